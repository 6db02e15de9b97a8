"""PPO end to end at tiny size: train, checkpoint, resume, load, evaluate."""

import numpy as np
import torch

from training import evaluate_suite, load_agent
from training.learners.ppo import PPOConfig, train_ppo

ENV = "RRPassiveShoulder-v0"
torch.set_num_threads(1)


def test_ppo_train_resume_load_evaluate(tmp_path):
    ov = {
        "n_envs": 8,
        "n_steps": 64,
        "batch_size": 256,
        "n_epochs": 1,
        "policy_kwargs": {"net_arch": {"pi": [16], "vf": [16]}},
    }
    cfg = PPOConfig(
        env_id=ENV,
        out=str(tmp_path / "ppo"),
        total_timesteps=512,
        overrides=ov,
        eval_freq=512,
        eval_tasks=3,
        checkpoint_freq=512,
        progress_bar=False,
    )
    r1 = train_ppo(cfg)
    assert r1.timesteps == 512 and (tmp_path / "ppo" / "checkpoints").is_dir()
    assert [c["timesteps"] for c in r1.curve] == [0, 512]
    cfg2 = PPOConfig(**{**cfg.__dict__, "total_timesteps": 1024})
    r2 = train_ppo(cfg2)
    assert r2.timesteps == 1024 and r2.curve[-1]["timesteps"] == 1024
    assert list((tmp_path / "ppo" / "tb").iterdir())
    agent = load_agent(tmp_path / "ppo", env_id=ENV)
    obs = np.zeros((5, 18), dtype=np.float32)
    obs[:, 16] = 1.0
    a, _ = agent.predict(obs)
    assert np.array_equal(a, r2.agent.predict(obs)[0]) and np.all(np.abs(a) <= 0.05 + 1e-12)  # ActionScale 0.05
    assert evaluate_suite(agent, "shoulder-heldout", 3).aggregate["n_tasks"] == 3


def test_a_run_killed_mid_way_and_started_again_ends_as_an_uninterrupted_one(tmp_path):
    """SIGKILL after the first full-state checkpoint, the same command again: the same agent and learning curve."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    ov = {
        "n_envs": 8,
        "n_steps": 64,
        "batch_size": 256,
        "n_epochs": 1,
        "policy_kwargs": {"net_arch": {"pi": [16], "vf": [16]}},
    }

    def cfg(out):
        return PPOConfig(
            env_id=ENV,
            out=str(out),
            total_timesteps=2048,
            overrides=ov,
            eval_freq=1024,
            eval_tasks=2,
            checkpoint_freq=512,
            progress_bar=False,
            seed=3,
        )

    whole = train_ppo(cfg(tmp_path / "whole"))
    killed = tmp_path / "killed"
    code = (
        (
            "import sys, torch; torch.set_num_threads(1); from training.learners.ppo import PPOConfig, train_ppo; "
            f"train_ppo(PPOConfig(**{json.dumps(cfg(killed).__dict__)}))"
        )
        .replace("true", "True")
        .replace("false", "False")
        .replace("null", "None")
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None and not list((killed / "checkpoints").glob("step_*")):
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "agent.json").exists(), "the run finished before it was killed (too fast?)"
    again = train_ppo(cfg(killed))
    assert again.timesteps == whole.timesteps == 2048
    assert [c["timesteps"] for c in again.curve] == [c["timesteps"] for c in whole.curve]
    assert [c["success_rate"] for c in again.curve] == [c["success_rate"] for c in whole.curve]
    for a, b in zip(again.agent.model.policy.state_dict().values(), whole.agent.model.policy.state_dict().values()):
        assert torch.equal(a, b)
    obs = np.zeros((3, 18), dtype=np.float32)
    obs[:, 16] = 1.0
    assert np.array_equal(again.agent.predict(obs)[0], whole.agent.predict(obs)[0])
