"""Free final time: minimise ``J(T) + w T`` over ``T`` in ``[T_min, T_max]`` by a 1-D search over inner solves.

    from expert import paper_problem, solve
    from expert.variants.free_time import solve_free_time
    r = solve_free_time(paper_problem(1), T_bounds=(0.5, 5.0), time_weight=1e4, solve=solve)
    r.T, r.cost, r.objective, r.solution       # T* ~ 1.79 s, J(T*), J + w T*, the Solution at T*

(:func:`expert.solve` of a ``Problem(T=None, T_bounds=..., time_weight=...)`` runs the same search through
:func:`solve_free_time_problem` and returns the Solution at ``T*`` with this summary in ``info["free_time"]``.)

## Method

``J(T)`` is the optimal energy of the fixed-``T`` problem (the paper's method, the ``solve`` passed in --
:func:`expert.solve` --, on the same N subintervals, ``h = T / N``).  The search:

1. **Scan**: ``n_scan`` horizons geometrically spaced over ``[T_min, T_max]`` (both ends included).  A cold
   solve (the default multistart) at the scan point nearest to ``problem.T``, then warm solves
   (``solve(..., guess=)``, which rescales the neighbour's solution in normalised time) outward along the
   grid.  Unless the task is rest to rest (below), cold solves at ``n_cold_scan`` more scan points, evenly
   spread, the two ends by default (``FreeTimeOptions.cold_scan``): warm chains follow one branch of local
   optima, and a chain from ``problem.T`` can end on a higher one than a cold solve finds (the paper's problem
   4 has such chains: ``tests/expert/test_free_time.py``).  Then one warm sweep each way along the grid, every
   point warm-started from its neighbour's best (skipped where that solve was already made).
   The two ends found the same optimum as a cold solve at every scan point on the 64 sampled passive-shoulder
   tasks, the 12 passive-elbow tasks with a moving start and the paper's problem 4 that were compared
   (``results/free_time_scan.md``), with 4 cold solves instead of 10.
2. **The 1-D search** on ``dF/dT = dJ/dT + w``, which every solved horizon gives exactly
   (:func:`horizon_derivative`: the envelope theorem): the sign at the scan's minimiser says on which side the
   minimum lies, and a safeguarded secant (regula falsi, Illinois) converges on the root of ``dF/dT`` in that
   scan interval in a few warm solves, every one warm-started from the nearest horizon already solved (the
   bounded Brent search on ``F`` over the minimiser's two scan intervals, which it replaced, took 15-25, and is
   kept where the signs do not bracket a root).
3. **Cold check**: a cold solve at ``T*``.  Warm chains can drift onto a worse local optimum; if the
   cold solve is lower, the search restarts from it (a new round: scan and 1-D search warm-started from the
   cold solution, at most ``max_rounds``).  The returned local-optimum choice is therefore never worse than a
   cold solve at ``T*``.
4. **Stationarity**: ``dJ/dT`` at ``T*`` (:func:`horizon_derivative`); at an interior optimum ``dJ/dT = -w``.

A **rest-to-rest** task (:func:`rest_to_rest`; with ``cold_scan`` None, the default) needs no scan and no 1-D search:
by the law below, the branch of every solution has its optimal horizon in closed form (:func:`law_horizon`),
where one warm solve retimes it, and ``dJ/dT = -3 J / T``.  So the search is the cold solve, the retimed warm
solve at the branch's ``T*``, and the cold check there (step 3: a lower branch restarts from it, its own ``T*``
again by the law); it reaches the optimum the scan and the 1-D search converge to (to ``xtol``) with two cold and one or
two warm solves instead of two cold and about fifty warm ones.

A bound is **active** when the minimum of ``F`` over the evaluated horizons is at ``T_min`` or ``T_max`` and
``F`` decreases towards it; the result says so (``bound_active``, ``message``).  With ``w = 0`` this is always
the upper bound for rest-to-rest tasks: retiming a discrete trajectory from ``T`` to ``T / s`` (angles
kept, velocities times ``s``, torques times ``s^2``) satisfies the midpoint dynamics exactly, so
``J(T) = J(T0) (T0 / T)^3`` for tasks with zero initial and final fixed velocities (the paper's problems
1-3), and ``T* = (3 J(T0) T0^3 / w)^(1/4)`` (clipped to the bounds).  The tests use this as an exact oracle.

Why not the paper's method with ``T`` as an unknown (time scaled to [0, 1], ``T`` appended to the Newton
system with the transversality condition ``dI_h/dT + w = 0``)?  It would add a dense row and column to the
block-tridiagonal Jacobian of :mod:`expert.core.discretization` (a bordered banded solve in every Newton step and
in the globalised Newton's curvature test, filter and restoration), in modules being rewritten; and it
inherits the inner solver's choice of local optimum at whatever ``T`` Newton walks through.  The outer
search costs about twenty warm inner solves plus two cold solves (``n_cold_scan + 2`` with the cold scan), and the cold
solves dominate either way (``results/free_time_curve.md``, ``benchmarks/free_time_curve.py``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from expert.core import formulation as fm
from expert.core.nodes import nodes_from_trajectory
from expert.problem import Problem
from expert.solution import Solution, SolveFn, SolverOptions

__all__ = [
    "FreeTimeOptions",
    "FreeTimeSolution",
    "solve_free_time",
    "solve_free_time_problem",
    "rest_to_rest",
    "law_horizon",
    "fixed_horizon",
    "horizon_derivative",
]


@dataclass(frozen=True)
class FreeTimeOptions:
    """Options of :func:`solve_free_time` (defaults in brackets).

    | field | meaning |
    |-------|---------|
    | ``n_scan`` [9] | horizons of the initial scan (geometric over the bounds, ends included; >= 3) |
    | ``xtol`` [1e-6] | absolute tolerance on T of the 1-D search (step 2) [s] |
    | ``max_evals`` [60] | evaluations of the 1-D search per round |
    | ``max_rounds`` [3] | restarts after a cold check that found a lower J |
    | ``cold_check`` [True] | cold solve at the optimum (step 3 of the module docstring) |
    | ``cold_scan`` [None] | also cold solves at ``n_cold_scan`` scan points, so that the search starts from the
    lowest branch the multistart finds on the scan, not only near ``problem.T``.  ``None``:
    yes unless the task is rest to rest (:func:`rest_to_rest`; there retiming maps every branch onto itself, so
    the cold solves add nothing, and the law replaces the scan and the 1-D search: below); False: the scan and
    the 1-D search without the cold scan, also for a rest-to-rest task |
    | ``n_cold_scan`` [2] | horizons of the cold scan (besides the start): evenly spread over the scan, both ends
    first (``n_scan``: every scan point) |
    | ``inner`` [SolverOptions()] | options of the inner :func:`expert.solve` calls |
    """

    n_scan: int = 9
    xtol: float = 1e-6
    max_evals: int = 60
    max_rounds: int = 3
    cold_check: bool = True
    cold_scan: bool | None = None
    n_cold_scan: int = 2
    inner: SolverOptions = dataclasses.field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        for name, lo in (("n_scan", 3), ("max_evals", 1), ("max_rounds", 1), ("n_cold_scan", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"FreeTimeOptions.{name} must be an integer >= {lo}, got {v!r}")
        if self.n_cold_scan > self.n_scan:
            raise ValueError(
                f"FreeTimeOptions.n_cold_scan must be at most n_scan = {self.n_scan}, got {self.n_cold_scan!r}"
            )
        v = self.xtol
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
            raise ValueError(f"FreeTimeOptions.xtol must be a positive number, got {v!r}")
        if not isinstance(self.cold_check, bool):
            raise ValueError(f"FreeTimeOptions.cold_check must be a bool, got {self.cold_check!r}")
        if self.cold_scan is not None and not isinstance(self.cold_scan, bool):
            raise ValueError(f"FreeTimeOptions.cold_scan must be a bool or None, got {self.cold_scan!r}")
        if not isinstance(self.inner, SolverOptions):
            raise ValueError(f"FreeTimeOptions.inner must be an expert.SolverOptions, got {type(self.inner).__name__}")


@dataclass(frozen=True, eq=False)
class FreeTimeSolution:
    """Result of :func:`solve_free_time`.

    | field | meaning | unit |
    |-------|---------|------|
    | ``T`` | optimal horizon | s |
    | ``solution`` | the :class:`~expert.Solution` of the fixed-T problem at ``T`` | - |
    | ``cost`` | ``J(T*)`` | J |
    | ``objective`` | ``J(T*) + w T*`` | J |
    | ``time_weight``, ``T_bounds`` | ``w`` and ``(T_min, T_max)`` as given | J/s, s |
    | ``success``, ``status``, ``message`` | outcome: status 0 = solved (interior or at a bound), 1 = the inner solve at the best horizon failed | - |
    | ``bound_active`` | ``"lower"``, ``"upper"`` or ``None`` (interior optimum) | - |
    | ``dJdT`` | ``dJ/dT`` at ``T*`` (:func:`horizon_derivative`); ``-w`` at an interior optimum | J/s |
    | ``curve`` | every evaluated ``(T, J)``, sorted by T (the lowest J found at each T) | s, J |
    | ``n_solves``, ``n_cold`` | inner solves in all, and how many of them were cold (multistart) | - |
    | ``rounds`` | search rounds (> 1 when a cold check found a lower branch) | - |
    | ``seconds`` | wall time | s |
    """

    T: float
    solution: Solution
    cost: float
    objective: float
    time_weight: float
    T_bounds: tuple[float, float]
    success: bool
    status: int
    message: str
    bound_active: str | None
    dJdT: float
    curve: tuple[tuple[float, float], ...]
    n_solves: int
    n_cold: int
    rounds: int
    seconds: float

    def summary(self) -> dict:
        """JSON-able dict without the Solution (for ``Solution.info``)."""
        fin = lambda v: None if isinstance(v, float) and not math.isfinite(v) else v  # noqa: E731
        d = {f.name: fin(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "solution"}
        d["T_bounds"] = list(self.T_bounds)
        d["curve"] = [list(c) for c in self.curve]
        return d


def rest_to_rest(problem: Problem) -> bool:
    """True when every fixed velocity (initial, and final where fixed) is zero: then ``J(T) T^3`` is constant
    on the discrete problem (module docstring)."""
    return problem.x0[2] == 0.0 and problem.x0[3] == 0.0 and all(v in (None, 0.0) for v in problem.xf[2:])


def _check(problem, T_bounds, time_weight, options) -> tuple[float, float, float, FreeTimeOptions]:
    if not isinstance(problem, Problem):
        raise ValueError(f"problem must be an expert.Problem, got {type(problem).__name__}")
    try:
        lo, hi = (float(v) for v in T_bounds)
    except (TypeError, ValueError):
        raise ValueError(f"T_bounds must be a pair (T_min, T_max) of numbers, got {T_bounds!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"T_bounds must satisfy 0 < T_min < T_max (finite), got {T_bounds!r}")
    if isinstance(time_weight, bool) or not isinstance(time_weight, (int, float)):
        raise ValueError(f"time_weight must be a number >= 0, got {time_weight!r}")
    w = float(time_weight)
    if not (math.isfinite(w) and w >= 0.0):
        raise ValueError(f"time_weight must be a finite number >= 0, got {time_weight!r}")
    opts = FreeTimeOptions() if options is None else options
    if not isinstance(opts, FreeTimeOptions):
        raise ValueError(
            f"options must be an expert.variants.free_time.FreeTimeOptions or None, got {type(opts).__name__}"
        )
    return lo, hi, w, opts


def fixed_horizon(problem: Problem, T: float) -> Problem:
    """``problem`` with the fixed horizon ``T`` (and, once ``Problem`` has them, no free-time fields)."""
    names = {f.name for f in dataclasses.fields(problem)}
    extra = {"T_bounds": None, "time_weight": 0.0} if "T_bounds" in names else {}
    return dataclasses.replace(problem, T=float(T), **extra)


def horizon_derivative(sol: Solution) -> float:
    """``dJ/dT`` of the fixed-horizon optimum ``sol`` along its branch, exactly, from the solution alone.

    ``J(T)`` is the stationary value of ``I_h = sum_k h G(z_k)`` (eq. 38; ``z_k`` the midpoint values and slopes
    ``(X_k+1 - X_k) / h`` of the nodes, ``h = T / N``).  With the node values fixed, ``I_h`` depends on ``h``
    through the weights and the slopes, and at a stationary point its total derivative is that partial one (the
    envelope theorem; the boundary values do not depend on T)::

        dJ/dT = (1 / N) sum_k [ G(z_k) - X'_k . dG/dX'(z_k) ]

    minus the discrete Hamiltonian (``H = X' . G_X' - G``), averaged over the intervals.  It agrees with central
    differences of warm re-solves to about 1e-9 relative and costs one evaluation of G and its gradient.
    """
    p = sol.problem
    cf = fm.coefficients(p.params, p.passive)
    X = nodes_from_trajectory(sol.x, sol.u, sol.lam, p.h)
    n = X.shape[1]
    z = np.hstack([0.5 * (X[:-1] + X[1:]), np.diff(X, axis=0) / p.h])
    G = fm.integrand(cf, z)
    g = fm.gradient(cf, z)
    return float(np.sum(G - np.sum(z[:, n:] * g[:, n:], axis=1))) / p.N


class _Search:
    """Evaluations of J(T) with a cache of the best solution per horizon (warm starts from the nearest)."""

    def __init__(self, problem: Problem, w: float, opts: FreeTimeOptions, solve: SolveFn):
        self.problem, self.w, self.opts, self.solve = problem, w, opts, solve
        self.warm_options = dataclasses.replace(opts.inner, fallback=False)  # a failed warm start stays failed
        self.best: dict[float, Solution] = {}
        self.n_solves = 0
        self.n_cold = 0
        self._dF: dict[float, tuple[Solution, float]] = {}
        self._tried: dict[float, list[tuple[float, float]]] = {}

    def _record(self, T: float, sol: Solution, cold: bool) -> Solution:
        """Count the solve, keep the lowest converged J per horizon, return ``sol`` itself."""
        self.n_solves += 1
        if cold:
            self.n_cold += 1
        old = self.best.get(T)
        if old is None or (sol.success and (not old.success or sol.cost < old.cost)):
            self.best[T] = sol
        return sol

    def cold(self, T: float) -> Solution:
        return self._record(T, self.solve(fixed_horizon(self.problem, T), options=self.opts.inner), True)

    def warm(self, T: float, guess: Solution | None = None) -> Solution:
        if guess is None:
            solved = [t for t, s in self.best.items() if s.success] or list(self.best)
            guess = self.best[min(solved, key=lambda t: abs(math.log(t / T)))]
        self._tried.setdefault(T, []).append((guess.problem.T, guess.cost))
        sol = self.solve(fixed_horizon(self.problem, T), guess=guess, options=self.warm_options)
        return self._record(T, sol, False)

    def tried(self, T: float, guess: Solution) -> bool:
        """Whether ``T`` was already solved warm from a solution at ``guess``'s horizon with its J (to 1e-9
        relative): the same branch there, so the same solve again (a cold solve at a scan end that found the
        warm chain's optimum adds nothing to the sweep)."""
        return any(
            Tg == guess.problem.T and abs(Jg - guess.cost) <= 1e-9 * abs(guess.cost)
            for Tg, Jg in self._tried.get(T, [])
        )

    def F(self, T: float) -> float:
        s = self.best.get(T)
        return s.cost + self.w * T if s is not None and s.success else math.inf

    def dF(self, T: float) -> float:
        """``dF/dT = dJ/dT + w`` of the kept solution at ``T`` (:func:`horizon_derivative`; NaN if it failed)."""
        s = self.best.get(T)
        if s is None or not s.success:
            return math.nan
        kept = self._dF.get(T)
        if kept is None or kept[0] is not s:  # computed for the solution kept at T now, not a replaced one
            kept = self._dF[T] = (s, horizon_derivative(s) + self.w)
        return kept[1]

    def evaluate(self, T: float) -> float:
        if T not in self.best:
            self.warm(T)
        return self.F(T)


def solve_free_time(
    problem: Problem,
    T_bounds: tuple[float, float],
    time_weight: float = 0.0,
    options: FreeTimeOptions | None = None,
    *,
    solve: SolveFn,
) -> FreeTimeSolution:
    """Minimise ``J(T) + time_weight * T`` over ``T`` in ``T_bounds`` (module docstring); ``solve`` solves the
    fixed-horizon problems (:func:`expert.solve`).

    ``problem.T`` only picks the horizon of the first (cold) solve: the scan point nearest to it (the geometric
    mean of the bounds when ``problem.T`` is None); everything else (task, N, arm) is kept.  Never raises for a
    failed inner solve (see ``success``); invalid arguments raise ``ValueError``.
    """
    t0 = time.perf_counter()
    lo, hi, w, opts = _check(problem, T_bounds, time_weight, options)
    S = _Search(problem, w, opts, solve)
    grid = [float(v) for v in np.geomspace(lo, hi, opts.n_scan)]
    grid[0], grid[-1] = lo, hi
    T_start = math.sqrt(lo * hi) if getattr(problem, "T", None) is None else float(problem.T)
    i0 = int(np.argmin([abs(math.log(g / T_start)) for g in grid]))

    cold_scan = (not rest_to_rest(problem)) if opts.cold_scan is None else opts.cold_scan
    law = opts.cold_scan is None and rest_to_rest(problem)
    seed = S.cold(grid[i0])
    rounds, note, i0 = (_by_law if law else _by_search)(S, seed, grid, i0, lo, hi, cold_scan)

    cands = [t for t in S.best if math.isfinite(S.F(t))]
    if not cands:
        sol = S.best[grid[i0]]
        return FreeTimeSolution(
            grid[i0],
            sol,
            sol.cost,
            math.inf,
            w,
            (lo, hi),
            False,
            1,
            "no inner solve converged: " + sol.message,
            None,
            math.nan,
            _curve(S),
            S.n_solves,
            S.n_cold,
            rounds,
            time.perf_counter() - t0,
        )
    Tstar = min(cands, key=S.F)
    sol = S.best[Tstar]
    # 4. dJ/dT at T* along its branch (the envelope theorem); by the law for rest to rest
    dJdT = -3.0 * sol.cost / Tstar if law else S.dF(Tstar) - w
    dF = dJdT + w
    bound = None
    tol_T = 2.0 * opts.xtol
    if Tstar >= hi - tol_T and not dF > 0.0:
        bound = "upper"
    elif Tstar <= lo + tol_T and not dF < 0.0:
        bound = "lower"
    if bound == "upper":
        why = ""
        if w == 0.0:
            law = ": J T^3 is constant for this rest-to-rest task" if rest_to_rest(problem) else ""
            why = f" (with w = 0 the energy alone decreases with T{law})"
        head = f"upper bound active: T* = T_max = {hi:g} s, J + w T still decreases there (dJ/dT + w = {dF:.3g}){why}"
    elif bound == "lower":
        head = f"lower bound active: T* = T_min = {lo:g} s, J + w T still increases there (dJ/dT + w = {dF:.3g})"
    else:
        head = f"interior optimum T* = {Tstar:.6g} s (dJ/dT + w = {dF:.3g})"
    msg = f"{head}; J = {sol.cost:.6g}, J + w T = {S.F(Tstar):.6g}; {S.n_solves} inner solves ({S.n_cold} cold){note}"
    return FreeTimeSolution(
        Tstar,
        sol,
        sol.cost,
        S.F(Tstar),
        w,
        (lo, hi),
        bool(sol.success),
        0 if sol.success else 1,
        msg,
        bound,
        dJdT,
        _curve(S),
        S.n_solves,
        S.n_cold,
        rounds,
        time.perf_counter() - t0,
    )


def _by_search(
    S: _Search, seed: Solution, grid: list[float], i0: int, lo: float, hi: float, cold_scan: bool
) -> tuple[int, str, int]:
    """Steps 1-3 of the module docstring (scan, 1-D search, cold check) from the cold ``seed`` at ``grid[i0]``: the
    rounds, the note for the message, and the scan index of the last seed."""
    opts = S.opts
    rounds = 0
    note = ""
    while True:
        rounds += 1
        # 1. scan: warm chains outward from the seed (they follow the seed's branch); with cold_scan, cold
        # solves at n_cold_scan scan points; then one sweep each way that warm-starts every scan point from
        # its neighbour's best solution (a lower branch found anywhere spreads to the horizons next to it)
        start = seed if seed.problem.T == grid[i0] else S.warm(grid[i0], seed)
        for rng in (range(i0 + 1, len(grid)), range(i0 - 1, -1, -1)):
            prev = start
            for i in rng:
                prev = S.warm(grid[i], prev if prev.success else None)
        if cold_scan and rounds == 1:
            for i in sorted({round(v) for v in np.linspace(0, len(grid) - 1, opts.n_cold_scan)} - {i0}):
                S.cold(grid[i])
        for order in (range(1, len(grid)), range(len(grid) - 2, -1, -1)):
            for i in order:
                nb = S.best[grid[i - 1] if order.step == 1 else grid[i + 1]]
                if nb.success and not S.tried(grid[i], nb):
                    S.warm(grid[i], nb)
        Fs = [S.F(g) for g in grid]
        if not any(math.isfinite(f) for f in Fs):
            break
        j = int(np.argmin(Fs))
        # 2. the 1-D search next to the scan's minimiser
        _refine(S, grid, j)
        cands = [t for t in S.best if math.isfinite(S.F(t))]
        Tstar = min(cands, key=S.F)
        # 3. cold check at T*
        if not opts.cold_check:
            break
        restart, said = _cold_check(S, Tstar, S.best[Tstar], rounds, "warm chain's")
        note += said
        if restart is not None:
            seed = restart
            i0 = int(np.argmin([abs(math.log(g / Tstar)) for g in grid]))
            continue
        break

    return rounds, note, i0


def _refine(S: _Search, grid: list[float], j: int) -> None:
    """Step 2 of the module docstring: the root of ``dF/dT`` next to the scan's minimiser ``grid[j]``.

    ``dF/dT`` is exact at every solved horizon (:func:`horizon_derivative`), so the side of ``grid[j]`` the
    minimum lies on is known, and where ``dF/dT`` changes sign between ``grid[j]`` and that neighbour, a
    safeguarded secant (regula falsi with the Illinois rule, a bisection whenever a step would leave the
    bracket or a solve fails; stopped when a step is below ``xtol``) converges on it in a few warm solves.  At a bound with ``dF/dT``
    pointing out of the interval there is nothing to search.  Where the signs do not bracket (a warm solve
    changed branch between the two horizons), the bounded Brent search on ``F`` in ``[grid[j-1], grid[j+1]]``
    as before."""
    opts = S.opts
    Tj, dj = grid[j], S.dF(grid[j])
    if dj == 0.0:
        return
    k = j + 1 if dj < 0.0 else j - 1
    if not 0 <= k < len(grid):
        return  # the bound's side: dF/dT points out of [T_min, T_max]
    dk = S.dF(grid[k])
    if not (math.isfinite(dj) and math.isfinite(dk) and (dj < 0.0) != (dk < 0.0)):
        a, b = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
        minimize_scalar(
            S.evaluate, bounds=(a, b), method="bounded", options={"xatol": opts.xtol, "maxiter": opts.max_evals}
        )
        return
    (a, fa), (b, fb) = sorted([(Tj, dj), (grid[k], dk)])
    side, prev = 0, math.nan
    for _ in range(opts.max_evals):
        if b - a <= opts.xtol:
            break
        T = a - fa * (b - a) / (fb - fa)
        if not a < T < b:
            T = 0.5 * (a + b)
        S.evaluate(T)
        fT = S.dF(T)
        if not math.isfinite(fT) and T != 0.5 * (a + b):
            T = 0.5 * (a + b)
            S.evaluate(T)
            fT = S.dF(T)
        if not math.isfinite(fT):
            break
        if fT == 0.0:
            break
        if (fT < 0.0) == (fa < 0.0):
            a, fa = T, fT
            if side == -1:
                fb *= 0.5  # Illinois: the end that stayed twice
            side = -1
        else:
            b, fb = T, fT
            if side == 1:
                fa *= 0.5
            side = 1
        if abs(T - prev) <= opts.xtol or abs(fT) <= 1e-12 * (abs(S.w) + abs(fT - S.w)):
            break
        prev = T


def _cold_check(S: _Search, Tstar: float, kept: Solution, rounds: int, what: str) -> tuple[Solution | None, str]:
    """Step 3 of the module docstring: a cold solve at ``Tstar`` against the ``kept`` solution there (``what`` it
    is, for the message).  Returns the cold solution when it is lower and rounds are left (the search restarts
    from it; else None) and the note for the message."""
    cold = S.cold(Tstar)
    if not cold.success:
        return None, "; the cold solve at T* did not converge (no check)"
    if kept.success and cold.cost > kept.cost * (1.0 + 1e-9):
        return None, f"; cold check at T*: the multistart found J = {cold.cost:.6g}, above the kept {kept.cost:.6g}"
    if kept.success and cold.cost >= kept.cost * (1.0 - 1e-9):
        return None, "; cold check at T* agrees"
    if rounds < S.opts.max_rounds:
        return cold, (
            f"; round {rounds}: the cold solve at T = {Tstar:.6g} found J = {cold.cost:.6g} below the {what} "
            f"{kept.cost:.6g}, search restarted from it"
        )
    return None, f"; the last cold check was still lower (J = {cold.cost:.6g}); rounds exhausted"


def law_horizon(sol: Solution, T_bounds: tuple[float, float], w: float) -> float:
    """The optimal horizon of the branch of ``sol`` (a solution of a rest-to-rest task, :func:`rest_to_rest`):
    the minimiser of ``J T^3 / T'^3 + w T'`` over ``T'`` in ``T_bounds``, ``(3 J T^3 / w)^(1/4)`` clipped to them
    (the upper bound for ``w = 0``)."""
    lo, hi = T_bounds
    if w == 0.0:
        return hi
    return min(max((3.0 * sol.cost * sol.problem.T**3 / w) ** 0.25, lo), hi)


def _by_law(
    S: _Search, seed: Solution, grid: list[float], i0: int, lo: float, hi: float, cold_scan: bool
) -> tuple[int, str, int]:
    """The search of a rest-to-rest task (module docstring): retiming maps every discrete trajectory of one
    horizon onto one of another with ``J T^3`` unchanged, so the branch of the cold ``seed`` has its optimum at
    :func:`law_horizon` exactly, where a warm solve retimes it (what the scan and the 1-D search converge to, to
    ``xtol``); then the cold check of step 3 at that horizon, a lower branch restarting the search from it."""
    opts, branch, rounds, note = S.opts, seed, 0, ""
    while branch.success:
        rounds += 1
        Tstar = law_horizon(branch, (lo, hi), S.w)
        if Tstar != branch.problem.T:
            S.warm(Tstar, branch)
        if not opts.cold_check:
            break
        restart, said = _cold_check(S, Tstar, S.best[Tstar], rounds, "retimed branch's")
        note += said
        if restart is not None:
            branch = restart
            continue
        break
    return max(rounds, 1), note + "; rest to rest: T* of each branch by the law J T^3 = const", i0


def _curve(S: _Search) -> tuple[tuple[float, float], ...]:
    return tuple((t, S.best[t].cost) for t in sorted(S.best) if S.best[t].success)


def solve_free_time_problem(
    problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None, solve: SolveFn
) -> Solution:
    """A ``Problem`` with a free final time (``T=None``, ``T_bounds``, ``time_weight``): :func:`solve_free_time`
    over its bounds and weight with ``options`` for the inner solves, and the Solution at ``T*`` with the
    search's summary (:meth:`FreeTimeSolution.summary`) in ``info["free_time"]``.  ``guess`` is not used (the
    search starts cold at the scan point nearest the geometric mean of the bounds)."""
    fo = FreeTimeOptions() if options is None else FreeTimeOptions(inner=options)
    r = solve_free_time(problem, problem.T_bounds, problem.time_weight, fo, solve=solve)
    return dataclasses.replace(r.solution, info={**r.solution.info, "free_time": r.summary()})
