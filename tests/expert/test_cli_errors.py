"""Every bad command-line value of ``python -m expert``: exit status 2, one line on stderr naming the argument, no
traceback, and nothing solved or written (the robustness suite's: tests/benchmarks/test_expert_suite.py)."""

import json
import subprocess
import sys

import pytest

import expert.__main__ as expert_cli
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
        (
            ["solve", "--passive", "elbow", "--x0", "free", "0", "0", "0", "--xf", "1", "0", "free", "0"],
            ["free components at both ends"],
        ),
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
        (
            ["solve", "--passive", "shoulder", "--x0", "0", "0", "0", "0", "--xf", "0.5", "3.14159", "free", "0"],
            ["unreachable"],
        ),
        (["solve", "--passive", "elbow", "--x0", "0", "0", "0", "0", "--xf", "2e6", "0", "0", "0"], ["xf[0]"]),
        # a winding search beyond its span limit is refused before any solve (expert.variants.windings.MAX_SPAN)
        (
            ["solve", "--passive", "elbow", "--x0", "0", "0", "1e6", "0", "--xf", "1", "0", "0", "0", "--N", "16"],
            ["MAX_SPAN", "698892", "--angles literal"],
        ),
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
    proc = subprocess.run(
        [sys.executable, "-m", "expert", "solve", "--paper-problem", "1", "--plot", "/dev/null/x.png"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr


def test_the_flags_are_the_command_dataclasses_and_errors_name_the_flags(monkeypatch, capsys):
    """``python -m expert``'s flags are the fields of its command dataclasses (their docstrings the help), and a
    value the library refuses is reported with the flag's name, not the library field's."""
    for name in ("solve", "table", "paper"):
        with pytest.raises(SystemExit) as exc:
            expert_cli.main([name, "--help"])
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Torque limit |u| <= UMAX [N m]" in out and "Subintervals of [0, T]" in out and "Output folder." in out
    _no_work(monkeypatch)
    for argv, what in (
        (P1 + ["--max-torque", "-1"], "--max-torque must be"),
        (P1 + ["--free-T", "5", "1"], "--free-T needs TMIN < TMAX"),
        (P1 + ["--free-T", "0.5", "5", "--time-weight", "-1"], "--time-weight must be"),
        (CUSTOM + ["--xf", "1e7", "0", "0", "0"], "--xf[0]"),
    ):
        err = _run(expert_cli.main, argv, capsys)
        assert what in err and "Problem." not in err, err
