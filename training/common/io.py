"""Atomic writes, whole directories put in place at once, and the lock of an output directory.

| name | what |
|------|------|
| :func:`atomic_write_bytes` | bytes, via a temp file in the same directory and ``os.replace`` (``durable``: fsync the file and the directory, surviving an OS crash too); the file gets the usual mode (0666 less the umask), not the temp file's 0600 |
| :func:`atomic_write_text` | UTF-8 text, the same way |
| :func:`staged_directory` | a directory written aside and renamed into place (replacing an old one): it appears complete or not at all |
| :class:`OutputLock` | an exclusive lock of an output directory (``OUT/.lock``): a second run into it is refused; the lock goes with the process, even on SIGKILL |
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "npz_bytes",
    "atomic_write_bytes",
    "atomic_write_text",
    "staged_directory",
    "OutputLock",
    "file_mode",
    "read_json",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a plain ``open(path, "w")`` gives a new file: 0o666 less the process's umask."""
    return 0o666 & ~_umask()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _unlink_quietly(path: str | Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def read_json(path: str | os.PathLike, damaged: str = "") -> Any:
    """The JSON document in ``path``; ``ValueError`` naming the file if it is missing or not valid JSON (with
    ``damaged`` appended, e.g. what that says about the directory).  The caller checks the document's shape."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{p} is missing") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: not valid JSON ({exc}){damaged}") from None


def npz_bytes(**arrays: np.ndarray) -> bytes:
    """The bytes of an uncompressed ``.npz`` of ``arrays`` (``np.savez`` to memory: written in one atomic step)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def atomic_write_bytes(path: str | os.PathLike, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` via a temp file in the same directory and ``os.replace`` (parents created).

    ``durable``: fsync the file and the directory too (survives an OS crash, not only a killed process).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise
    if durable:
        _fsync_dir(path.parent)


def atomic_write_text(path: str | os.PathLike, text: str, durable: bool = True) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"), durable=durable)


@contextlib.contextmanager
def staged_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty directory beside ``path``; on success it replaces ``path`` (an old directory there is moved
    aside first and removed after), on an exception it is removed.  A process killed at any point leaves either
    the old directory, or the new one, or none (plus a ``.<name>.staged-*`` / ``.<name>.old-*`` leftover that the
    next call removes): never a partial one at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in list(path.parent.glob(f".{path.name}.staged-*")) + list(path.parent.glob(f".{path.name}.old-*")):
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.staged-", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        os.replace(path, old)
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


class OutputLock:
    """An exclusive ``flock`` of ``OUT/.lock`` for as long as the ``with`` block runs (or until :meth:`release`).

    A second run into the same directory gets ``ValueError("another run is writing OUT (pid P, started by:
    CMD); ...")`` at once, before it does any work.  The kernel drops the lock when the process ends, however
    it ends (SIGKILL included), so a stale lock file never blocks a rerun.
    """

    _held: dict[Path, int] = {}
    """Directories this process holds, with a count: taking a held lock again (a library call inside a CLI that
    took it first) is a no-op."""

    def __init__(self, out: str | os.PathLike, what: str = "run") -> None:
        self.out = Path(out)
        self.what = what
        self._fh = None
        self._nested = False

    def acquire(self) -> OutputLock:
        self.out.mkdir(parents=True, exist_ok=True)
        key = self.out.resolve()
        if OutputLock._held.get(key):
            OutputLock._held[key] += 1
            self._nested = True
            return self
        path = self.out / ".lock"
        fh = open(path, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            fh.close()
            raise ValueError(
                f"another {self.what} is writing {self.out} ({holder}); wait for it to finish or use another --out"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}, started by: {' '.join(sys.argv)[:200]}\n")
        fh.flush()
        self._fh = fh
        OutputLock._held[key] = 1
        return self

    def release(self) -> None:
        key = self.out.resolve()
        if self._nested:
            OutputLock._held[key] -= 1
            self._nested = False
            return
        if self._fh is not None:
            OutputLock._held.pop(key, None)
            with contextlib.suppress(OSError):
                self._fh.seek(0)
                self._fh.truncate()
                fcntl.flock(self._fh, fcntl.LOCK_UN)
            self._fh.close()
            self._fh = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
