"""The damped Newton method of :mod:`expert.newton` as a readable Python loop over any residual and direction
callables: the reference :func:`expert.newton.damped_newton_compiled` is tested against (test-only; moved here
from ``expert/newton.py``)."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from expert.newton import CONVERGED, MAX_ITER, SINGULAR, STALLED, STATUS_NAMES, NewtonResult, _order

__all__ = ["damped_newton"]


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
