"""expert: energy-optimal trajectories of the underactuated RR arm by the paper's variational method.

    from expert import Problem, paper_problem, solve
    sol = solve(paper_problem(1))          # N = 64; sol.cost ~ 34528.7, sol.success, sol.how
    sol.x, sol.u, sol.multipliers          # states (N+1, 4), torques (N,), X6..X9 at the nodes
    resolve(problem2, sol)                 # a lean warm re-solve: solve(problem2, guess=sol) without the certificate

## Layers

The rule: a module imports only modules of its own row and of the rows above it (the import-linter contract of
``pyproject.toml``, checked by ``lint-imports`` in ``make test``).

| row | modules | job |
|-----|---------|-----|
| data | :mod:`expert.problem`, :mod:`expert.solution`, :mod:`expert.replay`, :mod:`expert.targets`, :mod:`expert.library` | the problem (and its time reversal), the solution, options and status codes, the env replay check, the windings of a target, the library of solved tasks |
| core | :mod:`expert.core` (its modules: its docstring) | the discrete system (38)-(39) of one fixed-horizon problem, the band solver, the Newton loops, the starts, the multistart, canonical units, the second-order certificate |
| problem classes | :mod:`expert.variants` | torque limits, final value, free final time, windings, tolerance box: each over the core, its sub-problems solved by the solve it is given |
| driver | :mod:`expert.solver` | :func:`solve` (one table of methods, ``METHODS``) and :func:`resolve` (the lean warm re-solve) |
| commands | :mod:`expert` (this package), :mod:`expert.plotting`, ``python -m expert`` (:mod:`expert.__main__`) | the public names, figures, the command line |
"""

from expert.core import warm_up as _warm_up_core
from expert.problem import Problem, paper_problem
from expert.solution import STATUS_MEANING, Solution, SolverOptions, StartReport
from expert.solver import resolve, solve
from expert.variants import limits as _limits


def warm_up_kernels() -> None:
    """Compile (or load from numba's cache) the expert's kernels: the core's and the torque limits' (their kernels and band solver)."""
    _warm_up_core()
    _limits.warm_up()


__all__ = [
    "Problem",
    "paper_problem",
    "solve",
    "resolve",
    "Solution",
    "SolverOptions",
    "StartReport",
    "STATUS_MEANING",
    "warm_up_kernels",
]
