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

:func:`regularized_newton` runs the whole iteration in one compiled call
(:func:`expert._kernels.regularized_newton`); :func:`regularized_newton_reference` is the same algorithm with its
loop in Python, kept as the documented reference that ``tests/test_expert_kernels.py`` checks it against.  One
iteration of :func:`regularized_newton_reference` is the sequence of named steps :func:`_regularized_direction`,
:func:`_filter_line_search`, :func:`_restoration_step` (if no step length is acceptable) and the multiplier
reset; the constants below carry the names and defaults of their IPOPT counterparts (the compiled loop gets
them as one array, ``_CONSTS``).  The reference's residuals, Jacobian assembly, LU factorisations and solves run
in the same compiled kernels, behind :class:`expert.discretization.Workspace`, so both variants take the same
steps; the least-squares multiplier reset (:func:`least_squares_multipliers`, at most 3 per start) is shared
Python code that the compiled loop returns to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from expert import discretization as dz
from expert.newton import CONVERGED, MAX_ITER, SINGULAR, STALLED, STATUS_NAMES, NewtonResult, _order

__all__ = ["regularized_newton", "regularized_newton_reference", "least_squares_multipliers"]

NX = dz.NX

# -- filter line search (Waechter & Biegler 2006, section 2.3; IPOPT option names and defaults in brackets) --
GAMMA_THETA = 1e-5
"""[gamma_theta, 1e-5] a trial point must reduce the violation theta to (1 - GAMMA_THETA) theta, ..."""
GAMMA_PHI = 1e-5
"""[gamma_phi, 1e-8] ... or the energy J below J - GAMMA_PHI theta; also the margins of a new filter entry."""
DELTA_SWITCH = 1.0
"""[delta, 1] switching condition: a step is 'f-type' (judged by Armijo on J alone) when
``t (-gd)^S_PHI > DELTA_SWITCH theta^S_THETA`` (gd = dJ . d < 0)."""
S_THETA = 1.1
"""[s_theta, 1.1] exponent of theta in the switching condition."""
S_PHI = 2.3
"""[s_phi, 2.3] exponent of the directional derivative in the switching condition."""
ETA_PHI = 1e-4
"""[eta_phi, 1e-8] Armijo constant of f-type steps (the ``armijo`` argument)."""
THETA_MAX_FACT = 1e4
"""[theta_max_fact, 1e4] trial points with theta > THETA_MAX_FACT max(1, theta_0) are rejected."""
FULL_STEP_DECREASE = 0.9
"""A full, unregularised Newton step is accepted outright when it reduces ||R||_inf to this fraction: near a
solution this is Newton's method of the paper (and avoids the Maratos effect that IPOPT handles with
second-order corrections)."""
MIN_STEP = 1e-10
"""[alpha_min, computed by IPOPT] the smallest step length of the backtracking (halving) line search."""

# -- regularisation of the primal block (IPOPT's inertia correction delta_w, here driven by a curvature test) --
KAPPA = 1e-8
"""Curvature test ``dp^T W dp >= KAPPA |dp|^2`` on the primal part dp of the step (Chiang & Zavala 2016)."""
DELTA_FIRST = 1e-3
"""[first_hessian_perturbation, 1e-4] first regularisation tried."""
DELTA_INC = 8.0
"""[perturb_inc_fact, 8] growth of the regularisation while the curvature test fails."""
DELTA_DEC = 0.25
"""[perturb_dec_fact, 1/3] the next iteration starts from DELTA_DEC times the last regularisation used."""
DELTA_MAX = 1e12
"""[max_hessian_perturbation, 1e20] beyond this the start ends as SINGULAR."""

# -- restoration and runaway multipliers --
RESTORE_DELTA = 1e6
"""Restoration step: the Newton system with RESTORE_DELTA (1 + max |diag|) on the primal diagonal, which is
nearly the minimum-norm step onto the linearised constraints (IPOPT instead solves a restoration NLP)."""
MAX_RESTORE = 50
"""Restoration steps per start."""
DUAL_RESET = 1e8
"""A residual this many times the starting one (plus 1) means the multipliers ran away: reset them
(IPOPT's least-squares multiplier estimate, ``bound_mult_reset_threshold`` in spirit)."""
DIVERGED = 1e14
"""A residual this many times the starting one (plus 1), after the resets, ends the start as diverged."""
MAX_DUAL_RESETS = 3


def least_squares_multipliers(disc: dz.Discretization, U: np.ndarray, ws: dz.Workspace | None = None) -> np.ndarray:
    """``U`` with the multiplier components X6..X9 replaced by their least-squares values.

    The residual (38)-(39) is linear in the multiplier nodes, so for fixed states and torques one linear
    least-squares solve gives the multipliers that best satisfy the stationarity rows (as interior-point codes
    initialise their multipliers).  The normal equations of that problem are banded (the multipliers of
    nodes more than two apart share no row; 11 off-diagonals) and are solved by banded Cholesky; a
    rank-deficient case falls back to a dense minimum-norm least-squares solve.
    """
    from scipy.linalg import LinAlgError, solveh_banded
    from scipy.sparse import csc_matrix

    ws = dz.Workspace(disc) if ws is None else ws
    U = np.array(U, dtype=np.float64).reshape(disc.N, NX)
    dual = np.zeros((disc.N, NX), dtype=bool)
    dual[:, 5:] = True
    cols = np.flatnonzero(dual.ravel())
    R = ws.residual(U).ravel()
    i, j, v = ws.jacobian_entries(U)
    Jc = csc_matrix((v, (i, j)), shape=(ws.n, ws.n))[:, cols]
    A = (Jc.T @ Jc).toarray()
    g = Jc.T @ (-R)
    bw = 11
    m = A.shape[0]
    ab = np.zeros((bw + 1, m))
    for k in range(bw + 1):
        ab[bw - k, k:] = np.diagonal(A, k)
    try:
        step = solveh_banded(ab, g)
        ok = bool(np.all(np.isfinite(step)))
    except (LinAlgError, ValueError):
        ok = False
    if not ok:
        step, *_ = np.linalg.lstsq(Jc.toarray(), -R, rcond=None)
    flat = U.ravel()
    flat[cols] += step
    return flat.reshape(disc.N, NX)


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


