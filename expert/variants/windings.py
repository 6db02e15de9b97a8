"""Windings: the optimum of a problem whose fixed target angles count modulo 2 pi.

The environments score a target angle modulo 2 pi (:data:`rr_env.tasks.ANGLE_MODES`): a task with
``angles="modulo"`` (the default of :class:`rr_env.Task` and :class:`~expert.problem.Problem`) is reached by
every *winding* ``k = (k1, k2)``, the literal target ``theta_i(T) = xf_i + 2 pi k_i``.  Its optimum is the lowest
energy over the windings; :func:`search` finds it and returns the Solution of the literal problem it reached
(``Solution.problem`` has ``angles="literal"`` and the turned target, ``Solution.winding`` says by how much).
Only angles fixed at both ends and imposed by the solver have a winding (a free or initial-free angle, and the
passive shoulder's theta1 when the conservation laws imply it, are reached wherever the motion takes them).

## Which windings can win (the physics)

*Passive elbow.*  Link 2 hangs on a free joint, so a slow motion leaves its angular momentum about the elbow
``p2 = (delta + beta cos th2) dth1 + delta dth2`` at zero, and ``p2 = 0`` conserves the first-order invariant
``G = th1 + Gamma(th2)``, ``Gamma' = delta / (delta + beta cos th2)`` (when ``delta > beta``).  A target's
*deficit* ``dG = G(xf) - G(x0)`` has to be built up by second-order effects (the arm is not linearly
controllable at rest, Section 3), which is what makes these motions expensive.  Turning the target by
``(k, -k)`` -- the shoulder k more turns, the passive link keeping its absolute orientation ``th1 + th2`` --
changes the deficit by ``2 pi k (1 - rho)``, ``rho = delta / sqrt(delta^2 - beta^2)`` (-0.572 k rad on the paper's
arm), at the price of the spin.  So the cheap windings lie on that diagonal, near
``k* = dG / (2 pi (rho - 1))``; every other winding asks the passive link for whole absolute turns.  Where the
held-out suites' optima lie against ``k*``, the literal target and the off-diagonal windings:
``results/windings_check.md`` (``benchmarks/windings_check.py``).

*Passive shoulder.*  The elbow's coordinate obeys a one-degree-of-freedom motion in the centrifugal potential
of the conserved momentum (Routh reduction); a start spinning at ``w`` stops most cheaply about ``w T / 2``
ahead, so the cheap windings of theta2 lie around the half-coasting point (:func:`plan`).

## The search

Along each search direction (the diagonal ``(1, -1)`` for the passive elbow with both angles fixed, plus ``(1,
0)`` when ``delta <= beta``; each fixed angle's axis otherwise) the energy of the windings is a profile ``J(t)``
with one minimum, or two (the spin near ``k*`` against the short way near the literal target).  So:

1. a full multistart (``SolverOptions.n_starts``) at the *base* winding -- each angle's winding nearest the
   half-coasting point ``x0 + (x_coast(T) - x0) / 2``, for a start at rest the literal target wrapped, so the
   result is never above the plain cold solve of that target -- at its two neighbours along each direction
   (where the second minimum of a two-minimum profile lies), and at the *predicted*
   winding (``plan``: for the passive elbow the diagonal's ``round(0.8 k*)`` from the base);
2. every winding between them and one beyond each by warm continuation (the neighbour's optimum turned by one
   more turn, :func:`expert.core.initial.warm_start`) plus one cold start; one sweep each way in which a winding
   takes its neighbour's optimum when that one is lower;
3. further out, by continuation, while the energy decreases;
4. a full multistart at the winner when it had none (the continuation found its winding, not necessarily its
   best mode).

A winding whose rigorous lower bound (:func:`lower_bound`) exceeds the best energy found by more than
:data:`BOUND_MARGIN` is not solved: it cannot win.

## The library's starts ("memory of motion")

A cold solve of a task the package's library of solved tasks covers (:mod:`expert.library`: sampler-like tasks
with angles modulo 2 pi, N = 64, the default arm) first solves warm from the ``SolverOptions.library_starts``
nearest solved tasks (the arm's :data:`expert.solution.LIBRARY_STARTS` by default), nearest first, each aiming at
the winding its neighbour reached and allowed :data:`LIBRARY_MAX_ITER` Newton iterations; a start that would
repeat one that has converged is skipped (:func:`expert.library.redundant`).  When one converges, the search only
continues one winding each way from the best, warm (a one-start cold solve of that winding only where the
continuation fails); with at least :data:`VOTE_NEIGHBOURS` neighbours, only toward the sides where a neighbour's
winding or the predicted one lies.  The multistart search above runs only when no library start converges.  What
this does to J and time on the held-out suites: ``results/suite_optimality.md`` and
``results/library_duplicates.md``.

## The work of a search (its limits)

* The walk covers the windings between the base and the predicted winding: :func:`plan` refuses (``ValueError``,
  before any solve) a problem whose predicted winding lies more than :data:`MAX_SPAN` turns from the base.  The
  prediction comes from the conservation of the passive link's invariant ``G`` in slow motions; a start spinning
  fast is no slow motion, and its deficit can put the prediction any number of turns away: without the limit the
  walk would not end (``results/expert_large_n.md``, the winding search on a spinning start).
* It solves at most :data:`MAX_WINDINGS` windings beside the library's starts (each a multistart, a one-start
  cold solve and a few warm continuations at most); a winding the lower bound prunes costs no solve.  A search
  that would need more stops, and its Solution says so (status 1, ``success`` False: the winding returned solves
  its literal target, but is not established as the optimum over the windings).  How many windings the
  searches solve: ``results/windings_check.md`` (the held-out suites) and ``results/expert_large_n.md`` (spinning
  starts).
* A lower bound costs O(1) however many turns its winding is away (:data:`EXACT_TURNS`).

So a cold search costs a bounded number of solves of its literal problems (a few per winding: a multistart or a
one-start cold solve, and warm continuations from its neighbours; plus the library's starts,
``SolverOptions.library_starts``), each linear in N, and ``O(MAX_SPAN)`` bound evaluations of O(1) each.

## Lower bounds (any arm, any horizon; exact for the continuous problem)

* Passive elbow (both angles and velocities fixed at both ends): the shoulder torque is the rate of the
  arm's angular momentum, ``u = dp/dt``, ``p = b11 dth1 + b12 dth2``, and ``int p / b11 dt = Q = dth1 +
  Psi(th2(T)) - Psi(th2(0))`` with ``Psi' = b12 / b11``, a function of the winding.  With ``b11 >= alpha - 2
  beta`` and ``p = p_lin + q`` (``p_lin`` linear between the end momenta): ``J >= (pT - p0)^2 / T +
  12 max(0, (alpha - 2 beta) |Q| - int |p_lin|)^2 / T^3``.
* Passive shoulder (theta2 fixed at both ends): with ``m = det B / b11`` and ``s = int sqrt(m) dth2``, the
  reduced motion is ``s'' = v + d``, ``v = u / sqrt(m)``, ``|d| <= g`` (the centrifugal force), and
  ``J >= m_min int v^2``.  Two bounds on ``int v^2``: the double integrator with a bounded disturbance
  (``min`` over the disturbance's reachable box of the minimum-energy control), and the travel bound
  ``|s(T)| <= c T + sqrt(T^3 / 3) sqrt(int v^2)`` with ``c = sqrt(2 (E0 - V_min))`` (energy argument).
* Otherwise 0 (no pruning).  A free final time or a final-value problem gets no bound either; a free final time
  is planned at the geometric mean of its bounds (where its search starts), and its windings compete on
  ``J + w T``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from expert.library import Converged, Library, redundant
from expert.problem import Problem
from expert.solution import Solution, SolveFn, SolverOptions
from expert.targets import Winding, base_winding, literal, nearest, relevant
from rr_env import dynamics

__all__ = [
    "CONTINUATION_STARTS",
    "LIBRARY_MAX_ITER",
    "VOTE_NEIGHBOURS",
    "BOUND_MARGIN",
    "MAX_SPAN",
    "MAX_WINDINGS",
    "EXACT_TURNS",
    "WindingPlan",
    "relevant",
    "literal",
    "nearest",
    "lower_bound",
    "plan",
    "search",
]

CONTINUATION_STARTS = 1
"""Cold starts (the "line" of :mod:`expert.core.initial`) beside the warm continuation at a winding that gets no full
multistart."""
LIBRARY_MAX_ITER = 30
"""Newton iterations (each of the warm damped Newton and its globalised fallback) allowed a library start: one
that needs more is far from its optimum (what it keeps of the held-out suites' optima, and the time it saves:
``results/suite_optimality.md``)."""
VOTE_NEIGHBOURS = 8
"""When at least this many library neighbours are asked for (the elbow's default 16; the shoulder's 2 are too few
to tell), the search continues from the best winding only toward the sides (``+d`` / ``-d`` along each search
direction) on which a neighbour reached its optimum or the predicted winding (:func:`plan`'s center) lies, and
not at all when all of them are at the best winding: a task whose neighbours agree lies away from the borders
between the windings' regions in task space.  Where the continuations that gave a lower J than every library
start went: ``results/library_duplicates.md`` (``benchmarks/library_duplicates.py``)."""
BOUND_MARGIN = 0.02
"""A winding is skipped when ``lower_bound > (1 + BOUND_MARGIN) * best J``: the bounds hold for the continuous
problem; the discrete J differs from it by O(h^2) (``results/convergence_order.md``), well inside the margin at the
env's N."""
CENTER_SHRINK = 0.8
"""The passive elbow's predicted diagonal winding is ``round(CENTER_SHRINK * k*)``: the spin costs, so the
optimum stops short of cancelling the deficit (a fit on sampler tasks; it only sets where the search starts)."""
MAX_SPAN = 1024
"""The farthest the predicted winding may lie from the base, in turns along the search direction: the search
walks every winding between them, so :func:`plan` refuses a problem whose prediction lies farther
(``ValueError``, before any solve).  A start spinning fast predicts a winding far away (the slow-motion deficit
of a motion that is anything but slow: ``results/expert_large_n.md``); such a task is solved at a literal target
of the user's choice (``angles="literal"``)."""
MAX_WINDINGS = 32
"""The most windings one search solves beside the library's starts (each winding: its warm continuations, one-start
or full multistarts; a winding pruned by its lower bound costs no solve and does not count).  A search that
would solve more stops there: its Solution is that of the best winding found, with status 1 (``success``
False), a message saying so and ``info["windings"]["limit_reached"]``.  How many windings searches solve:
``results/windings_check.md`` and ``results/expert_large_n.md``."""


# ---------------------------------------------------------------------------------------------------------
# Lower bounds
# ---------------------------------------------------------------------------------------------------------
_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


EXACT_TURNS = 16
"""An integral of a bound over at most this many turns is summed piece by piece (16-point Gauss-Legendre on at
most 272 pieces of pi / 8); over more, it is the whole turns times the integral over one turn plus the rest (the
integrands are 2 pi periodic), so a bound costs the same however many turns its winding is away (summed piece by
piece, its time and memory would grow with the turns)."""


def _integral(f: Callable[[np.ndarray], np.ndarray], a: float, b: float) -> float:
    """``int_a^b f`` by 16-point Gauss-Legendre on pieces of at most pi/8 (f smooth and 2 pi periodic here);
    beyond :data:`EXACT_TURNS` turns by the periodicity."""
    if a == b:
        return 0.0
    lo, hi = min(a, b), max(a, b)
    turns = math.floor((hi - lo) / (2.0 * math.pi))
    if turns > EXACT_TURNS:
        rest = lo + turns * 2.0 * math.pi
        v = turns * _integral(f, lo, lo + 2.0 * math.pi) + _integral(f, rest, hi)
        return v if b > a else -v
    n = max(1, int(math.ceil(abs(b - a) / (math.pi / 8))))
    edges = np.linspace(a, b, n + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
    pts = mid[:, None] + half[:, None] * _GL_X[None, :]
    return float(np.sum(half[:, None] * _GL_W[None, :] * f(pts)))


_COS_GRID = np.cos(np.linspace(0.0, math.pi, 4001))
_ANG_GRID = np.linspace(-math.pi, math.pi, 8001)


def _momentum_bound(p: Problem) -> float:
    al, be, de = p.params.alpha, p.params.beta, p.params.delta
    bmin = al - 2.0 * be
    if bmin <= 0.0 or any(v is None for v in p.x0) or any(v is None for v in p.xf):
        return 0.0
    x0, xf, T = p.x0, p.xf, p.T
    p0 = float(dynamics.momentum_c(p.params, x0[1], x0[2], x0[3]))
    pT = float(dynamics.momentum_c(p.params, xf[1], xf[2], xf[3]))
    Q = (xf[0] - x0[0]) + _integral(lambda q: (de + be * np.cos(q)) / (al + 2.0 * be * np.cos(q)), x0[1], xf[1])
    if p0 * pT >= 0.0:
        lin = 0.5 * T * (abs(p0) + abs(pT))
    else:
        lin = 0.5 * T * (p0 * p0 + pT * pT) / (abs(p0) + abs(pT))
    return (pT - p0) ** 2 / T + 12.0 * max(0.0, bmin * abs(Q) - lin) ** 2 / T**3


def _box_min(
    E: tuple[float, float], Ginv: tuple[float, float, float], lo: tuple[float, float], hi: tuple[float, float]
) -> float:
    """``min (E - D)^T Ginv (E - D)`` over the box ``lo <= D <= hi``; ``Ginv = (g00, g01, g11)`` is a positive
    definite symmetric 2 x 2 matrix."""
    if lo[0] <= E[0] <= hi[0] and lo[1] <= E[1] <= hi[1]:
        return 0.0
    g = ((Ginv[0], Ginv[1]), (Ginv[1], Ginv[2]))
    best = math.inf
    for j in (0, 1):  # the minimum lies on an edge: fix D_j at a bound, minimise over the other coordinate
        o = 1 - j
        for dj in (lo[j], hi[j]):
            # f(D_o) = (E - D)^T Ginv (E - D) with D_j = dj: minimiser r_o = -Ginv[o,j] r_j / Ginv[o,o], r = E - D
            rj = E[j] - dj
            ro = -g[o][j] * rj / g[o][o]
            do = min(max(E[o] - ro, lo[o]), hi[o])
            r = [0.0, 0.0]
            r[j], r[o] = rj, E[o] - do
            best = min(best, g[0][0] * r[0] * r[0] + 2.0 * g[0][1] * r[0] * r[1] + g[1][1] * r[1] * r[1])
    return best


@functools.lru_cache(maxsize=64)
def _routh_constants(al: float, be: float, de: float) -> tuple[float, float]:
    """The arm's constants of :func:`_routh_bound` (grid evaluations, so computed once per arm): ``0.999 min m``
    and ``max_q |be sin q / (al + 2 be cos q)^2 / sqrt(m(cos q))|``, the centrifugal bound per unit momentum^2."""
    m = lambda c: (al * de - de * de - be * be * c * c) / (al + 2.0 * be * c)  # noqa: E731
    m_min = 0.999 * float(np.min(m(_COS_GRID)))
    if m_min <= 0.0:
        return m_min, math.nan
    g1 = float(
        np.max(
            np.abs(be * np.sin(_ANG_GRID) / (al + 2.0 * be * np.cos(_ANG_GRID)) ** 2) / np.sqrt(m(np.cos(_ANG_GRID)))
        )
    )
    return m_min, g1


def _routh_bound(p: Problem) -> float:
    al, be, de = p.params.alpha, p.params.beta, p.params.delta
    x0, xf, T = p.x0, p.xf, p.T
    if any(v is None for v in x0) or xf[1] is None:
        return 0.0
    pm = float(dynamics.momentum_c(p.params, x0[1], x0[2], x0[3]))
    m = lambda c: (al * de - de * de - be * be * c * c) / (al + 2.0 * be * c)  # noqa: E731
    m_min, g1 = _routh_constants(float(al), float(be), float(de))
    if m_min <= 0.0:
        return 0.0
    S = _integral(lambda q: np.sqrt(m(np.cos(q))), x0[1], xf[1])
    sd0 = math.sqrt(m(math.cos(x0[1]))) * x0[3]
    V = lambda q: 0.5 * pm * pm / (al + 2.0 * be * np.cos(q))  # noqa: E731
    E0 = 0.5 * sd0 * sd0 + float(V(x0[1]))
    c = math.sqrt(max(0.0, 2.0 * (E0 - 0.5 * pm * pm / (al + 2.0 * be))))
    travel = 3.0 * max(0.0, abs(S) - c * T) ** 2 / T**3
    g = 1.001 * pm * pm * g1
    E1 = S - sd0 * T
    if xf[3] is None:
        di = 3.0 * max(0.0, abs(E1) - 0.5 * g * T * T) ** 2 / T**3
    else:
        E = (E1, math.sqrt(m(math.cos(xf[1]))) * xf[3] - sd0)
        # the inverse of G = [[T^3 / 3, T^2 / 2], [T^2 / 2, T]], whose determinant is T^4 / 12
        Ginv = (12.0 / T**3, -6.0 / T**2, 4.0 / T)
        lim = (0.5 * g * T * T, g * T)
        di = _box_min(E, Ginv, (-lim[0], -lim[1]), lim)
    return m_min * max(travel, di)


def lower_bound(problem: Problem) -> float:
    """A lower bound [J] on the energy of every motion that solves the literal ``problem`` (module docstring),
    0.0 where none applies (free final time, free initial components, free angles)."""
    if problem.T is None or problem.final_value or problem.xf[dynamics.actuated_index(problem.passive)] is None:
        return 0.0
    if problem.passive == "elbow":
        if problem.xf[1] is None:
            return 0.0
        return _momentum_bound(problem)
    return _routh_bound(problem)


# ---------------------------------------------------------------------------------------------------------
# The search
# ---------------------------------------------------------------------------------------------------------
class WindingPlan(NamedTuple):
    """Where the search starts and along which lattice directions it walks."""

    center: Winding
    """The predicted winding (solved first, with the full multistart)."""
    base: Winding
    """Each angle's winding nearest the half-coasting point (for a start at rest the literal target, wrapped):
    also solved with the full multistart, so the optimum is never above the plain cold solve of that target."""
    directions: tuple[Winding, ...]
    why: str


def plan(problem: Problem) -> WindingPlan:
    """The predicted winding and the search directions for a modulo ``problem`` (module docstring)."""
    rel = relevant(problem)
    p = problem.params
    base = base_winding(problem)  # each angle's winding nearest the half-coasting point
    if problem.passive == "elbow" and rel == (0, 1):
        de, be = p.delta, p.beta
        if de > be:
            rho = de / math.sqrt(de * de - be * be)
            xf = literal(problem, base).xf
            dG = (xf[0] - problem.x0[0]) + _integral(lambda q: de / (de + be * np.cos(q)), problem.x0[1], xf[1])
            kstar = dG / (2.0 * math.pi * (rho - 1.0))
            k = int(round(CENTER_SHRINK * kstar))
            center = (base[0] + k, base[1] - k)
            if abs(k) > MAX_SPAN:
                raise ValueError(
                    f"the winding search of {problem.describe()} would span {abs(k)} windings: the predicted winding "
                    f"{center} lies {abs(k)} turns along (1, -1) from the half-coasting winding {base} (passive-link "
                    f"deficit {dG:.4g} rad), more than expert.variants.windings.MAX_SPAN = {MAX_SPAN}; solve a literal "
                    "target instead (Problem(..., angles='literal'), or expert.variants.windings.literal(problem, k) "
                    "for a winding k of your choice)"
                )
            return WindingPlan(
                center, base, ((1, -1),), f"passive-link deficit {dG:.4g} rad at winding {base}: k* = {kstar:.3g}"
            )
        return WindingPlan(base, base, ((1, -1), (1, 0)), "delta <= beta: half-coasting point")
    dirs = tuple((1, 0) if i == 0 else (0, 1) for i in rel)
    return WindingPlan(base, base, dirs, "half-coasting point")


def search(
    problem: Problem,
    solve_literal: SolveFn,
    options: SolverOptions,
    guess: Solution | None = None,
    library: Library | None = None,
) -> Solution:
    """The lowest-energy Solution of the modulo ``problem`` over its windings (module docstring); for a free final
    time the windings compete on ``J + time_weight T`` at their optimal horizons.

    ``solve_literal(problem, guess=, options=)`` solves one literal problem (:func:`expert.solve` passes its
    dispatch over the problem classes, so a winding's literal problem may have a torque limit, free initial
    components or a free final time); ``options`` are its :class:`~expert.solution.SolverOptions`.  With
    ``guess``, the winding nearest the guess's final state is solved warm first (no fallback); if that fails and
    ``options.fallback``, the cold search follows.  With a ``library`` that covers the problem and
    ``options.library_starts_for(passive) > 0``, the cold search first solves warm from that many nearest solved tasks,
    nearest first, skipping a start that would repeat one that has converged (:func:`expert.library.redundant`),
    and, when one converges, only continues one winding each way from the best (:mod:`expert.library`), warm, with
    a one-start cold solve of that winding only where the continuation fails; with at least
    :data:`VOTE_NEIGHBOURS` neighbours, only toward the sides where a neighbour's winding or the predicted one lies.
    """
    t0 = time.perf_counter()
    if guess is not None:
        k = nearest(problem, guess.x[-1])
        warm = options if not options.fallback else dataclasses.replace(options, fallback=False)
        sol = solve_literal(literal(problem, k), guess=guess, options=warm)
        if sol.success or not options.fallback:
            return dataclasses.replace(
                sol, winding=k, seconds=time.perf_counter() - t0, info={**sol.info, "windings": {"warm": list(k)}}
            )
    search = _WindingSearch(problem, solve_literal, options, plan(problem))
    n_library = options.library_starts_for(problem.passive)
    neighbours = library.neighbours(problem, n_library) if library is not None and n_library > 0 else []
    search.from_library(library, neighbours)
    searched = not search.best_of
    sides: list[list[int]] = []  # the continuations' (direction, sign) that the neighbours' windings skip
    if search.best_of:  # one winding each way from the best, toward the neighbours' windings
        votes = [search.plan.center] + [nb.winding for nb in neighbours] if n_library >= VOTE_NEIGHBOURS else None
        sides = search.toward_neighbours(votes)
    else:  # no library start converged: the multistart search
        search.walk()
    return search.result(neighbours, sides, searched, t0)


class _WindingSearch:
    """One cold search over the windings of a modulo problem (:func:`search` runs its steps): the Solutions found
    at each winding, the windings solved, pruned or skipped, and the steps of the module docstring's search as
    methods.

    A winding ``k`` is *admissible* when its literal target is reachable and its lower bound does not exceed the
    best objective found by more than :data:`BOUND_MARGIN`; it is *within the limit* while the search has solved
    fewer than :data:`MAX_WINDINGS` windings (or has solved ``k`` before)."""

    def __init__(self, problem: Problem, solve_literal: SolveFn, options: SolverOptions, pl: WindingPlan):
        self.problem, self.solve_literal, self.options, self.plan = problem, solve_literal, options, pl
        self.w = problem.time_weight  # a free final time: the windings compete on J + w T (0 for a fixed horizon)
        self.best_of: dict[Winding, Solution] = {}  # the lowest-objective converged Solution found at each winding
        self.full: set[Winding] = set()  # windings solved with the full multistart
        self.failed: dict[Winding, Solution] = {}  # a failed attempt, kept when nothing converged there
        self.bounds: dict[Winding, float] = {}
        self.skipped: dict = {"pruned": [], "unreachable": [], "redundant": 0, "beyond_limit": []}
        self.solved: set[Winding] = set()  # the windings the search solved (the library's starts aside)
        self.one = dataclasses.replace(options, n_starts=CONTINUATION_STARTS, max_starts=CONTINUATION_STARTS)
        self.warm = dataclasses.replace(options, fallback=False)

    # -- the record of what was found -----------------------------------------------------------------------
    def objective(self, s: Solution) -> float:
        return s.cost if self.w == 0.0 else s.cost + self.w * s.problem.T

    def best_J(self) -> float:
        return min((self.objective(s) for s in self.best_of.values()), default=math.inf)

    def J(self, k: Winding) -> float:
        return self.objective(self.best_of[k]) if k in self.best_of else math.inf

    def keep(self, k: Winding, sol: Solution) -> bool:
        """Record ``sol`` at ``k``; True when it is the best there so far."""
        if not sol.success:
            self.failed.setdefault(k, sol)
            return False
        if k not in self.best_of or self.objective(sol) < self.J(k) * (1.0 - 1e-12):
            self.best_of[k] = sol
            return True
        return False

    def admissible(self, k: Winding) -> Problem | None:
        """The literal problem of winding ``k``, or None when it is unreachable or pruned by its lower bound."""
        try:
            lp = literal(self.problem, k)
        except ValueError:
            if list(k) not in self.skipped["unreachable"]:
                self.skipped["unreachable"].append(list(k))
            return None
        if k not in self.bounds:
            self.bounds[k] = lower_bound(lp)
        if self.bounds[k] > (1.0 + BOUND_MARGIN) * self.best_J():
            if list(k) not in self.skipped["pruned"]:
                self.skipped["pruned"].append(list(k))
            return None
        return lp

    def within_limit(self, k: Winding) -> bool:
        """True when ``k`` may be solved: solved before, or fewer than MAX_WINDINGS windings solved so far."""
        if k in self.solved or len(self.solved) < MAX_WINDINGS:
            self.solved.add(k)
            return True
        if list(k) not in self.skipped["beyond_limit"]:
            self.skipped["beyond_limit"].append(list(k))
        return False

    # -- the solves ---------------------------------------------------------------------------------------
    def multistart(self, k: Winding) -> bool:
        """The full multistart at winding ``k`` (once); True when ``k`` improved."""
        lp = self.admissible(k)
        if lp is None or k in self.full or not self.within_limit(k):
            return False
        self.full.add(k)
        return self.keep(k, self.solve_literal(lp, options=self.options))

    def continue_from(self, k: Winding, src: Winding, backup_only: bool = False) -> bool:
        """Warm continuation into winding ``k`` from the best Solution at ``src``, plus a one-start cold solve
        when ``k`` has no full multistart yet (with ``backup_only``, only when nothing has converged at ``k``);
        True when ``k`` improved."""
        lp = self.admissible(k)
        if lp is None or src not in self.best_of or not self.within_limit(k):
            return False
        improved = self.keep(k, self.solve_literal(lp, guess=self.best_of[src], options=self.warm))
        if k not in self.full and not (backup_only and k in self.best_of):
            improved |= self.keep(k, self.solve_literal(lp, options=self.one))
        return improved

    # -- the search ---------------------------------------------------------------------------------------
    def from_library(self, library: Library | None, neighbours: list) -> None:
        """Memory of motion: warm solves from the neighbours' optima, less those that would repeat a converged
        start (:func:`expert.library.redundant`)."""
        from_library = dataclasses.replace(self.warm, max_iter=min(self.warm.max_iter, LIBRARY_MAX_ITER))
        converged: list[Converged] = []  # the library starts that converged
        for nb in neighbours:
            v = library.scaled_controls(nb)
            if redundant(nb.winding, v, converged):
                self.skipped["redundant"] += 1
                continue
            lp = self.admissible(nb.winding)
            if lp is not None:
                sol = self.solve_literal(lp, guess=library.guess(nb), options=from_library)
                self.keep(nb.winding, sol)
                if sol.success:
                    converged.append((nb.winding, v, sol.u * sol.problem.T**2))

    def toward_neighbours(self, votes: list[Winding] | None) -> list[list[int]]:
        """One winding each way from the best along each search direction, warm, with a one-start cold solve
        only where the continuation fails; with ``votes`` (:data:`VOTE_NEIGHBOURS`), only toward the sides where
        one of them lies.  Returns the sides skipped, ``[d1, d2, sign]``."""
        kb = min(self.best_of, key=self.J)
        sides = []
        for d in self.plan.directions:
            for sgn in (1, -1):
                if votes is not None and not any(
                    sgn * ((k[0] - kb[0]) * d[0] + (k[1] - kb[1]) * d[1]) > 0 for k in votes
                ):
                    sides.append([*d, sgn])  # no neighbour, nor the predicted winding, on that side
                    continue
                self.continue_from((kb[0] + sgn * d[0], kb[1] + sgn * d[1]), kb, backup_only=True)
        return sides

    def walk(self) -> None:
        """Steps 1-3 of the module docstring's search (:meth:`result` does step 4)."""
        pl, best_of, J = self.plan, self.best_of, self.J
        self.multistart(pl.center)
        self.multistart(pl.base)
        for d in pl.directions:
            self.multistart((pl.base[0] + d[0], pl.base[1] + d[1]))
            self.multistart((pl.base[0] - d[0], pl.base[1] - d[1]))
        for d in pl.directions:
            line = lambda t, d=d: (pl.base[0] + t * d[0], pl.base[1] + t * d[1])  # noqa: E731
            tc = _steps(pl.base, pl.center, d)
            lo, hi = min(0, tc) - 1, max(0, tc) + 1
            # 1. out from the solved windings to cover [lo, hi]
            for t in range(1, hi + 1):
                if line(t) not in best_of:
                    self.continue_from(line(t), line(t - 1))
            for t in range(-1, lo - 1, -1):
                if line(t) not in best_of:
                    self.continue_from(line(t), line(t + 1))
            # 2. one sweep each way: a winding takes its neighbour's optimum when that one is better
            for ts, step in ((range(lo + 1, hi + 1), -1), (range(hi - 1, lo - 1, -1), 1)):
                for t in ts:
                    if J(line(t + step)) < J(line(t)):
                        self.continue_from(line(t), line(t + step))
            # 3. further out while the energy decreases
            for sgn, edge in ((1, hi), (-1, lo)):
                t = edge
                while line(t) in best_of:
                    nxt = line(t + sgn)
                    self.continue_from(nxt, line(t))
                    if J(nxt) >= J(line(t)):
                        break
                    t += sgn

    def result(self, neighbours: list, sides: list[list[int]], searched: bool, t0: float) -> Solution:
        """Step 4 (the winner's own full multistart after a multistart search) and the Solution of the best
        winding, with the search's summary in ``info["windings"]``."""
        pl, best_of, failed, skipped, J = self.plan, self.best_of, self.failed, self.skipped, self.J
        if best_of:
            k = min(best_of, key=J)
            if searched and k not in self.full:
                self.multistart(
                    k
                )  # the winner's own full multistart (the continuation found its winding, maybe not its mode)
            k = min(best_of, key=J)
            best = best_of[k]
        elif failed:
            k = min(failed, key=lambda t: failed[t].residual_norm)
            best = failed[k]
        else:
            raise ValueError(f"no winding of the target is reachable: {self.problem.describe()}")
        tried = sorted(set(best_of) | set(failed))
        limited = bool(skipped["beyond_limit"])
        summary = {
            "center": list(pl.center),
            "base": list(pl.base),
            "why": pl.why,
            "directions": [list(d) for d in pl.directions],
            "library_starts": [[*nb.winding, nb.distance] for nb in neighbours],
            "sides_skipped": sides,
            "tried": {f"{t[0]},{t[1]}": (J(t) if t in best_of else None) for t in tried},
            "full_multistart": sorted(list(t) for t in self.full),
            "bounds": {f"{t[0]},{t[1]}": b for t, b in self.bounds.items()},
            **skipped,
            "best": list(k),
            "limit_reached": limited,
        }
        src = (
            f"{len(neighbours)} library neighbours"
            + (f" ({skipped['redundant']} redundant skipped)" if skipped["redundant"] else "")
            if neighbours
            else f"({pl.center[0]}, {pl.center[1]})"
        )
        note = (
            f"windings: best ({k[0]}, {k[1]}) of {len(tried)} solved from {src}"
            + (f", {len(skipped['pruned'])} pruned by the lower bound" if skipped["pruned"] else "")
            + (
                f", stopped at the limit of {MAX_WINDINGS} windings with {len(skipped['beyond_limit'])} left"
                if limited
                else ""
            )
            + "; "
        )
        out = dict(
            winding=k, how=note + best.how, seconds=time.perf_counter() - t0, info={**best.info, "windings": summary}
        )
        if limited and best.success:  # the winding's solve converged, the search over the windings did not finish
            out.update(
                success=False,
                status=1,
                message=(
                    f"the winding search stopped at its limit of {MAX_WINDINGS} solved windings "
                    f"(expert.variants.windings.MAX_WINDINGS) with windings left to solve: the returned trajectory, of "
                    f"winding ({k[0]}, {k[1]}), solves its literal target but is not established as the optimum over the "
                    f"windings ({best.message})"
                ),
            )
        return dataclasses.replace(best, **out)


def _steps(a: Winding, b: Winding, d: Winding) -> int:
    """How many steps ``d`` lead from ``a`` to ``b`` (0 when ``b`` is not on that line)."""
    i = 0 if d[0] else 1
    t = (b[i] - a[i]) // d[i]
    return t if (a[0] + t * d[0], a[1] + t * d[1]) == b else 0
