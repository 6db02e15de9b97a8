"""Shared pieces of the command lines (``python -m rr_env``, ``python -m expert``): one-line argument errors,
argument types that check ranges, and output paths checked before any work is done."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Callable, NoReturn

__all__ = ["Parser", "finite_float", "float_in", "int_in", "output_file", "output_dir", "image_suffixes"]


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr (``prog: error: ...; see --help``), exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def finite_float(s: str) -> float:
    """A finite decimal number (``nan``, ``inf`` and words are rejected)."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {s!r}")
    return v


def float_in(lo: float, hi: float, unit: str = "") -> Callable[[str], float]:
    """Argument type: a finite number in ``[lo, hi]``."""

    def parse(s: str) -> float:
        v = finite_float(s)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must lie in [{lo:g}, {hi:g}]{unit}, got {s!r}")
        return v

    return parse


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """Argument type: an integer in ``[lo, hi]`` (``hi`` None: no upper bound)."""

    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}") from None
        if v < lo or (hi is not None and v > hi):
            allowed = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be an integer {allowed}, got {s!r}")
        return v

    return parse


def image_suffixes() -> tuple[str, ...]:
    """File suffixes Matplotlib can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.figure import Figure

    return tuple(sorted(Figure().canvas.get_supported_filetypes()))


def _writable_ancestor(folder: Path, what: str) -> None:
    a = folder
    while not a.exists():
        if a.parent == a:
            break
        a = a.parent
    if not a.is_dir():
        raise ValueError(f"{what}: cannot create {folder}: {a} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=a):
            pass
    except OSError as exc:
        raise ValueError(f"{what}: cannot write into {a} ({exc.strerror or exc})") from None


def output_file(path: str | os.PathLike, what: str, suffixes: tuple[str, ...] | None = None) -> Path:
    """``path`` as a Path after checking that a file can be written there (parents may be missing: they are
    created later); ``ValueError`` naming ``what`` otherwise.  ``suffixes``: allowed suffixes without the dot
    (an empty suffix is allowed too)."""
    p = Path(path)
    if str(path) == "" or p.is_dir():
        raise ValueError(f"{what}: {str(path)!r} is a directory, not a file name")
    if suffixes is not None and p.suffix and p.suffix.lower().lstrip(".") not in suffixes:
        raise ValueError(f"{what}: unsupported file type {p.suffix!r}; use one of {', '.join('.' + s for s in suffixes)}")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{what}: {p} is not writable")
    _writable_ancestor(p.parent if str(p.parent) else Path("."), what)
    return p


def output_dir(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path after checking that it is, or can be created as, a writable folder."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what}: {p} exists and is not a directory")
    _writable_ancestor(p, what)
    return p
