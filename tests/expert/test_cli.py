"""``python -m expert``: JSON round trip, custom tasks, figures, the paper table, argument errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from expert import Solution
from expert.__main__ import main


def test_solve_paper_problem_json(capsys):
    assert main(["solve", "--paper-problem", "3", "--N", "32", "--json"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)  # exactly one JSON object on stdout
    sol = Solution.from_dict(d)
    assert sol.success and sol.problem.N == 32 and sol.problem.passive == "shoulder"
    assert sol.x.shape == (33, 4) and sol.u.shape == (32,)
    assert sol.implied == (2,)
    assert sol.x[-1, 0] == pytest.approx(-1.10248, abs=1e-4)


def test_solve_custom_task_json(capsys):
    argv = [
        "solve",
        "--passive",
        "shoulder",
        "--x0",
        "0",
        "0",
        "5",
        "0",
        "--xf",
        "free",
        "3.14159",
        "free",
        "0",
        "--T",
        "1",
        "--N",
        "64",
        "--angles",
        "literal",
        "--json",
    ]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["problem"]["xf"] == [None, 3.14159, None, 0.0]
    assert d["success"] is True
    assert d["x"][-1][2] == pytest.approx(9.0016, abs=1e-3)


def test_solve_summary_and_plot(tmp_path, capsys):
    out = tmp_path / "p4.png"
    assert main(["solve", "--paper-problem", "4", "--plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "J = 173.007" in text and "success: True" in text
    assert out.stat().st_size > 10_000
    assert (tmp_path / "p4_stroboscope.png").stat().st_size > 10_000


def test_table(tmp_path, capsys):
    md = tmp_path / "table.md"
    assert main(["table", "--N", "32", "--out", str(md)]) == 0
    text = md.read_text()
    assert text.count("\n") == 6 and "eq. 62" in text and "eq. 81" in text
    assert capsys.readouterr().out.strip() == text.strip()


@pytest.mark.parametrize(
    "argv",
    [
        ["solve"],
        ["solve", "--paper-problem", "1", "--passive", "elbow"],
        ["solve", "--passive", "shoulder", "--x0", "0", "0", "0", "0", "--xf", "0.5", "3.14159", "free", "0"],
        ["solve", "--passive", "elbow", "--x0", "0", "0", "0", "0", "--xf", "1", "0", "0", "0", "--N", "1"],
    ],
)
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error" in err


def test_module_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "expert", "solve", "--paper-problem", "3", "--N", "16", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert np.isfinite(d["cost"]) and d["status"] == 0


def test_paper_command_writes_table_results_and_figures(tmp_path, capsys):
    """``python -m expert paper`` (what ``make run`` calls): every problem solved, written and re-loadable."""
    assert main(["paper", "--N", "32", "--out", str(tmp_path)]) == 0
    table = (tmp_path / "table.md").read_text()
    assert table.count("\n") == 6 and "| 4 | shoulder |" in table
    for k in (1, 2, 3, 4):
        sol = Solution.from_dict(json.loads((tmp_path / f"problem_{k}.json").read_text()))
        assert sol.success and sol.problem.N == 32
        assert (tmp_path / f"problem_{k}.png").stat().st_size > 10_000
        assert (tmp_path / f"problem_{k}_stroboscope.png").stat().st_size > 10_000


def test_the_summary_gives_significant_digits_labels_a_failed_solve_and_times_the_whole_solve(capsys):
    assert main(["solve", "--paper-problem", "4", "--T", "0.001"]) == 0
    text = capsys.readouterr().out
    j = next(line for line in text.splitlines() if line.startswith("J = "))
    assert "e+10" in j.split()[2] and len(j.split()[2]) <= 13  # 7.341535e+10, not 73415350000.000000
    assert "(the whole solve)" in text
    assert main(["solve", "--paper-problem", "4", "--max-iter", "1", "--n-starts", "1"]) == 1
    text = capsys.readouterr().out
    assert "success: False" in text and "of the last iterate, not a solution" in text and "not reached" in text
