"""The expert's optimal controls, replayed in the Gymnasium environments (the benchmark's core promise).

The expert solves the hat-function discretisation, whose dynamics rows are the implicit midpoint rule the
environments integrate with, so its control sequence must land on the target through ``gym.make`` at the same
N, with the reward summing to minus the expert's cost.
"""

import math

import gymnasium as gym
import numpy as np
import pytest

import rr_env
from expert import paper_problem, solve


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_paper_solutions_replay_through_gym_make(k):
    sol = solve(paper_problem(k))
    assert sol.success, sol.message
    env = gym.make(rr_env.ENV_IDS[rr_env.PAPER_TASK_PASSIVE[k]], task=k)
    env.reset(seed=0)
    base = env.unwrapped
    assert np.max(np.abs(sol.u)) <= base.max_torque  # the default torque limit covers the paper's optima
    fixed = [i for i, v in enumerate(base.task.xf) if v is not None and i not in sol.implied]
    # float64 actions: the env lands on the target to solver tolerance.
    env.reset(seed=0)
    for u in sol.u:
        _, _, _, _, info = env.step(np.array([u / base.max_torque], dtype=np.float64))
    assert np.all(np.abs(info["final_error"][fixed]) < 1e-9)
    # float32 actions (the action space's dtype) round the torque at ~6e-8 relative; the error follows.
    env.reset(seed=0)
    total = 0.0
    for k_step, u in enumerate(sol.u):
        _, reward, terminated, truncated, info = env.step(np.array([u / base.max_torque], dtype=np.float32))
        total += reward
        assert terminated == (k_step == len(sol.u) - 1) and not truncated
    assert np.all(np.abs(info["final_error"][fixed]) < 1e-5)
    assert info["success"] and not info["overspeed"]
    assert info["energy"] == pytest.approx(sol.cost, rel=1e-5)
    # The episode return is minus the energy plus a terminal penalty that is negligible at this accuracy.
    assert total == pytest.approx(-sol.cost, rel=1e-4)
    # With the torque in float64, the replay is the expert's own trajectory to solver tolerance.
    X = rr_env.integrators.rollout(base.params, base.passive, base.task.x0, sol.u, base.dt)
    assert np.max(np.abs(X - sol.x)) < 1e-6
    assert math.isclose(float(np.sum(sol.u**2) * base.dt), sol.cost, rel_tol=1e-12)
