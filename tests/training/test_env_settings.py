"""One source of truth for the env settings: an agent, a dataset and an evaluation take max_torque, the passive joint
and N from the env (or the dataset's recorded spec) they run on, and refuse a mismatch with a clear ValueError.

The three cases of the architecture review: evaluating with ``env_kwargs={"max_torque": 200}`` made the open-loop
expert normalise by 400; the references of a dataset rebuilt u* with the env's default ``max_torque`` although the
dataset records its own; ``python -m training.learners.bc --env RRPassiveElbow-v0 --dataset rr/passive-shoulder/...``
trained an elbow agent on shoulder data without a word.
"""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from tests.training.small_datasets import SHOULDER, SHOULDER_DATASET
from training import EnvSpec, env_spec, evaluate_suite, load_agent
from training.agents.experts import OpenLoopExpertAgent
from training.common.spec import spec_of
from training.datasets import GenerateConfig, episode_metadata, load_demonstrations, load_references, open_dataset
from training.evaluate import evaluate
from training.learners.bc import BCConfig, train_bc
from training.learners.bc import main as bc_main
from training.suites import load_suite

ELBOW = "RRPassiveElbow-v0"
torch.set_num_threads(1)


def test_the_spec_is_the_envs_own_config():
    assert env_spec(SHOULDER) == EnvSpec(SHOULDER, "shoulder", 400.0)
    assert env_spec("rr_env:" + ELBOW, max_torque=200) == EnvSpec(ELBOW, "elbow", 200.0)
    assert env_spec(ELBOW, max_torque=None).max_torque == 400.0  # None: the env's default
    env = gym.make(ELBOW, max_torque=250.0)
    assert spec_of(env) == env_spec(ELBOW, max_torque=250.0)
    venv = gym.make_vec(SHOULDER, num_envs=2, vectorization_mode="vector_entry_point", max_torque=3.0)
    assert spec_of(venv, SHOULDER) == env_spec(SHOULDER, max_torque=3.0)
    for bad, match in (({"max_torque": 0.0}, "max_torque"), ({"colour": 1}, "unknown env settings")):
        with pytest.raises(ValueError, match=match):
            env_spec(SHOULDER, **bad)
    with pytest.raises(ValueError, match="not an rr_env"):
        env_spec("CartPole-v1")
    a, b = env_spec(SHOULDER, N=64), env_spec(ELBOW, max_torque=200.0, N=32)
    assert a.mismatch(b) == ["passive joint shoulder vs elbow", "max_torque 400 vs 200 N m", "N 64 vs 32"]
    assert a.mismatch(env_spec(SHOULDER)) == []  # no N: any


def test_an_agent_is_made_for_the_max_torque_of_the_env_it_is_evaluated_on():
    """Case 1: the open-loop expert of the default env refuses an env with max_torque 200; made for it, it acts
    by u* / 200 and replays the optimum."""
    with pytest.raises(ValueError, match="max_torque 400 vs 200 N m"):
        evaluate_suite(
            load_agent("open-loop-expert", env_id=SHOULDER), "shoulder-heldout", 3, env_kwargs={"max_torque": 200.0}
        )
    agent = load_agent("open-loop-expert", env_id=SHOULDER, max_torque=200.0)
    res = evaluate_suite(agent, "shoulder-heldout", 3, env_kwargs={"max_torque": 200.0})
    assert res.aggregate["success_rate"] == 1.0 and all(abs(t["J_ratio_exact"] - 1) < 1e-6 for t in res.tasks)
    s = load_suite("shoulder-heldout", 3)
    agent.provide_references(s.references)
    agent.reset(list(s.tasks))
    assert np.allclose(agent._u[0, : s.tasks[0].N], s.references[0].u_star / 200.0)
    # the passive joint and the N of the tasks are the env's too
    with pytest.raises(ValueError, match="passive joint shoulder vs elbow"):
        evaluate_suite(load_agent("zero", env_id=SHOULDER), "elbow-heldout", 2)


