"""Nondimensionalisation: the expert solves every problem in canonical units, whatever the arm's scale.

## Why

The dynamics depend on the arm only through the inertia constants alpha, beta, delta (:mod:`rr_env.params`).
Scaling every mass and inertia by ``s`` (``alpha, beta, delta -> s alpha, s beta, s delta``) leaves the
optimal trajectory unchanged and scales the torque by ``s`` and the energy by ``s^2``; rescaling time by
``tau`` (``T -> tau T``, velocities ``-> v / tau``) scales the torque by ``tau^-2`` and the energy by
``tau^-3``; rescaling lengths by ``lambda`` (with the inertias as length squared) scales alpha, beta, delta by
``lambda^2``.  The discrete system (38)-(39) is exactly covariant under these changes of units, but the
solver's convergence test, regularisation, filter constants and default starts are tuned to the paper's unit
arm (alpha = 3.5 kg m^2) and horizons of 1-3 s.  So :func:`expert.solve` maps each fixed-horizon problem to

| canonical unit | value | effect |
|----------------|-------|--------|
| inertia ``M`` [kg m^2] | ``alpha / 3.5`` | canonical alpha = 3.5 (the paper's arm has M = 1) |
| time ``Tc`` [s] | ``T / clip(T, 1, 3)`` | canonical horizon in [1, 3] s (``Tc = 1`` for the paper's and the sampler's tasks) |

solves there and maps the :class:`~expert.solution.Solution` back (:func:`in_canonical_units`; a free final time is
scaled at each horizon its search solves, since the time unit depends on T).  Physical = canonical times:

| quantity | factor |
|----------|--------|
| time, ``T``, ``h``, ``t`` | ``Tc`` |
| angles | 1 |
| velocities | ``1 / Tc`` |
| torque ``u`` | ``M / Tc^2`` |
| energy ``J`` | ``M^2 / Tc^3`` |
| multipliers ``X6, X7`` (of the dynamics rows) / ``X8, X9`` (of the kinematic rows) | ``M / Tc`` / ``M^2 / Tc^2`` |
| their rates ``lam1, lam2`` / ``lam3, lam4`` | ``M / Tc^2`` / ``M^2 / Tc^3`` |

``residual_norm`` and ``residual_history`` stay in canonical units (the convergence test is applied
there), as do the energies quoted inside ``how``.  When both units are 1 (to 1e-12), nothing is mapped:
the paper's problems and the sampler's tasks are solved exactly as written.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from expert.problem import Problem
from expert.solution import Solution, SolveFn, SolverOptions
from rr_env.params import ArmParams

__all__ = [
    "Units",
    "ALPHA_CANONICAL",
    "T_CANONICAL",
    "units",
    "problem_in",
    "solution_in",
    "Canonical",
    "canonical",
    "in_canonical_units",
]

ALPHA_CANONICAL = 3.5
"""alpha of the canonical arm [kg m^2] (the paper's unit arm)."""
T_CANONICAL = (1.0, 3.0)
"""Range of canonical horizons [s] (the paper's T = 1 and the TaskSampler's T ~ U[1, 3])."""
_IDENTITY_TOL = 1e-12


class Units(NamedTuple):
    """A unit of inertia [kg m^2] and of time [s]; physical value = canonical value x factor."""

    mass: float
    time: float

    @property
    def velocity(self) -> float:
        return 1.0 / self.time

    @property
    def torque(self) -> float:
        return self.mass / self.time**2

    @property
    def energy(self) -> float:
        return self.mass**2 / self.time**3

    def state_factors(self) -> np.ndarray:
        """Factors of (theta1, theta2, dtheta1, dtheta2)."""
        return np.array([1.0, 1.0, self.velocity, self.velocity])

    def multiplier_factors(self) -> np.ndarray:
        """Factors of the node multipliers X6..X9."""
        return np.array([self.mass / self.time] * 2 + [self.mass**2 / self.time**2] * 2)

    def rate_factors(self) -> np.ndarray:
        """Factors of lam1..lam4 = X6'..X9'."""
        return self.multiplier_factors() / self.time

    @property
    def is_identity(self) -> bool:
        return abs(self.mass - 1.0) <= _IDENTITY_TOL and abs(self.time - 1.0) <= _IDENTITY_TOL


def units(problem: Problem) -> Units:
    """The canonical units of ``problem`` (module docstring)."""
    lo, hi = T_CANONICAL
    return Units(problem.params.alpha / ALPHA_CANONICAL, problem.T / min(max(problem.T, lo), hi))


def _map_state(values, factors, inverse: bool):
    out = []
    for v, f in zip(values, factors):
        out.append(None if v is None else (v / f if inverse else v * f))
    return tuple(out)


@lru_cache(maxsize=64)
def _arm(alpha: float, beta: float, delta: float) -> ArmParams:
    """The arm of the given inertia constants (an immutable ArmParams, built and validated once: a re-solve
    maps its problem and its guess's to the same canonical arm at every step)."""
    return ArmParams.from_inertia_constants(alpha, beta, delta)


def problem_in(problem: Problem, u: Units) -> Problem:
    """``problem`` expressed in the units ``u`` (i.e. with every quantity divided by its factor)."""
    p = problem.params
    params = _arm(p.alpha / u.mass, p.beta / u.mass, p.delta / u.mass)
    f = u.state_factors()
    return Problem(
        problem.passive,
        _map_state(problem.x0, f, True),
        _map_state(problem.xf, f, True),
        problem.T / u.time,
        problem.N,
        params,
        max_torque=None if problem.max_torque is None else problem.max_torque / u.torque,
        angles=problem.angles,
    )


def solution_in(sol: Solution, problem: Problem, u: Units, to_physical: bool) -> Solution:
    """``sol`` with every quantity multiplied (``to_physical``) or divided by its factor in units ``u``;
    ``problem`` is the Problem the result belongs to."""
    k = (lambda a, f: a * f) if to_physical else (lambda a, f: a / f)  # noqa: E731
    e = k(1.0, u.energy)
    starts = tuple(r._replace(cost=r.cost * e) for r in sol.starts)
    vel = u.velocity
    err = tuple(v if i < 2 else k(v, vel) for i, v in zip(sol.implied, sol.implied_error))
    return dataclasses.replace(
        sol,
        problem=problem,
        t=problem.t,
        x=k(sol.x, u.state_factors()),
        u=k(sol.u, u.torque),
        cost=sol.cost * e,
        multipliers=k(sol.multipliers, u.multiplier_factors()),
        lam=k(sol.lam, u.rate_factors()),
        implied_error=err,
        starts=starts,
    )


class Canonical(NamedTuple):
    """A problem (and guess) in canonical units, and the way back."""

    problem: Problem
    guess: Solution | None
    units: Units
    original: Problem

    def restore(self, sol: Solution) -> Solution:
        """The canonical ``sol`` in the original problem's units."""
        back = solution_in(sol, self.original, self.units, to_physical=True)
        note = (
            f"; solved in canonical units (inertia unit {self.units.mass:.6g} kg m^2, time unit "
            f"{self.units.time:.6g} s; J values above and the residuals are canonical)"
        )
        return dataclasses.replace(back, how=back.how + note)


def canonical(problem, guess=None) -> Canonical | None:
    """The canonical form of ``problem`` and ``guess`` for :func:`expert.solve`, or None when the
    canonical units are 1 (or the arguments are not a Problem / Solution: ``solve`` then reports the error)."""
    if not isinstance(problem, Problem) or (guess is not None and not isinstance(guess, Solution)):
        return None
    u = units(problem)
    if u.is_identity or not (math.isfinite(u.mass) and math.isfinite(u.time)):
        return None
    cp = problem_in(problem, u)
    cg = None
    if guess is not None:
        try:
            cg = solution_in(guess, problem_in(guess.problem, u), u, to_physical=False)
        except ValueError:  # the guess's problem leaves the allowed ranges in these units: solve cold
            cg = None
    return Canonical(cp, cg, u, problem)


def in_canonical_units(
    method: SolveFn, problem: Problem, guess: Solution | None = None, options: SolverOptions | None = None
) -> Solution:
    """``method(problem, guess=guess, options=options)`` solved in the canonical units of ``problem`` (a fixed
    horizon) and mapped back; ``method`` itself when those units are 1 (module docstring)."""
    c = canonical(problem, guess)
    if c is None:
        return method(problem, guess=guess, options=options)
    return c.restore(method(c.problem, guess=c.guess, options=options))
