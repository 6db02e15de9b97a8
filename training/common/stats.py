"""The statistics of an evaluation: summary statistics, the interquartile mean, bootstrap intervals.

| function | gives |
|----------|-------|
| :func:`summary_stats` | ``{median, q25, q75, mean, iqm, min, max, n}`` of the finite values |
| :func:`iqm` | the interquartile mean (mean of the middle 50 %, as rliable) |
| :func:`bootstrap_ci` | a 95 % interval of a statistic by a two-level bootstrap of ``(seeds, tasks)``: seeds, then tasks |
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["iqm", "summary_stats", "bootstrap_ci", "N_BOOT"]

N_BOOT = 2000
"""Bootstrap resamples of every interval (seeded: the same data give the same interval)."""


def iqm(x: np.ndarray) -> float:
    """Interquartile mean (mean of the middle 50 %, as rliable)."""
    x = np.sort(np.asarray(x, dtype=np.float64))
    n = len(x)
    if n == 0:
        return math.nan
    lo, hi = int(math.floor(0.25 * n)), int(math.ceil(0.75 * n))
    return float(np.mean(x[lo:hi])) if hi > lo else float(np.mean(x))


def summary_stats(x: Sequence[float]) -> dict | None:
    """``{median, q25, q75, mean, iqm, min, max, n}`` of finite values, or None if there are none."""
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=np.float64)
    if a.size == 0:
        return None
    q25, med, q75 = np.percentile(a, [25, 50, 75])
    return {
        "median": float(med),
        "q25": float(q25),
        "q75": float(q75),
        "mean": float(a.mean()),
        "iqm": iqm(a),
        "min": float(a.min()),
        "max": float(a.max()),
        "n": int(a.size),
    }


def bootstrap_ci(
    values: np.ndarray, n_boot: int = N_BOOT, seed: int = 0, stat: Callable[[np.ndarray], float] = np.mean
) -> tuple[float, float]:
    """95 % interval of ``stat`` by a two-level bootstrap of ``values (n_seeds, n_tasks)``: seeds, then tasks
    (a 1-d array is one seed)."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    if v.size == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    S, T = v.shape
    out = np.empty(n_boot)
    for b in range(n_boot):
        rows = v[rng.integers(0, S, S)]
        cols = rng.integers(0, T, (S, T))
        out[b] = stat(np.take_along_axis(rows, cols, axis=1))
    lo, hi = np.percentile(out, [2.5, 97.5])
    return float(lo), float(hi)
