"""expert: energy-optimal trajectories of the underactuated RR arm by the paper's variational method.

    from expert import Problem, paper_problem, solve
    sol = solve(paper_problem(1))          # N = 64; sol.cost ~ 34528.7, sol.success, sol.how
    sol.x, sol.u, sol.multipliers          # states (N+1, 4), torques (N,), X6..X9 at the nodes
    resolve(problem2, sol)                 # a lean warm re-solve: solve(problem2, guess=sol) without the certificate

## Layers (a module imports only its own layer and the rows before it; ``tests/test_import_structure.py`` checks it)

| layer | modules |
|-------|---------|
| core: data | :mod:`expert.problem` (Problem, paper_problem, the time reversal), :mod:`expert.solution` (Solution, SolverOptions, StartReport, status codes) |
| core: the discrete system | :mod:`expert.formulation` (G of eq. 50 / 75 and its derivatives), :mod:`expert._kernels` (compiled numba kernels), :mod:`expert.discretization` (eq. 38-39, the banded Jacobian, the solver's ``Workspace``) |
| core: solving it | :mod:`expert.newton` (damped Newton), :mod:`expert.globalization` (Newton for far-away starts), :mod:`expert.initial` (starts), :mod:`expert.replay` (replay check), :mod:`expert.multistart` (the plain fixed-T multistart solve), :mod:`expert.scaling` (canonical units) |
| above the core | :mod:`expert.certificate` (second-order certificate, run on every plain solve) |
| problem classes | :mod:`expert.variants` (torque limits, final value, free final time, windings, tolerance box) |
| driver | :mod:`expert.solver` (:func:`solve`: one table of methods, ``METHODS``; :func:`resolve`, the lean warm re-solve) |
| above the driver | :mod:`expert.suite` (robustness suite), :mod:`expert.limits_check` (env replay of limited solutions), :mod:`expert.plotting` (figures), ``python -m expert`` (:mod:`expert.__main__`) |

:mod:`expert.limits`, :mod:`expert.final_value`, :mod:`expert.free_time` and :mod:`expert.windings` are
deprecated aliases of the modules of :mod:`expert.variants` (kept for one release).
"""

from expert.problem import Problem, paper_problem
from expert.solution import STATUS_MEANING, Solution, SolverOptions, StartReport
from expert.solver import resolve, solve

__all__ = ["Problem", "paper_problem", "solve", "resolve", "Solution", "SolverOptions", "StartReport", "STATUS_MEANING"]
