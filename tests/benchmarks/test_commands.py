"""Every module of ``benchmarks/`` is a command of the one command-line layer (:mod:`benchmarks.common` over
:mod:`rr_env.cli`), so that the contract cannot drift: it imports without ``sys.path`` edits, answers ``--help``
(status 0) and refuses a bad flag or value with one ``error:`` line and status 2 before any work; its arguments are
one config dataclass whose every field has a docstring (the help); ``--markdown PATH`` is checked before the work
and the provenance header names the ``python -m benchmarks.<name>`` command.  The process pool of the benchmarks
(:func:`benchmarks.common.map_tasks`) keeps the items' order and reports failed items."""

from __future__ import annotations

import dataclasses
import importlib
import os
import pkgutil
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import benchmarks
from benchmarks.common import STOPPED, Command, TasksFailed, benchmark_command, map_tasks, parse_command
from benchmarks.report import command, markdown
from rr_env.cli import field_docs
from tests.interrupts import default_sigint

ROOT = Path(__file__).resolve().parents[2]
HELPERS = {"common", "limits_check"}
"""The modules of benchmarks/ that are not commands (benchmarks/__init__.py says what they hold)."""
MODULES = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__))
COMMANDS = [m for m in MODULES if m not in HELPERS]
NEEDS_CASADI = {
    "casadi_midpoint",
    "bench_expert",
    "physical_arms",
    "final_value_check",
    "torque_limits",
    "free_time_scan",
}
"""The commands that import the CasADi reference (the ``bench`` extra) at module level."""


def _module(name: str):
    if name in NEEDS_CASADI:
        pytest.importorskip("casadi")
    return importlib.import_module(f"benchmarks.{name}")


def _command_class(mod) -> type[Command]:
    classes = [
        v for v in vars(mod).values() if isinstance(v, type) and issubclass(v, Command) and v.__module__ == mod.__name__
    ]
    assert len(classes) == 1, f"{mod.__name__}: {classes}"
    return classes[0]


def test_the_modules_are_the_commands_and_the_named_helpers():
    assert set(HELPERS) <= set(MODULES)
    for name in MODULES:
        source = (ROOT / "benchmarks" / f"{name}.py").read_text()
        assert "sys.path" not in source, f"benchmarks/{name}.py edits sys.path"
        assert callable(getattr(_module(name), "main", None)) == (name not in HELPERS), name
        assert "argparse.ArgumentParser" not in source, f"benchmarks/{name}.py: a parser of its own"


@pytest.mark.parametrize("name", COMMANDS)
def test_help_is_status_0_and_names_the_module(name, capsys):
    mod = _module(name)
    with pytest.raises(SystemExit) as exc:
        mod.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: python -m benchmarks.{name} ")
    assert "--markdown PATH" in out or "--markdown [PATH]" in out


