"""expert: energy-optimal trajectories of the underactuated RR arm by the paper's variational method.

    from expert import Problem, paper_problem, solve
    sol = solve(paper_problem(1))          # N = 64; sol.cost ~ 34528.7, sol.success, sol.how
    sol.x, sol.u, sol.multipliers          # states (N+1, 4), torques (N,), X6..X9 at the nodes

Modules: :mod:`expert.problem` (Problem, paper_problem), :mod:`expert.formulation` (G of eq. 50 / 75 and
its derivatives), :mod:`expert.discretization` (eq. 38-39, the banded Jacobian and the solver's
``Workspace``), :mod:`expert._kernels` (their compiled numba kernels), :mod:`expert.reference` (the NumPy
reference formulas the kernels are tested against), :mod:`expert.newton`
(damped Newton), :mod:`expert.globalization` (Newton for far-away starts), :mod:`expert.initial` (starts),
:mod:`expert.solver` (solve, Solution, SolverOptions), :mod:`expert.plotting` (figures), CLI in
``python -m expert``.  Issue 9: :mod:`expert.certificate` (second-order certificate, run on every solve),
:mod:`expert.free_time` (``Problem(T=None, T_bounds=...)``), :mod:`expert.limits` (``Problem(max_torque=...)``),
:mod:`expert.final_value` (``Problem(x0=(None, ...))``), :mod:`expert.limits_check` (env replay).
"""

from expert.problem import Problem, paper_problem
from expert.solver import STATUS_MEANING, Solution, SolverOptions, StartReport, solve

__all__ = ["Problem", "paper_problem", "solve", "Solution", "SolverOptions", "StartReport", "STATUS_MEANING"]
