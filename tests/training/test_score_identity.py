"""Scores that cannot be mixed up: a row is one agent (one name) over distinct evaluations, one per training seed;
an evaluation records a hash of the agent's files; an SB3 row shows the seed, samples and wall time its zip
records; the training-time evaluation callback selects on validation tasks, not on the held-out suite, under its
own TensorBoard tag.

On 429bc63 ``training.score a.json b.json`` of two agents made one row of two "seeds", the same file twice counted
as two seeds, SB3 rows showed "-" for seeds, samples and wall time, and the callback only took held-out suites and
wrote SB3's own ``eval/success_rate``."""

from __future__ import annotations

import copy
import hashlib
import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

import training  # noqa: E402
import training.score as score_cli  # noqa: E402
from rr_env import TaskSampler  # noqa: E402
from training.callbacks import HeldOutEvalCallback  # noqa: E402
from training.common.validation import validation_tasks  # noqa: E402
from training.score import benchmark_row  # noqa: E402
from training.suites import load_suite  # noqa: E402

ENV = "RRPassiveShoulder-v0"


def zero_policy(obs):
    return np.zeros((len(obs), 1))


def half_policy(obs):
    return np.full((len(obs), 1), 0.5)


def _eval(policy, n=3):
    return training.evaluate_suite(training.load_agent(policy, env_id=ENV), "shoulder-heldout", n).to_dict()


def test_a_row_is_one_agent_over_distinct_evaluations(tmp_path, capsys):
    zero, half = _eval(zero_policy), _eval(half_policy)
    with pytest.raises(ValueError, match="different agents.*zero_policy.*half_policy"):
        benchmark_row([zero, half])
    with pytest.raises(ValueError, match="the same evaluation"):
        benchmark_row([zero, copy.deepcopy(zero)])
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(zero))
    b.write_text(json.dumps(zero))  # a copy of one file is not a second seed
    for argv in ([str(a), str(a)], [str(a), str(b)]):
        assert score_cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("error:") and "same evaluation" in err, err
    # two evaluations that record the same seed are one seed
    s0, s1 = copy.deepcopy(zero), _eval(zero_policy)
    for d in (s0, s1):
        d["agent"]["seed"] = 0
    with pytest.raises(ValueError, match="seed 0"):
        benchmark_row([s0, s1])
    s1["agent"]["seed"] = 1
    assert benchmark_row([s0, s1]).row["seeds"] == [0, 1]
    # two evaluations of the same agent files are one agent evaluated twice
    for d in (s0, s1):
        d["agent"]["files"] = {"path": "x", "sha256": "ab" * 32}
    with pytest.raises(ValueError, match="the same agent files"):
        benchmark_row([s0, s1])


def _sha256_manifest(directory):
    lines = []
    for rel in sorted(f.relative_to(directory).as_posix() for f in directory.rglob("*") if f.is_file()):
        if any(part.startswith(".") for part in rel.split("/")):
            continue
        lines.append(f"{hashlib.sha256((directory / rel).read_bytes()).hexdigest()}  {rel}\n")
    return hashlib.sha256("".join(lines).encode()).hexdigest()


@pytest.fixture(scope="module")
def ppo_zip(tmp_path_factory):
    d = tmp_path_factory.mktemp("ppo")
    model = PPO(
        "MlpPolicy",
        VecMonitor(DummyVecEnv([lambda: gym.make(ENV)])),
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=3,
        policy_kwargs={"net_arch": [8]},
    )
    model.learn(192)
    model.save(d / "model.zip")
    return model, d / "model.zip"


def test_an_evaluation_records_the_hash_of_the_agents_files(ppo_zip, tmp_path):
    model, z = ppo_zip
    agent = training.load_agent(z, env_id=ENV, plain_env=True)
    res = training.evaluate_suite(agent, "shoulder-heldout", 1)
    assert res.agent["files"] == {"path": str(z), "sha256": hashlib.sha256(z.read_bytes()).hexdigest(), "n_files": 1}
    d = training.save_sb3_agent(model, tmp_path / "saved")
    (d / ".lock").write_text("not the agent")  # hidden files (locks, staging) are not the agent's
    saved = training.load_agent(d).describe()
    # the model's own record; from a loaded zip the wall time is its save time less the start of its last learn, at
    # the zip's 2-second resolution (this model trains in less: 0 is a right reading)
    assert (saved["seed"], saved["timesteps"]) == (3, 192) and saved["wall_s"] >= 0
    files = saved["files"]
    assert files["sha256"] == _sha256_manifest(d) and files["n_files"] == len(list(d.iterdir())) - 1
    (d / "agent.json").write_text((d / "agent.json").read_text() + " ")
    assert training.load_agent(d).describe()["files"]["sha256"] != files["sha256"]  # any change shows


def test_an_sb3_row_shows_the_seed_samples_and_wall_time_its_zip_records(ppo_zip):
    model, z = ppo_zip
    res = training.evaluate_suite(training.load_agent(z, env_id=ENV, plain_env=True), "shoulder-heldout", 2)
    assert (res.agent["seed"], res.agent["timesteps"]) == (3, 192) and res.agent["wall_s"] >= 0  # 2-s resolution
    row = benchmark_row(res.to_dict()).row
    assert row["seeds"] == [3] and row["budget"]["samples_per_seed"] == [192]
    assert row["budget"]["wall_s_per_seed"][0] == res.agent["wall_s"]
    cells = [c.strip() for c in benchmark_row(res.to_dict()).markdown.split("|")]
    assert cells[3] == "1" and cells[-3] == "192" and cells[-2] != "-"


def test_the_training_time_evaluation_takes_validation_tasks_and_its_own_tag(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = PPO(
        "MlpPolicy",
        DummyVecEnv([lambda: gym.make(ENV)]),
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        seed=5,
        policy_kwargs={"net_arch": [8]},
        tensorboard_log=str(tmp_path / "tb"),
    )
    cb = HeldOutEvalCallback(eval_freq=32, n_tasks=2, curve_path=tmp_path / "curve.jsonl", cache_dir=tmp_path / "js")
    model.learn(32, callback=cb)
    spec = training.load_agent(model, env_id=ENV).spec
    assert cb.tasks == validation_tasks(spec, 2, 5)  # training-seed tasks of the sampler (the model's seed)
    held_out = set(load_suite("shoulder-heldout").tasks)
    assert not held_out & set(cb.tasks) and cb.tasks[0] == TaskSampler("shoulder").sample_many(1, seed=cb.task_seed)[0]
    (run,) = list((tmp_path / "tb").iterdir())
    acc = EventAccumulator(str(run))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert "validation/success_rate" in tags and "eval/success_rate" not in tags  # SB3's EvalCallback's tag
    # the held-out suite only when asked for, under its own tag
    cb2 = HeldOutEvalCallback(eval_freq=32, n_tasks=2, suite="shoulder-heldout")
    model.learn(32, callback=cb2, tb_log_name="heldout")
    assert cb2.tasks == list(load_suite("shoulder-heldout", 2).tasks)
    acc = EventAccumulator(str(tmp_path / "tb" / "heldout_1"))
    acc.Reload()
    assert "heldout/success_rate" in acc.Tags()["scalars"]
