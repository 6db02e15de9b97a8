"""Provenance header of the Markdown files the benchmarks write to ``results/``.

    from benchmarks.report import header, write
    write("results/windings_check.md", header("python -m benchmarks.windings_check --markdown ...") + table)

Every benchmark takes ``--markdown PATH``: what it prints is also written to PATH under the header
(:func:`markdown`).  Tables that the packages' own command lines print (``python -m expert table``, ``python -m
training.benchmark``) are written the same way by this module's command line::

    python -m benchmarks.report --markdown results/paper_problems.md -- python -m expert table
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from benchmarks.common import Command, benchmark_command, parse_command

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rr-underactuated", "numpy", "scipy", "numba", "gymnasium", "torch", "stable-baselines3", "casadi")


def commit() -> str:
    """The repository's commit (with ``-dirty`` when the work tree has changes), or ``unknown``."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine() -> str:
    """CPU count, platform and Python version of this machine."""
    return f"{os.cpu_count()} CPUs, {platform.platform()}, Python {platform.python_version()}"


def versions() -> str:
    out = []
    for p in PACKAGES:
        try:
            out.append(f"{p} {version(p)}")
        except PackageNotFoundError:
            pass
    return ", ".join(out)


def header(command: str) -> str:
    """A Markdown header: the command that wrote the file, when, the commit, the machine and the versions."""
    return (
        f"<!-- written by `{command}`; do not edit by hand -->\n"
        f"_Command_: `{command}`  \n_Date_: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  \n"
        f"_Commit_: {commit()}  \n_Machine_: {machine()}  \n_Versions_: {versions()}\n\n"
    )


def write(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` (creating its folder) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text if text.endswith("\n") else text + "\n")
    return p


def _threads() -> str:
    """``OMP_NUM_THREADS=... `` when it is set (``make bench`` sets it for the expert's benchmarks), else ``""``."""
    return f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""


def command(script: str, argv: Sequence[str] | None = None) -> str:
    """The command line that ran the benchmark module ``script`` (a file of ``benchmarks/``, e.g. ``__file__``) with
    ``argv`` (default ``sys.argv[1:]``): ``python -m benchmarks.<name> ...``, with ``OMP_NUM_THREADS=...`` in front
    when it is set."""
    args = sys.argv[1:] if argv is None else list(argv)
    return _threads() + shlex.join(["python", "-m", f"benchmarks.{Path(script).stem}", *args])


class _Tee(io.TextIOBase):
    def __init__(self, out):
        self.out, self.buf = out, io.StringIO()

    def write(self, s: str) -> int:
        self.buf.write(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()


@contextlib.contextmanager
def markdown(path: str | Path | None, script: str, argv: list[str] | None = None):
    """What the block prints to stdout, printed as usual and, when ``path`` is given and the block ends without an
    exception, also written to ``path`` under :func:`header` (the ``--markdown PATH`` option of every script)."""
    if path is None:
        yield
        return
    tee = _Tee(sys.stdout)
    sys.stdout = tee
    try:
        yield
    finally:
        sys.stdout = tee.out
    write(path, header(command(script, argv)) + tee.buf.getvalue())
    print(f"wrote {path}", file=sys.stderr)


@dataclass(frozen=True)
class ReportCommand(Command):
    """A command of the packages' own whose standard output is written to a results file."""

    markdown: str = field(metadata={"cli": {"metavar": "PATH"}})
    """The results file to write (under a provenance header)."""
    command: list[str] = field(
        default_factory=list, metadata={"cli": {"positional": True, "nargs": argparse.REMAINDER}}
    )
    """-- then the command (``python`` is this interpreter)."""

    def __post_init__(self) -> None:
        if not self.argv:
            raise ValueError("give the command after --")

    @property
    def argv(self) -> list[str]:
        """The command without the ``--`` in front."""
        return self.command[1:] if self.command[:1] == ["--"] else list(self.command)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks.report --markdown PATH -- COMMAND ...``: run a command of the packages' own (e.g.
    ``python -m expert table``), print its standard output and write it to PATH under :func:`header`, if the command
    succeeds (its exit status is returned either way)."""
    a = parse_command(ReportCommand, argv, __file__, main.__doc__)
    cmd = a.argv
    python = cmd[0] in ("python", "python3")
    res = subprocess.run([sys.executable, *cmd[1:]] if python else cmd, stdout=subprocess.PIPE, text=True)
    sys.stdout.write(res.stdout)
    if res.returncode == 0:
        write(a.markdown, header(_threads() + shlex.join(["python", *cmd[1:]] if python else cmd)) + res.stdout)
        print(f"wrote {a.markdown}", file=sys.stderr)
    return res.returncode


if __name__ == "__main__":
    raise SystemExit(main())
