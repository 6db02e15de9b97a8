"""Tolerance: the least energy of any motion that ends within the target's tolerance box.

An environment counts a task as reached when every fixed target component ends within its tolerance
(``|x_i(T) - xf_i| <= tol_i``, angles modulo 2 pi).  The optimum of the task it scores is therefore not the
exact-target optimum J* but the least energy over that box,

    J*_tol = min J   subject to the dynamics, x(0) = x0,  |x_i(T) - xf_i| <= tol_i (1 - TOL_MARGIN) for every fixed i,

(:class:`~expert.problem.Problem` with ``tolerance``).  The second-order nonholonomy makes it matter: on the
passive elbow an exact final state is dear and a near one cheap, so J*_tol can lie far below J*, and its optimum
lies on the box's boundary.  :data:`TOL_MARGIN` keeps it a hair inside, so that the environments' own test
accepts its replay.

## The method (:func:`search`)

1. **Candidates.**  The exact problem over its windings (:mod:`expert.variants.windings`): its optimum; the
   optima of its neighbouring windings along the search's directions and of the other windings the search solved
   within :data:`WINDING_FACTOR` of its energy (at most :data:`MAX_WINDINGS`; each winding has a box of its own,
   and a neighbour's exact optimum can be dearer and its box's cheaper); and the exact optima of the box's corners
   (each imposed component on one of its faces; cold multistarts at the best winding), the :data:`CORNER_STARTS`
   lowest: the exact target's optimum can lie on a dear branch while a cheap one crosses
   the box (a motion that builds up almost no first-order deficit, below).  A warm solve (``guess``) takes
   the winding nearest the guess's final state and the guess itself as its only candidate.
2. **Descent in the controls** from each candidate: ``min h sum u_k^2`` over the torques ``u`` with the final
   state of the implicit-midpoint rollout (the expert's discretisation) in the box, by sequential quadratic
   programming (SciPy's SLSQP; exact gradients of the final state by :func:`rr_env.integrators.midpoint_jacobians`).
   A descent in the controls, not along the optima of moving targets: the value function ``J*(c)`` of the target
   ``c`` is not smooth inside the box (the optimum switches branch at kinks, branches end at folds), and a
   descent of ``J*(c)`` stalls there; one in ``u`` crosses them, as an interior-point NLP solver does.
3. **Polish and check.**  The components the descent left on (or beyond, :data:`NEAR`) a face are fixed there, the others freed (their
   transversality condition, eq. 39, makes ``dJ/dx_i(T) = 0``); that literal problem is solved by the expert
   warm from the descent, to the solver's tolerance.  The Karush-Kuhn-Tucker conditions of the box are then
   checked with the final-state sensitivity (:func:`final_sensitivity`, exact by the envelope theorem): a face
   component's ``dJ/dx_i(T)`` must point out of the box (moving it inward would cost energy), a freed
   component must land inside.  A violation corrects the active set (the face released, or the freed component
   fixed at the face it crossed) and the problem is solved again, at most :data:`MAX_ACTIVE_SET_STEPS` times.
4. The lowest checked optimum is returned: ``cost`` is J*_tol, ``problem`` the literal box problem of its
   winding, ``info["tolerance"]`` says where it lands and what it saved.

If the zero-torque motion already ends in the box, J*_tol = 0 (checked first).

The passive shoulder's target components that the conservation laws imply (``Problem.implied``) are freed by
the solver as for the exact target; the descent constrains them to the box too, and the check requires them
inside.  Torque limits (``max_torque``) bound the descent's controls, and the polish is solved with the limit.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from expert.core import discretization as dz
from expert.core.nodes import nodes_from_trajectory
from expert.problem import Problem
from expert.solution import Solution, SolveFn, SolverOptions, guess_from_controls
from expert.targets import literal, nearest, relevant
from expert.variants.windings import plan
from rr_env.integrators import IntegrationFailed, midpoint_jacobians, rollout

__all__ = [
    "search",
    "final_sensitivity",
    "descend",
    "Descent",
    "TOL_MARGIN",
    "WINDING_FACTOR",
    "MAX_WINDINGS",
    "CORNER_STARTS",
    "MAX_ACTIVE_SET_STEPS",
]

TOL_MARGIN = 1e-8
"""The box solved is ``tol_i (1 - TOL_MARGIN)``: its optimum lies on a face, and the replay of its controls by the
environments' stepper (rounding ~1e-14 rad) must pass their test ``|e_i| <= tol_i``.  An agent that lands on the
face itself can spend less by about ``TOL_MARGIN`` times the energy the box saves: ``1e-8`` relative."""

WINDING_FACTOR = 3.0
"""Windings the exact search solved within this factor of the best one's energy are candidates (step 1)."""

