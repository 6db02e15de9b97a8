"""Torque limits ``|u| <= u_max`` by the paper's derivative multiplier and derivative excess variable (eq. 11, 25-26).

## Formulation

The inequality ``l(x, u) = u^2 - u_max^2 <= 0`` (eq. 11) enters the integrand as in eq. (25): two more
components of the extended vector, ``X10`` with ``X10' = nu`` (the derivative multiplier y5') and ``X11`` with
``X11' = s`` (the derivative excess variable y6'), both with ``X(t_I) = 0``::

    G_lim = G + nu (u^2 - u_max^2 + s^2)  [ - mu log(s^2) ]

``G`` is eq. (50) / (75) (:mod:`expert.core.formulation`).  ``z = (X, X')`` has 22 entries here:

| index | symbol | meaning |
|-------|--------|---------|
| 0-8 | X1..X9 | as in :mod:`expert.core.formulation` |
| 9, 10 | X10, X11 | integrals of nu and s (G_lim does not depend on them) |
| 11-19 | X1'..X9' | as in :mod:`expert.core.formulation` (u = z[15], lam1..lam4 = z[16..19]) |
| 20 | X10' = nu | multiplier of the limit |
| 21 | X11' = s | excess variable: ``u^2 + s^2 = u_max^2`` |

The hat-function discretisation and the residual are those of eq. (38)-(39), now with **11 components per
node**; X10 and X11 are free at ``t_F``, so their transversality conditions (eq. 26 / 39) hold at node N.
Since ``G_lim`` does not depend on X10 and X11, their rows telescope: on every interval
``u_k^2 - u_max^2 + s_k^2 = 0`` and ``nu_k s_k = 0``; the X5 row gives ``(2 + 2 nu_k) u_k = lam_act,k``.
So an interval is either free (``nu = 0``, ``s^2 = u_max^2 - u^2 > 0``) or on the limit (``s = 0``,
``|u| = u_max``, ``nu >= 0`` at a minimum).

## The complementarity degeneracy and what is done about it

Where an interval changes from free to saturated both ``nu`` and ``s`` pass through 0 and the Jacobian of
``(u^2 + s^2 - u_max^2, 2 nu s)`` in ``(nu, s)``, ``[[0, 2 s], [2 s, 2 nu]]``, is singular; Newton started from
the unconstrained optimum (which violates the limit) has no real root of ``s^2 = u_max^2 - u^2`` there.
:func:`solve_limited` therefore

1. solves the unconstrained problem (:func:`expert.solve`); if its peak torque is within the limit, that is
   the answer (no interval on the limit);
2. solves the **regularised** system at ``max_torque`` at once: the integrand gets ``- mu log(s^2)`` (an
   interior-point barrier on the slack ``s^2``), so the X11 rows become ``nu s^2 = mu``, which keeps ``nu > 0``
   and ``s != 0`` (a fraction-to-boundary rule keeps ``s > 0``) and the Jacobian regular through the
   transitions.  It starts from the unconstrained optimum with ``s = sqrt(max(u_max^2 - u^2, 0.01 u_max^2))`` and
   ``nu = mu / s^2``, at the large weight ``mu = 1e-2 u_max^2`` (:data:`DIRECT_MU`), where the barrier is smooth
   enough for Newton to move the saturated arcs into place.  Only if that solve fails (on some passive-elbow
   tasks of an arm other than the paper's), a **continuation in u_max** from just above the unconstrained peak
   down to ``max_torque``, geometric steps (halved on failure), each warm-started from the previous level, at
   ``mu = 1e-4 u_max^2``;
3. **continuation in mu** at ``max_torque``: ``mu`` divided by 10 per step (by less after a failed step,
   by up to 100 after successes) down to ``1e-12 u_max^2``; a level on the way is solved to the tolerance
   ``max(tol, 0.01 mu / u_max^2)`` (:func:`_loose`: no more precision than the barrier's own displacement of the
   optimum; a looser one stalls the continuation on hard tasks), and from ``mu = 1e-4 u_max^2`` down
   (:data:`POLISH_FROM`) every level first tries a short polish (step 4, 10 iterations), which ends the
   continuation when it converges to a valid point;
4. **polish**: Newton on the paper's exact system (``mu = 0``) from there.  On saturated intervals it drives
   ``s`` to 0 (``nu > 0``: regular), on free ones ``nu`` to 0.  If the polish fails (a weakly active interval,
   ``nu`` and ``s`` both near 0), the barrier solution is returned, which satisfies the dynamics to solver
   tolerance and ``|u| < u_max`` strictly (``info["limits"]["polished"]`` and ``["mu"]`` say which); it
   counts as a success only with ``mu <= 1e-9 u_max^2`` (its J is then within about ``T mu`` of the optimum).

The direct start of step 2 and the loose levels of step 3 replaced a continuation in ``u_max`` at every task
(eight levels solved to ``tol``) and the mu continuation down to ``1e-12 u_max^2``: the same optima (J to
1e-9 relative on the tasks of ``benchmarks/cold_classes.py`` and of the tests) in about a fifth of the Newton
iterations on the passive shoulder and under a half on the passive elbow (``results/cold_classes.md``).

A stationary point is accepted only with ``nu_k >= -1e-9 (1 + max nu)`` on every interval (a negative
multiplier is a stationary point that the limit pushes the wrong way) and ``|u_k| <= u_max (1 + 1e-9)``.
If the continuation stalls above ``max_torque`` (the limit too small to reach the target in T, or the
continuation lost), the result is a failure whose message names the smallest limit reached.

## The returned Solution

``x``, ``u``, ``cost``, ``lam`` and ``multipliers`` as for any solve (X1..X9); ``iterations`` counts the Newton
iterations of the whole continuation (without the unconstrained solve), ``residual_norm`` is ``max |R|`` of
the 11-component system (the limit rows in N^2 m^2); ``info["on_limit"]`` (a bool per step, ``|u_k| >= u_max
(1 - 1e-6)``) and ``info["limits"]`` (``nu`` per step, ``mu``, ``polished``, the unconstrained peak and J, the
number of continuation solves, a message).  ``local_minimum`` is None: the certificate of
:mod:`expert.core.certificate` covers the unconstrained system.

## Linear algebra

The residual and the Jacobian (block tridiagonal with 11x11 blocks, 21 sub- and super-diagonals in the natural
ordering) are compiled kernels (:mod:`expert.variants.limits_kernels`), factorised by the band solver of every
Newton loop (:mod:`expert.core.band`, compiled for this width): O(N) per Newton step, about a third of the NumPy
assembly's time (:func:`residual`, :func:`jacobian_blocks` and :func:`_band`, kept as the reference).
``tests/expert/test_limits.py`` checks the gradient and Hessian against finite differences, the residual's
Jacobian against finite differences of the residual, and the kernels against the NumPy reference.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import NamedTuple

import numpy as np

from expert.core import formulation as fm
from expert.core import system as sy
from expert.core.band import band_solver
from expert.core.discretization import Discretization, interval_blocks
from expert.core.nodes import nodes_from_trajectory, trajectory_from_nodes
from expert.problem import Problem, paper_problem
from expert.solution import Solution, SolveFn, SolverOptions
from expert.variants import limits_kernels as lk

__all__ = [
    "NL",
    "integrand",
    "gradient",
    "hessian",
    "LimitedDiscretization",
    "residual",
    "jacobian_blocks",
    "newton",
    "solve_limited",
    "warm_up",
]

NL = 11
"""Components of the extended vector with the limit (X1..X11)."""
IU, INU, IS = 4 + NL, 9 + NL, 10 + NL
"""Indices of u, nu and s in z = (X, X') (15, 20, 21)."""
_OLD = np.array(list(range(9)) + [NL + j for j in range(9)])
"""Position in the 22-vector of each entry of the 18-vector of :mod:`expert.core.formulation`."""


def _old(z: np.ndarray) -> np.ndarray:
    return z[..., _OLD]


def integrand(cf: fm.Coefficients, umax: float, mu: float, z: np.ndarray) -> np.ndarray:
    """``G_lim`` at the points ``z`` ``(M, 22)`` -> ``(M,)``."""
    z = np.asarray(z, dtype=np.float64)
    u, nu, s = z[..., IU], z[..., INU], z[..., IS]
    out = fm.integrand(cf, _old(z)) + nu * (u * u - umax * umax + s * s)
    return out - mu * np.log(s * s) if mu else out


def gradient(cf: fm.Coefficients, umax: float, mu: float, z: np.ndarray) -> np.ndarray:
    """``dG_lim/dz`` ``(M, 22)``."""
    z = np.asarray(z, dtype=np.float64)
    u, nu, s = z[..., IU], z[..., INU], z[..., IS]
    g = np.zeros(z.shape)
    g[..., _OLD] = fm.gradient(cf, _old(z))
    g[..., IU] += 2.0 * nu * u
    g[..., INU] = u * u - umax * umax + s * s
    g[..., IS] = 2.0 * nu * s - (2.0 * mu / s if mu else 0.0)
    return g


def hessian(cf: fm.Coefficients, umax: float, mu: float, z: np.ndarray) -> np.ndarray:
    """``d^2 G_lim/dz^2`` ``(M, 22, 22)``, symmetric."""
    z = np.asarray(z, dtype=np.float64)
    u, nu, s = z[..., IU], z[..., INU], z[..., IS]
    H = np.zeros(z.shape + (2 * NL,))
    H[..., _OLD[:, None], _OLD[None, :]] = fm.hessian(cf, _old(z))
    H[..., IU, IU] += 2.0 * nu
    H[..., IU, INU] = H[..., INU, IU] = 2.0 * u
    H[..., INU, IS] = H[..., IS, INU] = 2.0 * s
    H[..., IS, IS] = 2.0 * nu + (2.0 * mu / (s * s) if mu else 0.0)
    return H


@dataclasses.dataclass(frozen=True, eq=False)
class LimitedDiscretization:
    """The discrete system (38)-(39) of ``G_lim`` for one problem, limit ``umax`` and regularisation ``mu``."""

    base: Discretization
    umax: float
    mu: float

    @property
    def N(self) -> int:
        return self.base.N

    @property
    def h(self) -> float:
        return self.base.h

    @property
    def X0(self) -> np.ndarray:
        return np.concatenate([self.base.X0, [0.0, 0.0]])

    @property
    def fixed(self) -> np.ndarray:
        return np.concatenate([self.base.fixed, [False, False]])

    @property
    def target(self) -> np.ndarray:
        return np.concatenate([self.base.target, [0.0, 0.0]])

    def with_(self, umax: float | None = None, mu: float | None = None) -> LimitedDiscretization:
        return LimitedDiscretization(self.base, self.umax if umax is None else umax, self.mu if mu is None else mu)

    def full(self, U: np.ndarray) -> np.ndarray:
        return np.vstack([self.X0[None, :], np.asarray(U, dtype=np.float64).reshape(self.N, NL)])

    def points(self, U: np.ndarray) -> np.ndarray:
        X = self.full(U)
        return np.hstack([0.5 * (X[:-1] + X[1:]), (X[1:] - X[:-1]) / self.h])

    @functools.cached_property
    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(X0, cf, lim, fixed, target)`` as the kernels of :mod:`expert.variants.limits_kernels` take them."""
        cf = self.base.cf
        return (
            np.ascontiguousarray(self.X0),
            sy.pack(cf.alpha, cf.beta, cf.delta, cf.S1, cf.S2, self.h),
            np.array([self.umax, self.mu], dtype=np.float64),
            self.fixed.astype(np.int64),
            np.ascontiguousarray(self.target),
        )


def residual(d: LimitedDiscretization, U: np.ndarray) -> np.ndarray:
    """R ``(N, 11)``: eq. (38) at nodes 1..N-1, transversality (39) at node N for the free components
    (X5..X11 and free states), ``X_N,i - xf_i`` for the fixed states."""
    U = np.asarray(U, dtype=np.float64).reshape(d.N, NL)
    g = gradient(d.base.cf, d.umax, d.mu, d.points(U))
    half = 0.5 * d.h * g[:, :NL]
    dLa = half - g[:, NL:]
    dLb = half + g[:, NL:]
    R = dLb.copy()
    R[:-1] += dLa[1:]
    fx = d.fixed
    R[-1, fx] = U[-1, fx] - d.target[fx]
    return R


def jacobian_blocks(d: LimitedDiscretization, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dR/dU as blocks ``(diag (N, 11, 11), lower (N-1, 11, 11), upper (N-1, 11, 11))``: interval k contributes
    ``h P^T H_k P`` with ``P = [[I/2, I/2], [-I/h, I/h]]`` (:func:`expert.core.discretization.interval_blocks`)."""
    U = np.asarray(U, dtype=np.float64).reshape(d.N, NL)
    return tuple(interval_blocks(hessian(d.base.cf, d.umax, d.mu, d.points(U)), d.h, d.fixed))


_ORDER = {
    "elbow": (10, 9, 0, 4, 7, 5, 2, 1, 3, 6, 8),
    "shoulder": (10, 9, 0, 4, 7, 6, 2, 1, 3, 5, 8),
}
"""Components of a node in the band ordering of the compiled Newton loop: X11, X10, then the 9-component system's
order (:mod:`expert.core.discretization`).  The Jacobian then has :data:`_K` sub- and super-diagonals, against 18
in the natural ordering (21 for a generic block tridiagonal matrix with 11x11 blocks): the LU's work falls with
their square (``tests/expert/test_limits.py`` measures both widths on the Jacobian's pattern)."""
_K = 14
_BAND = band_solver(_K, _K)
"""The band solver of the limited system (:mod:`expert.core.band`, the one of every Newton loop)."""
_K_NATURAL = 2 * NL - 1
_BAND_NATURAL = band_solver(_K_NATURAL, _K_NATURAL)
"""The band solver of the natural ordering: the NumPy reference's (:func:`_band`)."""


@functools.lru_cache(maxsize=4)
def _positions(variant: str) -> np.ndarray:
    """Position of each component inside a node's block in the band ordering (:data:`_ORDER`)."""
    pos = np.empty(NL, dtype=np.int64)
    pos[list(_ORDER[variant])] = np.arange(NL)
    pos.setflags(write=False)
    return pos


def _band(diag, lower, upper) -> np.ndarray:
    """The band storage ``(11 N, ldab)`` of :mod:`expert.core.band` of the block tridiagonal matrix (natural
    ordering): the NumPy reference of :func:`expert.variants.limits_kernels.assemble`."""
    N = diag.shape[0]
    n = NL * N
    abT = _BAND_NATURAL.storage(n)
    kv = _BAND_NATURAL.kv
    i, j = np.meshgrid(np.arange(NL), np.arange(NL), indexing="ij")
    b = np.arange(N)[:, None, None] * NL
    rows, cols = b + i, b + j
    abT[cols, kv + rows - cols] = diag
    if N > 1:
        r, c = b[1:] + i, b[:-1] + j  # lower: row block k+1, column block k
        abT[c, kv + r - c] = lower
        r, c = b[:-1] + i, b[1:] + j  # upper: row block k, column block k+1
        abT[c, kv + r - c] = upper
    return abT


def _residual_compiled(d: LimitedDiscretization, U: np.ndarray) -> np.ndarray:
    """:func:`residual` by the compiled kernel (:mod:`expert.variants.limits_kernels`)."""
    X0, cf, lim, fixed, target = d.packed
    R = np.empty((d.N, NL))
    lk.residual(np.ascontiguousarray(U), X0, cf, lim, fixed, target, R)
    return R


def _direction(d: LimitedDiscretization, U: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    X0, cf, lim, fixed, _ = d.packed
    pos = _positions("elbow" if d.base.cf.S1 == 1.0 else "shoulder")
    abT = _BAND.storage(NL * d.N)
    if lk.assemble(np.ascontiguousarray(U), X0, cf, lim, fixed, pos, _K, _BAND.kv, abT) != 0:
        raise RuntimeError("expert.variants.limits: the band ordering does not hold the Jacobian's pattern")
    if not np.all(np.isfinite(abT)):
        return None
    piv = np.empty(abT.shape[0], dtype=np.int64)
    if _BAND.lu(abT, piv) != 0:
        return None
    x = np.empty((d.N, NL))
    x[:, pos] = -R  # the band ordering: component c of a node at position pos[c]
    x = x.ravel()
    _BAND.solve(abT, piv, x)
    D = x.reshape(d.N, NL)[:, pos]
    return D if np.all(np.isfinite(D)) else None


def warm_up() -> None:
    """Compile (or load from numba's cache) the limited system's kernels and band solver."""
    d = LimitedDiscretization(Discretization.from_problem(paper_problem(1, N=2)), 1.0, 1e-2)
    U = np.full((d.N, NL), 0.1)
    U[:, NL - 1] = np.cumsum(np.full(d.N, 0.5 * d.h))
    _direction(d, U, _residual_compiled(d, U))


class NewtonOutcome(NamedTuple):
    U: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    message: str


def _scale(d: LimitedDiscretization, U: np.ndarray) -> float:
    X5 = np.concatenate([[0.0], U[:, 4]])
    return 1.0 + float(np.max(np.abs(np.diff(X5)))) / d.h


def newton(d: LimitedDiscretization, U0: np.ndarray, *, tol: float = 1e-10, max_iter: int = 60) -> NewtonOutcome:
    """Damped Newton with a backtracking line search on ``||R||^2`` and, when ``mu > 0``, a fraction-to-boundary
    rule that keeps every ``s_k > 0``.  Converged when ``|R| <= tol (1 + max |u|)`` on the rows of X1..X9 and
    ``<= tol (1 + max |u|) (1 + u_max)`` on the rows of X10, X11 (``u^2 + s^2 - u_max^2`` is a torque squared)."""
    U = np.array(U0, dtype=np.float64).reshape(d.N, NL)
    U[-1, d.fixed] = d.target[d.fixed]
    with np.errstate(all="ignore"):
        R = _residual_compiled(d, U)
        rn = float(np.max(np.abs(R)))
        for it in range(max_iter + 1):
            if not math.isfinite(rn):
                return NewtonOutcome(U, False, it, rn, "non-finite residual")
            sc = tol * _scale(d, U)
            if np.max(np.abs(R[:, :9])) <= sc and np.max(np.abs(R[:, 9:])) <= sc * (1.0 + d.umax):
                return NewtonOutcome(U, True, it, rn, f"converged in {it} iterations")
            if it == max_iter:
                break
            D = _direction(d, U, R)
            if D is None:
                return NewtonOutcome(U, False, it, rn, "singular Newton system")
            a = 1.0
            if d.mu:
                s = np.diff(np.concatenate([[0.0], U[:, NL - 1]])) / d.h
                ds = np.diff(np.concatenate([[0.0], D[:, NL - 1]])) / d.h
                neg = ds < 0
                if neg.any():
                    a = min(1.0, 0.99 * float(np.min(-s[neg] / ds[neg])))
            f0 = float(np.sum(R * R))
            while a > 1e-10:
                Un = U + a * D
                Rn = _residual_compiled(d, Un)
                fn = float(np.sum(Rn * Rn))
                if math.isfinite(fn) and fn <= (1.0 - 1e-4 * a) * f0:
                    break
                a *= 0.5
            else:
                return NewtonOutcome(U, False, it, rn, "line search stalled")
            U, R = Un, Rn
            rn = float(np.max(np.abs(R)))
    return NewtonOutcome(U, False, max_iter, rn, f"no convergence in {max_iter} iterations")


def _rates(d: LimitedDiscretization, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u, nu, s)`` per interval."""
    dX = np.diff(d.full(U), axis=0) / d.h
    return dX[:, 4], dX[:, 9], dX[:, 10]


def _start(d: LimitedDiscretization, base_U: np.ndarray) -> np.ndarray:
    """Unknowns ``(N, 11)`` from the unconstrained unknowns ``(N, 9)``: ``s = sqrt(max(u_max^2 - u^2, eps))`` and
    ``nu = mu / s^2`` (the barrier's centre)."""
    X = np.vstack([d.base.X0[None, :], base_U])
    u = np.diff(X[:, 4]) / d.h
    s = np.sqrt(np.maximum(d.umax**2 - u * u, 1e-2 * d.umax**2))
    nu = d.mu / (s * s)
    U = np.zeros((d.N, NL))
    U[:, :9] = base_U
    U[:, 9] = np.cumsum(d.h * nu)
    U[:, 10] = np.cumsum(d.h * s)
    return U


def solve_limited(
    problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None, solve: SolveFn
) -> Solution:
    """Solve ``problem`` (with ``max_torque`` set) with ``|u| <= max_torque`` (module docstring), in the units it
    is given (:func:`expert.solve` calls it in canonical units, :mod:`expert.core.scaling`); ``solve`` solves the
    unconstrained problem (step 1, from ``guess``).  Returns an :class:`expert.Solution` whose
    ``info["on_limit"]`` marks the steps on the limit and ``info["limits"]`` reports the continuation.  Never
    raises for a failed solve."""
    if not isinstance(problem, Problem) or problem.max_torque is None:
        raise ValueError("solve_limited needs an expert.Problem with max_torque set")
    t0 = time.perf_counter()
    opts = SolverOptions() if options is None else options
    umax = float(problem.max_torque)
    free = solve(dataclasses.replace(problem, max_torque=None), guess=guess, options=options)
    peak = float(np.max(np.abs(free.u))) if np.all(np.isfinite(free.u)) else math.inf
    N = problem.N

    def done(sol: Solution, on, extra: dict, *, success=None, message=None) -> Solution:
        info = {
            **sol.info,
            "on_limit": [bool(v) for v in on],
            "limits": {
                "max_torque": umax,
                "unconstrained_peak": peak,
                "unconstrained_cost": free.cost,
                "n_on_limit": int(np.sum(on)),
                **extra,
            },
        }
        kw = {} if success is None else {"success": success, "status": 0 if success else 1}
        if message is not None:
            kw["message"] = message
        return dataclasses.replace(sol, problem=problem, info=info, seconds=time.perf_counter() - t0, **kw)

    if not free.success:
        return done(
            free,
            np.zeros(N, bool),
            {"message": "the unconstrained solve failed: " + free.message},
            success=False,
            message="torque limit: the unconstrained solve (the continuation's start) failed: " + free.message,
        )
    if peak <= umax:
        msg = f"limit inactive: the unconstrained optimum's peak |u| = {peak:.6g} N m is within {umax:g} N m"
        return done(free, np.zeros(N, bool), {"message": msg, "polished": True, "steps": 0})

    disc = Discretization.from_problem(dataclasses.replace(problem, max_torque=None))
    X = nodes_from_trajectory(free.x, free.u, free.lam, problem.h)
    its = [0]

    def run_newton(d, U, tol, max_iter=60):  # newton(), counting iterations over the whole continuation
        r = newton(d, U, tol=tol, max_iter=max_iter)
        its[0] += r.iterations
        return r

    # --- 2. the barrier at max_torque at once (mu = DIRECT_MU u_max^2 from the clipped start); only when that
    # solve fails, the continuation in u_max from just above the unconstrained peak, with mu = MU_REL u_max^2
    d = LimitedDiscretization(disc, umax, DIRECT_MU * umax**2)
    out = run_newton(d, _start(d, X[1:]), tol=_loose(opts.tol, DIRECT_MU))
    steps = 1
    if not out.converged:
        MU_REL = 1e-4  # barrier weight mu = MU_REL u_max^2 during the u_max continuation
        level = 1.02 * peak
        d = LimitedDiscretization(disc, level, MU_REL * level**2)
        out = run_newton(d, _start(d, X[1:]), tol=opts.tol)
        steps += 1
        if not out.converged:
            return done(
                free,
                np.zeros(N, bool),
                {"message": "continuation could not start: " + out.message},
                success=False,
                message="torque limit: the continuation could not start: " + out.message,
            )
        ratio = (umax / level) ** (1.0 / 8.0)
        cur, U = level, out.U
        while cur > umax:
            nxt = max(cur * ratio, umax)
            dn = d.with_(umax=nxt, mu=MU_REL * nxt**2)
            Ui = U.copy()  # keep s: shrink it with the limit where the interval is free
            res = run_newton(dn, Ui, tol=opts.tol)
            steps += 1
            if res.converged:
                cur, U, d = nxt, res.U, dn
                continue
            ratio = math.sqrt(ratio)  # halve the step in log(u_max)
            if ratio > 1.0 - 1e-4 or steps > 200:
                msg = (
                    f"torque limit {umax:g} N m: no trajectory found that reaches the target in T = {problem.T:g} s "
                    f"with |u| <= u_max below u_max = {cur:.6g} N m (the continuation from the unconstrained peak "
                    f"{peak:.6g} N m stalled: {res.message}); the limit is probably too small for this task and "
                    f"horizon"
                )
                return _failure(problem, d, U, free, done, msg, steps, its[0])
    else:
        U = out.U
    # --- 3. continuation in mu, each level solved to a tolerance of its size; from POLISH_FROM u_max^2 down, a
    # short polish on the exact system at every level (step 4) ends it once it converges to a valid point
    factor = 0.1
    while True:
        if d.mu <= POLISH_FROM * umax**2:
            pol = run_newton(d.with_(mu=0.0), U, tol=opts.tol, max_iter=POLISH_TRIAL_ITER)
            if pol.converged and _valid(d, pol.U):
                return _result(problem, d.with_(mu=0.0), pol.U, free, done, steps + 1, True, its[0])
        if not (d.mu > MU_MIN * umax**2 and steps <= 400):
            break
        mu = max(d.mu * factor, MU_MIN * umax**2)
        res = run_newton(d.with_(mu=mu), U, tol=_loose(opts.tol, mu / umax**2))
        steps += 1
        if res.converged:
            U, d = res.U, d.with_(mu=mu)
            factor = max(factor * factor, 0.01)  # speed up again after a success
        else:
            factor = math.sqrt(factor)  # a smaller reduction of mu
            if factor > 0.95:
                break
    # --- 4. polish on the exact system (mu = 0)
    pol = run_newton(d.with_(mu=0.0), U, tol=opts.tol)
    polished = False
    if pol.converged and _valid(d, pol.U):
        U, d, polished = pol.U, d.with_(mu=0.0), True
    return _result(problem, d, U, free, done, steps, polished, its[0])


def _valid(d: LimitedDiscretization, U: np.ndarray) -> bool:
    """A minimum's signs: ``nu >= 0`` and ``|u| <= u_max`` on every interval (to 1e-9 relative)."""
    u, nu, s = _rates(d, U)
    return bool(np.all(nu >= -1e-9 * (1.0 + np.max(np.abs(nu)))) and np.all(np.abs(u) <= d.umax * (1.0 + 1e-9)))


def _loose(tol: float, mu_rel: float) -> float:
    """The tolerance of a barrier solve at ``mu = mu_rel u_max^2``: a point on the way needs no more precision
    than the barrier's own displacement of the optimum (about ``mu``); the last levels get ``tol``."""
    return max(tol, LOOSE * mu_rel)


DIRECT_MU = 1e-2
"""Barrier weight (relative to u_max^2) of the first solve at ``max_torque`` (step 2)."""
POLISH_FROM = 1e-4
"""From this barrier weight (relative to u_max^2) down, every level of the mu continuation tries the polish."""
POLISH_TRIAL_ITER = 10
"""Newton iterations of a polish tried on the way (the last polish has the default budget)."""
LOOSE = 0.01
"""Tolerance of a barrier solve per unit of its relative weight (:func:`_loose`; 1 stalls the mu continuation on
some passive-elbow tasks, 0.01 none of those measured)."""
MU_MIN = 1e-12
"""Smallest barrier weight (relative to u_max^2) of the mu continuation; its J error is about T mu."""
MU_OK = 1e-9
"""A result on the barrier (the exact polish failed) counts as solved only with mu <= MU_OK u_max^2."""


def _as_solution(
    problem: Problem,
    d: LimitedDiscretization,
    U: np.ndarray,
    free,
    *,
    success: bool,
    message: str,
    how: str,
    rn: float,
    iterations: int = 0,
) -> Solution:
    X = d.full(U)
    x, u, lam = trajectory_from_nodes(X[:, :9], problem.h)
    if success:  # |u| = u_max to rounding on the limit (u^2 + s^2 = u_max^2 with s -> 0): clip the last ulps
        u = np.clip(u, -d.umax, d.umax)
    return dataclasses.replace(
        free,
        problem=problem,
        t=problem.t,
        x=x,
        u=u,
        cost=float(problem.h * np.sum(u * u)),
        success=success,
        status=0 if success else 1,
        message=message,
        iterations=iterations,
        residual_norm=rn,
        residual_history=(rn,),
        multipliers=X[:, 5:9].copy(),
        lam=lam,
        how=how,
        local_minimum=None,
        info={
            "certificate": {
                "local_minimum": None,
                "message": "not available with a torque limit: the "
                "certificate (expert.core.certificate) covers the unconstrained system (38)-(39)",
            }
        },
    )


def _result(problem, d, U, free, done, steps, polished, iterations):
    u, nu, s = _rates(d, U)
    rn = float(np.max(np.abs(residual(d, U))))
    umax = d.umax
    on = np.abs(u) >= umax * (1.0 - 1e-6)
    ok = bool(np.all(np.abs(u) <= umax * (1.0 + 1e-9)) and np.all(nu >= -1e-9 * (1.0 + np.max(np.abs(nu)))))
    if not polished and d.mu > MU_OK * umax**2:
        ok = False
        why = f"the barrier weight could not be reduced below mu = {d.mu:.3g} (> {MU_OK:g} u_max^2): not the optimum; "
    else:
        why = ""
    what = "exact system (mu = 0)" if polished else f"barrier mu = {d.mu:.3g} (polish on mu = 0 failed)"
    msg = (
        f"torque limit {umax:g} N m: {int(on.sum())}/{problem.N} steps on the limit, J = "
        f"{problem.h * float(np.sum(u * u)):.8g} (unconstrained {free.cost:.8g}); converged on the {what} "
        f"after {steps} continuation solves"
    )
    if not ok:
        msg = (
            "torque limit: "
            + (why or "the stationary point violates |u| <= u_max or has a negative multiplier; ")
            + msg
        )
    sol = _as_solution(
        problem,
        d,
        U,
        free,
        success=ok,
        message=msg,
        how=f"continuation in u_max and mu from the unconstrained optimum ({free.how})",
        rn=rn,
        iterations=iterations,
    )
    return done(
        sol,
        on,
        {
            "message": msg,
            "polished": polished,
            "mu": d.mu,
            "steps": steps,
            "nu": nu.tolist(),
            "max_nu": float(np.max(nu)),
        },
    )


def _failure(problem, d, U, free, done, msg, steps, iterations):
    u, nu, s = _rates(d, U)
    rn = float(np.max(np.abs(residual(d, U))))
    sol = _as_solution(
        problem,
        d,
        U,
        free,
        success=False,
        message=msg,
        how="torque-limit continuation failed",
        rn=rn,
        iterations=iterations,
    )
    return done(
        sol,
        np.abs(u) >= d.umax * (1.0 - 1e-6),
        {"message": msg, "polished": False, "steps": steps, "stalled_at": d.umax},
    )
