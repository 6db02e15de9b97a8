"""expert.solve's table of methods (expert.solver.METHODS)."""

import dataclasses
import math

import pytest

from expert import Problem, paper_problem, solve, solver

PI = math.pi
P1 = paper_problem(1, N=8)


@pytest.mark.parametrize(
    "problem, key",
    [
        (P1, "plain"),
        (dataclasses.replace(P1, max_torque=300.0), "limited"),
        (
            Problem("elbow", (0.0, -PI / 2, None, 0.0), (PI / 2, -PI / 2, 0.0, 0.0), N=8, angles="literal"),
            "final_value",
        ),
        (
            Problem(
                "elbow",
                (0.0, -PI / 2, None, 0.0),
                (PI / 2, -PI / 2, 0.0, 0.0),
                T=None,
                T_bounds=(0.5, 2.0),
                N=8,
                max_torque=300.0,
                angles="literal",
            ),
            "free_time",
        ),
        (dataclasses.replace(P1, T=None, T_bounds=(0.5, 2.0), max_torque=300.0), "free_time"),
    ],
)
def test_each_problem_class_picks_its_method(problem, key):
    assert solver.problem_class(problem) == key
    assert list(solver.METHODS) == ["free_time", "final_value", "limited", "plain"]
    assert [k for k, m in solver.METHODS.items() if m.canonical_units] == ["limited", "plain"]


def test_the_plain_method_is_certified_and_the_multistart_alone_is_not():
    from expert.core.multistart import solve_plain

    sol = solve(P1)
    bare = solve_plain(P1)
    assert sol.cost == bare.cost and sol.local_minimum is True and bare.local_minimum is None
    with pytest.raises(ValueError, match="use expert.solve"):
        solve_plain(dataclasses.replace(P1, max_torque=300.0))