MAX_WINDINGS = 4
"""At most this many windings besides the best are candidates: its neighbours first, then the lowest exact
energies."""

CORNER_STARTS = 3
"""The lowest-energy corners of the box (exact optima of targets on its corners) that are descent starts too."""

MAX_ACTIVE_SET_STEPS = 8
"""Corrections of the active set after the descent (step 3)."""

FACE = 1e-7
"""A component within ``FACE`` (relative to the box's half-width) of a face is on it (or beyond it)."""

FACE_START = 1e-2
"""The polish starts with a component on a face when the descent ended within ``FACE_START`` of it (relative to
the half-width; an SQP stopped early lands a little off the face): the check releases a face that does not hold."""

NEAR = 1.5
"""A descent that ends within this many half-widths of the box's centre is polished (step 3): the polish puts each
component on the face it ended on or beyond, or frees it."""

_SLSQP_MAXITER = 400


def final_sensitivity(solution: Solution) -> np.ndarray:
    """``dJ/dxf_i`` ``(4,)`` of a converged solution of a literal problem: how the optimal energy changes when the
    imposed target component ``i`` moves (NaN for the components the solver does not impose).

    By the envelope theorem it is the partial derivative of the discrete functional ``I_h`` with respect to the
    final node value ``X_N,i``, i.e. the transversality residual (eq. 39) of component ``i`` at the solution: the
    row the solver replaces by ``X_N,i = xf_i``.  Exact to the solver's tolerance (tested against finite
    differences of warm re-solves).
    """
    p = solution.problem
    d = dz.Discretization.from_problem(p)
    free = dz.Discretization(d.cf, d.N, d.h, d.X0, np.zeros(dz.NX, dtype=bool), np.zeros(dz.NX))
    X = nodes_from_trajectory(solution.x, solution.u, solution.lam, p.h)
    g = dz.residual(free, X[1:])[-1, :4].copy()
    g[~np.array(p.solver_fixed)] = math.nan
    return g


class Descent(NamedTuple):
    """What :func:`descend` returns."""

    u: np.ndarray
    """The controls it ended at [N m]."""
    x: np.ndarray
    """Their midpoint rollout ``(N + 1, 4)``."""
    cost: float
    """``h sum u^2`` [J]."""
    feasible: bool
    """The final state lies in the box (within the margin's rounding)."""
    near: bool
    """The final state lies within :data:`NEAR` times the box: worth polishing (an SQP stopped at its iteration
    limit on an ill-conditioned task ends close to the box's optimum, a hair outside)."""
    iterations: int
    message: str


