"""Damped Newton's method with affine-covariant step-length control (a pure function with a named result).

:func:`damped_newton_compiled` runs the algorithm on the discrete system (38)-(39) entirely in compiled code
(:func:`damped_newton_loop`); the solver's warm path uses it, and the tests check it against the
readable Python loop ``damped_newton`` of ``tests/expert/newton_reference.py`` (which takes any residual and
direction callables).

The paper solved its difference equations "using a damped Newton algorithm within a line search
methodology" (Section 7.3).  This one damps the Newton step by Deuflhard's affine-covariant strategy (P.
Deuflhard, *Newton Methods for Nonlinear Problems*, Springer 2004, Section 3.3, the NLEQ-ERR algorithm): a trial
step ``z + t dz`` is accepted when the *simplified Newton correction* there, ``dz_bar = -J(z)^{-1} R(z + t dz)``
(the same factorisation, one back-substitution), is shorter than ``dz`` (the natural monotonicity test
``||dz_bar|| < ||dz||``); the step length comes from Lipschitz estimates of the Jacobian (a prediction from the
previous step, a correction after a failed test), not from halving.  The test is invariant under any scaling
of the equations, which a residual merit ``||R||^2`` is not: on the system (38)-(39), whose rows mix
state, control and multiplier equations of very different sizes, the residual merit accepts short steps for
many iterations even from warm starts close to the root (the warm solves' factorisations:
``results/bench_expert.md``, ``benchmarks/bench_expert.py``).  After a full step that contracts (``||dz_bar|| <= chord_contraction
||dz||``) it takes simplified-Newton (chord) steps ``dz_bar`` with the same factorisation while each reduces
``||R||_inf`` at least ``1 / chord_ratio``-fold; convergence is always judged on the true residual.  It never
prints; the outcome is a :class:`NewtonResult`.

| status | name | meaning |
|--------|------|---------|
| 0 | ``CONVERGED`` | ``||R||_inf <= tol * scale(z)`` |
| 1 | ``MAX_ITER`` | the iteration limit was reached first |
| 2 | ``STALLED`` | no step length >= ``min_step`` passes the natural monotonicity test |
| 3 | ``SINGULAR`` | the Newton system could not be solved (singular Jacobian) or produced non-finite values |
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from expert.core.system import BAND, LDAB, NX, assemble, residual, residual_scale, solve_natural

__all__ = [
    "NewtonResult",
    "damped_newton_compiled",
    "damped_newton_loop",
    "CONVERGED",
    "MAX_ITER",
    "STALLED",
    "SINGULAR",
    "STATUS_NAMES",
]

CONVERGED, MAX_ITER, STALLED, SINGULAR = 0, 1, 2, 3
STATUS_NAMES = {
    CONVERGED: "converged",
    MAX_ITER: "maximum number of iterations reached",
    STALLED: "line search stalled",
    SINGULAR: "singular or non-finite Newton system",
}

_band_lu = BAND.lu


class NewtonResult(NamedTuple):
    """Outcome of a Newton solve (:func:`damped_newton_compiled`, :func:`expert.core.globalization.regularized_newton`)."""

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


_WHY = {
    0: " (non-finite residual at the start)",
    1: " (banded LU: singular Jacobian (zero pivot))",
    2: " (banded LU: singular Jacobian (non-finite entries))",
    3: " (non-finite Newton direction)",
}


def damped_newton_compiled(
    ws,
    U0: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 100,
    min_step: float = 1e-8,
    chord_contraction: float = 0.5,
    chord_ratio: float = 0.1,
) -> NewtonResult:
    """Damped Newton with chord steps (module docstring) on the system of an :class:`expert.core.discretization.Workspace`
    ``ws``, in one compiled call; the convergence test is ``||R||_inf <= tol (1 + max_k |u_k|)``.  ``U0``:
    ``(N, 9)`` or flat, not modified.  ``min_step``: the smallest step length tried before the iteration is
    declared stalled; ``chord_contraction``: chord steps are tried after a full Newton step whose simplified
    correction is at most this fraction of the Newton step; ``chord_ratio``: a chord step is kept only if it
    reduces ``||R||_inf`` by at least this factor."""
    U = ws._U(U0).copy()
    cap = max_iter + 64
    hist = np.empty(cap)
    steps = np.empty(cap)
    status, it, n_chord, nh, rn, why = damped_newton_loop(
        U,
        ws.X0,
        ws.cf,
        ws.fixed,
        ws.target,
        ws.pos,
        ws.perm,
        float(tol),
        int(max_iter),
        float(min_step),
        float(chord_contraction),
        float(chord_ratio),
        hist,
        steps,
    )
    h = hist[:nh].tolist()
    ch = f" (+ {n_chord} chord steps)" if n_chord else ""
    extra = (
        _WHY.get(why, "")
        if status == SINGULAR
        else (
            f" (no step length down to {min_step:.1e} passes the natural monotonicity test)"
            if status == STALLED
            else ""
        )
    )
    msg = STATUS_NAMES[status] + f" after {it} iterations{ch}, ||R||_inf = {rn:.3e}" + extra
    return NewtonResult(
        U.ravel(),
        status == CONVERGED,
        int(status),
        msg,
        int(it),
        float(rn),
        tuple(h),
        tuple(steps[: nh - 1].tolist()),
        _order(h),
        int(n_chord),
    )


@njit(cache=True, nogil=True)
def _norm2(d):
    s = 0.0
    for v in d.ravel():
        s += v * v
    return math.sqrt(s)


@njit(cache=True, nogil=True)
def _diff_norm2(a, b, c):
    """``||a - c b||_2``."""
    s = 0.0
    af = a.ravel()
    bf = b.ravel()
    for i in range(af.shape[0]):
        v = af[i] - c * bf[i]
        s += v * v
    return math.sqrt(s)


@njit(cache=True, nogil=True)
def damped_newton_loop(
    U, X0, cf, fixed, target, pos, perm, tol, max_iter, min_step, chord_contraction, chord_ratio, hist, steps
):
    """The damped Newton loop (module docstring; ``damped_newton`` of ``tests/expert/newton_reference.py``)
    on the system (38)-(39), entirely compiled (the warm-start path): Deuflhard's affine-covariant damping (the
    natural monotonicity test on the simplified Newton correction, NLEQ-ERR) with chord steps.

    ``U`` ``(N, 9)`` is the start and is overwritten by the last iterate.  ``hist`` / ``steps`` receive the
    residual history and the accepted step lengths.  Returns ``(status, iterations, chord_steps, n_hist,
    residual_norm, why)``: status as in the module docstring; ``why`` explains a SINGULAR status (0: non-finite
    residual at the start, 1: zero pivot, 2: non-finite Jacobian, 3: non-finite direction).
    """
    N = U.shape[0]
    n = NX * N
    invh = 1.0 / cf[5]
    R = np.empty((N, NX))
    Rt = np.empty((N, NX))
    Ut = np.empty((N, NX))
    d = np.empty((N, NX))
    db = np.empty((N, NX))
    db_prev = np.empty((N, NX))
    lu = np.empty((n, LDAB))
    piv = np.empty(n, dtype=np.int64)
    cap = hist.shape[0]
    rn, _, _ = residual(U, X0, cf, fixed, target, R)
    hist[0] = rn
    nh = 1
    ns = 0
    n_chord = 0
    it = 0
    have_prev = False
    nd_prev = 0.0
    ndb_prev = 0.0
    lam_prev = 1.0
    if not math.isfinite(rn):
        return 3, 0, 0, nh, rn, 0
    while True:
        if rn <= tol * residual_scale(U, X0, invh):
            return 0, it, n_chord, nh, rn, -1
        if it == max_iter or nh >= cap:
            return 1, it, n_chord, nh, rn, -1
        it += 1
        assemble(U, X0, cf, fixed, pos, lu)
        info = _band_lu(lu, piv)
        if info != 0:
            return 3, it - 1, n_chord, nh, rn, 1 if info > 0 else 2
        solve_natural(lu, piv, perm, R, d)
        nd = _norm2(d)
        if not math.isfinite(nd):
            return 3, it - 1, n_chord, nh, rn, 3
        lam = 1.0
        if have_prev:  # predicted step length (Deuflhard's a-priori estimate)
            den = _diff_norm2(db_prev, d, 1.0) * nd
            if den > 0.0:
                lam = min(1.0, nd_prev * ndb_prev / den * lam_prev)
        reduced = False
        theta = 0.0
        while True:
            if lam < min_step:
                return 2, it, n_chord, nh, rn, -1
            for k in range(N):
                for c in range(NX):
                    Ut[k, c] = U[k, c] + lam * d[k, c]
            rt, _, _ = residual(Ut, X0, cf, fixed, target, Rt)
            ndb = math.inf
            if math.isfinite(rt):
                solve_natural(lu, piv, perm, Rt, db)
                ndb = _norm2(db)
            if not math.isfinite(ndb):
                lam *= 0.1
                reduced = True
                continue
            theta = ndb / nd
            den = _diff_norm2(db, d, 1.0 - lam)
            mu = 0.5 * nd * lam * lam / den if den > 0.0 else math.inf
            if theta >= 1.0:  # natural monotonicity test failed: a-posteriori estimate
                lam = min(mu, 0.5 * lam)
                reduced = True
                continue
            lam_new = min(1.0, mu)
            if lam < 1.0 and not reduced and lam_new >= 4.0 * lam:
                lam = lam_new
                continue
            break
        U[:, :] = Ut
        R[:, :] = Rt
        rn = rt
        hist[nh] = rn
        nh += 1
        steps[ns] = lam
        ns += 1
        have_prev = True
        nd_prev = nd
        ndb_prev = ndb
        lam_prev = lam
        db_prev[:, :] = db
        if lam == 1.0 and theta <= chord_contraction:
            # chord steps: db is the simplified Newton correction at the new iterate (the same factorisation)
            while rn > tol * residual_scale(U, X0, invh) and nh < cap:
                for k in range(N):
                    for c in range(NX):
                        Ut[k, c] = U[k, c] + db[k, c]
                rt, _, _ = residual(Ut, X0, cf, fixed, target, Rt)
                if not rt <= chord_ratio * rn:  # also for NaN
                    break
                U[:, :] = Ut
                R[:, :] = Rt
                rn = rt
                hist[nh] = rn
                nh += 1
                steps[ns] = 1.0
                ns += 1
                n_chord += 1
                have_prev = False  # the a-priori estimate needs the correction of a Newton step
                if rn <= tol * residual_scale(U, X0, invh):
                    break  # converged: the next correction would not be used (the loop's head returns)
                solve_natural(lu, piv, perm, R, db)