@pytest.mark.parametrize("name", COMMANDS)
def test_a_bad_flag_is_one_error_line_and_status_2(name, capsys):
    mod = _module(name)
    with pytest.raises(SystemExit) as exc:
        mod.main(["--no-such-flag"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err


@pytest.mark.parametrize("name", COMMANDS)
def test_the_arguments_are_one_dataclass_whose_fields_are_documented(name):
    cls = _command_class(_module(name))
    docs = field_docs(cls)
    assert [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)] == []


REQUIRED = {
    "bc_data_scale": ["--npz", "FILE"],
    "dagger_label_classes": ["--datasets-path", "DIR", "--agent", "DIR"],
    "elbow_modes": ["--dataset", "FILE"],
    "expert_suite": ["--passive", "shoulder"],
    "handover": ["--agent", "zero"],
    "plan_library_scale": ["--npz", "FILE"],
    "plan_network_scale": ["--library", "FILE"],
    "neural_plan": ["--atlas", "FILE", "--agent", "DIR"],
    "neural_plan_fit": ["--atlas", "FILE"],
    "neural_plan_gate": ["--atlas", "FILE"],
    "report": [],
}
"""The required arguments of the commands that have some (FILE, DIR: an existing file, folder)."""


def _parse(name: str, argv: list[str]):
    """The command's dataclass from ``argv`` as its main parses it (no work can start here)."""
    mod = _module(name)
    return parse_command(_command_class(mod), argv, mod.__file__, mod.__doc__)


@pytest.mark.parametrize("name", COMMANDS)
def test_an_unwritable_markdown_file_is_refused_before_any_work(name, tmp_path, capsys):
    required = [
        str(tmp_path) if a == "DIR" else str(Path(__file__)) if a == "FILE" else a for a in REQUIRED.get(name, [])
    ]
    tail = ["--", "python", "-c", "pass"] if name == "report" else []
    with pytest.raises(SystemExit) as exc:
        _parse(name, [*required, "--markdown", str(tmp_path), *tail])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: --markdown") and "is a directory" in err, err


@pytest.mark.parametrize(
    "name, argv, fragment",
    [
        ("suite_optimality", ["--n", "0"], "--n must be >= 1"),
        ("suite_optimality", ["--library", "default", "65"], "--library"),
        ("suite_optimality", ["--suites", "nope"], "invalid choice"),
        ("windings_check", ["--workers", "0"], "--workers"),
        ("windings_check", ["--evals", "/nonexistent/e.json"], "--evals"),
        ("control_precision", ["--n", "201"], "--n must be in 1..200"),
        ("control_precision", ["--levels", "1.5"], "--levels"),
        ("library_duplicates", ["--seed", "1", "2", "--n-seed", "3"], "one --n-seed per --seed"),
        ("elbow_cold_trace", ["--every", "0"], "--every"),
        ("bc_data_scale", [], "one of --records and --npz"),
        ("bc_data_scale", ["--npz", "/nonexistent.npz"], "--npz /nonexistent.npz: no such file"),
        ("bench_datasets", ["--sigmas", "1e-3,x"], "--sigmas"),
        ("bench_env", ["--seconds", "0"], "--seconds"),
        ("bench_overheads", ["--tasks", "0"], "--tasks"),
        ("replay_accuracy", ["--n", "two"], "must be an integer"),
        ("convergence_order", ["--problems", "5"], "--problems"),
        ("tolerance_optimum", ["--tolerances", "0"], "tolerance in (0, 1]"),
        ("expert_large_n", ["--extra-tol", "-1"], "--extra-tol"),
        ("expert_profile", ["--compare", "/nonexistent.npz"], "--compare"),
        ("free_time_curve", ["--bounds", "3", "1"], "--bounds"),
        ("free_time_scan", ["--n-elbow", "-1"], "--n-elbow"),
        ("handover", ["--agent", "zero", "--m", "1,x"], "--m"),
        ("handover", ["--agent", "zero", "--env", "CartPole-v1"], "unknown env id"),
        ("torque_limits", ["--elbow-tasks", "200"], "--elbow-tasks"),
        ("casadi_midpoint", ["--md", "/proc/x.md"], "--md"),
        ("plan_library_scale", ["--npz", "/nonexistent.npz"], "--npz"),
        ("neural_plan", ["--atlas", "/nonexistent.npz", "--agent", "/tmp"], "--atlas /nonexistent.npz: no such file"),
        ("neural_plan", ["--atlas", __file__, "--agent", "/nonexistent"], "--agent /nonexistent: no such directory"),
        ("neural_plan", ["--atlas", __file__, "--agent", "/tmp", "--compare", "bc"], "NAME=PATH"),
        ("neural_plan", ["--atlas", __file__, "--agent", "/tmp", "--suite", "nope"], "unknown suite 'nope'"),
        ("neural_plan_fit", ["--atlas", "/nonexistent.npz"], "--atlas /nonexistent.npz: no such file"),
        ("neural_plan_fit", ["--atlas", __file__, "--pieces", "0"], "--pieces"),
        ("neural_plan_fit", ["--atlas", __file__, "--piece-volume", "0"], "--piece-volume must be > 0"),
        ("neural_plan_gate", ["--atlas", "/nonexistent.npz"], "--atlas /nonexistent.npz: no such file"),
        ("neural_plan_gate", ["--atlas", __file__, "--variants", "float32:x:3"], "BATCH must be 'full' or an integer"),
        ("neural_plan_gate", ["--atlas", __file__, "--variants", "half:full:3"], "GateSettings.dtype"),
        ("dagger_label_classes", ["--datasets-path", "/nonexistent", "--agent", "/nonexistent"], "--datasets-path"),
        ("report", ["--markdown", "x.md"], "give the command after --"),
    ],
)
def test_bad_values_are_one_error_line_before_any_work(name, argv, fragment, capsys):
    with pytest.raises(SystemExit) as exc:
        _parse(name, argv)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == "" and len(err.splitlines()) == 1 and err.startswith("error: ") and fragment in err, err


def test_the_provenance_header_names_the_module_command(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert command("benchmarks/replay_accuracy.py", ["--n", "3"]) == "python -m benchmarks.replay_accuracy --n 3"
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    path = tmp_path / "r.md"
    with markdown(path, str(ROOT / "benchmarks" / "replay_accuracy.py"), ["--n", "3", "--markdown", str(path)]):
        print("| a |")
    text = path.read_text()
    assert text.startswith(
        f"<!-- written by `OMP_NUM_THREADS=1 python -m benchmarks.replay_accuracy --n 3 --markdown {path}`"
    )
    assert text.endswith("| a |\n") and capsys.readouterr().out == "| a |\n"


def test_the_modules_run_from_the_repository_root_without_path_edits():
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(
        [sys.executable, "-m", "benchmarks.report", "--markdown", "x.md"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and res.stdout == "" and res.stderr == "error: give the command after --\n"
    res = subprocess.run(
        [sys.executable, "-m", "benchmarks.windings_check", "--help"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0 and res.stdout.startswith("usage: python -m benchmarks.windings_check"), res.stderr


# ---------------------------------------------------------------------------------------------------------
# the process pool of the benchmarks
# ---------------------------------------------------------------------------------------------------------
_WARM_UPS: list[int] = []


def _warm_up() -> None:
    _WARM_UPS.append(os.getpid())


def _square_after_warm_up(x: int) -> tuple[int, int]:
    """``(x * x, warm-ups this process has run)``; 3 raises."""
    if x == 3:
        raise ValueError("three")
    return x * x, len(_WARM_UPS)


def test_map_tasks_keeps_the_order_and_warms_each_worker_once():
    values = map_tasks(
        _square_after_warm_up,
        [x for x in range(8) if x != 3],
        workers=2,
        desc="squares",
        warm_up=_warm_up,
        progress=False,
    )
    assert [v for v, _ in values] == [x * x for x in range(8) if x != 3]
    assert {n for _, n in values} == {1}  # every worker warmed up once, before its first item
    assert _WARM_UPS == []  # in the workers, not here


def test_failed_items_are_reported_together_after_the_others_ran(capsys):
    with pytest.raises(TasksFailed, match=r"squares: 1 of 6 work items failed \(item 3: ValueError: three\)"):
        map_tasks(_square_after_warm_up, range(6), workers=2, desc="squares", progress=False)

    @benchmark_command
    def main(argv=None) -> int:
        map_tasks(_square_after_warm_up, range(6), workers=2, desc="squares", progress=False)
        return 0

    assert main() == 1
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: squares: 1 of 6 work items failed")


def test_ctrl_c_on_the_pool_is_one_line_and_status_130(tmp_path):
    """A terminal's Ctrl-C (SIGINT to the whole process group) while the workers solve: the command stops within
    seconds with the line STOPPED and status 130, no worker prints a traceback, and --markdown is not written."""
    md = tmp_path / "w.md"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "benchmarks.windings_check",
            "--suites",
            "shoulder-heldout",
            "--workers",
            "2",
            "--markdown",
            str(md),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: proc.stderr.read(1), "")), daemon=True)
    reader.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not re.search(r" [1-9]\d*/200 ", "".join(err)):
        time.sleep(0.1)
    assert proc.poll() is None, "".join(err)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("still running 20 s after Ctrl-C")
    reader.join(timeout=5)
    text = "".join(err)
    assert proc.returncode == 130, text
    assert "Traceback" not in text and text.strip().splitlines()[-1] == STOPPED, text
    assert not md.exists()
