"""The problem classes of the expert as variants over its core (as the method classes of ``scipy.integrate._ivp``
sit under ``solve_ivp``).

| module | problem class | what it adds to the core |
|--------|---------------|--------------------------|
| :mod:`expert.variants.limits` | ``Problem(max_torque=...)`` | ``|u| <= u_max`` by the paper's derivative multiplier and excess variable; continuation from the unconstrained optimum |
| :mod:`expert.variants.final_value` | ``Problem(x0=(None, ...))`` | free initial components, solved as the time-reversed initial-value problem |
| :mod:`expert.variants.free_time` | ``Problem(T=None, T_bounds=..., time_weight=...)`` | a 1-D search over the horizon, minimising ``J(T) + w T`` |
| :mod:`expert.variants.windings` | ``Problem(angles="modulo")`` | the lowest-energy winding of the target angles |
| :mod:`expert.variants.tolerance` | ``Problem(tolerance=...)`` | the least energy over the target's tolerance box (the optimum of the task the environments score) |

:func:`expert.solve` picks the variant from the problem (its table ``expert.solver.METHODS``; the windings wrap
the others: each winding's literal problem may itself be limited, final-value or free-time).  A variant never
imports the driver: it gets the solve of its sub-problems as an argument (``solve`` / ``solve_literal``, a
:class:`expert.solution.SolveFn`), so it builds on the core (:mod:`expert.problem`, :mod:`expert.solution`,
:mod:`expert.core.discretization`, :mod:`expert.core.formulation`, ...) only.  To call one directly, pass
:func:`expert.solve`::

    from expert import paper_problem, solve
    from expert.variants.free_time import solve_free_time
    r = solve_free_time(paper_problem(1, N=16), T_bounds=(0.5, 5.0), time_weight=1e4, solve=solve)
"""
