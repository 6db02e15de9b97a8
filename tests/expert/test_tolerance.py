"""expert.variants.tolerance: the least energy over the target's tolerance box (``Problem(tolerance=...)``).

The sensitivity dJ/dxf is the derivative of the optimal energy (finite differences of warm re-solves); the box
optimum is at most the exact one, lands inside the box (its replay passes the env's own test) and satisfies the
box's optimality conditions; on tasks where the exact target's optimum lies on a dear branch it finds the cheap
one that IPOPT finds on the same discretisation with box bounds; a warm solve from an agent's own controls
descends to the same optimum; and the input errors are precise."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import rr_env  # noqa: F401 - registers the environments
from expert import Problem, resolve, solve
from expert.solution import guess_from_controls
from expert.variants.tolerance import TOL_MARGIN, final_sensitivity
from rr_env.tasks import Task, TaskSampler
from training.suites import load_suite

TOL = (0.01, 0.01, 0.01, 0.01)


@pytest.fixture(scope="module")
def elbow_suite():
    return load_suite("elbow-heldout")


def _replay(env_id: str, task: Task, u: np.ndarray):
    env = gym.make(env_id)
    env.reset(options={"task": task})
    info = {}
    for uk in u:
        _, _, term, _, info = env.step(np.array([uk / env.unwrapped.max_torque]))  # float64: the torques exactly
        if term:
            break
    return info, float(env.unwrapped.energy)


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_the_final_sensitivity_is_the_derivative_of_the_optimal_energy(passive):
    task = TaskSampler(passive).sample_many(1, seed=3)[0]
    sol = solve(Problem.from_task(task, passive))
    lit = sol.problem
    g = final_sensitivity(sol)
    for i in range(4):
        if not lit.solver_fixed[i]:
            assert math.isnan(g[i])
            continue
        e = 1e-5
        J = []
        for sg in (1.0, -1.0):
            xf = list(lit.xf)
            xf[i] += sg * e
            J.append(resolve(dataclasses.replace(lit, xf=tuple(xf)), sol).cost)
        fd = (J[0] - J[1]) / (2 * e)
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-6 * max(1.0, sol.cost))


def _check_box_optimum(box_sol, task, passive, env_id, J_exact):
    assert box_sol.success and box_sol.cost <= J_exact * (1 + 1e-12)
    lit = box_sol.problem
    assert lit.tolerance == TOL and lit.angles == "literal"
    err = box_sol.x[-1] - np.array([np.nan if v is None else v for v in lit.xf])
    fixed = np.array(lit.fixed)
    assert np.all(np.abs(err[fixed]) <= np.array(TOL)[fixed] * (1 - TOL_MARGIN) * (1 + 1e-9))
    info, energy = _replay(env_id, task, box_sol.u)
    assert info["success"], "the env's own test must accept the box optimum's replay"
    assert energy == pytest.approx(box_sol.cost, rel=1e-9)
    t = box_sol.info["tolerance"]
    assert t["J_exact"] == pytest.approx(J_exact, rel=1e-12)
    # optimality of the box: on a face, dJ/dxf points out of the box (moving inward costs); freed: inside
    for f, g in zip(t["faces"], [t["sensitivity"][i] for i in range(4) if lit.fixed[i]]):
        assert f in (-1, 0, 1)
        assert f * g <= 1e-9 * max(1.0, box_sol.cost) / 0.01


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_the_box_optimum_lands_in_the_box_below_the_exact_optimum_and_the_env_accepts_it(passive):
    env_id = rr_env.ENV_IDS[passive]
    for task in TaskSampler(passive).sample_many(1, seed=11):
        exact = solve(Problem.from_task(task, passive))
        box = solve(Problem.from_task(task, passive, tolerance=TOL))
        _check_box_optimum(box, task, passive, env_id, exact.cost)
        assert box.local_minimum is not False
        assert box.cost < exact.cost  # a fixed target component can always move toward a cheaper end


def _cheap_branch(elbow_suite, cm, k):
    task = elbow_suite.tasks[k]
    box = solve(Problem.from_task(task, "elbow", tolerance=TOL))
    _check_box_optimum(box, task, "elbow", "RRPassiveElbow-v0", elbow_suite.references[k].J_star)
    lit = box.problem
    r = cm.solve_casadi("elbow", task.x0, list(lit.xf), task.T, task.N, xf_tol=TOL)
    assert r.success
    # IPOPT relaxes each bound outward by 1e-8 (its bound_relax_factor), the expert's box lies 1e-10 rad inside:
    # on these small energies (dJ/dxf ~ 1e2 J/rad) that is a few 1e-6 relative in IPOPT's favour
    assert box.cost <= r.cost * (1 + 1e-5)
    assert box.cost < 0.1 * box.info["tolerance"]["J_exact"]


def test_where_the_exact_optimum_is_dear_the_box_optimum_is_the_cheap_branch_ipopt_finds(elbow_suite, cm):
    """A held-out elbow task whose exact optimum lies on a dear branch (453.6 J): the box's optimum is a cheap
    one (8.14 J), which IPOPT (box bounds on the final state, from the straight line) finds too."""
    _cheap_branch(elbow_suite, cm, 123)


@pytest.mark.slow
def test_a_cheap_branch_found_only_from_the_boxs_corners(elbow_suite, cm):
    """Task 13: a descent from the exact optimum (232.8 J) stalls at 146 J; from the corners' optima 1.49 J."""
    _cheap_branch(elbow_suite, cm, 13)


