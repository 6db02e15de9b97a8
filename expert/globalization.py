"""Newton's method on the discrete system (38)-(39) globalised for far-away starts.

The system of :mod:`expert.discretization` is the gradient of the discrete functional ``I_h``; seen as
an optimisation problem it is the KKT system of

    min_p  J(p) = sum_k h u_k^2   s.t.  c_k(p) = 0  (k = 0..N-1),   p = (x, X5) at the nodes,

with the multipliers ``mu_k = X^d_{k+1} - X^d_k = h lam_k`` (``X^d`` = X6..X9).  Plain damped Newton on
``||R||^2`` (:func:`expert.newton.damped_newton`) converges fast from good starts, but from far away it
can creep or stall, and it is attracted by any stationary point.  This variant keeps the same Newton
matrix (the Jacobian of R) but

* adds ``delta I`` to its primal block when the step fails a curvature test ``dp^T W dp >= kappa |dp|^2``
  (an inertia-free substitute for the inertia correction of interior-point codes; Chiang & Zavala 2016),
  so that the step points downhill for the energy on the linearised constraint set;
* accepts steps by a filter line search on the pair (constraint violation ``theta = sum_k |c_k|_1``,
  energy ``J``) as in IPOPT (Waechter & Biegler 2006): a trial point is taken when it is not dominated by
  the filter and sufficiently reduces ``theta`` or ``J`` (Armijo on ``J`` when the step is a descent
  direction for ``J`` and the violation is small), or when it is a full unregularised step that reduces
  ``||R||_inf`` by 10 % (no Maratos effect close to the solution);
* when no step length is acceptable, takes a restoration step: the Newton system with a very large primal
  regularisation, which is the minimum-norm step onto the linearised constraints, accepted when it reduces
  ``theta``;
* when the residual runs away (the multipliers blow up while the filter keeps the states in check), resets
  the multipliers to their least-squares values (:func:`least_squares_multipliers`, at most 3 times), and
  ends the start as diverged (``STALLED``) if the residual still grows past ``1e14`` times its start.

Near a non-degenerate local minimum it takes full unregularised steps, i.e. it is Newton's method of the
paper with quadratic convergence.  Result: :class:`expert.newton.NewtonResult`.
"""

from __future__ import annotations

import math

import numpy as np

from expert import discretization as dz
from expert.newton import CONVERGED, MAX_ITER, SINGULAR, STALLED, STATUS_NAMES, NewtonResult, _order

__all__ = ["regularized_newton", "least_squares_multipliers"]

NX = dz.NX
G_THETA, G_PHI, F_DELTA, S_THETA, S_PHI = 1e-5, 1e-5, 1.0, 1.1, 2.3
RESTORE_DELTA = 1e6
DUAL_RESET = 1e8
"""A residual this many times the starting one (plus 1) means the multipliers ran away: reset them."""
DIVERGED = 1e14
"""A residual this many times the starting one (plus 1), after the resets, ends the start as diverged."""
MAX_DUAL_RESETS = 3


def least_squares_multipliers(disc: dz.Discretization, U: np.ndarray) -> np.ndarray:
    """``U`` with the multiplier components X6..X9 replaced by their least-squares values.

    The residual (38)-(39) is linear in the multiplier nodes, so for fixed states and torques one linear
    least-squares solve gives the multipliers that best satisfy the stationarity rows (as interior-point codes
    initialise their multipliers).
    """
    U = np.array(U, dtype=np.float64).reshape(disc.N, NX)
    dual = np.zeros((disc.N, NX), dtype=bool)
    dual[:, 5:] = True
    cols = np.flatnonzero(dual.ravel())
    J = dz.jacobian_dense(disc, U)
    R = dz.residual_reference(disc, U).ravel()
    step, *_ = np.linalg.lstsq(J[:, cols], -R, rcond=None)
    flat = U.ravel()
    flat[cols] += step
    return flat.reshape(disc.N, NX)


