"""Ctrl-C in ``python -m expert``: one line on stderr, exit status 130, within seconds, no traceback -- also while
the solver is inside a compiled (numba) loop (the robustness suite's: tests/benchmarks/test_expert_suite.py)."""

import signal
import subprocess
import sys
import time

import pytest

import expert.__main__ as expert_cli
from tests.interrupts import default_sigint


def _status(main, argv) -> int:
    try:
        return main(argv)
    except KeyboardInterrupt:  # pytest would stop the session
        pytest.fail("Ctrl-C escaped main() (a traceback on the command line)")


def test_ctrl_c_inside_a_compiled_solve_stops_it_within_seconds():
    """N = 20000: one start of the globalised Newton is a single compiled call of tens of seconds (before, the
    interrupt waited for it to return, then printed a traceback)."""
    cmd = [sys.executable, "-m", "expert", "solve", "--paper-problem", "1", "--N", "20000", "--n-starts", "1"]
    # the kernels compiled and cached first (a fresh checkout compiles them for a minute, under load longer), so
    # that the wait below ends inside the Newton loop, not in the compiler
    subprocess.run([*cmd[:7], "16", "--n-starts", "1"], capture_output=True, timeout=900, check=True)
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    time.sleep(6.0)  # imported, set up, and in the first start's Newton loop
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"still running 10 s after Ctrl-C; stderr: {err[-2000:]}")
    assert proc.returncode == 130, err
    assert out == "" and err.strip() == "python -m expert solve: interrupted (Ctrl-C)", err


@pytest.mark.parametrize(
    "argv, patched",
    [
        (["solve", "--paper-problem", "3", "--N", "16"], "solve"),
        (["table", "--N", "16"], "table"),
        (["paper", "--N", "16", "--out", "OUT"], "solve_paper"),
    ],
)
def test_ctrl_c_in_every_command_is_one_line_and_status_130(argv, patched, monkeypatch, tmp_path, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(expert_cli, patched, interrupted)
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert _status(expert_cli.main, argv) == 130
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == f"python -m expert {argv[0]}: interrupted (Ctrl-C)\n"
    assert not (tmp_path / "out").exists()
