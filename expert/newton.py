"""Damped Newton's method with a backtracking line search (a pure function with a named result).

:func:`damped_newton_compiled` is the same algorithm on the discrete system (38)-(39), run entirely in compiled
code (:func:`expert._kernels.damped_newton`); the solver's warm path uses it, and the tests check it against
:func:`damped_newton` (the readable reference, which takes any residual and direction callables).

The paper solved its difference equations "using a damped Newton algorithm within a line search
methodology" (Section 7.3).  This one minimises the merit ``phi(z) = 1/2 ||R(z)||^2`` along the Newton
direction: full steps when they decrease ``phi`` enough (Armijo), otherwise backtracking with safeguarded
quadratic interpolation.  Optionally (``chord=``), once the iteration is in its quadratic regime, it tries
simplified-Newton (chord) steps that reuse the last factorisation and keeps them while they reduce
``||R||_inf`` at least tenfold; convergence is always judged on the true residual.  It never prints; the
outcome is a :class:`NewtonResult`.

| status | name | meaning |
|--------|------|---------|
| 0 | ``CONVERGED`` | ``||R||_inf <= tol * scale(z)`` |
| 1 | ``MAX_ITER`` | the iteration limit was reached first |
| 2 | ``STALLED`` | the line search found no step >= ``min_step`` that decreases the merit |
| 3 | ``SINGULAR`` | the Newton system could not be solved (singular Jacobian) or produced non-finite values |
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

__all__ = ["NewtonResult", "damped_newton", "damped_newton_compiled", "CONVERGED", "MAX_ITER", "STALLED", "SINGULAR", "STATUS_NAMES"]

CONVERGED, MAX_ITER, STALLED, SINGULAR = 0, 1, 2, 3
STATUS_NAMES = {CONVERGED: "converged", MAX_ITER: "maximum number of iterations reached",
                STALLED: "line search stalled", SINGULAR: "singular or non-finite Newton system"}


class NewtonResult(NamedTuple):
    """Outcome of :func:`damped_newton`."""

    z: np.ndarray
    """Last iterate."""
    converged: bool
    status: int
    """One of the codes in the module docstring."""
    message: str
    iterations: int
    """Number of Newton directions computed (Jacobian factorisations)."""
    residual_norm: float
    """``||R(z)||_inf`` at the last iterate."""
    residual_history: tuple[float, ...]
    """``||R||_inf`` at the start and after every iteration."""
    steps: tuple[float, ...]
    """Accepted step lengths (1.0 = full Newton step)."""
    rate: float
    """Observed order of convergence from the last three residuals (about 2 for quadratic; NaN if unknown)."""
    chord_steps: int = 0
    """Accepted simplified-Newton (chord) steps, which reuse the last factorisation (not in ``iterations``)."""


def _order(hist: list[float]) -> float:
    h = [r for r in hist if r > 0.0]
    if len(h) < 3:
        return math.nan
    a, b, c = h[-3], h[-2], h[-1]
    if not (a > b > c) or b >= 1.0 * a:
        return math.nan
    den = math.log(b / a)
    return math.log(c / b) / den if den != 0.0 else math.nan


def damped_newton(
    residual: Callable[[np.ndarray], np.ndarray],
    direction: Callable[[np.ndarray, np.ndarray], np.ndarray],
    z0: np.ndarray,
    *,
    tol: float = 1e-9,
    scale: Callable[[np.ndarray], float] | None = None,
    max_iter: int = 100,
    min_step: float = 1e-8,
    armijo: float = 1e-4,
    chord: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    chord_trigger: float = 0.05,
    chord_ratio: float = 0.1,
) -> NewtonResult:
    """Solve ``R(z) = 0`` from ``z0``.

    Parameters
    ----------
    residual : ``z -> R(z)`` (any shape; compared by its max norm).
    direction : ``(z, R(z)) -> dz`` solving ``J(z) dz = -R(z)``; may raise ``numpy.linalg.LinAlgError``.
    z0 : starting point (not modified).
    tol : convergence when ``||R||_inf <= tol * scale(z)``.
    scale : residual scale (default 1).
    max_iter : maximum number of Newton directions.
    min_step : smallest step length the line search tries before declaring a stall.
    armijo : sufficient-decrease constant ``c`` in ``phi(z + t dz) <= (1 - 2 c t) phi(z)``.
    chord : optional ``(z, R(z)) -> dz`` solving ``J(z_old) dz = -R(z)`` with the factorisation of the last
        :func:`direction` call (simplified Newton).  It is tried after a full Newton step that reduced
        ``||R||_inf`` by at least ``chord_trigger`` (the quadratic regime), and after every accepted chord step;
        the full chord step is accepted only if it reduces ``||R||_inf`` by at least ``chord_ratio``, otherwise
        it is discarded and a regular Newton step (new Jacobian, line search) follows.  Convergence is
        decided by the same test on the true residual either way.
    """
    z = np.array(z0, dtype=np.float64, copy=True)
    R = residual(z)
    rn = float(np.max(np.abs(R))) if R.size else 0.0
    hist = [rn]
    steps: list[float] = []
    sc = (lambda _z: 1.0) if scale is None else scale
    n_chord = 0
    try_chord = False

    def done(status: int, it: int, extra: str = "") -> NewtonResult:
        ch = f" (+ {n_chord} chord steps)" if n_chord else ""
        msg = STATUS_NAMES[status] + f" after {it} iterations{ch}, ||R||_inf = {rn:.3e}" + extra
        return NewtonResult(z, status == CONVERGED, status, msg, it, rn, tuple(hist), tuple(steps), _order(hist),
                            n_chord)

    if not math.isfinite(rn):
        return done(SINGULAR, 0, " (non-finite residual at the start)")
    it = 0
    while True:
        if rn <= tol * sc(z):
            return done(CONVERGED, it)
        if try_chord:
            try:
                dz = chord(z, R)
            except (np.linalg.LinAlgError, ValueError):
                dz = None
            if dz is not None:
                zt = z + dz
                Rt = residual(zt)
                rt = float(np.max(np.abs(Rt)))
                if rt <= chord_ratio * rn:  # False for NaN
                    z, R, rn = zt, Rt, rt
                    hist.append(rn)
                    steps.append(1.0)
                    n_chord += 1
                    continue
            try_chord = False
        if it == max_iter:
            return done(MAX_ITER, it)
        it += 1
        try:
            dz = direction(z, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return done(SINGULAR, it - 1, f" ({exc})")
        if not np.all(np.isfinite(dz)):
            return done(SINGULAR, it - 1, " (non-finite Newton direction)")
        phi = 0.5 * float(np.vdot(R, R))
        t = 1.0
        while True:
            zt = z + t * dz
            Rt = residual(zt)
            phit = 0.5 * float(np.vdot(Rt, Rt))
            if math.isfinite(phit) and phit <= (1.0 - 2.0 * armijo * t) * phi:
                break
            if t <= min_step:
                return done(STALLED, it, f" (no decrease along the Newton direction down to step {t:.1e})")
            # quadratic model phi(t) ~ phi (1 - 2 t) + (phit - phi (1 - 2t)) t^2 / t^2 -> minimiser, safeguarded
            if math.isfinite(phit):
                denom = 2.0 * (phit - phi * (1.0 - 2.0 * t))
                tq = 2.0 * phi * t * t / denom if denom > 0.0 else 0.5 * t
                t = min(0.5 * t, max(0.1 * t, tq))
            else:
                t = 0.1 * t
        rn_old = rn
        z, R = zt, Rt
        rn = float(np.max(np.abs(R)))
        hist.append(rn)
        steps.append(t)
        try_chord = chord is not None and t == 1.0 and rn <= chord_trigger * rn_old


_WHY = {0: " (non-finite residual at the start)", 1: " (banded LU: singular Jacobian (zero pivot))",
        2: " (banded LU: singular Jacobian (non-finite entries))", 3: " (non-finite Newton direction)"}


def damped_newton_compiled(
    ws,
    U0: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 100,
    min_step: float = 1e-8,
    armijo: float = 1e-4,
    chord_trigger: float = 0.05,
    chord_ratio: float = 0.1,
) -> NewtonResult:
    """:func:`damped_newton` with chord steps on the system of an :class:`expert.discretization.Workspace` ``ws``,
    in one compiled call; the convergence test is ``||R||_inf <= tol (1 + max_k |u_k|)``.  Same arguments and
    result as :func:`damped_newton` (``U0``: ``(N, 9)`` or flat, not modified)."""
    from expert import _kernels  # noqa: PLC0415 - numba import only where the kernels are used

    U = ws._U(U0).copy()
    cap = max_iter + 64
    hist = np.empty(cap)
    steps = np.empty(cap)
    status, it, n_chord, nh, rn, why = _kernels.damped_newton(
        U, ws.X0, ws.cf, ws.fixed, ws.target, ws.pos, ws.perm, float(tol), int(max_iter), float(min_step),
        float(armijo), float(chord_trigger), float(chord_ratio), hist, steps)
    h = [float(v) for v in hist[:nh]]
    ch = f" (+ {n_chord} chord steps)" if n_chord else ""
    extra = _WHY.get(why, "") if status == SINGULAR else (
        f" (no decrease along the Newton direction down to step {min_step:.1e})" if status == STALLED else "")
    msg = STATUS_NAMES[status] + f" after {it} iterations{ch}, ||R||_inf = {rn:.3e}" + extra
    return NewtonResult(U.ravel(), status == CONVERGED, int(status), msg, int(it), float(rn), tuple(h),
                        tuple(float(v) for v in steps[:nh - 1]), _order(h), int(n_chord))
