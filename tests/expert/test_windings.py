"""Target angles modulo 2 pi (expert.variants.windings): the expert's optimum is the optimum of the task the env scores."""

import dataclasses
import json
import math

import gymnasium as gym
import numpy as np
import pytest

import rr_env
from expert import Problem, Solution, SolverOptions, paper_problem, solve
from expert.variants.windings import literal, lower_bound, nearest, plan, relevant
from rr_env import Task, TaskSampler

PI = math.pi


def _replay(env_id: str, task: Task, u: np.ndarray) -> dict:
    env = gym.make(env_id)
    env.reset(options={"task": task})
    mt = env.unwrapped.max_torque
    info = {}
    for uk in u:
        _, _, term, _, info = env.step(np.array([uk / mt]))
        if term:
            break
    return info


def test_task_angles_default_to_the_envs_scoring_and_round_trip():
    t = Task((0.0, 0.0, 0.0, 0.0), (1.0, 2.0, 0.0, 0.0))
    assert t.angles == "modulo" and Task.from_dict(t.to_dict()) == t
    assert Task.from_dict({"x0": [0, 0, 0, 0], "xf": [1, 2, 0, 0]}).angles == "modulo"
    lit = t.literal((1, -1))
    assert lit.angles == "literal" and lit.xf[:2] == pytest.approx((1.0 + 2 * PI, 2.0 - 2 * PI))
    assert rr_env.paper_task(1).angles == "literal" and paper_problem(3).angles == "literal"
    with pytest.raises(ValueError, match="angles"):
        Task((0, 0, 0, 0), (1, 2, 0, 0), angles="mod")
    with pytest.raises(ValueError, match="free target angle"):
        Task((0, 0, 0, 0), (None, 2, 0, 0)).literal((1, 0))
    p = Problem.from_task(t, "elbow")
    assert p.angles == "modulo" and Problem.from_dict(p.to_dict()) == p and p.task() == t


def test_the_env_scores_a_modulo_task_modulo_and_a_literal_task_as_written():
    task = TaskSampler("elbow").sample_many(1, 101)[0]
    sol = solve(Problem.from_task(task, "elbow"))
    assert sol.success and sol.winding == (1, -1)
    assert sol.problem.angles == "literal" and sol.problem.xf[0] == pytest.approx(task.xf[0] + 2 * PI)
    info = _replay(rr_env.ENV_IDS["elbow"], task, sol.u)  # the sampler's task: modulo
    assert info["success"] and np.max(np.abs(info["final_error"])) < 1e-6
    assert info["energy"] == pytest.approx(sol.cost, rel=1e-9)
    info = _replay(rr_env.ENV_IDS["elbow"], task.literal(), sol.u)  # the same target, literally: one turn off
    assert not info["success"] and abs(info["final_error"][0]) == pytest.approx(2 * PI, abs=1e-6)
    info = _replay(rr_env.ENV_IDS["elbow"], sol.problem.task(), sol.u)  # the winding reached, literally
    assert info["success"]


# Tasks where the cheaper winding is known (benchmarks/windings_check.py solves every winding of the suites).
KNOWN = [
    # (passive, task, winding, J*, literal J): rest-to-rest elbow moves where the shoulder turns and the passive
    # link keeps its orientation, once and three times; a spinning passive-shoulder start that stops one turn on.
    ("elbow", TaskSampler("elbow").sample_many(1, 101)[0], (1, -1), 2483.306, 8686.83),
    ("elbow", TaskSampler("elbow").sample_many(2, 101)[1], (3, -3), 7041.223, 31198.9),
    ("shoulder", TaskSampler("shoulder").sample_many(2, 12345)[1], (0, 1), 0.380235, 12.8),
    # an elbow target near +-pi: the nearest winding of theta2 is one turn back
    ("elbow", Task((0.0, -PI + 0.05, 0.0, 0.0), (0.3, PI - 0.05, 0.0, 0.0), T=1.5), (0, -1), 1197.019, 104469.7),
]


