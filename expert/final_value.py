"""Deprecated alias of :mod:`expert.variants.final_value` (final-value problems), kept for one release.

The names are those of :mod:`expert.variants.final_value`; :func:`solve_final_value` keeps its old signature
(no ``solve`` argument) and solves the reversed problem with :func:`expert.solve`, as it did.  New code:
``expert.solve(Problem(x0=(None, ...), ...))``; :func:`env_task` and :func:`node0_transversality` from
:mod:`expert.variants.final_value`.
"""

from __future__ import annotations

from expert.problem import Problem
from expert.solution import Solution, SolverOptions
from expert.solver import solve
from expert.variants import final_value as _final_value
from expert.variants.final_value import R, env_task, node0_transversality, reverse

__all__ = ["reverse", "solve_final_value", "env_task", "node0_transversality", "R"]


def solve_final_value(problem: Problem, *, guess: Solution | None = None,
                      options: SolverOptions | None = None) -> Solution:
    """Deprecated: :func:`expert.variants.final_value.solve_final_value` with :func:`expert.solve` for the
    reversed problem (the old behaviour of this function)."""
    return _final_value.solve_final_value(problem, guess=guess, options=options, solve=solve)
