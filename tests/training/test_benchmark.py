"""The benchmark driver end to end at a tiny size (the quick configuration's code path), and its results schema."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from training import load_agent
from training.benchmark import bootstrap_ci, load_config, run_benchmark
from training.benchmark.config import external_agents
from training.benchmark.jobs import make_jobs
from training.benchmark.learners import DatasetRef, LearnerInputs, _dagger_hash, _ran_to


def test_configs_load_and_are_checked(tmp_path):
    quick, full, cluster = load_config("quick"), load_config("full"), load_config("cluster")
    assert quick.workers == 2 and len(full.seeds) >= 3
    # the cluster configuration is the full one at a larger scale: every learner and baseline, more of everything
    assert set(cluster.agents) == set(full.agents) and set(cluster.baselines) == set(full.baselines)
    assert all(set(cluster.agents_of(e)) == set(full.agents_of(e)) for e in full.envs)
    assert len(cluster.seeds) > len(full.seeds) and cluster.workers > full.workers
    assert all(cluster.episodes(e) >= full.episodes(e) for e in full.envs)
    assert cluster.ppo["timesteps"]["RRPassiveElbow-v0"] > full.ppo["timesteps"]["RRPassiveElbow-v0"]
    assert set(quick.agents) == {"bc", "dagger", "dart", "ppo", "plan-library", "plan-network", "ppo-residual"}
    with pytest.raises(ValueError, match="reserved"):
        load_config("quick", ["seeds=[7000001]"])
    with pytest.raises(ValueError, match="unknown keys"):
        load_config("quick", ["colour=1"])


def test_set_reaches_into_blocks_and_merges_mappings():
    quick = load_config("quick")
    cfg = load_config(
        "quick",
        [
            "bc.epochs=5",
            "ppo.timesteps.RRPassiveElbow-v0=1000",
            "per_env.RRPassiveElbow-v0.dagger.rounds=1",
            "dagger={rounds: 7}",
        ],
    )
    assert cfg.bc == {**quick.bc, "epochs": 5}
    assert cfg.ppo["timesteps"] == {**quick.ppo["timesteps"], "RRPassiveElbow-v0": 1000}
    assert cfg.per_env["RRPassiveElbow-v0"]["dagger"] == {**quick.per_env["RRPassiveElbow-v0"]["dagger"], "rounds": 1}
    assert cfg.dagger == {**quick.dagger, "rounds": 7}  # a mapping merges into its block
    assert load_config("quick", ["seeds=[0,1]"]).seeds == [0, 1]  # a list replaces
    for ov, what in (
        ("bc.epochs.x=1", "bc.epochs is 150, not a mapping"),
        ("bc..x=1", "bad key"),
        ("agents=[sac]", "external.sac.<env id>=PATH"),
        ("external.bc.RRPassiveShoulder-v0=x", "learner"),
        ("external.mine.CartPole-v1=x", "not one of the config's envs"),
        ("bc=[", "not YAML"),
    ):
        with pytest.raises(ValueError, match=re.escape(what)):
            load_config("quick", [ov])
    ext = load_config("quick", ["external.mine.RRPassiveShoulder-v0=[a.zip, b.zip]"])
    assert external_agents(ext, "RRPassiveShoulder-v0") == {"mine": ["a.zip", "b.zip"]}
    assert external_agents(ext, "RRPassiveElbow-v0") == {}


def test_an_env_of_its_own_agents_list_gets_the_jobs_of_those_agents_only(tmp_path):
    """``per_env.<env>.agents`` replaces ``agents`` for that env (the full configuration trains the neural plan on
    the elbow only); an agent that is not a learner is refused before any work."""
    cfg = load_config("full")
    assert "neural-plan" in cfg.agents and "neural-plan" not in cfg.agents_of("RRPassiveShoulder-v0")
    ds = {env: f"rr/{env}" for env in cfg.envs}
    kinds = {(j.env, j.kind) for j in make_jobs(cfg, tmp_path, ds)}
    assert ("RRPassiveElbow-v0", "neural-plan") in kinds and ("RRPassiveShoulder-v0", "neural-plan") not in kinds
    assert ("RRPassiveShoulder-v0", "plan-library") in kinds
    for bad in ("[sac]", "bc"):
        with pytest.raises(ValueError, match=r"per_env\.RRPassiveShoulder-v0\.agents must be a list of learned agents"):
            load_config("quick", [f"per_env.RRPassiveShoulder-v0.agents={bad}"])


def test_a_finished_ppo_run_counts_as_finished_though_sb3_ends_on_a_whole_rollout():
    assert _ran_to(2_007_040, 2_000_000, 64)  # 245 rollouts of 64 x 128 steps: the full configuration's runs
    assert not _ran_to(1_998_848, 2_000_000, 64)  # a shorter run: continued
    assert not _ran_to(4_014_080, 2_000_000, 64)  # a longer one is not this configuration's


def test_bootstrap_interval():
    v = np.array([[1, 0, 1, 1], [1, 1, 0, 1]], dtype=float)
    lo, hi = bootstrap_ci(v)
    assert lo <= v.mean() <= hi and 0 <= lo < hi <= 1
    assert bootstrap_ci(np.ones((3, 5))) == (1.0, 1.0)


def test_tiny_benchmark_end_to_end(tmp_path):
    ov = [
        "envs=[RRPassiveShoulder-v0]",
        "suite_tasks=4",
        "workers=0",
        "dataset_episodes={RRPassiveShoulder-v0: 5}",
        "bc={hidden: [16, 16], epochs: 3, patience: 2}",
        "dagger={rounds: 1, episodes_per_round: 2, finetune_epochs: 2}",
        "per_env={}",
        "stroboscopes=false",
        "plan_library={extra_tasks: 2}",
        "plan_network={epochs: 2, hidden: [16], gate_hidden: [8]}",
        "dart={rounds: 1, episodes_per_round: 2, finetune_epochs: 2, select_tasks: 0}",
        "ppo={timesteps: 512, eval_freq: 512, eval_tasks: 2, checkpoint_freq: 0, overrides: {n_envs: 8, n_steps: 64, "
        "batch_size: 256, n_epochs: 1}}",
        "ppo_residual={timesteps: 512, eval_freq: 512, eval_tasks: 2, checkpoint_freq: 0, overrides: {n_envs: 8, "
        "n_steps: 64, batch_size: 256, n_epochs: 1}}",
    ]
    cfg = load_config("quick", ov)
    out = tmp_path / "bench"
    res = run_benchmark(cfg, out, progress=False)
    assert not res["errors"]
    doc = json.loads((out / "results.json").read_text())
    assert set(doc) >= {"config", "rows", "versions", "git", "seeds", "wall_s", "plots", "datasets"}
    assert doc["versions"]["torch"] and "commit" in doc["git"]
    agents = {r["agent"]: r for r in doc["rows"]}
    assert set(agents) == {
        "zero",
        "random",
        "open-loop-expert",
        "closed-loop-expert",
        "bc",
        "dagger",
        "dart",
        "ppo",
        "plan-library",
        "plan-network",
        "ppo-residual",
    }
    for r in doc["rows"]:
        assert set(r) >= {
            "success_rate",
            "success_rate_3x",
            "success_rate_10x",
            "J_ratio",
            "scaled_error",
            "budget",
            "final_error_abs_median",
        }
        assert set(r["success_rate"]) >= {"mean", "ci95", "iqm_over_seeds"}
    assert agents["open-loop-expert"]["success_rate"]["mean"] == 1.0
    assert abs(agents["open-loop-expert"]["J_ratio_exact"]["median"] - 1) < 1e-6
    assert agents["open-loop-expert"]["J_ratio"]["median"] > 1 and all(r["below_optimum"] == 0 for r in doc["rows"])
    assert agents["zero"]["success_rate"]["mean"] == 0.0
    assert agents["ppo"]["budget"]["samples_per_seed"] == [512]
    table = (out / "table.md").read_text()
    assert table.count("\n") == 2 + 11 and "open-loop-expert" in table
    for name in (
        "J_ratio_distributions.png",
        "J_ratio_cdf.png",
        "success_vs_tolerance.png",
        "handover.png",
        "ppo_learning_curves.png",
    ):
        assert (out / "plots" / name).stat().st_size > 0
    assert agents["ppo-residual"]["budget"]["samples_per_seed"] == [512]
    for kind in (
        "bc",
        "dagger",
        "dart",
        "ppo",
        "plan-library",
        "plan-network",
        "ppo-residual",
    ):  # where load_agent reads them
        agent = load_agent(out / "agents" / "RRPassiveShoulder-v0" / kind, env_id="RRPassiveShoulder-v0")
        assert agent.describe()["kind"] == kind
    listed = sorted(p.name for p in (out / "agents" / "RRPassiveShoulder-v0").iterdir())
    assert listed == sorted(("bc", "dagger", "dart", "ppo", "plan-library", "plan-network", "ppo-residual")), listed
    # resumable: a second run reuses every finished job
    cfg.example_tasks = 0
    res2 = run_benchmark(cfg, out, progress=False)
    assert res2["rows"] == res["rows"]
    # another BC setting: BC, DAgger and DART (trained from BC) are made again, PPO and the baselines are reused; one's
    # own agent joins the table
    ev = out / "eval" / "RRPassiveShoulder-v0"
    stamps = {p.stem: p.stat().st_mtime_ns for p in ev.glob("*.json")}
    hashes = {
        k: json.loads((out / "agents" / "RRPassiveShoulder-v0" / k / "agent.json").read_text())["config_hash"]
        for k in ("bc", "dagger", "ppo")
    }
    cfg3 = load_config(
        "quick",
        ov
        + [
            "bc.epochs=2",
            "example_tasks=0",
            "external.mine.RRPassiveShoulder-v0=tests.training.test_own_agents:half_policy",
        ],
    )
    res3 = run_benchmark(cfg3, out, progress=False)
    assert not res3["errors"]
    again = {p.stem: p.stat().st_mtime_ns for p in ev.glob("*.json")}
    assert {k for k in stamps if again[k] != stamps[k]} == {"bc", "dagger", "dart"}
    for k in ("bc", "dagger", "ppo"):
        h = json.loads((out / "agents" / "RRPassiveShoulder-v0" / k / "agent.json").read_text())["config_hash"]
        assert (h != hashes[k]) == (k != "ppo")
    mine = next(r for r in res3["rows"] if r["agent"] == "mine")
    assert mine["success_rate"]["mean"] == 0.0 and mine["n_tasks"] == 4
    assert "| mine |" in (out / "table.md").read_text()
    # two runs into one directory at once: refused
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from training.common.io import OutputLock; "
            "lock = OutputLock(sys.argv[1]).acquire(); print('held', flush=True); time.sleep(60)",
            str(out),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match="another .* is writing"):
            run_benchmark(cfg3, out, progress=False)
    finally:
        holder.kill()
        holder.wait()


TINY = [
    "envs=[RRPassiveShoulder-v0]",
    "suite_tasks=3",
    "workers=1",
    "dataset_episodes={RRPassiveShoulder-v0: 4}",
    "bc={hidden: [16, 16], epochs: 3, patience: 2}",
    "dagger={rounds: 1, episodes_per_round: 2, finetune_epochs: 2}",
    "per_env={}",
    "stroboscopes=false",
    "example_tasks=0",
    "baselines=[zero, open-loop-expert]",
    "plan_library={extra_tasks: 2}",
    "plan_network={epochs: 2, hidden: [16], gate_hidden: [8]}",
    "dart={rounds: 1, episodes_per_round: 2, finetune_epochs: 2, select_tasks: 0}",
    "ppo={timesteps: 1024, eval_freq: 512, eval_tasks: 2, checkpoint_freq: 512, overrides: {n_envs: 8, "
    "n_steps: 64, batch_size: 256, n_epochs: 1}}",
    "ppo_residual={timesteps: 512, eval_freq: 512, eval_tasks: 2, checkpoint_freq: 512, overrides: {n_envs: 8, "
    "n_steps: 64, batch_size: 256, n_epochs: 1}}",
]


def _outcome(results: dict) -> list[tuple]:
    """What a benchmark found, without its timings."""
    return [
        (
            r["agent"],
            r["success_rate"]["mean"],
            r["success_rate_10x"]["mean"],
            r["scaled_error"]["median"],
            r["J_ratio"] and r["J_ratio"]["median"],
            r["budget"]["samples_per_seed"],
        )
        for r in results["rows"]
    ]


def test_a_benchmark_killed_mid_way_and_started_again_ends_as_an_uninterrupted_one(tmp_path):
    import os
    import signal
    import time

    whole = run_benchmark(load_config("quick", TINY), tmp_path / "whole", progress=False)
    out = tmp_path / "killed"
    argv = [sys.executable, "-m", "training.benchmark", "--out", str(out), "--no-progress"]
    for ov in TINY:
        argv += ["--set", ov]
    proc = subprocess.Popen(
        argv,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    deadline = time.monotonic() + 300

    def finished_agents() -> list:
        try:  # the run renames staged folders while it is walked
            return list((out / "agents").rglob("agent.json"))
        except FileNotFoundError:
            return []

    while time.monotonic() < deadline and proc.poll() is None and not finished_agents():
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "results.json").exists(), "the run finished before it was killed"
    again = subprocess.run(
        argv, capture_output=True, text=True, timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    assert again.returncode == 0, again.stderr[-2000:]
    assert _outcome(json.loads((out / "results.json").read_text())) == _outcome(whole)


def test_a_dagger_field_added_later_leaves_the_hash_of_agents_made_before_it(tmp_path):
    """select_tasks = 0 is DAgger as it was before the field existed: the agents made then stay reusable."""

    def inputs(dagger):
        return LearnerInputs(
            env="RRPassiveShoulder-v0",
            seed=0,
            agent_dir=tmp_path / "a",
            bc_agent_dir=tmp_path / "b",
            bc={},
            dagger=dagger,
            ppo={},
            dataset=DatasetRef("rr/x/expert-v1", str(tmp_path)),
        )

    assert _dagger_hash(inputs({})) == _dagger_hash(inputs({"select_tasks": 0}))
    assert _dagger_hash(inputs({"select_tasks": 100})) != _dagger_hash(inputs({}))
    assert _dagger_hash(inputs({"class_consistent_labels": False})) == _dagger_hash(inputs({}))
    assert _dagger_hash(inputs({"class_consistent_labels": True})) != _dagger_hash(inputs({}))


def test_an_agent_of_another_job_of_other_settings_is_replaced_not_used(tmp_path):
    """DAgger's BC start (and residual PPO's base) on disk with another config_hash is built again and swapped in;
    with the right hash it is used as it is."""
    from training.benchmark.learners import _agent_of_another_job

    target = tmp_path / "bc"
    target.mkdir()
    (target / "agent.json").write_text(json.dumps({"kind": "bc", "config_hash": "old"}))

    def build(d):
        d.mkdir()
        (d / "agent.json").write_text(json.dumps({"kind": "bc", "config_hash": "new"}))

    with _agent_of_another_job(target, "new", build, "test") as got:
        assert got == target
    assert json.loads((target / "agent.json").read_text())["config_hash"] == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bc"]  # no stale or temporary copy left
    with _agent_of_another_job(target, "new", lambda d: pytest.fail("built again"), "test") as got:
        assert got == target


def test_an_agent_of_another_job_that_job_finishes_meanwhile_leaves_no_working_copy(tmp_path):
    """DAgger and DART of one seed start together and both build their BC start; the one that loses the race to
    put it in place uses the finished agent (the same settings) and removes its working copy, which a finished
    ``make run`` left beside the agents (``agents/<env>/.bc.dagger-<pid>/``)."""
    from training.benchmark.learners import _agent_of_another_job

    target = tmp_path / "bc"

    def build_while_the_other_job_finishes(d):
        for where in (target, d):  # the other job puts its agent in place while this one builds its own
            where.mkdir()
            (where / "agent.json").write_text(json.dumps({"kind": "bc", "config_hash": "h"}))

    with _agent_of_another_job(target, "h", build_while_the_other_job_finishes, "dagger") as got:
        assert got == target
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bc"]

    def build_while_another_writes_other_settings(d):  # a copy that cannot be put in place is used, then removed
        shutil.rmtree(target)
        for where, h in ((target, "other"), (d, "h2")):
            where.mkdir()
            (where / "agent.json").write_text(json.dumps({"kind": "bc", "config_hash": h}))
        (target / "busy").mkdir()

    real_rename = os.rename

    def rename_refused_onto_target(src, dst):  # the other job holds the directory (another file system, say)
        if target in (Path(src), Path(dst)):
            raise OSError("directory busy")
        return real_rename(src, dst)

    with mock.patch("os.rename", rename_refused_onto_target):
        with _agent_of_another_job(target, "h2", build_while_another_writes_other_settings, "dagger") as got:
            assert got != target and json.loads((got / "agent.json").read_text())["config_hash"] == "h2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bc"]
