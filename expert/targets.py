"""The literal targets of a problem whose target angles count modulo 2 pi: which angles have a winding, the
literal problem of a winding, the winding nearest a state, and the half-coasting point the searches start from.

Shared by the winding search (:mod:`expert.variants.windings`) and the library of solved tasks
(:mod:`expert.library`).  A *winding* ``k = (k1, k2)`` turns the target angles by whole turns: the literal
target ``theta_i(T) = xf_i + 2 pi k_i``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from expert.problem import Problem
from rr_env import dynamics, integrators

__all__ = ["Winding", "relevant", "literal", "nearest", "coast", "half_coast", "base_winding"]

Winding = tuple[int, int]


def relevant(problem: Problem) -> tuple[int, ...]:
    """Indices (0 = theta1, 1 = theta2) of the angles whose target has a winding: fixed at both ends, imposed
    by the solver (not implied by the passive shoulder's conservation laws); () for a literal problem."""
    if problem.angles != "modulo":
        return ()
    fixed = problem.solver_fixed
    return tuple(i for i in (0, 1) if fixed[i] and problem.x0[i] is not None)


def _implied_theta1_winding(problem: Problem, k2: int) -> int:
    """The winding of a passive-shoulder theta1 target implied by the holonomic constraint (eq. 62) when theta2
    is turned by ``k2``: the one nearest the value the motion reaches."""
    th2f = problem.xf[1] + 2.0 * math.pi * k2
    holo = float(dynamics.holonomic_theta1(problem.params, np.asarray(problem.x0, dtype=float), th2f))
    return int(round((holo - problem.xf[0]) / (2.0 * math.pi)))


def literal(problem: Problem, winding: Winding) -> Problem:
    """The literal problem of ``problem`` turned by ``winding``: ``xf_i + 2 pi k_i`` on the angles of
    :func:`relevant` (``ValueError`` if that target is unreachable, e.g. inconsistent with the passive
    shoulder's holonomic constraint)."""
    xf = list(problem.xf)
    rel = relevant(problem)
    for i in (0, 1):
        if winding[i] and i not in rel:
            raise ValueError(f"winding {winding}: the target angle {i + 1} has no winding in this problem")
    if problem.angles == "modulo" and 0 in problem.implied and problem.xf[0] is not None:
        xf[0] = problem.xf[0] + 2.0 * math.pi * _implied_theta1_winding(problem, winding[1])
    for i in rel:
        xf[i] = problem.xf[i] + 2.0 * math.pi * winding[i]
    return dataclasses.replace(problem, xf=tuple(xf), angles="literal")


def nearest(problem: Problem, x_final: np.ndarray) -> Winding:
    """The winding whose literal target lies nearest the state ``x_final`` (a warm start's continuation)."""
    k = [0, 0]
    for i in relevant(problem):
        k[i] = int(round((float(x_final[i]) - problem.xf[i]) / (2.0 * math.pi)))
    return (k[0], k[1])


def coast(problem: Problem) -> np.ndarray:
    """The state reached at T with zero torque (the uncontrolled motion from x0); for a free final time at the
    geometric mean of the bounds (where its search starts).  x0 when the midpoint rule cannot follow that motion
    (absurd velocities)."""
    x0 = np.array([0.0 if v is None else v for v in problem.x0])
    T = problem.T if problem.T is not None else math.sqrt(problem.T_bounds[0] * problem.T_bounds[1])
    try:
        x = integrators.rollout(problem.params, problem.passive, x0, np.zeros(problem.N), T / problem.N)
    except integrators.IntegrationFailed:
        return x0
    return x[-1] if np.all(np.isfinite(x[-1])) else x0


def half_coast(problem: Problem) -> np.ndarray:
    x0 = np.array([0.0 if v is None else v for v in problem.x0])
    return x0 + 0.5 * (coast(problem) - x0)


@functools.lru_cache(maxsize=256)
def base_winding(problem: Problem) -> Winding:
    """Each angle's winding nearest the half-coasting point: for a start at rest, the literal target wrapped
    (memoised: a cold solve asks for it twice, for the library's key and the search plan)."""
    return nearest(problem, half_coast(problem))