def _box(problem: Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the boxed components (every fixed one), their centres and half-widths ``tol (1 - TOL_MARGIN)``."""
    idx = np.array([i for i, v in enumerate(problem.xf) if v is not None])
    centre = np.array([problem.xf[i] for i in idx], dtype=np.float64)
    half = np.array([problem.tolerance[i] for i in idx], dtype=np.float64) * (1.0 - TOL_MARGIN)
    return idx, centre, half


def descend(problem: Problem, u0: np.ndarray) -> Descent:
    """Step 2 of the module docstring: SLSQP from the controls ``u0`` on the single-shooting form of the literal
    box ``problem`` (``angles="literal"``, ``tolerance`` set)."""
    N, h = problem.N, problem.h
    x0 = np.asarray(problem.x0, dtype=np.float64)
    idx, centre, half = _box(problem)
    u0 = np.asarray(u0, dtype=np.float64)
    J0 = max(h * float(u0 @ u0), 1e-12)
    scale = math.sqrt(J0 / problem.T)  # the rms torque: variables v = u / scale, objective J / J0
    if problem.max_torque is not None:
        limit = problem.max_torque
    else:
        limit = max(2.0 * float(np.max(np.abs(u0))), 4.0 * scale, 1e-9)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def traj(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = v.tobytes()
        if key not in cache:
            cache.clear()
            u = scale * v
            try:
                x = rollout(problem.params, problem.passive, x0, u, h)
            except IntegrationFailed:
                cache[key] = (np.full((N + 1, 4), 1e9), np.zeros((4, N)))
                return cache[key]
            A, B = midpoint_jacobians(problem.params, problem.passive, x, u, h)
            G = np.empty((4, N))  # dx_N / du_k = A_{N-1} ... A_{k+1} B_k
            L = np.eye(4)
            for k in range(N - 1, -1, -1):
                G[:, k] = L @ B[k]
                L = L @ A[k]
            cache[key] = (x, G * scale)
        return cache[key]

    def cons(v: np.ndarray) -> np.ndarray:
        e = (traj(v)[0][-1, idx] - centre) / half
        return np.concatenate([1.0 - e, 1.0 + e])

    def cons_jac(v: np.ndarray) -> np.ndarray:
        Gi = traj(v)[1][idx] / half[:, None]
        return np.vstack([-Gi, Gi])

    c = h * scale * scale / J0
    v = u0 / scale
    for _ in range(3):  # widen the control bound while the descent ends on it (no torque limit)
        res = minimize(
            lambda w: c * float(w @ w),
            v,
            jac=lambda w: 2.0 * c * w,
            method="SLSQP",
            bounds=None if problem.max_torque is None else [(-limit / scale, limit / scale)] * N,
            constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
            options={"maxiter": _SLSQP_MAXITER, "ftol": 1e-13},
        )
        v = np.asarray(res.x, dtype=np.float64)
        if problem.max_torque is not None or np.max(np.abs(v)) * scale < limit * (1.0 - 1e-6):
            break
        limit *= 2.0
    x, _ = traj(v)
    u = scale * v
    e = np.abs(x[-1, idx] - centre) - half
    finite = bool(np.all(np.isfinite(x)))
    feasible = finite and bool(np.all(e <= 1e-9 * half))
    near = finite and bool(np.all(e <= (NEAR - 1.0) * half))
    return Descent(u, x.copy(), float(h * u @ u), feasible, near, int(res.nit), str(res.message))


class _Checked(NamedTuple):
    solution: Solution
    landing: tuple[float | None, ...]
    """The literal target the polish imposed (face values; None where freed)."""
    faces: tuple[int, ...]
    """Per boxed component: -1 / +1 on the lower / upper face, 0 freed (inside)."""
    sensitivity: tuple[float, ...]
    steps: int


def _config(box: Problem, modes: dict[int, int]) -> Problem:
    """The literal problem with every imposed boxed component on its face (``modes`` +-1) or freed (0), and the
    components the conservation laws imply left free (the solver frees them anyway; they follow from the others)."""
    xf = list(box.xf)
    for i in box.implied:
        xf[i] = None
    for i, m in modes.items():
        xf[i] = None if m == 0 else box.xf[i] + m * box.tolerance[i] * (1.0 - TOL_MARGIN)
    return dataclasses.replace(box, xf=tuple(xf), tolerance=None)


def _polish(box: Problem, d: Descent, solve_literal: SolveFn, options: SolverOptions) -> _Checked | None:
    """Step 3 of the module docstring from the descent ``d`` of the literal ``box`` problem; None if it fails."""
    idx, centre, half = _box(box)
    implied = set(box.implied)
    e = (d.x[-1, idx] - centre) / half
    modes = {
        int(i): (int(np.sign(ei)) if abs(ei) >= 1.0 - FACE_START else 0)
        for i, ei in zip(idx, e)
        if int(i) not in implied
    }
    warm = dataclasses.replace(options, fallback=False)
    guess: Solution | None = None
    seen: set[tuple[int, ...]] = set()
    for step in range(MAX_ACTIVE_SET_STEPS + 1):
        key = tuple(sorted(modes.items()))
        if key in seen:
            return None  # the corrections cycle
        seen.add(key)
        if all(m == 0 for m in modes.values()):
            return None  # nothing imposed: only the zero-torque motion, handled by search()
        try:
            cp = _config(box, modes)
        except ValueError:
            return None  # e.g. a freed component that the passive shoulder's conservation laws then imply
        start = guess if guess is not None else guess_from_controls(cp, d.u, d.x)
        sol = solve_literal(cp, guess=dataclasses.replace(start, problem=cp), options=warm)
        if not sol.success:
            return None
        guess = sol
        g = final_sensitivity(sol)
        changed = False
        for i, m in list(modes.items()):
            if m == 0:
                off = (sol.x[-1, i] - box.xf[i]) / (box.tolerance[i] * (1.0 - TOL_MARGIN))
                if abs(off) > 1.0 + 1e-9:
                    modes[i] = int(np.sign(off))
                    changed = True
            elif g[i] * m > 1e-9 * max(1.0, sol.cost) / box.tolerance[i]:
                modes[i] = 0  # J falls when the component moves inward: release the face
                changed = True
        if changed:
            continue
        inside = all(
            abs(sol.x[-1, i] - box.xf[i]) <= box.tolerance[i] * (1.0 - TOL_MARGIN) * (1.0 + 1e-9) for i in map(int, idx)
        )
        if not inside:  # an implied component left the box: this active set does not hold
            return None
        landing = tuple(cp.xf)
        sens = tuple(float(v) if math.isfinite(v) else 0.0 for v in g)
        e = (sol.x[-1, idx] - centre) / half  # implied components: on a face or inside, as they landed
        faces = tuple(
            modes[int(i)] if int(i) in modes else (int(np.sign(ei)) if abs(ei) >= 1.0 - FACE else 0)
            for i, ei in zip(idx, e)
        )
        return _Checked(sol, landing, faces, sens, step)
    return None


def _zero_motion(box: Problem) -> Solution | None:
    """The zero-torque motion's Solution if it ends in the box (then J*_tol = 0), else None."""
    idx, centre, half = _box(box)
    u = np.zeros(box.N)
    try:
        x = rollout(box.params, box.passive, np.asarray(box.x0, dtype=np.float64), u, box.h)
    except IntegrationFailed:
        return None
    if not np.all(np.abs(x[-1, idx] - centre) <= half):
        return None
    return Solution(
        problem=box,
        t=box.t,
        x=x,
        u=u,
        cost=0.0,
        success=True,
        status=0,
        message="converged",
        iterations=0,
        residual_norm=0.0,
        residual_history=(),
        multipliers=np.zeros((box.N + 1, 4)),
        lam=np.zeros((box.N, 4)),
        implied=box.implied,
        implied_error=(),
        how="the zero-torque motion ends within the tolerance box",
    )


def _corner_optima(problem: Problem, exact: Solution, solve_literal: SolveFn, options: SolverOptions) -> list[Solution]:
    """Cold optima of the literal targets on the box's corners at the exact optimum's winding, each from the
    default multistart (``options``): where the exact target's optimum lies on a dear branch, a cheap one that
    crosses the box is found there (a corner is itself a point of the box: its optimum bounds J*_tol)."""
    imposed = [i for i, f in enumerate(problem.solver_fixed) if f]
    k = tuple(exact.winding)
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(imposed)):
        xf = list(problem.xf)
        for i, sg in zip(imposed, signs):
            xf[i] = problem.xf[i] + sg * problem.tolerance[i] * (1.0 - TOL_MARGIN)
        try:
            corner = literal(dataclasses.replace(problem.exact(), xf=tuple(xf)), k)
        except ValueError:
            continue  # a corner the passive shoulder's conservation laws make unreachable
        sol = solve_literal(corner, options=options)
        if sol.success:
            out.append(dataclasses.replace(sol, winding=k))
    return out


