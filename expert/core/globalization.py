"""Newton's method on the discrete system (38)-(39) globalised for far-away starts.

The system of :mod:`expert.core.discretization` is the gradient of the discrete functional ``I_h``; seen as
an optimisation problem it is the KKT system of

    min_p  J(p) = sum_k h u_k^2   s.t.  c_k(p) = 0  (k = 0..N-1),   p = (x, X5) at the nodes,

with the multipliers ``mu_k = X^d_{k+1} - X^d_k = h lam_k`` (``X^d`` = X6..X9).  Plain damped Newton on
``||R||^2`` (:func:`expert.core.newton.damped_newton_compiled`) converges fast from good starts, but from far away it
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
paper with quadratic convergence.  Result: :class:`expert.core.newton.NewtonResult`.

:func:`regularized_newton` runs the whole iteration in one compiled call
(:func:`regularized_newton_loop`).  The same algorithm with its loop in Python is the test-only
reference ``regularized_newton_reference`` of ``tests/expert/globalization_reference.py``: one iteration is the
sequence of named steps ``_regularized_direction``, ``_filter_line_search``, ``_restoration_step`` (if no step
length is acceptable) and the multiplier reset.  The constants below carry the names and defaults of their
IPOPT counterparts (the compiled loop gets them as one array, ``_CONSTS``).  The reference's residuals,
Jacobian assembly, LU factorisations and solves run in the same compiled kernels, behind
:class:`expert.core.discretization.Workspace`, so both take the same steps; the least-squares multiplier reset
(:func:`least_squares_multipliers`, at most 3 per start) is shared Python code that the compiled loop returns to.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg import LinAlgError, solveh_banded
from scipy.sparse import csc_matrix

from expert.core import discretization as dz
from expert.core.newton import CONVERGED, STATUS_NAMES, NewtonResult, _order
from expert.core.system import BAND, KV, LDAB, NX, assemble, residual, residual_scale, solve_natural

__all__ = ["regularized_newton", "regularized_newton_loop", "least_squares_multipliers"]

_band_lu, _add_diagonal, _band_matvec = BAND.lu, BAND.add_diagonal, BAND.matvec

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
    nodes more than two apart share no row; 11 off-diagonals) and are solved by banded Cholesky, read off the
    sparse normal matrix (O(N) time and memory).  A rank-deficient case falls back to a dense minimum-norm
    least-squares solve up to ``N = LSTSQ_DENSE_MAX_N`` and, above (where the dense ``(9N, 4N)`` matrix and its
    SVD would cost O(N^2) memory and O(N^3) time), to the banded Cholesky of the normal equations with the
    ridge ``LSTSQ_RIDGE`` times their largest diagonal entry (the minimum-norm solution's approximation).
    """
    ws = dz.Workspace(disc) if ws is None else ws
    U = np.array(U, dtype=np.float64).reshape(disc.N, NX)
    dual = np.zeros((disc.N, NX), dtype=bool)
    dual[:, 5:] = True
    cols = np.flatnonzero(dual.ravel())
    R = ws.residual(U).ravel()
    i, j, v = ws.jacobian_entries(U)
    Jc = csc_matrix((v, (i, j)), shape=(ws.n, ws.n))[:, cols]
    A = Jc.T @ Jc  # sparse: the same entries as before, never densified
    g = Jc.T @ (-R)
    bw = 11
    m = A.shape[0]
    ab = np.zeros((bw + 1, m))
    for k in range(bw + 1):
        ab[bw - k, k:] = A.diagonal(k)
    step = _banded_cholesky(ab, g)
    if step is None and disc.N <= LSTSQ_DENSE_MAX_N:
        step, *_ = np.linalg.lstsq(Jc.toarray(), -R, rcond=None)
    elif step is None:
        ab[bw] += LSTSQ_RIDGE * max(1.0, float(np.max(ab[bw])))
        step = _banded_cholesky(ab, g)
        if step is None:  # nothing better than the multipliers as they are
            step = np.zeros(m)
    flat = U.ravel()
    flat[cols] += step
    return flat.reshape(disc.N, NX)