def regularized_newton(
    disc: dz.Discretization,
    U0: np.ndarray,
    *,
    tol: float = 1e-9,
    scale=None,
    max_iter: int = 200,
    min_step: float = 1e-10,
    kappa: float = 1e-8,
    delta0: float = 1e-3,
    delta_max: float = 1e12,
    armijo: float = 1e-4,
) -> NewtonResult:
    """Solve the discrete system from ``U0`` ``(N, 9)`` (see the module docstring)."""
    N = disc.N
    U = np.array(U0, dtype=np.float64).reshape(N, NX)
    U[-1, disc.fixed] = disc.target[disc.fixed]
    primal = np.zeros((N, NX), dtype=bool)
    primal[:, :5] = True
    primal[-1, disc.fixed] = False
    pidx = np.flatnonzero(primal.ravel())
    sc = (lambda _U: 1.0) if scale is None else scale
    variant = dz._variant(disc.cf)

    R = dz.residual_reference(disc, U)
    rn = float(np.max(np.abs(R)))
    hist, steps = [rn], []
    filt: list[tuple[float, float]] = []
    theta_max = None
    n_restore = 0
    max_restore = 50
    n_resets = 0
    delta_last = 0.0

    def done(status: int, it: int, extra: str = "") -> NewtonResult:
        msg = STATUS_NAMES[status] + f" after {it} iterations, ||R||_inf = {rn:.3e}" + extra
        return NewtonResult(U.ravel().copy(), status == CONVERGED, status, msg, it, rn, tuple(hist), tuple(steps),
                            _order(hist))

    if not math.isfinite(rn):
        return done(SINGULAR, 0, " (non-finite residual at the start)")
    for it in range(max_iter + 1):
        if rn <= tol * sc(U):
            return done(CONVERGED, it)
        if it == max_iter:
            return done(MAX_ITER, it)
        blk = dz.blocks(disc, U)
        ab0 = blk.banded(variant)
        delta = 0.0
        while True:
            ab = ab0.add_diagonal(pidx, delta) if delta > 0.0 else ab0
            try:
                d = ab.solve(-R.ravel(), overwrite=delta > 0.0).reshape(N, NX)
                ok = bool(np.all(np.isfinite(d)))
            except (np.linalg.LinAlgError, ValueError):
                ok = False
            if ok:
                dp = np.where(primal, d, 0.0)
                dd = float(np.sum(dp * dp))
                curv = float(np.sum(dp * blk.matvec(dp))) + delta * dd
                if curv >= kappa * dd:
                    break
            delta = max(delta0, delta_last / 4.0) if delta == 0.0 else 8.0 * delta
            if delta > delta_max:
                return done(SINGULAR, it, " (no regularisation gave a step with positive curvature)")
        if delta > 0.0:
            delta_last = delta
        c = dz.constraint_values(disc, U)
        theta = float(np.sum(np.abs(c)))
        phi = dz.objective(disc, U)
        gd = float(np.sum(dz.objective_gradient(disc, U) * d))
        if theta_max is None:
            theta_max = 1e4 * max(1.0, theta)
        t = 1.0
        accepted = False
        while t >= min_step:
            Ut = U + t * d
            Rt = dz.residual_reference(disc, Ut)
            rt = float(np.max(np.abs(Rt)))
            if math.isfinite(rt):
                if t == 1.0 and delta == 0.0 and rt <= 0.9 * rn:
                    accepted = True
                    break
                thetat = float(np.sum(np.abs(dz.constraint_values(disc, Ut))))
                phit = dz.objective(disc, Ut)
                if thetat <= theta_max and not any(thetat >= a and phit >= b for a, b in filt):
                    ftype = gd < 0.0 and t * (-gd) ** S_PHI > F_DELTA * theta ** S_THETA
                    if ftype:
                        ok = phit <= phi + armijo * t * gd
                    else:
                        ok = thetat <= (1.0 - G_THETA) * theta or phit <= phi - G_PHI * theta
                    if ok:
                        if not ftype:
                            filt.append(((1.0 - G_THETA) * theta, phi - G_PHI * theta))
                        accepted = True
                        break
            t *= 0.5
        if not accepted and n_restore < max_restore and theta > 0.0:
            # restoration: a (nearly) minimum-norm step towards the linearised constraints (the Newton
            # system with a very large primal regularisation), accepted when it reduces the violation
            n_restore += 1
            ab = ab0.add_diagonal(pidx, RESTORE_DELTA * (1.0 + float(np.max(np.abs(ab0.diagonal(pidx))))))
            try:
                d = ab.solve(-R.ravel(), overwrite=True).reshape(N, NX)
            except (np.linalg.LinAlgError, ValueError):
                d = np.zeros_like(U)
            t = 1.0
            while t >= min_step:
                Ut = U + t * d
                thetat = float(np.sum(np.abs(dz.constraint_values(disc, Ut))))
                if math.isfinite(thetat) and thetat <= (1.0 - G_THETA) * theta:
                    Rt = dz.residual_reference(disc, Ut)
                    rt = float(np.max(np.abs(Rt)))
                    accepted = math.isfinite(rt)
                    break
                t *= 0.5
            if accepted:
                filt = [f for f in filt if f[0] < thetat]
        if not accepted:
            return done(STALLED, it + 1, f" (no step accepted by the filter down to {min_step:.1e})")
        U, R, rn = Ut, Rt, rt
        if rn > DUAL_RESET * (1.0 + hist[0]) and n_resets < MAX_DUAL_RESETS:
            n_resets += 1
            U = least_squares_multipliers(disc, U)
            R = dz.residual_reference(disc, U)
            rn = float(np.max(np.abs(R)))
        hist.append(rn)
        steps.append(t)
        if not rn <= DIVERGED * (1.0 + hist[0]):
            return done(STALLED, it + 1, f" (diverged: the residual grew to {rn:.1e} after {n_resets} multiplier resets)")
    raise AssertionError("unreachable")  # pragma: no cover
