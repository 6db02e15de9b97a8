"""The expert's seeded robustness suite, ``python -m benchmarks.expert_suite``: its run on random tasks (slow), every
bad argument refused before any task is solved, Ctrl-C (one line saying how to resume, exit status 130) and the
resume from its results file.

The full 200-task suites per variant are run by ``make bench`` (results/expert_suite_*.md); the slow test keeps a
smaller sample under test so a regression in the initialiser or the globalisation is caught.
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import benchmarks.expert_suite as suite_cli
from benchmarks.expert_suite import run_suite
from tests.cli_errors import run_expecting_usage_error as _run
from tests.interrupts import default_sigint

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.parametrize("passive, n_tasks", [("elbow", 40), ("shoulder", 100)])
def test_default_solve_succeeds_on_random_tasks(passive, n_tasks, tmp_path):
    report = run_suite(passive, n_tasks=n_tasks, seed=0, out=tmp_path / "suite.jsonl", progress=False)
    assert report.n_tasks == n_tasks
    assert not report.false_successes  # every reported success passes the independent replay check
    assert report.success_rate >= 0.99, report.to_markdown()
    # resuming from the file solves nothing again and reports the same
    again = run_suite(passive, n_tasks=n_tasks, seed=0, out=tmp_path / "suite.jsonl", progress=False)
    assert [r.cost for r in again.results] == [r.cost for r in report.results]


# ---------------------------------------------------------------------------------------------------------
# every argument checked before any task is solved
# ---------------------------------------------------------------------------------------------------------
SUITE = ["--passive", "shoulder", "--no-progress"]


@pytest.mark.parametrize(
    "argv, names",
    [
        (SUITE + ["--n", "-3"], ["--n", ">= 1"]),
        (SUITE + ["--n", "0"], ["--n", ">= 1"]),
        (SUITE + ["--n", "two"], ["--n", "integer"]),
        (SUITE + ["--seed", "-1"], ["--seed", ">= 0"]),
        (SUITE + ["--tol", "0"], ["--tol"]),
        (SUITE + ["--tol", "nan"], ["--tol"]),
        (SUITE + ["--min-rate", "1.5"], ["--min-rate", "[0, 1]"]),
        (SUITE + ["--max-torque", "-2"], ["--max-torque"]),
        (SUITE + ["--max-torque", "inf"], ["--max-torque"]),
        (SUITE + ["--out", "/proc/nope"], ["--out", "/proc"]),
        (SUITE + ["--compare", "/nonexistent/base.jsonl"], ["--compare", "/nonexistent/base.jsonl"]),
        (SUITE + ["--markdown", "/proc/nope.md"], ["--markdown", "/proc"]),
        (["--n", "3"], ["--passive"]),
    ],
)
def test_suite_cli_bad_values_before_any_work(argv, names, monkeypatch, capsys):
    def forbidden(*args, **kwargs):
        raise AssertionError("work started although an argument was invalid")

    monkeypatch.setattr(suite_cli, "run_suite", forbidden)
    err = _run(suite_cli.main, argv, capsys)
    assert err.startswith("error: "), err
    for name in names:
        assert name in err, err


def test_suite_cli_bad_paths_before_any_work(tmp_path, file_in_the_way, monkeypatch, capsys):
    monkeypatch.setattr(suite_cli, "run_suite", lambda *a, **k: pytest.fail("work started"))
    for argv in (
        SUITE + ["--out", str(file_in_the_way / "s.jsonl")],
        SUITE + ["--out", str(tmp_path)],
        SUITE + ["--compare", str(tmp_path)],
        SUITE + ["--markdown", str(tmp_path)],
    ):
        err = _run(suite_cli.main, argv, capsys)
        assert "--out" in err or "--compare" in err or "--markdown" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


# ---------------------------------------------------------------------------------------------------------
# Ctrl-C and the resume
# ---------------------------------------------------------------------------------------------------------
def _status(main, argv) -> int:
    try:
        return main(argv)
    except KeyboardInterrupt:  # pytest would stop the session
        pytest.fail("Ctrl-C escaped main() (a traceback on the command line)")


def test_ctrl_c_in_the_suite_says_how_to_resume(monkeypatch, tmp_path, capsys):
    out = tmp_path / "suite.jsonl"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(suite_cli, "run_suite", interrupted)
    argv = [
        "--passive",
        "shoulder",
        "--n",
        "2",
        "--out",
        str(out),
        "--no-progress",
        "--markdown",
        str(tmp_path / "s.md"),
    ]
    assert _status(suite_cli.main, argv) == 130
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (
        f"python -m benchmarks.expert_suite: interrupted (Ctrl-C); rerun the same command to resume from {out}\n"
    )
    assert not (tmp_path / "s.md").exists()  # the report is written only when the suite has finished
    assert _status(suite_cli.main, ["--passive", "shoulder", "--n", "2", "--no-progress"]) == 130
    assert capsys.readouterr().err == (
        "python -m benchmarks.expert_suite: interrupted (Ctrl-C); nothing was kept (no --out)\n"
    )


def test_the_command_stops_on_ctrl_c_and_resumes_from_its_file(tmp_path):
    """The module as a user runs it from the repository's root: SIGINT after the first tasks are in the file, then
    the same command with fewer tasks solves none of them again, and writes its report under a provenance header."""
    out = tmp_path / "suite.jsonl"
    cmd = [
        sys.executable,
        "-m",
        "benchmarks.expert_suite",
        "--passive",
        "shoulder",
        "--n",
        "5000",  # minutes of solves: the shoulder's take milliseconds each, so fewer could all end before SIGINT lands
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.monotonic() + 60
    while (
        time.monotonic() < deadline
        and proc.poll() is None
        and (not out.exists() or len(out.read_text().splitlines()) < 2)
    ):
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert stdout == "" and stderr.strip().splitlines()[-1] == (
        f"python -m benchmarks.expert_suite: interrupted (Ctrl-C); rerun the same command to resume from {out}"
    )
    done = [json.loads(line) for line in out.read_text().splitlines() if line.strip().endswith("}")]
    assert len(done) >= 2 and len(done) < 5000
    md = tmp_path / "suite.md"
    res = subprocess.run(
        [*cmd[:6], "2", *cmd[7:], "--markdown", str(md)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert len(out.read_text().splitlines()) == len(done)  # nothing solved again: both tasks came from the file
    assert "| shoulder | 0 | 2 | 2 | 100.0% |" in res.stdout
    text = md.read_text()
    assert text.startswith("<!-- written by `") and "python -m benchmarks.expert_suite --passive shoulder --n 2" in text
    assert res.stdout in text
