"""Where a result came from: the code's git commit and the versions of the packages that computed it."""

from __future__ import annotations

import os
import platform
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

__all__ = ["git_state", "versions", "package_version", "PACKAGES"]

ROOT = Path(__file__).resolve().parents[2]
"""The checkout (or install) the code runs from."""

PACKAGES = ("rr-underactuated", "numpy", "scipy", "gymnasium", "torch", "stable-baselines3", "minari", "numba")
"""Packages whose versions a result records."""


def git_state() -> dict:
    """``{"commit", "dirty"}`` of the code (``RR_GIT_COMMIT`` if set, e.g. for a run from ``git archive``; None
    outside a git checkout)."""
    if os.environ.get("RR_GIT_COMMIT"):
        return {"commit": os.environ["RR_GIT_COMMIT"], "dirty": False, "from": "RR_GIT_COMMIT"}
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
        return {"commit": commit or None, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_version(name: str) -> str | None:
    """The installed version of ``name`` (None if it is not installed)."""
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def versions() -> dict:
    """Python, the platform and the versions of :data:`PACKAGES`."""
    return {"python": platform.python_version(), "platform": platform.platform(),
            **{p: package_version(p) for p in PACKAGES}}
