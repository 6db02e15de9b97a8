"""Every bad command-line value of ``python -m expert`` and ``python -m expert.suite``: exit status 2, one line on stderr naming the argument, no
traceback, and nothing solved or written."""

import json
import subprocess
import sys

import pytest

import expert.__main__ as expert_cli
import expert.suite as suite_cli
from tests.cli_errors import run_expecting_usage_error as _run

P1 = ["solve", "--paper-problem", "1"]
CUSTOM = ["solve", "--passive", "elbow", "--x0", "0", "0", "0", "0"]


def _no_work(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("work started although an argument was invalid")

    monkeypatch.setattr(expert_cli, "solve", forbidden)
    monkeypatch.setattr(expert_cli, "solve_paper", forbidden)
    monkeypatch.setattr(expert_cli, "table", forbidden)


@pytest.mark.parametrize(
    "argv, names",
    [
        (P1 + ["--T", "-1"], ["--T", "[0.001, 1000]"]),
        (P1 + ["--T", "0"], ["--T"]),
        (P1 + ["--T", "1e4"], ["--T"]),
        (P1 + ["--T", "nan"], ["--T", "finite"]),
        (CUSTOM + ["--xf", "nan", "0", "0", "0"], ["--xf", "'free'"]),
        (CUSTOM + ["--xf", "none", "0", "0", "0"], ["--xf", "'free'"]),
        (CUSTOM + ["--xf", "FREE", "0", "0", "0"], ["--xf", "'free'"]),
        (CUSTOM + ["--xf", "inf", "0", "0", "0"], ["--xf"]),
        # a free initial component is a final-value problem; free at both ends is not supported
        (["solve", "--passive", "elbow", "--x0", "free", "0", "0", "0", "--xf", "1", "0", "free", "0"], ["free components at both ends"]),
        (["solve", "--passive", "elbow", "--x0", "nan", "0", "0", "0", "--xf", "1", "0", "0", "0"], ["--x0"]),
        (P1 + ["--seed", "-5"], ["--seed", ">= 0"]),
        (P1 + ["--seed", "1.5"], ["--seed", "integer"]),
        (P1 + ["--N", "1"], ["--N", "[2, 100000]"]),
        (P1 + ["--N", "1000000"], ["--N"]),
        (P1 + ["--N", "ten"], ["--N"]),
        (P1 + ["--tol", "0"], ["--tol"]),
        (P1 + ["--tol", "nan"], ["--tol"]),
        (P1 + ["--max-iter", "0"], ["--max-iter"]),
        (P1 + ["--n-starts", "-1"], ["--n-starts"]),
        (P1 + ["--paper-problem", "5"], ["--paper-problem"]),
        (P1 + ["--passive", "elbow"], ["--paper-problem"]),
        (["solve"], ["--paper-problem"]),
        (["solve", "--passive", "shoulder", "--x0", "0", "0", "0", "0", "--xf", "0.5", "3.14159", "free", "0"],
         ["unreachable"]),
        (["solve", "--passive", "elbow", "--x0", "0", "0", "0", "0", "--xf", "2e6", "0", "0", "0"], ["xf[0]"]),
        # a winding search beyond its span limit is refused before any solve (expert.variants.windings.MAX_SPAN)
        (["solve", "--passive", "elbow", "--x0", "0", "0", "1e6", "0", "--xf", "1", "0", "0", "0", "--N", "16"],
         ["MAX_SPAN", "698892", "--angles literal"]),
        (["table", "--N", "1"], ["--N"]),
        (["paper", "--seed", "-1"], ["--seed"]),
        (["frobnicate"], ["invalid choice"]),
    ],
)
def test_expert_cli_bad_values(argv, names, monkeypatch, capsys):
    _no_work(monkeypatch)
    err = _run(expert_cli.main, argv, capsys)
    for name in names:
        assert name in err, err


def test_expert_cli_bad_paths_checked_before_the_solve(tmp_path, file_in_the_way, monkeypatch, capsys):
    _no_work(monkeypatch)
    cases = [
        (P1 + ["--plot", str(tmp_path / "figure.txt")], "unsupported file type '.txt'"),
        (P1 + ["--plot", str(file_in_the_way / "figure.png")], "is not a directory"),
        (P1 + ["--plot", str(tmp_path)], "is a directory"),
        (["table", "--out", str(file_in_the_way / "t.md")], "is not a directory"),
        (["paper", "--out", str(file_in_the_way)], "is not a directory"),
    ]
    for argv, what in cases:
        err = _run(expert_cli.main, argv, capsys)
        assert what in err and ("--plot" in err or "--out" in err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing written


def test_T_with_paper_problem_is_honoured(capsys):
    assert expert_cli.main(["solve", "--paper-problem", "3", "--N", "16", "--T", "2", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["problem"]["T"] == 2.0 and d["problem"]["xf"][1] == pytest.approx(3.141592653589793)
    assert d["t"][-1] == pytest.approx(2.0) and d["success"]


def test_plot_directory_is_created(tmp_path, capsys):
    out = tmp_path / "new" / "p3.svg"
    assert expert_cli.main(["solve", "--paper-problem", "3", "--N", "16", "--plot", str(out)]) == 0
    assert out.stat().st_size > 1000 and (tmp_path / "new" / "p3_stroboscope.svg").exists()


def test_no_traceback_from_the_module_entry_point():
    proc = subprocess.run([sys.executable, "-m", "expert", "solve", "--paper-problem", "1", "--plot", "/dev/null/x.png"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr


# ---------------------------------------------------------------------------------------------------------
# python -m expert.suite: every argument checked before any task is solved
# ---------------------------------------------------------------------------------------------------------
SUITE = ["--passive", "shoulder", "--no-progress"]


@pytest.mark.parametrize("argv, names", [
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
    (["--n", "3"], ["--passive"]),
])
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
    for argv in (SUITE + ["--out", str(file_in_the_way / "s.jsonl")], SUITE + ["--out", str(tmp_path)],
                 SUITE + ["--compare", str(tmp_path)]):
        err = _run(suite_cli.main, argv, capsys)
        assert "--out" in err or "--compare" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
