"""Residual PPO: it starts as its base agent (a zero action head), saves and loads with its base, continues a
shorter run as an uninterrupted one (the base agent reset on the restored tasks), and refuses a base of other
settings."""

import json

import numpy as np
import pytest
import torch

from training import evaluate_suite, load_agent
from training.learners.plan_library import PlanLibraryConfig, train_plan_library
from training.learners.ppo import RESIDUAL_YAML, PPOConfig, ResidualPPOAgent, main, train_ppo
from training.suites import load_suite

ENV = "RRPassiveShoulder-v0"
OV = {
    "n_envs": 4,
    "n_steps": 64,
    "batch_size": 256,
    "n_epochs": 1,
    "policy_kwargs": {"net_arch": {"pi": [16], "vf": [16]}, "log_std_init": -2.0},
}
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def base_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("base") / "plan-library"
    train_plan_library(list(load_suite("shoulder-heldout", 3).references), PlanLibraryConfig(env_id=ENV), d)
    return d


def _cfg(out, base, total=256, **ov):
    return PPOConfig(
        env_id=ENV,
        out=str(out),
        total_timesteps=total,
        hyperparams=str(RESIDUAL_YAML),
        overrides={**OV, **ov},
        eval_freq=0,
        checkpoint_freq=256,
        progress_bar=False,
        seed=5,
        base_agent=str(base),
    )


def test_a_residual_run_starts_as_its_base_and_loads_with_it(tmp_path, base_dir):
    train_ppo(_cfg(tmp_path / "r", base_dir, learning_rate=0.0))  # no update: the residual stays at its start
    agent = load_agent(tmp_path / "r")
    assert isinstance(agent, ResidualPPOAgent)
    assert json.loads((tmp_path / "r" / "agent.json").read_text())["kind"] == "ppo-residual"
    assert (tmp_path / "r" / "base" / "library.npz").exists()
    ours = evaluate_suite(agent, "shoulder-heldout", 3)
    base = evaluate_suite(load_agent(base_dir), "shoulder-heldout", 3)
    assert [t["J"] for t in ours.tasks] == [t["J"] for t in base.tasks]  # zero residual: the base's episodes
    assert all(t["success"] for t in ours.tasks)


def test_a_trained_residual_stays_within_its_range_and_a_longer_run_continues_a_shorter_one(tmp_path, base_dir):
    whole = train_ppo(_cfg(tmp_path / "whole", base_dir, total=512))
    train_ppo(_cfg(tmp_path / "parts", base_dir, total=256))
    parts = train_ppo(_cfg(tmp_path / "parts", base_dir, total=512))  # restored: the base reset on the saved tasks
    assert parts.resumed_from == 256 and parts.timesteps == whole.timesteps == 512
    for a, b in zip(
        parts.agent.residual.model.policy.state_dict().values(), whole.agent.residual.model.policy.state_dict().values()
    ):
        assert torch.equal(a, b)
    su = load_suite("shoulder-heldout", 3)
    obs = np.zeros((3, 18), dtype=np.float32)
    whole.agent.reset(list(su.tasks))
    base = load_agent(base_dir)
    base.reset(list(su.tasks))
    d = whole.agent.predict(obs)[0] - base.predict(obs)[0]
    assert np.all(np.abs(d) <= 0.01 + 1e-12) and np.any(d != 0.0)  # ActionScale 0.01 of ppo_residual.yml


def test_a_base_of_other_settings_is_refused(tmp_path, base_dir, capsys):
    cfg = _cfg(tmp_path / "x", base_dir)
    cfg.base_agent_hash = "0000000000000000"
    with pytest.raises(ValueError, match="config_hash"):
        train_ppo(cfg)
    assert main(["--env", ENV, "--out", str(tmp_path / "y"), "--base-agent", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.strip().startswith("error:")
