"""Final-value problems: free initial components, transversality at t = 0 (paper Sections 1 and 4), by time reversal.

    from math import pi
    from expert import Problem, solve
    from expert.variants.final_value import env_task
    p = Problem("elbow", x0=(0, -pi/2, None, 0), xf=(pi/2, -pi/2, 0, 0))   # dtheta1(0) free
    sol = solve(p)              # sol.x[0] is the full initial state, sol.info["final_value"]
    task = env_task(sol)        # an rr_env Task with that x0: gym.make(..., task=task) replays sol.u

## Method

A final-value problem fixes the whole target ``xf`` and leaves some initial components free; the optimum
satisfies the transversality condition ``G_X'_i = 0`` at ``t = 0`` (eq. 23 at the other end) for every free
initial component ``i``; discretely, ``-G_X'_i(0) + h/2 G_X_i(0) = 0`` on the first interval (the derivative of
``I_h`` with respect to the free node-0 value, as eq. 39 is at node N).

The arm without gravity and friction is time reversible, and so is the implicit midpoint rule: with
``R = diag(1, 1, -1, -1)``, ``x~_j = R x_{N-j}``, ``u~_k = u_{N-1-k}`` maps discrete trajectories onto discrete
trajectories with the same energy, the dynamics rows c1, c2 onto themselves and the kinematic rows c3, c4
onto minus themselves (so ``lam~ = S lam`` reversed, ``S = diag(1, 1, -1, -1)``).  The discrete functional
``I_h`` of the final-value problem is therefore that of the **reversed initial-value problem**
(``x0~ = R xf``, ``xf~ = R x0`` with the same free components) composed with this linear bijection of the
unknowns (X5..X9 enter only through differences, so their normalisation at either end does not matter), and
its stationary points, transversality at ``t = 0`` included, are the reversed problem's, transversality at
``t = T`` included.  :func:`solve_final_value` solves the reversed problem with the ``solve`` passed in (:func:`expert.solve` passes
its own: default initialiser, torque limits and free final time as for any problem) and maps the Solution back; the second-order
certificate carries over (a congruence preserves the inertia).  ``tests/expert/test_final_value.py`` checks the
node-0 transversality residual of the mapped solution directly, and the optimum against CasADi + IPOPT with the
free initial components as free variables.

Free components at both ends at once are not supported (``ValueError``).

## The environments

The envs need a full initial state.  A solved final-value problem has one: ``sol.x[0]``.
:func:`env_task` returns the :class:`rr_env.tasks.Task` from it to ``xf`` (the same T and N), on which the
solution's torques replay like those of any boundary-value problem.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from expert.core import formulation as fm
from expert.problem import TIME_REVERSAL, Problem, time_reversed
from expert.solution import Solution, SolveFn, SolverOptions
from rr_env.tasks import Task

__all__ = ["reverse", "solve_final_value", "env_task", "node0_transversality", "R"]

R = TIME_REVERSAL
"""Time reversal of a state: angles kept, velocities negated (:data:`expert.problem.TIME_REVERSAL`)."""
_S = R
"""Signs of the multiplier rates lam1..lam4 under time reversal (kinematic rows change sign)."""

reverse = time_reversed
"""The time-reversed problem of a final-value problem (:func:`expert.problem.time_reversed`)."""


def _back(sol_r: Solution, problem: Problem) -> Solution:
    """The reversed problem's Solution mapped back onto the final-value ``problem``."""
    p = (
        dataclasses.replace(problem, T=sol_r.problem.T, T_bounds=None, time_weight=0.0)
        if problem.T is None
        else problem
    )
    x = (sol_r.x * R)[::-1].copy()
    u = sol_r.u[::-1].copy()
    lam = (sol_r.lam * _S)[::-1].copy()
    h = p.h
    mult = np.zeros((p.N + 1, 4))
    mult[1:] = np.cumsum(h * lam, axis=0)
    info = {
        **sol_r.info,
        "final_value": {
            "x0": x[0].tolist(),
            "free_initial": [i for i, v in enumerate(problem.x0) if v is None],
            "reversed_problem": sol_r.problem.describe(),
            "message": "solved as the time-reversed initial-value problem; x0 = the solved initial state",
        },
    }
    if "on_limit" in info:
        info["on_limit"] = list(info["on_limit"])[::-1]
    if "limits" in info and "nu" in info["limits"]:
        info["limits"] = {**info["limits"], "nu": list(info["limits"]["nu"])[::-1]}
    # the reversed problem's implied final components are initial components here: reported by index
    err = tuple(float(e) * float(R[i]) for i, e in zip(sol_r.implied, sol_r.implied_error))
    return dataclasses.replace(
        sol_r,
        problem=p,
        t=p.t,
        x=x,
        u=u,
        lam=lam,
        multipliers=mult,
        implied=sol_r.implied,
        implied_error=err,
        how="time reversal (final-value problem): " + sol_r.how,
        info=info,
    )


def solve_final_value(
    problem: Problem, *, guess: Solution | None = None, options: SolverOptions | None = None, solve: SolveFn
) -> Solution:
    """Solve a final-value ``problem`` (module docstring): ``solve`` solves its time reversal (an initial-value
    problem; :func:`expert.solve` passes its own literal solve, so a torque limit or a free final time of the
    reversed problem is handled as for any problem); ``guess``: a Solution of this problem (it is reversed)."""
    rev = reverse(problem)
    g = None
    if guess is not None:
        g = (
            dataclasses.replace(
                guess,
                problem=reverse(guess.problem) if guess.problem.final_value else guess.problem,
                x=(guess.x * R)[::-1].copy(),
                u=guess.u[::-1].copy(),
                lam=(guess.lam * _S)[::-1].copy(),
            )
            if guess.problem.final_value
            else guess
        )
    return _back(solve(rev, guess=g, options=options), problem)


def env_task(sol: Solution) -> Task:
    """The env :class:`~rr_env.tasks.Task` of a solved problem: ``x0`` = the solution's initial state (full), the
    problem's target, T and N (for a final-value problem the way to replay it in ``gym.make(..., task=...)``)."""
    p = sol.problem
    return Task(x0=tuple(float(v) for v in sol.x[0]), xf=p.xf, T=p.T, N=p.N, angles=p.angles)


def node0_transversality(sol: Solution) -> np.ndarray:
    """``-G_X'(0) + h/2 G_X(0)`` of the original (not reversed) hat-function system on the first interval (9,).

    The components of a free initial state must vanish there (the transversality conditions at t = 0); a check
    of a solved final-value problem that does not go through the time reversal.
    """
    p = sol.problem
    X = np.zeros((p.N + 1, 9))
    X[:, :4] = sol.x
    X[1:, 4] = np.cumsum(p.h * sol.u)
    X[:, 5:] = sol.multipliers
    z = np.hstack([0.5 * (X[0] + X[1]), (X[1] - X[0]) / p.h])[None]
    g = fm.gradient(fm.coefficients(p.params, p.passive), z)[0]
    return -g[9:] + 0.5 * p.h * g[:9]