def _regularized_direction(ws: dz.Workspace, U: np.ndarray, R: np.ndarray, pidx: np.ndarray, pmask: np.ndarray,
                           state: _Filter, kappa: float, delta0: float, delta_max: float):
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


def _filter_line_search(ws: dz.Workspace, disc: dz.Discretization, U: np.ndarray, d: np.ndarray, rn: float,
                        theta: float, phi: float, delta: float, state: _Filter, min_step: float, armijo: float):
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
                ftype = gd < 0.0 and t * (-gd) ** S_PHI > DELTA_SWITCH * theta ** S_THETA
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


def _restoration_step(ws: dz.Workspace, U: np.ndarray, R: np.ndarray, theta: float, pidx: np.ndarray,
                      state: _Filter, min_step: float):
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
    ``workspace``: a :class:`expert.discretization.Workspace` of ``disc`` to reuse (one is made otherwise).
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
        return NewtonResult(U.ravel().copy(), status == CONVERGED, status, msg, it, rn, tuple(hist), tuple(steps),
                            _order(hist))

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
            U = least_squares_multipliers(disc, U, ws)
            R = ws.residual(U)
            theta, rn = ws.theta, ws.rmax
        hist.append(rn)
        steps.append(t)
        if not rn <= DIVERGED * (1.0 + hist[0]):
            return done(STALLED, it + 1,
                        f" (diverged: the residual grew to {rn:.1e} after {state.n_resets} multiplier resets)")
    raise AssertionError("unreachable")  # pragma: no cover


_RESET = 4
"""Status of :func:`expert._kernels.regularized_newton` asking for a least-squares multiplier reset."""
_CONSTS = np.array([GAMMA_THETA, GAMMA_PHI, DELTA_SWITCH, S_THETA, S_PHI, THETA_MAX_FACT, FULL_STEP_DECREASE,
                    DELTA_INC, DELTA_DEC, RESTORE_DELTA, MAX_RESTORE, DUAL_RESET, DIVERGED, MAX_DUAL_RESETS],
                   dtype=np.float64)


def regularized_newton(
    disc: dz.Discretization,
    U0: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 200,
    min_step: float = MIN_STEP,
    kappa: float = KAPPA,
    delta0: float = DELTA_FIRST,
    delta_max: float = DELTA_MAX,
    armijo: float = ETA_PHI,
    workspace: dz.Workspace | None = None,
) -> NewtonResult:
    """:func:`regularized_newton_reference` in one compiled call (:func:`expert._kernels.regularized_newton`):
    the same algorithm, constants and floating-point operations inside each step, hence the same iterates
    (the tests check them), with the convergence test ``||R||_inf <= tol (1 + max_k |u_k|)`` (the solver's).
    The least-squares multiplier reset (at most ``MAX_DUAL_RESETS`` per start) returns to Python and calls
    :func:`least_squares_multipliers` between two compiled calls.  ``U0`` ``(N, 9)`` or flat, not modified."""
    from expert import _kernels  # noqa: PLC0415

    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    N = disc.N
    ws = dz.Workspace(disc) if workspace is None else workspace
    U = ws._U(U0).copy()
    U[-1, disc.fixed] = disc.target[disc.fixed]
    primal = np.zeros((N, NX), dtype=bool)
    primal[:, :5] = True
    primal[-1, disc.fixed] = False
    pidx = np.flatnonzero(primal.ravel()).astype(np.int64)
    pmask = primal.ravel().astype(np.float64)
    m = int(max_iter)
    hist, steps, fa, fb, state = np.empty(m + 1), np.empty(m + 1), np.empty(m + 2), np.empty(m + 2), np.empty(8)
    args = (ws.X0, ws.cf, ws.fixed, ws.target, ws.pos, ws.perm, pidx, pmask, float(tol), m, float(min_step),
            float(kappa), float(delta0), float(delta_max), float(armijo), _CONSTS, hist, steps, fa, fb, state)
    status, it, nh, rn, why, n_resets = _kernels.regularized_newton(U, *args, 0)
    while status == _RESET:  # the multipliers ran away: least-squares values, then the loop goes on
        U = np.ascontiguousarray(least_squares_multipliers(disc, U, ws))
        status, it, nh, rn, why, n_resets = _kernels.regularized_newton(U, *args, 1)
    extra = {0: " (non-finite residual at the start)",
             1: " (no regularisation gave a step with positive curvature)",
             2: f" (no step accepted by the filter down to {min_step:.1e})",
             3: f" (diverged: the residual grew to {rn:.1e} after {n_resets} multiplier resets)"}.get(why, "")
    msg = STATUS_NAMES[int(status)] + f" after {it} iterations, ||R||_inf = {rn:.3e}" + extra
    h = [float(v) for v in hist[:nh]]
    return NewtonResult(U.ravel(), status == CONVERGED, int(status), msg, int(it), float(rn), tuple(h),
                        tuple(float(v) for v in steps[:nh - 1]), _order(h))
