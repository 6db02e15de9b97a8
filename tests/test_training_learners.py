"""Smoke runs of BC, DAgger and PPO end to end (train, save, load, evaluate) at tiny size, and the wrappers."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import rr_env
from rr_env import TaskSampler
from training import load_agent
from training.bc import BCConfig, demonstrations_from_references, fit_bc, step_weights, train_bc
from training.dagger import DAggerConfig, beta_schedule, train_dagger
from training.evaluate import evaluate_suite
from training.features import angle_errors, features, mirror_observations
from training.suites import optimal_references
from training.wrappers import RewardConfig, ShapedReward, VecShapedReward, potential

ENV = "RRPassiveShoulder-v0"
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def refs():
    return optimal_references(TaskSampler("shoulder").sample_many(8, seed=11), ENV, cache_dir=None)


def test_bc_train_save_load_evaluate(tmp_path, refs):
    demos = demonstrations_from_references(ENV, refs)
    assert len(demos) == 8 * 64 and demos.n_episodes == 8
    # the demonstrations are the optimal controls
    assert np.allclose(demos.actions[:64, 0] * 400.0, refs[0].u_star, rtol=1e-6, atol=1e-5)
    agent, hist = train_bc(demos, BCConfig(env_id=ENV, hidden=(32, 32), epochs=30, patience=5), tmp_path / "bc")
    assert hist["val_steps"] > 0 and hist["epochs_run"] <= 30
    assert min(hist["val_loss"]) == hist["best_val_loss"]
    loaded = load_agent(tmp_path / "bc", env_id=ENV)
    obs = demos.obs[:50]
    assert np.array_equal(agent.predict(obs)[0], loaded.predict(obs)[0])
    meta = json.loads((tmp_path / "bc" / "agent.json").read_text())
    assert meta["kind"] == "bc" and meta["feature_kind"] == "terminal"
    assert json.loads((tmp_path / "bc" / "config.json").read_text())["bc"]["hidden"] == [32, 32]
    res = evaluate_suite(loaded, "shoulder-heldout", 4)
    assert res.aggregate["n_tasks"] == 4 and res.agent["kind"] == "bc"


def test_dagger_aggregates_closed_loop_labels(tmp_path, refs):
    demos = demonstrations_from_references(ENV, refs)
    cfg = DAggerConfig(bc=BCConfig(env_id=ENV, hidden=(32, 32), epochs=10, patience=3), rounds=2,
                       episodes_per_round=3, beta0=0.5, beta_decay=0.5, finetune_epochs=3)
    assert beta_schedule(cfg) == [0.5, 0.25]
    agent, hist = train_dagger(demos, cfg, refs, tmp_path / "dagger")
    rounds = hist["rounds"]
    assert [r["round"] for r in rounds] == [0, 1, 2]
    assert rounds[1]["samples"] == len(demos) + rounds[1]["new_samples"] and rounds[2]["samples"] > rounds[1]["samples"]
    assert 0.2 < rounds[1]["expert_step_fraction"] < 0.8
    # only states inside the closed-loop expert's trusted region are labelled
    assert 0.0 < rounds[1]["label_fraction"] <= 1.0
    assert rounds[1]["new_samples"] == round(rounds[1]["label_fraction"] * 3 * 64)
    loaded = load_agent(tmp_path / "dagger", env_id=ENV)
    assert loaded.kind == "dagger"
    assert evaluate_suite(loaded, "shoulder-heldout", 3).aggregate["n_tasks"] == 3


def test_ppo_train_resume_load_evaluate(tmp_path):
    from training.ppo import PPOConfig, train_ppo

    ov = {"n_envs": 8, "n_steps": 64, "batch_size": 256, "n_epochs": 1,
          "policy_kwargs": {"net_arch": {"pi": [16], "vf": [16]}}}
    cfg = PPOConfig(env_id=ENV, out=str(tmp_path / "ppo"), total_timesteps=512, overrides=ov, eval_freq=512,
                    eval_tasks=3, checkpoint_freq=512, progress_bar=False)
    r1 = train_ppo(cfg)
    assert r1.timesteps == 512 and (tmp_path / "ppo" / "checkpoints").is_dir()
    assert [c["timesteps"] for c in r1.curve] == [0, 512]
    cfg2 = PPOConfig(**{**cfg.__dict__, "total_timesteps": 1024, "resume": True})
    r2 = train_ppo(cfg2)
    assert r2.timesteps == 1024 and r2.curve[-1]["timesteps"] == 1024
    assert list((tmp_path / "ppo" / "tb").iterdir())
    agent = load_agent(tmp_path / "ppo", env_id=ENV)
    obs = np.zeros((5, 18), dtype=np.float32)
    obs[:, 16] = 1.0
    a, _ = agent.predict(obs)
    assert np.array_equal(a, r2.agent.predict(obs)[0]) and np.all(np.abs(a) <= 0.05 + 1e-12)  # ActionScale 0.05
    assert evaluate_suite(agent, "shoulder-heldout", 3).aggregate["n_tasks"] == 3


def test_dagger_starts_from_a_given_bc_agent(tmp_path, refs):
    demos = demonstrations_from_references(ENV, refs)
    bc, _ = train_bc(demos, BCConfig(env_id=ENV, hidden=(16,), epochs=3, patience=3, feature_kind="invariant"),
                     tmp_path / "bc")
    cfg = DAggerConfig(bc=BCConfig(env_id=ENV), rounds=0, initial=str(tmp_path / "bc"))
    agent, hist = train_dagger(demos, cfg, refs, tmp_path / "dagger")
    assert hist["rounds"][0]["initial"] == str(tmp_path / "bc") and agent.kind == "dagger"
    assert agent.feature_kind == "invariant"  # the refits keep the initial network's features
    assert np.array_equal(agent.predict(demos.obs[:20])[0], bc.predict(demos.obs[:20])[0])
    with pytest.raises(ValueError, match="trained on"):
        train_dagger(demos, DAggerConfig(bc=BCConfig(env_id="RRPassiveElbow-v0"), rounds=0,
                                         initial=str(tmp_path / "bc")), refs)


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
    for t, sign in ((task, 1.0), (rr_env.Task(tuple(-v for v in task.x0), tuple(None if v is None else -v for v in task.xf),
                                                task.T, task.N), -1.0)):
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


def test_step_weights_mark_the_last_steps_of_each_episode(refs):
    demos = demonstrations_from_references(ENV, refs)
    w = step_weights(demos.obs, 4, 20.0)
    per_episode = w[:, 0].reshape(8, 64)
    assert np.all(per_episode[:, -4:] == 20.0) and np.all(per_episode[:, :-4] == 1.0)
    assert np.all(step_weights(demos.obs, 4, 1.0) == 1.0)
    with pytest.raises(ValueError, match="final_steps_weight"):
        BCConfig(final_steps_weight=0.0)


def test_bc_mirror_doubles_the_training_split(refs):
    demos = demonstrations_from_references(ENV, refs)
    cfg = dict(env_id=ENV, hidden=(16,), epochs=2, patience=2)
    _, plain = fit_bc(demos, BCConfig(**cfg, mirror=False))
    _, mirrored = fit_bc(demos, BCConfig(**cfg, mirror=True))
    assert mirrored["train_steps"] == 2 * plain["train_steps"] and mirrored["val_steps"] == plain["val_steps"]
    with pytest.raises(ValueError, match="shape"):
        mirror_observations(demos.obs[0], demos.actions[:1])


def test_shaping_telescopes_and_vec_matches_single_env():
    """Potential-based shaping sums to -Phi(s0) whatever the actions; the VecEnv and Gymnasium forms agree."""
    from rr_env.sb3 import make_sb3_vec_env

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
    single = ShapedReward(gym.make(ENV), energy_scale=0.01, terminal="log", success_bonus=1.0, shaping_weight=0.5,
                          gamma=0.99)
    vec = VecShapedReward(make_sb3_vec_env(ENV, num_envs=1, seed=9),
                          RewardConfig(energy_scale=0.01, terminal="log", success_bonus=1.0, shaping_weight=0.5, gamma=0.99))
    single.reset(seed=9)
    vec.reset()
    for a in actions[:, :1]:
        _, r1, term, _, _ = single.step(a[0])
        _, r2, _, _ = vec.step(a)
        assert r1 == pytest.approx(float(r2[0]), rel=1e-4, abs=1e-5)
    assert term
