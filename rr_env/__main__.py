"""Command line: ``python -m rr_env demo --out out/demo [--seed 0]`` (a thin layer over :func:`rr_env.demo.run_demo`,
on the dataclass layer of :mod:`rr_env.cli`).

The flags are the fields of :class:`DemoCommand` (their docstrings are the ``--help``).  Both are checked before
any episode runs; a bad value is one line ``error: ...`` on stderr and exit status 2.  Ctrl-C stops the demo with
one line on stderr and exit status 130; the pictures written before are whole (each is written aside and renamed
into place), and the same command writes them all again.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rr_env.cli import check_output_dir, fail, interruptible, parse_subcommands
from rr_env.demo import run_demo

PROG = "python -m rr_env"


@dataclass(frozen=True)
class DemoCommand:
    """``python -m rr_env demo``: roll out one episode of each environment and write pictures."""

    out: str = "out/demo"
    """Output directory."""
    seed: int = 0
    """Seed of the demo controller's noise, an integer >= 0."""

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"--seed must be an integer >= 0, got {self.seed}")


COMMANDS = {"demo": (DemoCommand, "roll out one episode of each environment and write pictures")}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rr_env demo`` (module docstring): 0 on success, 2 for bad input, 130 for Ctrl-C."""
    name, cmd = parse_subcommands(
        COMMANDS, None if argv is None else list(argv), prog=PROG, description="rr_env command line"
    )
    try:
        check_output_dir(cmd.out)
    except ValueError as exc:
        return fail(exc)
    message = (
        f"{PROG} {name}: interrupted; the pictures finished so far are in {cmd.out}; rerun the same command "
        "to write them all"
    )
    return interruptible(lambda: _demo(cmd), message=message)()


def _demo(cmd: DemoCommand) -> int:
    for path in run_demo(Path(cmd.out), seed=cmd.seed):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
