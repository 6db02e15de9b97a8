"""Final-value problems: free initial components, transversality at t = 0, both variants,
cross-checked against CasADi + IPOPT with the free initial components as free variables; the env replay."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import expert.__main__ as expert_cli
import rr_env
from expert import Problem, Solution, solve
from expert.variants.final_value import env_task, node0_transversality, reverse
from rr_env.integrators import rollout

PI = math.pi
ELBOW = Problem("elbow", x0=(0.0, -PI / 2, None, 0.0), xf=(PI / 2, -PI / 2, 0.0, 0.0), N=32, angles="literal")
SHOULDER = Problem("shoulder", x0=(None, 0.0, None, 0.0), xf=(0.3, PI, 0.0, 0.0), N=32, angles="literal")


@pytest.mark.parametrize("p", [ELBOW, SHOULDER], ids=["elbow", "shoulder"])
def test_final_value_problem_meets_transversality_at_t0_and_ipopt(p, cm):
    sol = solve(p)
    assert sol.success and sol.local_minimum is True, sol.message
    free = [i for i, v in enumerate(p.x0) if v is None]
    fixed = [i for i, v in enumerate(p.x0) if v is not None]
    np.testing.assert_allclose(sol.x[0, fixed], np.array(p.x0, dtype=object)[fixed].astype(float), atol=1e-12)
    r0 = node0_transversality(sol)
    assert np.max(np.abs(r0[free])) < 1e-8 * (1 + np.max(np.abs(sol.u)))
    # replayed forwards from the solved initial state it reaches the target
    X = rollout(p.params, p.passive, sol.x[0], sol.u, p.h)
    imposed = [i for i in range(4) if i not in sol.implied]
    assert np.max(np.abs(X[-1, imposed] - np.array(p.xf)[imposed])) < 1e-8
    assert sol.cost == pytest.approx(p.h * np.sum(sol.u**2), rel=1e-12)
    # IPOPT on the same transcription with the free initial components free, from a perturbed expert start
    r = cm.solve_problem(p, x_guess=sol.x + 0.05, u_guess=sol.u * 1.1)
    assert r.success and r.cost == pytest.approx(sol.cost, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(r.x[0], sol.x[0], atol=1e-5)


def test_elbow_numbers_and_env_replay():
    p = dataclass_N(ELBOW, 64)
    sol = solve(p)
    assert sol.success
    assert sol.x[0, 2] == pytest.approx(1.62, abs=0.05) and sol.cost < 34528.7  # below problem 1 (dtheta1(0) = 0)
    task = env_task(sol)
    env = gym.make(rr_env.ENV_IDS["elbow"], task=task)
    env.reset(seed=0)
    for u in sol.u:
        *_, info = env.step(np.array([u / env.unwrapped.max_torque], dtype=np.float64))
    assert np.max(np.abs(info["final_error"])) < 1e-8 and info["energy"] == pytest.approx(sol.cost, rel=1e-9)
    back = Solution.from_dict(json.loads(json.dumps(sol.to_dict())))
    assert back.problem == p and back.info["final_value"]["x0"] == sol.x[0].tolist()


def dataclass_N(p, N):
    return p.with_N(N)


def test_final_value_problem_validation():
    with pytest.raises(ValueError, match="free components at both ends"):
        Problem("elbow", x0=(0, 0, None, 0), xf=(1, 1, None, 0))
    with pytest.raises(ValueError, match="x0\\[1\\]"):
        Problem("elbow", x0=(0, "a", None, 0), xf=(1, 1, 0, 0))
    with pytest.raises(ValueError, match="is no env Task"):
        ELBOW.task()
    assert ELBOW.final_value and not reverse(ELBOW).final_value
    assert Problem.from_dict(json.loads(json.dumps(ELBOW.to_dict()))) == ELBOW


def test_cli_accepts_free_initial_components(capsys):
    code = expert_cli.main(
        [
            "solve",
            "--passive",
            "elbow",
            "--x0",
            "0",
            "-1.5707963",
            "free",
            "0",
            "--xf",
            "1.5707963",
            "-1.5707963",
            "0",
            "0",
            "--N",
            "16",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "free" in out and "x(0) = (" in out
