"""Observation features (wrapped angle errors, the mirror symmetry) and the learning reward's wrappers."""

import gymnasium as gym
import numpy as np
import pytest

import rr_env
from rr_env.sb3 import make_sb3_vec_env
from training.features import angle_errors, features, mirror_observations
from training.wrappers import RewardConfig, ShapedReward, VecShapedReward, potential

ENV = "RRPassiveShoulder-v0"


def test_features_give_wrapped_angle_errors():
    env = gym.make(ENV)
    obs, info = env.reset(seed=3)
    task = info["task"]
    x = env.unwrapped.state
    _, _, e = angle_errors(obs[None])
    assert e[0, 0] == 0.0  # theta1 free for the shoulder sampler
    assert e[0, 1] == pytest.approx(rr_env.tasks.wrap_angle(x[1] - task.xf[1]), abs=1e-5)
    assert features(obs).shape == (26,)


@pytest.mark.parametrize("env_id", ["RRPassiveShoulder-v0", "RRPassiveElbow-v0"])
def test_mirrored_rollout_is_the_rollout_of_the_mirrored_task(env_id):
    """The reflection (theta, dtheta, u) -> (-theta, -dtheta, -u) maps env rollouts to env rollouts, same energy."""
    env = gym.make(env_id)
    obs, info = env.reset(seed=5)
    task = info["task"]
    acts = np.random.default_rng(0).uniform(-0.05, 0.05, size=(task.N, 1)).astype(np.float32)
    runs = []
    for t, sign in (
        (task, 1.0),
        (
            rr_env.Task(tuple(-v for v in task.x0), tuple(None if v is None else -v for v in task.xf), task.T, task.N),
            -1.0,
        ),
    ):
        obs, _ = env.reset(options={"task": t})
        O = [obs]
        for a in acts:
            obs, _, term, trunc, info = env.step(sign * a)
            O.append(obs)
        runs.append((np.array(O), info["energy"]))
    mo, ma = mirror_observations(runs[0][0], acts[:1].repeat(len(runs[0][0]), 0))
    assert np.array_equal(mo, runs[1][0]) and np.array_equal(ma[:, 0], -acts[0, 0].repeat(len(mo)))
    assert runs[0][1] == runs[1][1] > 0
    # the features of the reflection are those of the reflected state (errors flip sign, |errors| stay)
    f0, f1 = features(runs[0][0], "invariant"), features(mo, "invariant")
    assert np.allclose(np.abs(f0), np.abs(f1), atol=1e-6) and not np.allclose(f0, f1)


def test_shaping_telescopes_and_vec_matches_single_env():
    """Potential-based shaping sums to -Phi(s0) whatever the actions; the VecEnv and Gymnasium forms agree."""
    cfg = RewardConfig(energy_scale=0.0, terminal="env", shaping_weight=1.0, gamma=1.0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.02, 0.02, (64, 2, 1))
    venv = VecShapedReward(make_sb3_vec_env(ENV, num_envs=2, seed=5), cfg)
    obs0 = venv.reset()
    phi0 = potential(obs0, cfg)
    total = np.zeros(2)
    for a in actions:
        _, r, done, infos = venv.step(a)
        total += r
    assert done.all()
    assert np.allclose(total, -phi0, atol=1e-4)  # energy_scale 0: the terminal term vanishes too
    single = ShapedReward(
        gym.make(ENV), energy_scale=0.01, terminal="log", success_bonus=1.0, shaping_weight=0.5, gamma=0.99
    )
    vec = VecShapedReward(
        make_sb3_vec_env(ENV, num_envs=1, seed=9),
        RewardConfig(energy_scale=0.01, terminal="log", success_bonus=1.0, shaping_weight=0.5, gamma=0.99),
    )
    single.reset(seed=9)
    vec.reset()
    for a in actions[:, :1]:
        _, r1, term, _, _ = single.step(a[0])
        _, r2, _, _ = vec.step(a)
        assert r1 == pytest.approx(float(r2[0]), rel=1e-4, abs=1e-5)
    assert term