def test_a_warm_solve_from_an_agents_controls_descends_into_the_box(elbow_suite):
    task = elbow_suite.tasks[0]
    cold = solve(Problem.from_task(task, "elbow", tolerance=TOL))
    lit = cold.problem
    # an "agent" that spends more: the optimum of a target off the box's centre, lands inside the box
    off = dataclasses.replace(lit, xf=tuple(v + 0.004 for v in lit.xf), tolerance=None)
    agent = resolve(off, cold)
    guess = guess_from_controls(lit.exact(), agent.u)
    warm = resolve(Problem.from_task(task, "elbow", tolerance=TOL), guess)
    assert warm.success and warm.info["tolerance"]["J_exact"] is None
    assert warm.cost == pytest.approx(cold.cost, rel=1e-9)
    assert warm.cost <= agent.cost


def test_a_start_already_in_the_box_costs_nothing():
    x0 = (0.3, -1.0, 0.0, 0.0)
    p = Problem("elbow", x0, (0.305, -1.004, 0.0, 0.0), tolerance=TOL)
    sol = solve(p)
    assert sol.success and sol.cost == 0.0 and np.all(sol.u == 0.0)
    np.testing.assert_allclose(sol.x[-1], x0)


def test_tolerance_input_errors():
    base = dict(passive="elbow", x0=(0, 0, 0, 0), xf=(1, 0, 0, 0))
    for bad, match in (
        ((0.0, 0.01, 0.01, 0.01), r"in \(0, 1\]"),
        ((0.01,) * 3, "4 numbers"),
        ((2.0,) * 4, r"in \(0, 1\]"),
        ("abcd", "4 numbers"),
        ((math.nan,) * 4, r"in \(0, 1\]"),
    ):
        with pytest.raises(ValueError, match=match):
            Problem(**base, tolerance=bad)
    with pytest.raises(ValueError, match="free final time"):
        Problem(**{**base, "T": None}, T_bounds=(0.5, 2.0), tolerance=TOL)
    with pytest.raises(ValueError, match="free initial"):
        Problem("elbow", (None, 0, 0, 0), (1, 0, 0, 0), tolerance=TOL)
    p = Problem(**base, tolerance=TOL)
    assert Problem.from_dict(p.to_dict()) == p and p.exact().tolerance is None
    assert "within +-(0.01, 0.01, 0.01, 0.01)" in p.describe()
