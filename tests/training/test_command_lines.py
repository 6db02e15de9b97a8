"""The command lines of training: built from their config dataclasses (help and defaults cannot drift), the flags
of earlier releases kept, bad input one ``error:`` line with exit status 2 before any work."""

import dataclasses
import json
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pytest

import training.atlas.__main__ as atlas_cli
import training.benchmark.__main__ as benchmark_cli
import training.datasets.__main__ as datasets_cli
import training.evaluate as evaluate_cli
import training.learners.bc as bc
import training.learners.dagger as dagger
import training.learners.neural_plan.__main__ as neural_plan_cli
import training.learners.ppo as ppo
import training.suites as suites
from rr_env import ArmParams
from rr_env.cli import field_docs, parse
from tests.cli_errors import run_expecting_usage_error
from tests.training.small_atlas import TINY
from training.atlas.build import AtlasConfig
from training.atlas.store import Atlas
from training.learners.bc import BCCommand, BCConfig
from training.learners.dagger import DAggerConfig
from training.learners.ppo import PPOConfig

ENV = "RRPassiveShoulder-v0"


@dataclass
class _Inner:
    rate: float = 0.5
    """Learning rate [1/s] (``rate``, :func:`x.y`)."""
    widths: tuple[int, ...] = (3, 4)
    """Layer widths."""


@dataclass
class _Command:
    out: str
    """Where to write."""
    kind: Literal["a", "b"] = "a"
    """Which kind."""
    fast: bool = True
    """Go fast."""
    count: int | None = None
    """How many."""
    inner: _Inner = field(default_factory=_Inner)
    """Nested settings."""
    tags: list[str] = field(default_factory=list, metadata={"cli": {"action": "append"}})
    """Repeatable."""


def _fails(main, argv, capsys) -> str:
    err = run_expecting_usage_error(main, argv, capsys)
    assert err.startswith("error:"), err
    return err


def test_a_command_line_from_a_dataclass(capsys):
    assert field_docs(_Command)["fast"] == "Go fast."
    cmd = parse(
        _Command,
        ["--out", "o", "--no-fast", "--rate", "2", "--widths", "7", "8", "9", "--tags", "x", "--tags", "y", "--k", "b"],
        prog="p",
        aliases={"kind": ["--k"]},
    )
    assert cmd == _Command("o", "b", False, None, _Inner(2.0, (7, 8, 9)), ["x", "y"])
    assert parse(_Command, ["--out", "o"], prog="p") == _Command("o")
    with pytest.raises(SystemExit):
        parse(_Command, ["--help"], prog="p")
    text = " ".join(capsys.readouterr().out.split())
    assert "Learning rate [1/s] (rate, x.y). (default: 0.5)" in text and "Where to write. (required)" in text
    assert "--fast, --no-fast" in text and "(default: 3 4)" in text
    for argv, what in (
        (["--count", "x"], "must be an integer, got 'x'"),
        (["--out", "o", "--kind", "c"], "invalid choice"),
        ([], "required: --out"),
        (["--out", "o", "--rate", "fast"], "must be a number"),
    ):
        err = _fails(lambda a: parse(_Command, a, prog="p"), argv, capsys)
        assert what in err, err


@pytest.mark.parametrize(
    "module, cls, skip", [(bc, BCConfig, ()), (dagger, DAggerConfig, ("bc",)), (ppo, PPOConfig, ("overrides",))]
)
def test_every_config_field_is_a_flag_with_its_default_in_the_help(module, cls, skip, capsys):
    with pytest.raises(SystemExit):
        module.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        assert f"--{f.name.replace('_', '-')}" in text, f.name
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            continue  # required (PPO's --out)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if not isinstance(default, bool) and default is not None:
            shown = " ".join(map(str, default)) if isinstance(default, tuple) else str(default)
            assert f"(default: {shown})" in text or f"(default: {default:g})" in text, (f.name, shown)


