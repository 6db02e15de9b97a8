"""The globalised Newton method of :mod:`expert.core.globalization` with its loop in Python: the readable reference
:func:`expert.core.globalization.regularized_newton` (one compiled call) is tested against (test-only; moved here
from ``expert/core/globalization.py``).

One iteration is the sequence of named steps :func:`_regularized_direction`, :func:`_filter_line_search`,
:func:`_restoration_step` (if no step length is acceptable) and the least-squares multiplier reset; the
residuals, Jacobian assembly, LU factorisations and solves run in the compiled kernels behind
:class:`expert.core.discretization.Workspace`, so both take the same steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from expert.core import discretization as dz
from expert.core import globalization as gl  # gl.least_squares_multipliers: looked up at call time (tests patch it)
from expert.core.globalization import (
    DELTA_DEC,
    DELTA_FIRST,
    DELTA_INC,
    DELTA_MAX,
    DELTA_SWITCH,
    DIVERGED,
    DUAL_RESET,
    ETA_PHI,
    FULL_STEP_DECREASE,
    GAMMA_PHI,
    GAMMA_THETA,
    KAPPA,
    MAX_DUAL_RESETS,
    MAX_RESTORE,
    MIN_STEP,
    RESTORE_DELTA,
    S_PHI,
    S_THETA,
    THETA_MAX_FACT,
)
from expert.core.newton import CONVERGED, MAX_ITER, SINGULAR, STALLED, STATUS_NAMES, NewtonResult, _order

__all__ = ["regularized_newton_reference"]

NX = dz.NX


@dataclass
class _Filter:
    """The filter of (theta, J) pairs and the per-start counters of :func:`regularized_newton`."""

    entries: list[tuple[float, float]] = field(default_factory=list)
    theta_max: float = math.inf
    n_restore: int = 0
    n_resets: int = 0
    delta_last: float = 0.0

    def acceptable(self, theta: float, J: float) -> bool:
        """Not dominated by any filter entry and within theta_max."""
        return theta <= self.theta_max and not any(theta >= a and J >= b for a, b in self.entries)

    def add(self, theta: float, J: float) -> None:
        self.entries.append(((1.0 - GAMMA_THETA) * theta, J - GAMMA_PHI * theta))


def _regularized_direction(
    ws: dz.Workspace,
    U: np.ndarray,
    R: np.ndarray,
    pidx: np.ndarray,
    pmask: np.ndarray,
    state: _Filter,
    kappa: float,
    delta0: float,
    delta_max: float,
):
    """The Newton direction with the smallest primal regularisation delta (0, then delta0 or DELTA_DEC times the
    last one, growing by DELTA_INC) whose primal part passes the curvature test; ``None`` if none up to
    ``delta_max``.  Returns ``(d, delta)``; the workspace keeps the unregularised Jacobian assembled."""
    ws.assemble(U)
    rhs = -R.ravel()
    delta = 0.0
    while True:
        try:
            ws.factorise(None, delta, pidx)
            d = ws.solve_factored(rhs)
            ok = bool(np.all(np.isfinite(d)))
        except (np.linalg.LinAlgError, ValueError):
            ok = False
        if ok:
            dp = d * pmask
            dd = float(dp @ dp)
            curv = float(dp @ ws.matvec(dp)) + delta * dd
            if curv >= kappa * dd:
                if delta > 0.0:
                    state.delta_last = delta
                return d.reshape(U.shape), delta
        delta = max(delta0, DELTA_DEC * state.delta_last) if delta == 0.0 else DELTA_INC * delta
        if delta > delta_max:
            return None


def _filter_line_search(
    ws: dz.Workspace,
    disc: dz.Discretization,
    U: np.ndarray,
    d: np.ndarray,
    rn: float,
    theta: float,
    phi: float,
    delta: float,
    state: _Filter,
    min_step: float,
    armijo: float,
):
    """Backtracking (halving) line search with the filter acceptance test; ``(Ut, Rt, rt, t)`` or ``None``."""
    gd = float(dz.objective_gradient_dot(disc, U, d))
    t = 1.0
    while t >= min_step:
        Ut = U + t * d
        Rt = ws.residual(Ut)
        rt = ws.rmax
        if math.isfinite(rt):
            if t == 1.0 and delta == 0.0 and rt <= FULL_STEP_DECREASE * rn:
                return Ut, Rt, rt, t
            thetat = ws.theta
            phit = ws.cost
            if state.acceptable(thetat, phit):
                ftype = gd < 0.0 and t * (-gd) ** S_PHI > DELTA_SWITCH * theta**S_THETA
                if ftype:
                    ok = phit <= phi + armijo * t * gd
                else:
                    ok = thetat <= (1.0 - GAMMA_THETA) * theta or phit <= phi - GAMMA_PHI * theta
                if ok:
                    if not ftype:
                        state.add(theta, phi)
                    return Ut, Rt, rt, t
        t *= 0.5
    return None


def _restoration_step(
    ws: dz.Workspace, U: np.ndarray, R: np.ndarray, theta: float, pidx: np.ndarray, state: _Filter, min_step: float
):
    """A (nearly) minimum-norm step towards the linearised constraints (the Newton system with a very large
    primal regularisation), accepted when it reduces the violation; ``(Ut, Rt, rt, t)`` or ``None``."""
    state.n_restore += 1
    big = RESTORE_DELTA * (1.0 + float(np.max(np.abs(ws.diagonal(pidx)))))
    try:
        ws.factorise(None, big, pidx)
        d = ws.solve_factored(-R.ravel()).reshape(U.shape)
    except (np.linalg.LinAlgError, ValueError):
        d = np.zeros_like(U)
    t = 1.0
    while t >= min_step:
        Ut = U + t * d
        Rt = ws.residual(Ut)
        thetat = ws.theta
        if math.isfinite(thetat) and thetat <= (1.0 - GAMMA_THETA) * theta:
            rt = ws.rmax
            if not math.isfinite(rt):
                return None
            state.entries = [f for f in state.entries if f[0] < thetat]
            return Ut, Rt, rt, t
        t *= 0.5
    return None


def regularized_newton_reference(
    disc: dz.Discretization,
    U0: np.ndarray,
    *,
    tol: float = 1e-9,
    scale=None,
    max_iter: int = 200,
    min_step: float = MIN_STEP,
    kappa: float = KAPPA,
    delta0: float = DELTA_FIRST,
    delta_max: float = DELTA_MAX,
    armijo: float = ETA_PHI,
    workspace: dz.Workspace | None = None,
) -> NewtonResult:
    """Solve the discrete system from ``U0`` ``(N, 9)`` (see the module docstring): the readable reference of
    :func:`regularized_newton`, its loop in Python over the kernels of ``workspace``.

    ``scale``: callable ``U -> float`` of the convergence test ``||R||_inf <= tol scale(U)`` (default 1).
    ``workspace``: a :class:`expert.core.discretization.Workspace` of ``disc`` to reuse (one is made otherwise).
    """
    N = disc.N
    ws = dz.Workspace(disc) if workspace is None else workspace
    U = np.array(U0, dtype=np.float64).reshape(N, NX)
    U[-1, disc.fixed] = disc.target[disc.fixed]
    primal = np.zeros((N, NX), dtype=bool)
    primal[:, :5] = True
    primal[-1, disc.fixed] = False
    pidx = np.flatnonzero(primal.ravel())
    pmask = primal.ravel().astype(np.float64)
    sc = (lambda _U: 1.0) if scale is None else scale

    R = ws.residual(U)
    theta, rn = ws.theta, ws.rmax
    hist, steps = [rn], []
    state = _Filter()

    def done(status: int, it: int, extra: str = "") -> NewtonResult:
        msg = STATUS_NAMES[status] + f" after {it} iterations, ||R||_inf = {rn:.3e}" + extra
        return NewtonResult(
            U.ravel().copy(), status == CONVERGED, status, msg, it, rn, tuple(hist), tuple(steps), _order(hist)
        )

    if not math.isfinite(rn):
        return done(SINGULAR, 0, " (non-finite residual at the start)")
    state.theta_max = THETA_MAX_FACT * max(1.0, theta)
    for it in range(max_iter + 1):
        if rn <= tol * sc(U):
            return done(CONVERGED, it)
        if it == max_iter:
            return done(MAX_ITER, it)
        phi = ws.cost
        step = _regularized_direction(ws, U, R, pidx, pmask, state, kappa, delta0, delta_max)
        if step is None:
            return done(SINGULAR, it, " (no regularisation gave a step with positive curvature)")
        d, delta = step
        trial = _filter_line_search(ws, disc, U, d, rn, theta, phi, delta, state, min_step, armijo)
        if trial is None and state.n_restore < MAX_RESTORE and theta > 0.0:
            trial = _restoration_step(ws, U, R, theta, pidx, state, min_step)
        if trial is None:
            return done(STALLED, it + 1, f" (no step accepted by the filter down to {min_step:.1e})")
        U, R, rn, t = trial  # ws.theta and ws.cost are those of U (its residual was the last evaluated)
        theta = ws.theta
        if rn > DUAL_RESET * (1.0 + hist[0]) and state.n_resets < MAX_DUAL_RESETS:
            state.n_resets += 1
            U = gl.least_squares_multipliers(disc, U, ws)
            R = ws.residual(U)
            theta, rn = ws.theta, ws.rmax
        hist.append(rn)
        steps.append(t)
        if not rn <= DIVERGED * (1.0 + hist[0]):
            return done(
                STALLED, it + 1, f" (diverged: the residual grew to {rn:.1e} after {state.n_resets} multiplier resets)"
            )
    raise AssertionError("unreachable")  # pragma: no cover
