"""The benchmark driver end to end at a tiny size (the quick configuration's code path), and its results schema."""

import json

import numpy as np
import pytest

from training import load_agent
from training.benchmark import bootstrap_ci, load_config, run_benchmark


def test_configs_load_and_are_checked(tmp_path):
    quick, full = load_config("quick"), load_config("full")
    assert quick.workers == 2 and len(full.seeds) >= 3
    assert set(quick.agents) == {"bc", "dagger", "ppo"}
    with pytest.raises(ValueError, match="reserved"):
        load_config("quick", ["seeds=[7000001]"])
    with pytest.raises(ValueError, match="unknown keys"):
        load_config("quick", ["colour=1"])


def test_bootstrap_interval():
    v = np.array([[1, 0, 1, 1], [1, 1, 0, 1]], dtype=float)
    lo, hi = bootstrap_ci(v)
    assert lo <= v.mean() <= hi and 0 <= lo < hi <= 1
    assert bootstrap_ci(np.ones((3, 5))) == (1.0, 1.0)


def test_tiny_benchmark_end_to_end(tmp_path):
    ov = ["envs=[RRPassiveShoulder-v0]", "suite_tasks=4", "workers=0", "dataset_episodes={RRPassiveShoulder-v0: 5}",
          "bc={hidden: [16, 16], epochs: 3, patience: 2}", "dagger={rounds: 1, episodes_per_round: 2, finetune_epochs: 2}",
          "per_env={}", "stroboscopes=false",
          "ppo={timesteps: 512, eval_freq: 512, eval_tasks: 2, checkpoint_freq: 0, overrides: {n_envs: 8, n_steps: 64, "
          "batch_size: 256, n_epochs: 1}}"]
    cfg = load_config("quick", ov)
    out = tmp_path / "bench"
    res = run_benchmark(cfg, out, progress=False)
    assert not res["errors"]
    doc = json.loads((out / "results.json").read_text())
    assert set(doc) >= {"config", "rows", "versions", "git", "seeds", "wall_s", "plots", "datasets"}
    assert doc["versions"]["torch"] and "commit" in doc["git"]
    agents = {r["agent"]: r for r in doc["rows"]}
    assert set(agents) == {"zero", "random", "open-loop-expert", "closed-loop-expert", "bc", "dagger", "ppo"}
    for r in doc["rows"]:
        assert set(r) >= {"success_rate", "success_rate_3x", "success_rate_10x", "J_ratio", "scaled_error", "budget",
                          "final_error_abs_median"}
        assert set(r["success_rate"]) >= {"mean", "ci95", "iqm_over_seeds"}
    assert agents["open-loop-expert"]["success_rate"]["mean"] == 1.0
    assert abs(agents["open-loop-expert"]["J_ratio"]["median"] - 1) < 1e-6
    assert agents["zero"]["success_rate"]["mean"] == 0.0
    assert agents["ppo"]["budget"]["samples_per_seed"] == [512]
    table = (out / "table.md").read_text()
    assert table.count("\n") == 2 + 7 and "open-loop-expert" in table
    for name in ("J_ratio_distributions.png", "success_vs_tolerance.png", "ppo_learning_curves.png"):
        assert (out / "plots" / name).stat().st_size > 0
    for kind in ("bc", "dagger", "ppo"):  # where load_agent reads them
        agent = load_agent(out / "agents" / "RRPassiveShoulder-v0" / kind, env_id="RRPassiveShoulder-v0")
        assert agent.describe()["kind"] == kind
    # resumable: a second run reuses every finished job
    cfg.example_tasks = 0
    res2 = run_benchmark(cfg, out, progress=False)
    assert res2["rows"] == res["rows"]