def _winding_candidates(problem: Problem, exact: Solution) -> list[tuple[int, int]]:
    """The windings besides the exact optimum's whose boxes are searched too: its neighbours along the winding
    search's directions, then those the search solved within :data:`WINDING_FACTOR` of its energy, at most
    :data:`MAX_WINDINGS` (each winding has a box of its own; a neighbour's exact optimum can be dearer and its box's
    cheaper)."""
    best = tuple(exact.winding)
    if problem.angles != "modulo" or not relevant(problem):
        return []
    out = []
    for d in plan(problem).directions:
        for sg in (1, -1):
            k = (best[0] + sg * d[0], best[1] + sg * d[1])
            if k not in out:
                out.append(k)
    tried = (exact.info.get("windings") or {}).get("tried") or {}
    for J, k in sorted(
        ((J, tuple(int(v) for v in key.split(","))) for key, J in tried.items() if J is not None and math.isfinite(J)),
        key=lambda t: t[0],
    ):
        if J > WINDING_FACTOR * exact.cost:
            break
        if k != best and k not in out:
            out.append(k)
    return out[:MAX_WINDINGS]


def _candidates(problem: Problem, exact: Solution, solve_literal: SolveFn, options: SolverOptions) -> list[Solution]:
    """Step 1 of the module docstring: the exact optimum, those of the other windings within reach, and the optima
    of the box's corners."""
    out = [exact]
    for k in _winding_candidates(problem, exact):
        try:
            lp = literal(problem.exact(), k)
        except ValueError:
            continue  # a winding the passive shoulder's conservation laws make unreachable
        sol = solve_literal(lp, options=options)
        if sol.success:
            out.append(dataclasses.replace(sol, winding=k))
    corners = _corner_optima(problem, exact, solve_literal, options)
    corners.sort(key=lambda c: c.cost)
    added = 0
    for c in corners:
        if added >= CORNER_STARTS:
            break
        if all(abs(c.cost - o.cost) > 1e-9 * max(1.0, o.cost) for o in out):
            out.append(dataclasses.replace(c, how="corner of the box: " + c.how))
            added += 1
    return out