def test_references_of_a_dataset_use_the_max_torque_it_records(low_torque_dataset, small_dataset):
    """Case 2: u* of a dataset generated with max_torque 1.5 is its actions times 1.5 (not the env's default 400),
    so its energy is the stored J*."""
    out, _ = low_torque_dataset
    demos = load_demonstrations(SHOULDER_DATASET, out)
    assert demos.spec == EnvSpec(SHOULDER, "shoulder", 1.5, 16, T_range=(1.0, 3.0))
    refs = load_references(SHOULDER_DATASET, out)
    metas = episode_metadata(open_dataset(SHOULDER_DATASET, out))
    for r, m in zip(refs, metas):
        assert np.max(np.abs(r.u_star)) <= 1.5 + 1e-6
        assert r.task.dt * np.sum(r.u_star**2) == pytest.approx(m["J_star"], rel=1e-5)
    assert np.allclose(refs[0].u_star, demos.actions[:16, 0] * 1.5)
    with pytest.raises(ValueError, match="passive joint elbow vs shoulder"):
        load_references(SHOULDER_DATASET, small_dataset[0], env_id=ELBOW)


def test_a_learner_refuses_demonstrations_of_another_env(small_dataset, tmp_path, capsys):
    """Case 3: BC for the passive elbow on passive-shoulder data is refused, in the library and on the command line
    (one ``error:`` line, exit status 2, nothing written)."""
    out, _ = small_dataset
    demos = load_demonstrations(SHOULDER_DATASET, out)
    with pytest.raises(ValueError, match="passive joint elbow vs shoulder"):
        train_bc(demos, BCConfig(env_id=ELBOW, hidden=(8,), epochs=1), tmp_path / "bc")
    assert not (tmp_path / "bc").exists()
    code = bc_main(
        ["--env", ELBOW, "--dataset", SHOULDER_DATASET, "--datasets-path", str(out), "--out", str(tmp_path / "cli")]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("error:") and "passive joint" in err, err
    assert not (tmp_path / "cli").exists()


def test_a_learned_agent_acts_for_its_datasets_env_and_refuses_others(low_torque_dataset, small_dataset, tmp_path):
    """A BC agent of the max_torque-1.5 dataset saves and loads that spec; evaluated on the default env (400 N m) or
    on tasks of another N than its dataset's (16), it is refused."""
    demos = load_demonstrations(SHOULDER_DATASET, low_torque_dataset[0])
    agent, _ = train_bc(demos, BCConfig(env_id=SHOULDER, hidden=(8,), epochs=2, patience=2), tmp_path / "bc")
    assert agent.spec == EnvSpec(SHOULDER, "shoulder", 1.5, 16, T_range=(1.0, 3.0))
    meta = json.loads((tmp_path / "bc" / "agent.json").read_text())
    assert meta["max_torque"] == 1.5 and meta["N"] == 16
    loaded = load_agent(tmp_path / "bc", env_id=SHOULDER)
    assert loaded.spec == agent.spec
    tasks = [r.task for r in load_references(SHOULDER_DATASET, low_torque_dataset[0])]
    res = evaluate(loaded, SHOULDER, tasks, J_star=[1.0] * len(tasks), env_kwargs={"max_torque": 1.5})
    assert res.aggregate["n_tasks"] == len(tasks)
    with pytest.raises(ValueError, match="max_torque 1.5 vs 400 N m"):
        evaluate(loaded, SHOULDER, tasks, J_star=[1.0] * len(tasks))
    default = train_bc(
        load_demonstrations(SHOULDER_DATASET, small_dataset[0]),
        BCConfig(env_id=SHOULDER, hidden=(8,), epochs=2, patience=2),
    )[0]
    with pytest.raises(ValueError, match=r"tasks with N = 64 \(it is made for N = 16\)"):
        evaluate_suite(default, "shoulder-heldout", 2)


def test_a_dataset_takes_the_settings_of_its_env():
    cfg = GenerateConfig(env_id=SHOULDER, episodes=1).checked()
    assert cfg.max_torque == 400.0 and cfg.dataset_id == SHOULDER_DATASET and cfg.N == 64
    assert GenerateConfig(env_id=ELBOW, episodes=1, max_torque=250).checked().max_torque == 250.0
    with pytest.raises(ValueError, match="max_torque"):
        GenerateConfig(env_id=ELBOW, episodes=1, max_torque=-1.0).checked()
    assert OpenLoopExpertAgent(env_spec(ELBOW, max_torque=250.0)).max_torque == 250.0
