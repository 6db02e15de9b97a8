"""PPO end to end at tiny size: train, checkpoint, resume, load, evaluate."""

import numpy as np
import torch

from training import evaluate_suite, load_agent
from training.ppo import PPOConfig, train_ppo

ENV = "RRPassiveShoulder-v0"
torch.set_num_threads(1)


def test_ppo_train_resume_load_evaluate(tmp_path):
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