def search(
    problem: Problem,
    solve_exact: SolveFn,
    solve_literal: SolveFn,
    options: SolverOptions,
    guess: Solution | None = None,
) -> Solution:
    """The least-energy Solution of ``problem`` over its tolerance box (module docstring).

    ``solve_exact(problem, guess=, options=)`` solves an exact problem over its windings (the driver's solve),
    ``solve_literal`` one literal problem (the driver's dispatch over the problem classes).  With ``guess``,
    the descent starts from its controls in the box of the winding nearest its final state.  The returned
    Solution's ``problem`` is the literal box problem of its winding; ``info["tolerance"]`` holds ``J_exact``
    (the exact target's optimum, None for a warm solve), ``landing`` (the literal target of the active set:
    face values, None where freed), ``faces`` (-1 / 0 / +1 per fixed component), ``sensitivity`` (dJ/dxf there)
    and ``candidates`` (the energy each candidate descended to).
    """
    t0 = time.perf_counter()
    k0 = nearest(problem, np.asarray(problem.x0, dtype=np.float64)) if problem.angles == "modulo" else (0, 0)
    try:
        zero = _zero_motion(dataclasses.replace(literal(problem.exact(), k0), tolerance=problem.tolerance))
    except ValueError:
        zero = None
    if zero is not None:  # nothing to do: J*_tol = 0
        return dataclasses.replace(
            zero,
            winding=k0,
            seconds=time.perf_counter() - t0,
            info={
                "tolerance": {"J_exact": None, "landing": None, "faces": None, "sensitivity": None, "candidates": []}
            },
        )
    if guess is not None:
        k = nearest(problem, guess.x[-1]) if problem.angles == "modulo" else (0, 0)
        exact = None
        starts = [(k, guess)]
    else:
        exact = solve_exact(problem.exact(), options=options)
        if not exact.success:
            return dataclasses.replace(
                exact, seconds=time.perf_counter() - t0, message="the exact target's solve failed: " + exact.message
            )
        starts = [(tuple(s.winding), s) for s in _candidates(problem, exact, solve_literal, options)]
    best: tuple[float, Solution, dict] | None = None
    tried: list[dict] = []
    for k, start in starts:
        box = dataclasses.replace(literal(problem.exact(), k), tolerance=problem.tolerance)
        try:
            d = descend(box, start.u)
        except ValueError:
            continue
        checked = _polish(box, d, solve_literal, options) if d.near else None
        tried.append(
            {
                "winding": list(k),
                "J_start": float(start.cost),
                "J_descent": d.cost,
                "J": None if checked is None else checked.solution.cost,
                "descent": d.message,
            }
        )
        if checked is not None and (best is None or checked.solution.cost < best[0]):
            sol = dataclasses.replace(checked.solution, problem=box, winding=k)
            best = (
                sol.cost,
                sol,
                {
                    "landing": list(checked.landing),
                    "faces": list(checked.faces),
                    "sensitivity": list(checked.sensitivity),
                    "active_set_steps": checked.steps,
                },
            )
    J_exact = None if exact is None else float(exact.cost)
    if best is None:
        base = exact if exact is not None else guess
        return dataclasses.replace(
            base,
            success=False,
            status=1,
            seconds=time.perf_counter() - t0,
            message="no candidate's descent into the tolerance box could be polished and "
            "checked (see info['tolerance'])",
            info={**base.info, "tolerance": {"J_exact": J_exact, "candidates": tried}},
        )
    cost, sol, where = best
    saved = "" if J_exact is None else f" ({cost / J_exact:.4g} of the exact target's J = {J_exact:.6g})"
    how = f"tolerance box: J = {cost:.6g}{saved} from {len(tried)} candidate(s); " + sol.how
    return dataclasses.replace(
        sol,
        how=how,
        seconds=time.perf_counter() - t0,
        info={**sol.info, "tolerance": {"J_exact": J_exact, **where, "candidates": tried}},
    )