def test_the_flags_of_earlier_releases_still_parse():
    cmd = parse(
        BCCommand,
        [
            "--env",
            ENV,
            "--dataset",
            "d",
            "--out",
            "o",
            "--features",
            "invariant",
            "--no-mirror",
            "--final-steps-weight",
            "3",
            "--hidden",
            "8",
            "8",
            "--epochs",
            "5",
            "--seed",
            "2",
        ],
        prog="p",
        aliases=bc.BC_ALIASES,
    )
    assert cmd.bc == BCConfig(
        env_id=ENV, feature_kind="invariant", mirror=False, final_steps_weight=3.0, hidden=(8, 8), epochs=5, seed=2
    )
    cmd = parse(
        dagger.DAggerCommand,
        [
            "--env",
            ENV,
            "--dataset",
            "d",
            "--out",
            "o",
            "--rounds",
            "2",
            "--episodes-per-round",
            "5",
            "--beta0",
            "0.3",
            "--beta-decay",
            "0.7",
            "--oracle",
            "closed-loop-expert",
            "--initial",
            "dir",
            "--finetune-epochs",
            "9",
            "--features",
            "raw",
            "--no-mirror",
            "--seed",
            "4",
        ],
        prog="p",
        aliases=bc.BC_ALIASES,
    )
    d = cmd.dagger
    assert (d.rounds, d.episodes_per_round, d.beta0, d.beta_decay, d.oracle, d.initial, d.finetune_epochs) == (
        2,
        5,
        0.3,
        0.7,
        "closed-loop-expert",
        "dir",
        9,
    )
    assert (d.bc.env_id, d.bc.feature_kind, d.bc.mirror, d.bc.seed) == (ENV, "raw", False, 4)
    cmd = parse(
        ppo.PPOCommand,
        [
            "--env",
            ENV,
            "--out",
            "o",
            "--timesteps",
            "100",
            "--conf-file",
            "f.yml",
            "--n-envs",
            "4",
            "--eval-freq",
            "10",
            "--eval-tasks",
            "3",
            "--checkpoint-freq",
            "0",
            "--no-progress",
        ],
        prog="p",
        aliases=ppo.PPO_ALIASES,
    )
    p = cmd.ppo
    assert (
        p.env_id,
        p.out,
        p.total_timesteps,
        p.hyperparams,
        p.eval_freq,
        p.eval_tasks,
        p.checkpoint_freq,
        p.progress_bar,
        cmd.n_envs,
    ) == (ENV, "o", 100, "f.yml", 10, 3, 0, False, 4)


