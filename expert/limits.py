"""Deprecated alias of :mod:`expert.variants.limits` (torque limits), kept for one release.

The names are those of :mod:`expert.variants.limits`; :func:`solve_limited` keeps its old signature (no
``solve`` argument): it solves in canonical units with :func:`expert.solve` for the unconstrained start, as it
did.  New code: ``expert.solve(Problem(..., max_torque=U))``, or
``expert.variants.limits.solve_limited(problem, solve=expert.solve)`` in canonical units.
"""

from __future__ import annotations

from functools import partial

from expert.problem import Problem
from expert.scaling import in_canonical_units
from expert.solution import Solution, SolverOptions
from expert.solver import solve
from expert.variants import limits as _limits
from expert.variants.limits import (IS, INU, IU, MU_MIN, MU_OK, NL, LimitedDiscretization, NewtonOutcome, gradient,
                                    hessian, integrand, jacobian_blocks, newton, residual)

__all__ = ["NL", "IU", "INU", "IS", "MU_MIN", "MU_OK", "integrand", "gradient", "hessian", "LimitedDiscretization",
           "residual", "jacobian_blocks", "newton", "NewtonOutcome", "solve_limited"]


def solve_limited(problem: Problem, *, guess: Solution | None = None,
                  options: SolverOptions | None = None) -> Solution:
    """Deprecated: :func:`expert.variants.limits.solve_limited` in canonical units with :func:`expert.solve` for
    the unconstrained start (the old behaviour of this function)."""
    if not isinstance(problem, Problem) or problem.max_torque is None:
        raise ValueError("solve_limited needs an expert.Problem with max_torque set")
    return in_canonical_units(partial(_limits.solve_limited, solve=solve), problem, guess, options)
