"""expert.solve's table of methods (expert.solver.METHODS) and the deprecated aliases of the old module paths."""

import dataclasses
import math

import pytest

import expert
from expert import Problem, paper_problem, solve
from expert import final_value as old_final_value
from expert import free_time as old_free_time
from expert import limits as old_limits
from expert import solver
from expert import windings as old_windings
from expert.solution import STATUS_MEANING, Solution, SolverOptions, StartReport
from expert.variants import final_value, free_time, limits, windings

PI = math.pi
P1 = paper_problem(1, N=8)


@pytest.mark.parametrize("problem, key", [
    (P1, "plain"),
    (dataclasses.replace(P1, max_torque=300.0), "limited"),
    (Problem("elbow", (0.0, -PI / 2, None, 0.0), (PI / 2, -PI / 2, 0.0, 0.0), N=8, angles="literal"), "final_value"),
    (Problem("elbow", (0.0, -PI / 2, None, 0.0), (PI / 2, -PI / 2, 0.0, 0.0), T=None, T_bounds=(0.5, 2.0), N=8,
             max_torque=300.0, angles="literal"), "free_time"),
    (dataclasses.replace(P1, T=None, T_bounds=(0.5, 2.0), max_torque=300.0), "free_time"),
])
def test_each_problem_class_picks_its_method(problem, key):
    assert solver.problem_class(problem) == key
    assert list(solver.METHODS) == ["free_time", "final_value", "limited", "plain"]
    assert [k for k, m in solver.METHODS.items() if m.canonical_units] == ["limited", "plain"]


def test_the_plain_method_is_certified_and_the_multistart_alone_is_not():
    from expert.multistart import solve_plain

    sol = solve(P1)
    bare = solve_plain(P1)
    assert sol.cost == bare.cost and sol.local_minimum is True and bare.local_minimum is None
    with pytest.raises(ValueError, match="use expert.solve"):
        solve_plain(dataclasses.replace(P1, max_torque=300.0))


def test_the_old_names_are_the_new_objects():
    assert expert.Solution is Solution and expert.SolverOptions is SolverOptions and expert.StartReport is StartReport
    assert solver.Solution is Solution and solver.STATUS_MEANING is STATUS_MEANING
    assert old_windings.search is windings.search and old_windings.lower_bound is windings.lower_bound
    assert old_final_value.env_task is final_value.env_task and old_final_value.reverse is final_value.reverse
    assert old_free_time.FreeTimeOptions is free_time.FreeTimeOptions and old_limits.NL == limits.NL


def test_the_deprecated_conveniences_solve_as_expert_solve():
    fv = Problem("elbow", (0.0, -PI / 2, None, 0.0), (PI / 2, -PI / 2, 0.0, 0.0), N=8, angles="literal")
    assert old_final_value.solve_final_value(fv).cost == solve(fv).cost
    lim = dataclasses.replace(P1, max_torque=0.9 * float(max(abs(solve(P1).u))))
    a, b = old_limits.solve_limited(lim), solve(lim)
    assert a.success and a.cost == b.cost and a.info["limits"] == b.info["limits"]
    with pytest.raises(ValueError, match="max_torque set"):
        old_limits.solve_limited(P1)
    opts = old_free_time.FreeTimeOptions(n_scan=3)
    r = old_free_time.solve_free_time(P1, (0.5, 2.0), 1e4, opts)
    new = free_time.solve_free_time(P1, (0.5, 2.0), 1e4, opts, solve=solve)
    assert r.success and (r.T, r.cost, r.curve) == (new.T, new.cost, new.curve)
