"""Every bad command-line value of ``python -m rr_env``: exit status 2, one line on stderr naming the argument, no
traceback, and nothing run or written."""

import subprocess
import sys

import pytest

import rr_env.__main__ as rr_env_cli
from tests.cli_errors import run_expecting_usage_error as _run


@pytest.mark.parametrize(
    "argv, names",
    [
        (["demo", "--seed", "-1"], ["--seed", ">= 0"]),
        (["demo", "--seed", "x"], ["--seed"]),
        (["nope"], ["invalid choice"]),
        ([], ["command"]),
    ],
)
def test_rr_env_cli_bad_values(argv, names, capsys):
    err = _run(rr_env_cli.main, argv, capsys)
    for name in names:
        assert name in err, err


def test_rr_env_cli_bad_out_checked_before_any_episode(file_in_the_way, monkeypatch, capsys):
    monkeypatch.setattr(rr_env_cli, "run_demo", lambda *a, **k: pytest.fail("ran although --out is bad"))
    for out in (file_in_the_way, file_in_the_way / "sub"):
        err = _run(rr_env_cli.main, ["demo", "--out", str(out)], capsys)
        assert "--out" in err


def test_no_traceback_from_the_module_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "rr_env", "demo", "--seed", "-1"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr


def test_ctrl_c_in_the_demo_is_one_line_and_status_130(tmp_path, monkeypatch, capsys):
    """Ctrl-C during ``python -m rr_env demo`` (here: while the second env's episode runs) stops it with one line
    saying what to do, exit status 130, no traceback; the pictures finished before it are whole, none partial."""
    import rr_env.demo as demo

    real, calls = demo.run_episode, []

    def interrupted_second(passive, **kwargs):
        calls.append(passive)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(passive, **kwargs)

    monkeypatch.setattr(demo, "run_episode", interrupted_second)
    assert rr_env_cli.main(["demo", "--out", str(tmp_path / "demo")]) == 130
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "interrupted" in err[0] and "rerun" in err[0] and "Traceback" not in captured.err
    names = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert names == ["RRPassiveElbow-v0_frames.png", "RRPassiveElbow-v0_stroboscope.png"], names


def test_the_dataclass_layer_takes_integer_choices_and_a_field_s_own_value_type(capsys):
    """``Literal[1, 2]`` flags convert their value before the choice is checked, and ``metadata={"cli": {"type":
    ...}}`` converts the values of a type the layer's table does not cover (here four numbers or ``free``)."""
    import argparse
    from dataclasses import dataclass, field
    from typing import Literal

    from rr_env.cli import parse

    def value(text):
        if text == "free":
            return None
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number or 'free', got {text!r}") from None

    @dataclass
    class Command:
        k: Literal[1, 2] = 1
        """A problem number."""
        x: tuple[float | None, ...] | None = field(default=None, metadata={"cli": {"type": value, "nargs": 4}})
        """Four numbers or free."""

    cmd = parse(Command, ["--k", "2", "--x", "1", "free", "3", "-4"], prog="p")
    assert cmd.k == 2 and cmd.x == (1.0, None, 3.0, -4.0)
    for argv, what in (
        (["--k", "3"], "invalid choice: 3"),
        (["--x", "1", "2", "3"], "expected 4 arguments"),
        (["--x", "1", "no", "3", "4"], "'free', got 'no'"),
    ):
        err = _run(lambda a: parse(Command, a, prog="p"), argv, capsys)
        assert what in err, err


def test_the_demo_s_flags_are_its_command_dataclass(capsys):
    """``python -m rr_env demo --help``: the fields of DemoCommand, their docstrings the help."""
    with pytest.raises(SystemExit) as exc:
        rr_env_cli.main(["demo", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Output directory. (default: out/demo)" in out and "Seed of the demo controller's noise" in out
