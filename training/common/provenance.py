"""Where a result came from: the code's git commit and the versions of the packages that computed it."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

__all__ = ["git_state", "versions", "package_version", "PACKAGES", "settings_hash", "provenance", "files_digest"]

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
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=10,
            ).stdout.strip()
        )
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
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        **{p: package_version(p) for p in PACKAGES},
    }


def settings_hash(settings: Any) -> str:
    """sha256 (first 16 hex digits) of ``settings`` as canonical JSON (dataclasses as dicts, tuples as lists): what
    a finished piece (an agent, an evaluation) stores, so that a rerun reuses it only for the same settings."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return plain(dataclasses.asdict(v))
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, Path):
            return str(v)
        if isinstance(v, float) and v == int(v) and abs(v) < 2**53:
            return int(v)  # 1e6 and 1000000 are the same setting
        return v

    blob = json.dumps(plain(settings), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def provenance() -> dict:
    """``{"versions", "git"}``: what every result file records."""
    return {"versions": versions(), "git": git_state()}


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def files_digest(path: str | Path) -> dict:
    """``{"path", "sha256", "n_files"}`` of a file or a directory: what an evaluation records of an agent's files.

    A file: its sha256 (what ``sha256sum FILE`` prints).  A directory: the sha256 of its manifest, one line
    ``"<sha256 of the file>  <relative path>\n"`` (``sha256sum``'s format, POSIX paths) per file, in path order;
    hidden files and directories (a name starting with ``.``: locks, staging copies) are left out.
    ``ValueError`` if the path does not exist."""
    p = Path(path)
    if p.is_file():
        return {"path": str(p), "sha256": _file_sha256(p), "n_files": 1}
    if not p.is_dir():
        raise ValueError(f"{p} is missing")
    files = sorted((f.relative_to(p).as_posix(), f) for f in p.rglob("*") if f.is_file())
    lines = [
        f"{_file_sha256(f)}  {rel}\n" for rel, f in files if not any(part.startswith(".") for part in rel.split("/"))
    ]
    return {"path": str(p), "sha256": hashlib.sha256("".join(lines).encode()).hexdigest(), "n_files": len(lines)}
