"""Provenance header for the Markdown tables the benchmark scripts write to ``results/``.

    from report import header, write
    write("results/windings_check.md", header("python benchmarks/windings_check.py --markdown ...") + table)
"""

from __future__ import annotations

import os
import platform
import subprocess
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