LSTSQ_DENSE_MAX_N = 128
"""Up to this N a rank-deficient multiplier reset is the dense minimum-norm least-squares solve (a (9N, 4N) matrix
and its SVD); above, the ridge-regularised banded solve (:func:`least_squares_multipliers`)."""
LSTSQ_RIDGE = 1e-12
"""Ridge of the large-N rank-deficient multiplier reset, relative to the normal matrix's largest diagonal entry."""


def _banded_cholesky(ab: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """The solution of the banded symmetric system (upper storage ``ab``), or None if it is not positive definite
    or the result is not finite."""
    try:
        step = solveh_banded(ab, g)
    except (LinAlgError, ValueError):
        return None
    return step if bool(np.all(np.isfinite(step))) else None


_RESET = 4
"""Status of :func:`regularized_newton_loop` asking for a least-squares multiplier reset."""
_CONSTS = np.array(
    [
        GAMMA_THETA,
        GAMMA_PHI,
        DELTA_SWITCH,
        S_THETA,
        S_PHI,
        THETA_MAX_FACT,
        FULL_STEP_DECREASE,
        DELTA_INC,
        DELTA_DEC,
        RESTORE_DELTA,
        MAX_RESTORE,
        DUAL_RESET,
        DIVERGED,
        MAX_DUAL_RESETS,
    ],
    dtype=np.float64,
)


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
    """Solve the discrete system from ``U0`` (module docstring) in one compiled call
    (:func:`regularized_newton_loop`), with the convergence test ``||R||_inf <= tol (1 + max_k |u_k|)``
    (the solver's).  The least-squares multiplier reset (at most ``MAX_DUAL_RESETS`` per start) returns to
    Python and calls :func:`least_squares_multipliers` between two compiled calls.  ``U0`` ``(N, 9)`` or flat,
    not modified.  The readable Python loop of the same algorithm (same constants and floating-point operations
    inside each step, hence the same iterates) is ``regularized_newton_reference`` of
    ``tests/expert/globalization_reference.py``, which the tests check this against."""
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
    args = (
        ws.X0,
        ws.cf,
        ws.fixed,
        ws.target,
        ws.pos,
        ws.perm,
        pidx,
        pmask,
        float(tol),
        m,
        float(min_step),
        float(kappa),
        float(delta0),
        float(delta_max),
        float(armijo),
        _CONSTS,
        hist,
        steps,
        fa,
        fb,
        state,
    )
    status, it, nh, rn, why, n_resets = regularized_newton_loop(U, *args, 0)
    while status == _RESET:  # the multipliers ran away: least-squares values, then the loop goes on
        U = np.ascontiguousarray(least_squares_multipliers(disc, U, ws))
        status, it, nh, rn, why, n_resets = regularized_newton_loop(U, *args, 1)
    extra = {
        0: " (non-finite residual at the start)",
        1: " (no regularisation gave a step with positive curvature)",
        2: f" (no step accepted by the filter down to {min_step:.1e})",
        3: f" (diverged: the residual grew to {rn:.1e} after {n_resets} multiplier resets)",
    }.get(why, "")
    msg = STATUS_NAMES[int(status)] + f" after {it} iterations, ||R||_inf = {rn:.3e}" + extra
    h = [float(v) for v in hist[:nh]]
    return NewtonResult(
        U.ravel(),
        status == CONVERGED,
        int(status),
        msg,
        int(it),
        float(rn),
        tuple(h),
        tuple(float(v) for v in steps[: nh - 1]),
        _order(h),
    )


@njit(cache=True, nogil=True)
def _gd(U, X0, d, invh):
    """``dJ/dU . d`` (only the X5 column of the gradient is non-zero: ``2 u_k - 2 u_(k+1)``)."""
    N = U.shape[0]
    s = 0.0
    prev = X0[4]
    for k in range(N):
        u = (U[k, 4] - prev) * invh
        g = 2.0 * u
        if k + 1 < N:
            g -= 2.0 * (U[k + 1, 4] - U[k, 4]) * invh
        s += g * d[k, 4]
        prev = U[k, 4]
    return s


@njit(cache=True, nogil=True)
def regularized_newton_loop(
    U,
    X0,
    cf,
    fixed,
    target,
    pos,
    perm,
    pidx,
    pmask,
    tol,
    max_iter,
    min_step,
    kappa,
    delta0,
    delta_max,
    armijo,
    consts,
    hist,
    steps,
    fa,
    fb,
    state,
    resume,
):
    """``regularized_newton_reference`` (``tests/expert/globalization_reference.py``) entirely compiled: the same
    iteration (regularised direction, filter line search, restoration, least-squares multiplier resets) with the
    same constants (``consts``: GAMMA_THETA, GAMMA_PHI, DELTA_SWITCH, S_THETA, S_PHI, THETA_MAX_FACT, FULL_STEP_DECREASE,
    DELTA_INC, DELTA_DEC, RESTORE_DELTA, MAX_RESTORE, DUAL_RESET, DIVERGED, MAX_DUAL_RESETS).

    ``U`` ``(N, 9)`` (fixed components of node N already imposed) is overwritten by the last iterate; ``pidx``
    are the primal unknowns (natural indices), ``pmask`` their 0/1 mask; ``hist`` / ``steps`` (length
    ``max_iter + 1``) receive the residual history and step lengths; ``fa`` / ``fb`` (length ``max_iter + 2``)
    hold the filter and ``state`` (8) the loop's counters between calls.  Returns ``(status, iterations,
    n_hist, residual_norm, why, n_resets)``: status as in :mod:`expert.core.newton`, or 4 (reset the multipliers)
    when the multipliers ran away: the caller then replaces the multipliers of ``U`` by their least-squares
    values (:func:`expert.core.globalization.least_squares_multipliers`, a rare step left in Python so that the
    iterates equal the reference's) and calls again with ``resume=1`` and the same buffers, which finishes
    that iteration and continues.  ``why`` = 0 non-finite start, 1 no regularisation passed the curvature
    test, 2 no step accepted, 3 diverged, -1 otherwise.
    """
    g_theta, g_phi, d_switch, s_theta, s_phi, theta_max_fact, full_dec = (
        consts[0],
        consts[1],
        consts[2],
        consts[3],
        consts[4],
        consts[5],
        consts[6],
    )
    d_inc, d_dec, restore_delta = consts[7], consts[8], consts[9]
    max_restore, dual_reset, diverged, max_resets = int(consts[10]), consts[11], consts[12], int(consts[13])
    N = U.shape[0]
    n = NX * N
    invh = 1.0 / cf[5]
    R = np.empty((N, NX))
    Rt = np.empty((N, NX))
    Ut = np.empty((N, NX))
    d = np.empty((N, NX))
    ab = np.empty((n, LDAB))
    lu = np.empty((n, LDAB))
    piv = np.empty(n, dtype=np.int64)
    b = np.empty(n)
    y = np.empty(n)
    bidx = np.empty(pidx.shape[0], dtype=np.int64)
    for i in range(pidx.shape[0]):
        bidx[i] = perm[pidx[i]]
    if resume == 0:
        nf = 0  # filter entries (fa, fb) = (theta, J); at most one new entry per iteration
        n_restore = 0
        n_resets = 0
        delta_last = 0.0
        rn, theta, phi = residual(U, X0, cf, fixed, target, R)
        hist[0] = rn
        nh = 1
        if not math.isfinite(rn):
            return 3, 0, nh, rn, 0, n_resets
        theta_max = theta_max_fact * max(1.0, theta)
        it = 0
        t = 1.0
        pending = False
    else:  # after a multiplier reset: finish the iteration that triggered it
        it, nh, nf, n_restore, n_resets = int(state[0]), int(state[1]), int(state[2]), int(state[3]), int(state[4])
        delta_last, theta_max, t = state[5], state[6], state[7]
        rn, theta, phi = residual(U, X0, cf, fixed, target, R)
        pending = True
    while True:
        if pending:
            hist[nh] = rn
            steps[nh - 1] = t
            nh += 1
            it += 1
            pending = False
            if not rn <= diverged * (1.0 + hist[0]):
                return 2, it, nh, rn, 3, n_resets
        if rn <= tol * residual_scale(U, X0, invh):
            return 0, it, nh, rn, -1, n_resets
        if it == max_iter:
            return 1, it, nh, rn, -1, n_resets
        # -- regularised direction: the smallest delta whose step passes the curvature test --
        assemble(U, X0, cf, fixed, pos, ab)
        delta = 0.0
        found = False
        while True:
            if delta != 0.0:
                _add_diagonal(lu, ab, bidx, delta)
            else:
                lu[:, :] = ab
            ok = _band_lu(lu, piv) == 0
            if ok:
                solve_natural(lu, piv, perm, R, d)
                df = d.ravel()
                for i in range(n):
                    if not math.isfinite(df[i]):
                        ok = False
                        break
            if ok:
                df = d.ravel()
                dd = 0.0
                for i in range(n):
                    v = df[i] * pmask[i]
                    b[perm[i]] = v
                    dd += v * v
                _band_matvec(ab, b, y)
                curv = 0.0
                for i in range(n):
                    curv += df[i] * pmask[i] * y[perm[i]]
                curv += delta * dd
                if curv >= kappa * dd:
                    if delta > 0.0:
                        delta_last = delta
                    found = True
                    break
            delta = max(delta0, d_dec * delta_last) if delta == 0.0 else d_inc * delta
            if delta > delta_max:
                break
        if not found:
            return 3, it, nh, rn, 1, n_resets
        # -- filter line search --
        gd = _gd(U, X0, d, invh)
        t = 1.0
        accepted = False
        rt = math.nan
        thetat = math.nan
        phit = math.nan
        while t >= min_step:
            for k in range(N):
                for c in range(NX):
                    Ut[k, c] = U[k, c] + t * d[k, c]
            rt, thetat, phit = residual(Ut, X0, cf, fixed, target, Rt)
            if math.isfinite(rt):
                if t == 1.0 and delta == 0.0 and rt <= full_dec * rn:
                    accepted = True
                    break
                acc = thetat <= theta_max
                if acc:
                    for q in range(nf):
                        if thetat >= fa[q] and phit >= fb[q]:
                            acc = False
                            break
                if acc:
                    ftype = gd < 0.0 and t * (-gd) ** s_phi > d_switch * theta**s_theta
                    if ftype:
                        ok = phit <= phi + armijo * t * gd
                    else:
                        ok = thetat <= (1.0 - g_theta) * theta or phit <= phi - g_phi * theta
                    if ok:
                        if not ftype:
                            fa[nf] = (1.0 - g_theta) * theta
                            fb[nf] = phi - g_phi * theta
                            nf += 1
                        accepted = True
                        break
            t *= 0.5
        # -- restoration: (nearly) minimum-norm step onto the linearised constraints --
        if not accepted and n_restore < max_restore and theta > 0.0:
            n_restore += 1
            dmax = 0.0
            for i in range(bidx.shape[0]):
                v = abs(ab[bidx[i], KV])
                if not v <= dmax:
                    dmax = v
            _add_diagonal(lu, ab, bidx, restore_delta * (1.0 + dmax))
            if _band_lu(lu, piv) == 0:
                solve_natural(lu, piv, perm, R, d)
            else:
                d[:, :] = 0.0
            t = 1.0
            while t >= min_step:
                for k in range(N):
                    for c in range(NX):
                        Ut[k, c] = U[k, c] + t * d[k, c]
                rt, thetat, phit = residual(Ut, X0, cf, fixed, target, Rt)
                if math.isfinite(thetat) and thetat <= (1.0 - g_theta) * theta:
                    if math.isfinite(rt):
                        keep = 0
                        for q in range(nf):
                            if fa[q] < thetat:
                                fa[keep] = fa[q]
                                fb[keep] = fb[q]
                                keep += 1
                        nf = keep
                        accepted = True
                    break
                t *= 0.5
        if not accepted:
            return 2, it + 1, nh, rn, 2, n_resets
        U[:, :] = Ut
        R[:, :] = Rt
        rn = rt
        theta = thetat
        phi = phit
        pending = True
        if rn > dual_reset * (1.0 + hist[0]) and n_resets < max_resets:
            n_resets += 1
            state[0], state[1], state[2], state[3], state[4] = it, nh, nf, n_restore, n_resets
            state[5], state[6], state[7] = delta_last, theta_max, t
            return 4, it, nh, rn, -1, n_resets
