"""Provenance header for the Markdown tables the benchmark scripts write to ``results/``.

    from report import header, write
    write("results/windings_check.md", header("python benchmarks/windings_check.py --markdown ...") + table)

Every script of ``benchmarks/`` takes ``--markdown PATH``: what it prints is also written to PATH under the header
(:func:`markdown`).  Tables that the packages' own command lines print (``python -m expert table``, ``python -m
expert.suite``, ``python -m training.benchmark``) are written the same way by this module's command line::

    python benchmarks/report.py --markdown results/paper_problems.md -- python -m expert table
"""

from __future__ import annotations

import contextlib
import io
import os
import platform
import shlex
import subprocess
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rr-underactuated", "numpy", "scipy", "numba", "gymnasium", "torch", "stable-baselines3", "casadi")


def commit() -> str:
    """The repository's commit (with ``-dirty`` when the work tree has changes), or ``unknown``."""
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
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
    return (f"<!-- written by `{command}`; do not edit by hand -->\n"
            f"_Command_: `{command}`  \n_Date_: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  \n"
            f"_Commit_: {commit()}  \n_Machine_: {machine()}  \n_Versions_: {versions()}\n\n")


def write(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` (creating its folder) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text if text.endswith("\n") else text + "\n")
    return p


def command(script: str, argv: list[str] | None = None) -> str:
    """The command line that ran ``script`` (a path under ``benchmarks/``) with ``argv`` (default ``sys.argv[1:]``),
    with ``OMP_NUM_THREADS=...`` in front when it is set (``make bench`` sets it for the expert's benchmarks)."""
    args = sys.argv[1:] if argv is None else list(argv)
    env = f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""
    return env + shlex.join(["python", f"benchmarks/{Path(script).name}", *args])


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


MARKDOWN_HELP = ("also write what is printed to PATH (e.g. results/<script>.md) under a provenance header: command, "
                 "date, commit, machine, versions")


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/report.py --markdown PATH -- COMMAND ...``: run a command of the packages' own (e.g.
    ``python -m expert table``), print its standard output and write it to PATH under :func:`header`, if the command
    succeeds (its exit status is returned either way)."""
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__.split("\n")[0])
    ap.add_argument("--markdown", required=True, metavar="PATH", help="the results file to write")
    ap.add_argument("cmd", nargs=argparse.REMAINDER, help="-- then the command (python is this interpreter)")
    a = ap.parse_args(argv)
    cmd = a.cmd[1:] if a.cmd[:1] == ["--"] else a.cmd
    if not cmd:
        ap.error("give the command after --")
    python = cmd[0] in ("python", "python3")
    res = subprocess.run([sys.executable, *cmd[1:]] if python else cmd, stdout=subprocess.PIPE, text=True)
    sys.stdout.write(res.stdout)
    if res.returncode == 0:
        env = f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""
        write(a.markdown, header(env + shlex.join(["python", *cmd[1:]] if python else cmd)) + res.stdout)
        print(f"wrote {a.markdown}", file=sys.stderr)
    return res.returncode


if __name__ == "__main__":
    raise SystemExit(main())
