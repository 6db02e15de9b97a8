"""The damped Newton method of :mod:`expert.core.newton` as a readable Python loop over any residual and linear-solve
callables: the reference :func:`expert.core.newton.damped_newton_compiled` is tested against (test-only; moved here
from ``expert/core/newton.py``).

The step-length control is Deuflhard's affine-covariant one (NLEQ-ERR; *Newton Methods for Nonlinear
Problems*, Springer 2004, Section 3.3): the natural monotonicity test on the simplified Newton correction, an
a-priori step length predicted from the previous step and an a-posteriori one after a failed test.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from expert.core.newton import CONVERGED, MAX_ITER, SINGULAR, STALLED, STATUS_NAMES, NewtonResult, _order

__all__ = ["damped_newton"]


def damped_newton(
    residual: Callable[[np.ndarray], np.ndarray],
    factorise: Callable[[np.ndarray], None],
    solve: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    *,
    tol: float = 1e-9,
    scale: Callable[[np.ndarray], float] | None = None,
    max_iter: int = 100,
    min_step: float = 1e-8,
    chord_contraction: float = 0.5,
    chord_ratio: float = 0.1,
) -> NewtonResult:
    """Solve ``R(z) = 0`` from ``z0``.

    Parameters
    ----------
    residual : ``z -> R(z)`` (flat; compared by its max norm).
    factorise : ``z -> None`` factorises ``J(z)``; may raise ``numpy.linalg.LinAlgError``.
    solve : ``rhs -> J^{-1} rhs`` with the last factorisation.
    z0 : starting point (not modified).
    tol : convergence when ``||R||_inf <= tol * scale(z)``.
    scale : residual scale (default 1).
    max_iter : maximum number of Newton directions (factorisations).
    min_step : smallest step length tried before declaring a stall.
    chord_contraction : after a full step with ``||dz_bar|| <= chord_contraction ||dz||``, chord steps ``dz_bar``
        (the simplified Newton corrections of the same factorisation) are taken while each reduces ``||R||_inf``
        at least by the factor ``chord_ratio``.
    """
    z = np.array(z0, dtype=np.float64, copy=True)
    R = residual(z)
    rn = float(np.max(np.abs(R))) if R.size else 0.0
    hist = [rn]
    steps: list[float] = []
    sc = (lambda _z: 1.0) if scale is None else scale
    n_chord = 0
    prev = None  # (||dz||, dz_bar, step) of the last Newton step, for the a-priori step length

    def done(status: int, it: int, extra: str = "") -> NewtonResult:
        ch = f" (+ {n_chord} chord steps)" if n_chord else ""
        msg = STATUS_NAMES[status] + f" after {it} iterations{ch}, ||R||_inf = {rn:.3e}" + extra
        return NewtonResult(
            z, status == CONVERGED, status, msg, it, rn, tuple(hist), tuple(steps), _order(hist), n_chord
        )

    if not math.isfinite(rn):
        return done(SINGULAR, 0, " (non-finite residual at the start)")
    it = 0
    while True:
        if rn <= tol * sc(z):
            return done(CONVERGED, it)
        if it == max_iter:
            return done(MAX_ITER, it)
        it += 1
        try:
            factorise(z)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return done(SINGULAR, it - 1, f" ({exc})")
        dz = solve(-R)
        nd = float(np.linalg.norm(dz))
        if not math.isfinite(nd):
            return done(SINGULAR, it - 1, " (non-finite Newton direction)")
        t = 1.0
        if prev is not None:  # a-priori estimate: omega ~ ||dz_bar_prev - dz|| / (t_prev ||dz_prev|| ||dz_bar_prev||)
            nd_prev, db_prev, t_prev = prev
            den = float(np.linalg.norm(db_prev - dz)) * nd
            if den > 0.0:
                t = min(1.0, nd_prev * float(np.linalg.norm(db_prev)) / den * t_prev)
        reduced = False
        while True:
            if t < min_step:
                return done(
                    STALLED, it, f" (no step length down to {min_step:.1e} passes the natural monotonicity test)"
                )
            zt = z + t * dz
            Rt = residual(zt)
            db = solve(-Rt) if np.all(np.isfinite(Rt)) else None
            if db is None or not math.isfinite(float(np.linalg.norm(db))):
                t *= 0.1
                reduced = True
                continue
            theta = float(np.linalg.norm(db)) / nd  # contraction of the simplified correction
            den = float(np.linalg.norm(db - (1.0 - t) * dz))
            mu = 0.5 * nd * t * t / den if den > 0.0 else math.inf  # a-posteriori step length
            if theta >= 1.0:
                t = min(mu, 0.5 * t)
                reduced = True
                continue
            if t < 1.0 and not reduced and min(1.0, mu) >= 4.0 * t:
                t = min(1.0, mu)
                continue
            break
        z, R = zt, Rt
        rn = float(np.max(np.abs(R)))
        hist.append(rn)
        steps.append(t)
        prev = (nd, db, t)
        if t == 1.0 and theta <= chord_contraction:
            while rn > tol * sc(z):
                zc = z + db
                Rc = residual(zc)
                rc = float(np.max(np.abs(Rc)))
                if not rc <= chord_ratio * rn:  # also for NaN
                    break
                z, R, rn = zc, Rc, rc
                hist.append(rn)
                steps.append(1.0)
                n_chord += 1
                prev = None
                db = solve(-R)
