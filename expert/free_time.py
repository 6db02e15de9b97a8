"""Deprecated alias of :mod:`expert.variants.free_time` (free final time), kept for one release.

The names are those of :mod:`expert.variants.free_time`; :func:`solve_free_time` keeps its old signature (no
``solve`` argument) and solves the fixed horizons with :func:`expert.solve`, as it did.  New code:
``expert.solve(Problem(..., T=None, T_bounds=(T_min, T_max), time_weight=w))`` (the search's summary in
``Solution.info["free_time"]``), or ``expert.variants.free_time.solve_free_time(..., solve=expert.solve)`` for
the :class:`FreeTimeSolution`.
"""

from __future__ import annotations

from expert.problem import Problem
from expert.solver import solve
from expert.variants import free_time as _free_time
from expert.variants.free_time import FreeTimeOptions, FreeTimeSolution, fixed_horizon, rest_to_rest

__all__ = ["FreeTimeOptions", "FreeTimeSolution", "solve_free_time", "rest_to_rest", "fixed_horizon"]


def solve_free_time(problem: Problem, T_bounds: tuple[float, float], time_weight: float = 0.0,
                    options: FreeTimeOptions | None = None) -> FreeTimeSolution:
    """Deprecated: :func:`expert.variants.free_time.solve_free_time` with :func:`expert.solve` for the fixed
    horizons (the old behaviour of this function)."""
    return _free_time.solve_free_time(problem, T_bounds, time_weight, options, solve=solve)