@pytest.mark.parametrize("passive, task, winding, J, J_literal", KNOWN, ids=["elbow-1", "elbow-3", "shoulder", "pi"])
def test_the_cheaper_winding_is_found(passive, task, winding, J, J_literal):
    sol = solve(Problem.from_task(task, passive))
    assert sol.success and sol.winding == winding and sol.cost == pytest.approx(J, rel=1e-6)
    lit = solve(Problem.from_task(task.literal(), passive))
    assert lit.success and lit.cost > sol.cost and lit.cost == pytest.approx(J_literal, rel=0.01)
    info = _replay(rr_env.ENV_IDS[passive], task, sol.u)
    assert info["success"] and info["energy"] == pytest.approx(sol.cost, rel=1e-9)
    assert json.loads(json.dumps(sol.to_dict()))["winding"] == list(winding)
    assert Solution.from_dict(sol.to_dict()).winding == winding


@pytest.mark.parametrize("passive, seed", [("elbow", 5), ("shoulder", 6)])
def test_the_optimum_is_at_most_the_literal_and_every_neighbouring_winding(passive, seed):
    """J* <= the cold solve at the literal target and at each of its 8 (elbow) / 2 (shoulder) neighbours."""
    for task in TaskSampler(passive).sample_many(2, seed):
        sol = solve(Problem.from_task(task, passive))
        assert sol.success
        ks = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)] if passive == "elbow" else [(0, -1), (0, 0), (0, 1)]
        for k in ks:
            other = solve(Problem.from_task(task.literal(k), passive))
            assert not other.success or sol.cost <= other.cost * (1 + 1e-9), (k, sol.winding, sol.cost, other.cost)


def test_lower_bounds_hold_and_prune():
    """The bounds are below every solved winding's energy, and they exclude the far windings."""
    for passive, task, winding, J, _ in KNOWN[:3]:
        p = Problem.from_task(task, passive)
        steps = [(k, -k) for k in range(-2, 5)] if passive == "elbow" else [(0, k) for k in range(-2, 3)]
        for k in steps:
            lp = literal(p, k)
            s = solve(lp, options=SolverOptions(n_starts=7))
            if s.success:
                assert lower_bound(lp) <= s.cost, (passive, k)
        far = (winding[0] + 8, winding[1] - 8) if passive == "elbow" else (0, winding[1] + 4)
        assert lower_bound(literal(p, far)) > 2.0 * J
    assert lower_bound(Problem("elbow", (0, 0, 0, 0), (None, 1.0, 0, 0), angles="literal")) == 0.0  # no bound
    sol = solve(Problem.from_task(KNOWN[2][1], "shoulder"))
    assert sol.info["windings"]["pruned"], "the shoulder's bound excludes windings without solving them"


def test_a_warm_start_continues_in_the_winding_of_its_guess():
    passive, task, winding, _, _ = KNOWN[0]
    base = solve(Problem.from_task(task, passive))
    near = Task(task.x0, (task.xf[0] + 0.02, task.xf[1] - 0.02, 0.0, 0.0), task.T)
    p = Problem.from_task(near, passive)
    assert nearest(p, base.x[-1]) == winding
    warm = solve(p, guess=base)
    assert warm.success and warm.winding == winding and warm.how.startswith("warm start")
    assert warm.cost == pytest.approx(solve(Problem.from_task(near.literal(winding), passive)).cost, rel=1e-8)


def test_which_angles_have_a_winding():
    assert relevant(Problem.from_task(TaskSampler("elbow").sample_many(1, 0)[0], "elbow")) == (0, 1)
    assert relevant(Problem.from_task(TaskSampler("shoulder").sample_many(1, 0)[0], "shoulder")) == (1,)
    assert relevant(paper_problem(1)) == ()  # literal
    p3 = dataclasses.replace(paper_problem(3), angles="modulo")  # theta1 free, theta2 fixed
    assert relevant(p3) == (1,)
    fv = Problem("elbow", (0.0, None, 0.0, 0.0), (1.0, 0.5, 0.0, 0.0))  # theta2(0) free: no winding of theta2
    assert relevant(fv) == (0,)
    assert plan(Problem.from_task(KNOWN[0][1], "elbow")).directions == ((1, -1),)


def test_the_paper_problems_keep_their_literal_targets():
    sol = solve(paper_problem(1))
    assert sol.winding == (0, 0) and sol.cost == pytest.approx(34528.676, rel=1e-6)
    assert "windings" not in sol.info