@pytest.fixture
def no_work(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("work started although the input was bad")

    for module, name in (
        (bc, "train_bc"),
        (dagger, "train_dagger"),
        (ppo, "train_ppo"),
        (evaluate_cli, "evaluate"),
        (evaluate_cli, "evaluate_suite"),
        (benchmark_cli, "run_benchmark"),
        (suites, "build_suite"),
        (datasets_cli, "generate"),
    ):
        monkeypatch.setattr(module, name, forbidden)


@pytest.mark.parametrize(
    "main, argv, what",
    [
        (bc.main, ["--dataset", "d", "--out", "o", "--epochs", "0"], "epochs must be a positive integer"),
        (bc.main, ["--dataset", "d", "--out", "o", "--seed", "7000001"], "reserved"),
        (bc.main, ["--dataset", "rr/none/expert-v1", "--out", "o", "--datasets-path", "/nonexistent"], "no dataset"),
        (bc.main, ["--dataset", "d", "--out", "o", "--activation", "gelu"], "invalid choice"),
        (dagger.main, ["--dataset", "d", "--out", "o", "--oracle", "nobody"], "invalid choice"),
        (dagger.main, ["--dataset", "d", "--out", "o", "--beta0", "2"], "beta0"),
        (ppo.main, ["--timesteps", "many"], "must be an integer"),
        (
            evaluate_cli.main,
            ["--agent", "bogus", "--env", ENV, "--suite", "shoulder-heldout", "--out", "r.json"],
            "neither a built-in",
        ),
        (evaluate_cli.main, ["--agent", "zero", "--env", ENV, "--suite", "nope", "--out", "r.json"], "unknown suite"),
        (
            evaluate_cli.main,
            ["--agent", "zero", "--env", ENV, "--suite", "shoulder-heldout", "--n", "0", "--out", "r"],
            "--n must be a positive",
        ),
        (
            evaluate_cli.main,
            ["--agent", "zero", "--env", ENV, "--suite", "elbow-heldout", "--out", "r.json"],
            "is for RRPassiveElbow-v0",
        ),
        (
            evaluate_cli.main,
            ["--agent", "zero", "--suite", "shoulder-heldout", "--tasks", "t.json", "--out", "r.json"],
            "not both",
        ),
        (
            evaluate_cli.main,
            ["--agent", "zero", "--env", "CartPole-v1", "--suite", "shoulder-heldout", "--out", "r"],
            "not an rr_env",
        ),
        (benchmark_cli.main, ["--config", "nope"], "no benchmark config"),
        (benchmark_cli.main, ["--set", "colour=1"], "unknown keys"),
        (benchmark_cli.main, ["--workers", "two"], "must be an integer"),
        (suites.main, ["build", "--suite", "nope"], "invalid choice"),
        (benchmark_cli.main, ["--set", "agents=[sac]"], "external.sac"),
        (benchmark_cli.main, ["--set", "bc.epochs.x=1"], "not a mapping"),
        (datasets_cli.main, ["generate", "--out", "/proc/nope", "--episodes", "2"], "cannot write in /proc"),
        (evaluate_cli.main, ["--agent", "zero", "--env", ENV, "--out", "/proc/nope/r.json"], "cannot write in /proc"),
    ],
)
def test_bad_input_is_one_error_line_and_status_2_before_any_work(
    main, argv, what, no_work, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    err = _fails(main, argv, capsys)
    assert what in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize(
    "main, argv",
    [
        (evaluate_cli.main, ["--agent", "zero", "--env", ENV, "--suite", "shoulder-heldout"]),
        (bc.main, ["--dataset", "d"]),
        (dagger.main, ["--dataset", "d"]),
        (ppo.main, []),
        (benchmark_cli.main, []),
    ],
)
def test_an_out_path_under_a_file_is_refused_before_the_run(main, argv, file_in_the_way, no_work, capsys):
    err = _fails(main, argv + ["--out", str(file_in_the_way / "sub")], capsys)
    assert "--out" in err and "not a directory" in err, err


def test_ppo_checks_its_hyperparameter_file_first(tmp_path, no_work, capsys):
    err = _fails(ppo.main, ["--out", str(tmp_path / "ppo"), "--conf-file", str(tmp_path / "none.yml")], capsys)
    assert "none.yml" in err
    assert not (tmp_path / "ppo").exists()


@pytest.mark.parametrize(
    "main, prog", [(benchmark_cli.main, "training.benchmark"), (datasets_cli.main, "training.datasets")]
)
def test_the_package_command_lines_answer_help(main, prog, capsys):
    """The packages' ``__main__`` (``python -m training.datasets`` itself runs in tests/training/test_datasets.py)."""
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0 and "usage: python -m " + prog in capsys.readouterr().out


def test_the_benchmark_help_lists_the_configurations_the_keys_and_resuming(capsys):
    with pytest.raises(SystemExit):
        benchmark_cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "configurations: cluster, full, medium, quick" in text and "bc.epochs=5" in text
    for key in ("dataset_episodes", "per_env", "external", "suite_tasks"):
        assert f" {key} " in text, key
    assert "resuming: rerun the same command" in text and "config hash" in text


@pytest.mark.parametrize(
    "module, name, argv",
    [
        (datasets_cli, "generate", ["generate", "--out", "OUT", "--episodes", "2"]),
        (benchmark_cli, "run_benchmark", ["--out", "OUT"]),
        (evaluate_cli, "evaluate_suite", ["--agent", "zero", "--env", ENV, "--n", "1", "--out", "OUT/r.json"]),
        (suites, "build_suite", ["build", "--suite", "elbow-heldout", "--out", "OUT"]),
    ],
)
def test_ctrl_c_is_one_line_and_status_130(module, name, argv, monkeypatch, tmp_path, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(module, name, interrupted)
    main = module.main
    assert main([a.replace("OUT", str(tmp_path / "o")) for a in argv]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("interrupted;") and "rerun the same command" in err[0]


@pytest.mark.parametrize(
    "argv, what",
    [
        (
            [
                "training.evaluate",
                "--agent",
                "zero",
                "--env",
                ENV,
                "--suite",
                "shoulder-heldout",
                "--n",
                "0",
                "--out",
                "r",
            ],
            "--n must be a positive",
        ),
        (["training.suites", "build", "--suite", "nope"], "invalid choice"),
    ],
)
def test_the_module_entry_points_print_one_line_and_nothing_else(argv, what, tmp_path):
    """(runpy would warn on stderr if importing the package imported the module it runs.)"""
    out = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 2 and out.stdout == "" and what in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


@dataclass
class _Boxed:
    box: list[tuple[float, float]] | None = None
    """A box, (lo, hi) per component."""
    corners: tuple[tuple[int, int, int], ...] = ((0, 0, 0),)
    """Corners."""


@dataclass
class _Nested:
    box: list[list[float]] | None = None
    """Items of no fixed length."""


@dataclass
class _Records:
    rows: list[dict] = field(default_factory=list)
    """Items of no type the command line takes."""


def test_a_sequence_of_fixed_length_items_is_one_flag_of_k_values_per_item(capsys):
    """A field of items of a fixed length k (``list[tuple[float, float]]``) is one flag taking k values per item;
    a field of items the command line cannot take is a TypeError when the command line is built, not a field
    silently left off it."""
    cmd = parse(_Boxed, ["--box", "0", "1", "-2.5", "2", "--corners", "1", "2", "3", "4", "5", "6"], prog="p")
    assert cmd == _Boxed([(0.0, 1.0), (-2.5, 2.0)], ((1, 2, 3), (4, 5, 6)))
    assert parse(_Boxed, [], prog="p") == _Boxed()
    with pytest.raises(SystemExit):
        parse(_Boxed, ["--help"], prog="p")
    assert "(default: 0 0 0)" in " ".join(capsys.readouterr().out.split())
    err = _fails(lambda a: parse(_Boxed, a, prog="p"), ["--box", "0", "1", "2"], capsys)
    assert err == "error: --box takes 2 values per item, got 3", err
    err = _fails(lambda a: parse(_Boxed, a, prog="p"), ["--corners", "1", "x", "3"], capsys)
    assert "must be an integer, got 'x'" in err, err
    for cls, what in ((_Nested, r"_Nested\.box: .*list\[float\]"), (_Records, r"_Records\.rows: .*dict")):
        with pytest.raises(TypeError, match=what):
            parse(cls, [], prog="p")


def test_the_atlas_command_line_builds_a_sub_box_and_leaves_only_the_atlas(tiny_atlas, tmp_path, capsys):
    """``python -m training.atlas build`` with the tiny atlas's settings as flags (its box as --box) builds the
    tiny atlas, bit for bit, and leaves the atlas and its rounds' state (OUT.partial, which a build of more rounds
    continues): no lock folder."""
    out = tmp_path / "a.npz"
    argv = ["build", "--out", str(out), "--intervals", "3", "3", "3", "--pad", "0"]
    argv += ["--box", *(str(v) for lo_hi in TINY.box for v in lo_hi), "--rounds", "2", "--check-entries", "30"]
    argv += ["--heldout", "10", "--seeds-per-round", "2", "--workers", "0"]
    assert atlas_cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["out"] == str(out) and summary["branches"] == len(tiny_atlas.branches)
    built = Atlas.load(out)
    assert built.box == tiny_atlas.box and AtlasConfig(**built.meta["config"]) == TINY
    for k, v in tiny_atlas.nodes.items():
        assert np.array_equal(built.nodes[k], v), k
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "a.npz.partial"]


@pytest.mark.parametrize(
    "argv, what",
    [
        (["build", "--out", "a.npz", "--box", "1", "1.3", "0.3"], "--box takes 2 values per item, got 3"),
        (["build", "--out", "a.npz", "--box", "1", "1.3", "0.3", "0.6"], "AtlasConfig.box must be 3 pairs"),
        (["build", "--out", "a.npz", "--box", "1", "1", "0", "1", "0", "1"], "AtlasConfig.box must be 3 pairs"),
        (["build", "--out", "a.npz", "--rounds", "0"], "AtlasConfig.rounds must be an integer >= 1, got 0"),
        (["build", "--out", "a.npz", "--workers", "-1"], "--workers must be a non-negative integer"),
        (["coverage", "--atlas", "a.npz", "--n", "0"], "--n must be a positive integer, got 0"),
        (["coverage", "--atlas", "a.npz", "--n", "-3"], "--n must be a positive integer, got -3"),
        (["coverage", "--atlas", "a.npz", "--workers", "-1"], "--workers must be a non-negative integer"),
        (["coverage", "--atlas", "a.npz", "--n", "x"], "must be an integer, got 'x'"),
    ],
)
def test_the_atlas_commands_check_their_numbers_before_any_work(argv, what, tmp_path, capsys, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("work started although the input was bad")

    for name in ("atlas_for", "coverage", "load_suite"):
        monkeypatch.setattr(atlas_cli, name, forbidden)
    monkeypatch.setattr(atlas_cli.Atlas, "load", forbidden)
    monkeypatch.chdir(tmp_path)
    err = _fails(atlas_cli.main, argv, capsys)
    assert what in err, err
    assert list(tmp_path.iterdir()) == []


def test_python_m_training_lists_every_command_line_and_the_version():
    import importlib

    import training
    from training.__main__ import COMMANDS

    out = subprocess.run([sys.executable, "-m", "training"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stderr == ""
    for module, _ in COMMANDS:
        assert f"python -m {module}" in out.stdout
        packages = (
            "training.datasets",
            "training.benchmark",
            "training.robustness",
            "training.atlas",
            "training.learners.neural_plan",
        )
        mod = importlib.import_module(module.split()[0] + (".__main__" if module.split()[0] in packages else ""))
        assert callable(mod.main), module
    assert training.__version__ in out.stdout
    v = subprocess.run(
        [sys.executable, "-m", "training.evaluate", "--version"], capture_output=True, text=True, timeout=120
    )
    assert v.returncode == 0 and training.__version__ in v.stdout


@pytest.mark.parametrize(
    "main, argv",
    [
        (bc.main, ["--help"]),
        (dagger.main, ["--help"]),
        (ppo.main, ["--help"]),
        (benchmark_cli.main, ["--help"]),
        (evaluate_cli.main, ["--help"]),
        (datasets_cli.main, ["generate", "--help"]),
    ],
)
def test_help_is_plain_text_with_a_help_line_for_every_flag(main, argv, capsys):
    import re

    with pytest.raises(SystemExit):
        main(argv)
    text = capsys.readouterr().out
    assert "``" not in text and not re.search(r":(func|class|mod|meth|attr|data):", text), text
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^  (--[\w-]+)", line)
        if m and m.group(1) not in ("--help", "--version"):
            same_line = re.search(r"\S {2,}\S", line.strip())
            next_line = i + 1 < len(lines) and re.match(r"^ {20,}\S", lines[i + 1])
            assert same_line or next_line, f"{m.group(1)} has no help"


def test_a_nested_field_named_like_an_enclosing_one_gets_its_path_as_a_prefix():
    """DAgger's --select-tasks (its rounds) and --bc-select-tasks (BC's epochs) are two flags, not a conflict."""
    from rr_env.cli import parse

    cmd = parse(
        dagger.DAggerCommand,
        ["--dataset", "d", "--out", "o", "--select-tasks", "5", "--bc-select-tasks", "7", "--select-every", "3"],
        prog="x",
    )
    assert (cmd.dagger.select_tasks, cmd.dagger.bc.select_tasks, cmd.dagger.bc.select_every) == (5, 7, 3)
    b = parse(bc.BCCommand, ["--dataset", "d", "--out", "o", "--select-tasks", "4"], prog="x")
    assert b.bc.select_tasks == 4  # no enclosing field of that name: the plain flag


def test_one_version_number_read_from_the_package_metadata():
    """``--version``, ``training.__version__`` and every results header (the provenance's package versions) give
    the installed package's version; no module writes a version number of its own."""
    import importlib.metadata
    import re
    from pathlib import Path

    import training
    from training.common.provenance import versions

    installed = importlib.metadata.version("rr-underactuated")
    assert training.__version__ == installed == versions()["rr-underactuated"]
    v = subprocess.run([sys.executable, "-m", "training", "--version"], capture_output=True, text=True, timeout=120)
    assert v.returncode == 0 and installed in v.stdout, v.stdout
    root = Path(training.__file__).resolve().parents[1]
    literal = re.compile(r"^\s*__version__\s*=\s*['\"]\d+\.\d+", re.M)  # a release number (not the fallback)
    for package in ("rr_env", "expert", "training"):
        for path in (root / package).rglob("*.py"):
            assert not literal.search(path.read_text()), f"{path} writes its own version number"


@pytest.mark.parametrize(
    "override, what",
    [
        ("bc.epochs=0", "bc: BCConfig.epochs must be a positive integer"),
        ("bc.lr=-1", "BCConfig.lr"),
        ("bc.hidden=[0]", "BCConfig.hidden"),
        ("dagger.rounds=-1", "dagger: DAggerConfig.rounds"),
        ("dart.rounds=-1", "dart: DAggerConfig.rounds"),
        ("per_env.RRPassiveElbow-v0.bc.epochs=0", "per_env.RRPassiveElbow-v0.bc: BCConfig.epochs"),
        ("bc.nokey=3", "bc.nokey: not a setting"),
        ("bc.seed=3", "bc.seed: set by the benchmark"),
        ("dagger.nokey=3", "dagger.nokey: not a setting"),
        ("ppo.nokey=3", "ppo.nokey: not a setting"),
        ("plan_library.nokey=3", "plan_library.nokey: not a setting"),
        ("plan_network.hidden=[0]", "plan_network"),
        ("atlas.passive=elbow", "atlas.passive: set by the benchmark"),
        ("atlas.intervals=[3, 3, 3]", "atlas (of RRPassiveShoulder-v0): AtlasConfig.intervals"),
        ("per_env.RRPassiveElbow-v0.atlas.rounds=0", "per_env.RRPassiveElbow-v0.atlas: AtlasConfig.rounds"),
        ("neural_plan.seed=1", "neural_plan.seed: set by the benchmark"),
        ("neural_plan.dtype=half", "neural_plan: NeuralPlanConfig.dtype"),
        ("per_env.RRPassiveElbow-v0.colour=1", "per_env.RRPassiveElbow-v0.colour"),
        ("per_env.CartPole-v1.bc={epochs: 3}", "per_env.CartPole-v1: unknown env id"),
        ("bc=3", "bc must be a mapping"),
        ("seeds=-1", "seeds must be a non-empty list"),
        ("seeds=[]", "seeds must be a non-empty list"),
        ("seeds=[0, 0]", "seeds: 0 twice"),
        ("seeds=[a]", "seeds"),
        ("envs=[]", "envs must be a non-empty list"),
        ("suite_tasks=0", "suite_tasks must be"),
        ("suite_tasks=201", "suite_tasks must be"),
        ("ppo.timesteps=-5", "ppo.timesteps"),
        ("ppo.timesteps.RRPassiveElbow-v0=-1", "ppo.timesteps"),
        ("ppo_residual.timesteps=0", "ppo_residual.timesteps"),
        ("ppo.eval_tasks=0", "eval_tasks"),
        ("ppo.hyperparams=none.yml", "none.yml"),
        ("ppo.overrides={n_envs: 0}", "n_envs"),
        ("dataset_episodes=0", "dataset_episodes"),
        ("dataset_episodes.RRPassiveElbow-v0=1", "dataset_episodes"),
        ("workers=-1", "workers"),
        ("example_tasks=-1", "example_tasks"),
    ],
)
def test_every_benchmark_override_is_checked_before_any_work(override, what, no_work, capsys, tmp_path, monkeypatch):
    """docs/benchmark.md: every --set is checked with the rest of the configuration before any work starts (no
    dataset built, no learner run): one ``error:`` line naming the entry, exit status 2."""
    import training.benchmark.run as run

    monkeypatch.setattr(run, "generate", lambda *a, **k: pytest.fail("a dataset was built"))
    monkeypatch.chdir(tmp_path)
    err = _fails(benchmark_cli.main, ["--out", str(tmp_path / "o"), "--set", override], capsys)
    assert what in err, err
    assert list(tmp_path.iterdir()) == []
    if override == "workers=-1":  # the flag is checked as the key
        assert what in _fails(benchmark_cli.main, ["--out", str(tmp_path / "o"), "--workers", "-1"], capsys)
        assert list(tmp_path.iterdir()) == []


def _saved_mlp_agent(path, env_id, max_torque=400.0):
    """A saved (untrained) BC agent of ``env_id``: what ``--initial`` / ``--base-agent`` take."""
    from training.common.spec import env_spec
    from training.features import features
    from training.learners.bc import MLPAgent, MLPPolicy

    n_in = features(np.zeros((1, 18), np.float32), "terminal").shape[1]
    agent = MLPAgent(
        env_spec(env_id, max_torque=max_torque),
        MLPPolicy.build(n_in, (4,), "silu"),
        "terminal",
        (4,),
        "silu",
        "bc",
        {"config_hash": "x"},
    )
    return agent.save(path)


def _damaged_agent(path):
    """A directory with a valid ``agent.json`` whose weights are truncated (a copy interrupted, a disk full)."""
    d = _saved_mlp_agent(path, ENV)
    (d / "model.pt").write_bytes((d / "model.pt").read_bytes()[:100])
    return d


@pytest.mark.parametrize("which", ["damaged", "other-arm", "other-torque"])
def test_dagger_checks_its_initial_agent_before_any_work(which, small_dataset, tmp_path, no_work, capsys):
    out, _ = small_dataset
    agent = {
        "damaged": lambda p: _damaged_agent(p),
        "other-arm": lambda p: _saved_mlp_agent(p, "RRPassiveElbow-v0"),
        "other-torque": lambda p: _saved_mlp_agent(p, ENV, 50.0),
    }[which](tmp_path / "bc")
    err = _fails(
        dagger.main,
        [
            "--dataset",
            "rr/passive-shoulder/expert-v1",
            "--datasets-path",
            str(out),
            "--out",
            str(tmp_path / "d"),
            "--initial",
            str(agent),
        ],
        capsys,
    )
    assert (
        str(agent) in err
        and {"damaged": "model.pt", "other-arm": "passive", "other-torque": "max_torque"}[which] in err
    )
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("which", ["damaged", "other-arm"])
def test_ppo_checks_its_base_agent_before_copying_it(which, tmp_path, capsys, monkeypatch):
    """A damaged base agent (or one of the other arm) is refused before anything is written: no copy in OUT/base
    that a later run would take for the base of this run; and a plain run refuses an OUT that holds one."""
    agent = (
        _damaged_agent(tmp_path / "base")
        if which == "damaged"
        else _saved_mlp_agent(tmp_path / "base", "RRPassiveElbow-v0")
    )
    out = tmp_path / "run"
    err = _fails(
        ppo.main,
        ["--out", str(out), "--base-agent", str(agent), "--timesteps", "64", "--n-envs", "2", "--no-progress"],
        capsys,
    )
    assert str(agent) in err and ("model.pt" in err if which == "damaged" else "passive" in err), err
    assert not out.exists()
    with pytest.raises(ValueError, match="base agent"):  # the library refuses it before copying it too
        ppo.train_ppo(
            PPOConfig(
                env_id=ENV,
                out=str(out),
                total_timesteps=64,
                overrides={"n_envs": 2},
                base_agent=str(agent),
                progress_bar=False,
                eval_freq=0,
            )
        )
    assert not (out / "base").exists()
    (out / "base").mkdir(parents=True)  # as a residual run killed before its first checkpoint leaves it
    err = _fails(ppo.main, ["--out", str(out), "--timesteps", "64", "--n-envs", "2"], capsys)
    assert "base" in err and "residual" in err, err


@pytest.mark.parametrize(
    "argv, what",
    [
        (["--n-envs", "0"], "n_envs"),
        (["--n-envs", "-2"], "n_envs"),
        (["--eval-tasks", "0"], "eval_tasks"),
        (["--timesteps", "0"], "timesteps"),
        (["--seed", "-1"], "seed"),
    ],
)
def test_ppo_bad_numbers_are_one_error_line(argv, what, tmp_path, no_work, capsys):
    err = _fails(ppo.main, ["--out", str(tmp_path / "p")] + argv, capsys)
    assert what in err, err
    assert not (tmp_path / "p").exists()


def test_ppo_needs_an_out_as_every_learner(no_work, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = _fails(ppo.main, ["--timesteps", "64"], capsys)
    assert "--out" in err and "required" in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv, what",
    [
        (["--lr", "-1"], "BCConfig.lr"),
        (["--lr", "nan"], "BCConfig.lr"),
        (["--hidden", "0"], "BCConfig.hidden"),
        (["--hidden", "8", "-1"], "BCConfig.hidden"),
        (["--weight-decay", "-0.1"], "BCConfig.weight_decay"),
        (["--batch-size", "0"], "BCConfig.batch_size"),
    ],
)
def test_bc_bad_numbers_are_one_error_line(argv, what, tmp_path, no_work, capsys):
    err = _fails(bc.main, ["--dataset", "d", "--out", str(tmp_path / "b")] + argv, capsys)
    assert what in err, err
    assert not (tmp_path / "b").exists()


class _Stop(Exception):
    pass


@pytest.mark.parametrize("name", ["bc", "dagger", "plan_library"])
def test_the_learners_take_the_env_from_the_dataset(name, small_dataset, tmp_path, monkeypatch, capsys):
    """No --env: the agent is for the dataset's env (the passive shoulder's here, where BC's and DAgger's --env
    default was the shoulder and the plan library's the elbow); a --env of the other arm is one plain error line."""
    import importlib

    from tests.training.small_datasets import SMALL

    module = importlib.import_module(f"training.learners.{name}")
    out, _ = small_dataset
    seen = {}

    def stop(
        *args, **kwargs
    ):  # train_bc(demos, cfg, ...), train_dagger(demos, cfg, ...), train_plan_library(refs, cfg, ...)
        seen["cfg"] = args[1]
        raise _Stop

    monkeypatch.setattr(
        module, {"bc": "train_bc", "dagger": "train_dagger", "plan_library": "train_plan_library"}[name], stop
    )
    argv = ["--dataset", "rr/passive-shoulder/expert-v1", "--datasets-path", str(out), "--out", str(tmp_path / "a")]
    err = _fails(module.main, argv + ["--env", "RRPassiveElbow-v0"], capsys)
    assert "dataset 'rr/passive-shoulder/expert-v1' holds demonstrations of RRPassiveShoulder-v0" in err, err
    assert "not of RRPassiveElbow-v0" in err and "passive joint" in err, err
    with pytest.raises(_Stop):
        module.main(argv)
    cfg = {"bc": lambda c: c, "dagger": lambda c: c.bc, "plan_library": lambda c: c}[name](seen["cfg"])
    assert cfg.env_id in ((None, SMALL.env_id) if name != "plan_library" else (SMALL.env_id,))


@pytest.mark.parametrize(
    "content",
    [
        "garbage{",
        '{"x0": 1}',
        '[{"x0": 1}]',
        '[{"x0": [0, 0, 0, 0], "xf": [1, 0, 0, 0], "T": "a", "N": 16}]',
        "[3]",
        None,
    ],
)
def test_a_bad_task_file_is_one_error_line_naming_it(content, tmp_path, no_work, capsys):
    path = tmp_path / "tasks.json"
    if content is not None:
        path.write_text(content)
    err = _fails(
        evaluate_cli.main,
        ["--agent", "zero", "--env", "RRPassiveElbow-v0", "--tasks", str(path), "--out", str(tmp_path / "r.json")],
        capsys,
    )
    assert str(path) in err, err
    assert not (tmp_path / "r.json").exists()


@pytest.fixture
def heavy_atlas(tiny_atlas, tmp_path):
    """The tiny atlas's file, as if it had been built for another arm (ArmParams(m2=2))."""
    return dataclasses.replace(tiny_atlas, params=ArmParams(m2=2.0)).save(tmp_path / "heavy.npz")


def test_an_atlas_of_another_arm_is_refused_before_any_work(heavy_atlas, tmp_path, capsys, monkeypatch):
    """An atlas records its arm: neither a neural plan is trained on it for the registered env (the default arm)
    nor its coverage measured against a suite of that env's optima; one error line naming both arms."""

    def forbidden(*args, **kwargs):
        raise AssertionError("work started although the input was bad")

    monkeypatch.setattr(neural_plan_cli, "train_neural_plan", forbidden)
    monkeypatch.setattr(atlas_cli, "coverage", forbidden)
    out = tmp_path / "agent"
    err = _fails(neural_plan_cli.main, ["--atlas", str(heavy_atlas), "--out", str(out)], capsys)
    assert "the atlas is for RRPassiveElbow-v0" in err and "ArmParams.m2 2 vs 1 differ" in err, err
    assert not (out / "agent.json").exists()
    err = _fails(atlas_cli.main, ["coverage", "--atlas", str(heavy_atlas), "--suite", "elbow-heldout"], capsys)
    assert f"the atlas {heavy_atlas} is for" in err and "ArmParams.m2 2 vs 1 differ" in err, err
