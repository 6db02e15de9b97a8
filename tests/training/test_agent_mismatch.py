"""No silent mismatch: an agent carries the env it was made for (env id, arm, torque limit, the other env settings,
the N and T of its tasks) and its pipeline (wrappers, action scale, observation normalisation); evaluated anywhere
else it is one ValueError naming the setting (on the command line one ``error:`` line, status 2), or it runs on
the user's explicit ``allow_mismatch`` and the result says so.  A bare SB3 ``.zip`` records no pipeline: it runs
only on the user's word (``plain_env``) or with the pipeline given (``action_scale``, ``vecnormalize``).

The cases reproduced on 429bc63: a PPO behind an action scale of 0.05 saved with ``model.save`` acted at scale 1
("no wrappers recorded"); a plan library of the default arm was scored on m2 + 1 %, ``max_torque=200`` and
T = 0.5 s without a word."""

from __future__ import annotations

import json
import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import rr_env  # noqa: E402,F401
import training  # noqa: E402
import training.evaluate as evaluate_cli  # noqa: E402
from rr_env import ArmParams, TaskSampler  # noqa: E402
from training.common.spec import EnvSpec, env_spec, saved_spec, training_spec  # noqa: E402
from training.evaluate import evaluate, evaluate_suite  # noqa: E402
from training.learners.plan_library import PlanLibraryConfig, train_plan_library  # noqa: E402
from training.score import benchmark_row  # noqa: E402
from training.suites import load_suite  # noqa: E402
from training.wrappers import ActionScale  # noqa: E402

ENV = "RRPassiveShoulder-v0"
HEAVIER = ArmParams(m2=1.01)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:") and "Traceback" not in err, err
    return err


def test_the_spec_holds_the_arm_the_other_settings_and_the_tasks():
    spec = env_spec(ENV, params=HEAVIER, integrator="rk4", N=64, T_range=(1.0, 3.0))
    assert spec.params == HEAVIER and dict(spec.settings) == {"integrator": "rk4"}
    assert EnvSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec  # agent.json's record, round trip
    assert pickle.loads(pickle.dumps(spec)) == spec and hash(pickle.loads(pickle.dumps(spec))) == hash(spec)
    assert spec.mismatch(env_spec(ENV)) == ["ArmParams.m2 1.01 vs 1", "integrator 'rk4' vs 'midpoint'"]
    assert env_spec(ENV) == EnvSpec(ENV, "shoulder", 400.0)  # the defaults are not recorded as settings
    plain = training_spec(ENV)  # what an agent trained on gym.make(ENV) is made for: the default sampler's tasks
    assert (plain.N, plain.T_range) == (64, TaskSampler("shoulder").T_range)
    short = TaskSampler("shoulder", T_range=(0.5, 0.5)).sample_many(2, seed=1)
    assert plain.tasks_mismatch(short) == ["tasks with T = 0.5 s outside its T range [1, 3] s"]
    assert plain.tasks_mismatch(TaskSampler("shoulder").sample_many(5, seed=1)) == []


@pytest.fixture(scope="module")
def plan_library(tmp_path_factory, expert_jit_warm):
    """A plan library of one passive-shoulder optimum of the default arm, saved (the issue's agent)."""
    out = tmp_path_factory.mktemp("pl") / "plan-library"
    refs = list(load_suite("shoulder-heldout", 1).references)
    train_plan_library(refs, PlanLibraryConfig(env_id=ENV), out)
    return out


def test_a_plan_library_of_the_default_arm_is_refused_on_another_arm_torque_limit_or_duration(
    plan_library, tmp_path, capsys
):
    meta = json.loads((plan_library / "agent.json").read_text())
    recorded = EnvSpec.from_dict(meta["spec"])
    assert recorded.params == ArmParams() and recorded.N == 64 and recorded.T_range == (1.0, 3.0)
    agent = training.load_agent(plan_library)
    assert agent.spec == recorded
    suite = load_suite("shoulder-heldout", 2)
    tasks = list(suite.tasks)
    for kwargs, named in (
        ({"params": HEAVIER}, "ArmParams.m2 1 vs 1.01"),
        ({"max_torque": 200.0}, "max_torque 400 vs 200"),
        ({"integrator": "rk4"}, "integrator 'midpoint' vs 'rk4'"),
    ):
        with pytest.raises(ValueError, match=named):
            evaluate(agent, ENV, tasks, J_star=[1.0, 1.0], env_kwargs=kwargs)
    short = TaskSampler("shoulder", T_range=(0.5, 0.5)).sample_many(2, seed=4)
    with pytest.raises(ValueError, match=r"T = 0.5 s outside its T range \[1, 3\] s"):
        evaluate(agent, ENV, short, J_star=[1.0, 1.0])
    # the command line: one error line, status 2, nothing written
    f = tmp_path / "short.json"
    f.write_text(json.dumps([t.to_dict() for t in short]))
    out = tmp_path / "r.json"
    assert evaluate_cli.main(["--agent", str(plan_library), "--tasks", str(f), "--out", str(out)]) == 2
    assert "T = 0.5 s" in _one_error_line(capsys) and not out.exists()
    # on the user's explicit word it runs, the result says what differed, and it is not a benchmark row
    res = evaluate(agent, ENV, short, J_star=[1.0, 1.0], allow_mismatch=True)
    assert res.extra["mismatch"] == ["tasks with T = 0.5 s outside its T range [1, 3] s"]
    with pytest.raises(ValueError, match="outside what it was made for"):
        benchmark_row(res.to_dict())
    assert (
        evaluate_cli.main(["--agent", str(plan_library), "--tasks", str(f), "--out", str(out), "--allow-mismatch"]) == 0
    )
    assert json.loads(out.read_text())["mismatch"] == res.extra["mismatch"]


def test_a_suites_stored_optima_are_not_scored_against_another_arm():
    """The suite's J* are optima of the default arm: an env of another arm (or dynamics) is refused even for an
    agent made for it."""
    heavier = env_spec(ENV, params=HEAVIER)
    with pytest.raises(ValueError, match="suite.*ArmParams.m2"):
        evaluate_suite(
            training.load_agent("zero", env_id=heavier), "shoulder-heldout", 2, env_kwargs={"params": HEAVIER}
        )


def test_an_agent_saved_before_the_spec_record_is_loaded_as_made_for_the_default_env(plan_library, tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    for f in plan_library.iterdir():
        (old / f.name).write_bytes(f.read_bytes())
    meta = json.loads((old / "agent.json").read_text())
    del meta["spec"]
    (old / "agent.json").write_text(json.dumps(meta))
    spec, note = saved_spec(meta, "agent.json")
    assert spec == training_spec(ENV) and "earlier release" in note
    agent = training.load_agent(old)
    assert agent.spec == training_spec(ENV)
    assert "earlier release" in agent.describe()["spec_assumed"]
    with pytest.raises(ValueError, match="ArmParams.m2"):
        evaluate_suite(agent, "shoulder-heldout", 1, env_kwargs={"params": HEAVIER})


@pytest.fixture(scope="module")
def scaled_ppo(tmp_path_factory):
    """A PPO trained as one's own script would: behind ActionScale(0.05) (raw observations) and VecNormalize,
    saved with ``model.save``; the statistics kept aside."""
    d = tmp_path_factory.mktemp("zip")
    venv = VecNormalize(DummyVecEnv([lambda: ActionScale(gym.make(ENV), scale=0.05)]), norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=1, seed=3, policy_kwargs={"net_arch": [8]})
    model.learn(128)
    model.save(d / "model.zip")
    venv.save(str(d / "stats.pkl"))
    return model, d


def _training_pipeline_actions(model, obs):
    f = model.get_env().normalize_obs(obs.astype(np.float32))
    a, _ = model.predict(f.astype(np.float32), deterministic=True)
    return 0.05 * np.clip(a, -1, 1)


def test_a_bare_zip_runs_only_on_the_users_word_for_its_pipeline(scaled_ppo, tmp_path, capsys):
    model, d = scaled_ppo
    z = d / "model.zip"
    with pytest.raises(ValueError, match="records no pipeline.*--plain-env"):
        training.load_agent(z, env_id=ENV)
    out = tmp_path / "r.json"
    assert evaluate_cli.main(["--agent", str(z), "--env", ENV, "--n", "1", "--out", str(out)]) == 2
    assert "--plain-env" in _one_error_line(capsys) and not out.exists()
    # the zip shows it was trained behind VecNormalize: without its statistics it is refused
    with pytest.raises(ValueError, match="VecNormalize.*--vecnormalize"):
        training.load_agent(z, env_id=ENV, action_scale=0.05)
    # SB3's usual name beside the model is found; with the action scale given it acts as trained
    (d / "vec_normalize.pkl").write_bytes((d / "stats.pkl").read_bytes())
    agent = training.load_agent(z, env_id=ENV, action_scale=0.05)
    assert agent.action_scale == 0.05 and agent.obs_norm is not None and agent.spec == training_spec(ENV)
    tasks = list(load_suite("shoulder-heldout", 3).tasks)
    venv = gym.make_vec(ENV, num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"tasks": tasks})
    agent.reset(tasks)
    np.testing.assert_allclose(agent.predict(obs)[0], _training_pipeline_actions(model, obs), rtol=1e-6, atol=1e-8)
    explicit = training.load_agent(z, env_id=ENV, action_scale=0.05, vecnormalize=d / "stats.pkl")
    np.testing.assert_allclose(explicit.predict(obs)[0], agent.predict(obs)[0])
    assert (
        evaluate_cli.main(["--agent", str(z), "--env", ENV, "--n", "1", "--out", str(out), "--action-scale", "0.05"])
        == 0
    )
    doc = json.loads(out.read_text())
    assert doc["agent"]["action_scale"] == 0.05 and doc["agent"]["obs_norm"] is True
    assert "vec_normalize.pkl" in doc["agent"]["source"]
    # contradictory words are refused
    with pytest.raises(ValueError, match="plain_env"):
        training.load_agent(z, env_id=ENV, action_scale=0.05, plain_env=True)


def test_a_bare_zip_of_the_plain_env_runs_on_the_users_word(tmp_path, capsys):
    model = PPO(
        "MlpPolicy",
        DummyVecEnv([lambda: gym.make(ENV)]),
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=1,
        policy_kwargs={"net_arch": [8]},
    )
    model.learn(64)
    model.save(tmp_path / "plain.zip")
    with pytest.raises(ValueError, match="--plain-env"):
        training.load_agent(tmp_path / "plain.zip", env_id=ENV)
    agent = training.load_agent(tmp_path / "plain.zip", env_id=ENV, plain_env=True)
    assert agent.action_scale == 1.0 and agent.obs_norm is None and "plain env" in agent.describe()["source"]
    # statistics beside a zip that was not trained behind VecNormalize belong to something else: refused
    VecNormalize(DummyVecEnv([lambda: gym.make(ENV)])).save(str(tmp_path / "vec_normalize.pkl"))
    with pytest.raises(ValueError, match="not trained behind VecNormalize"):
        training.load_agent(tmp_path / "plain.zip", env_id=ENV, plain_env=True)
    # a model in memory without its env records no pipeline either
    loaded = PPO.load(tmp_path / "plain.zip")
    with pytest.raises(ValueError, match="plain_env"):
        training.load_agent(loaded, env_id=ENV)
    assert training.load_agent(loaded, env_id=ENV, plain_env=True).action_scale == 1.0


def test_saved_agents_record_their_spec_and_pipeline(scaled_ppo, tmp_path):
    model, _ = scaled_ppo
    d = training.save_sb3_agent(model, tmp_path / "sb3")
    meta = json.loads((d / "agent.json").read_text())
    assert EnvSpec.from_dict(meta["spec"]) == training_spec(ENV)
    assert meta["pipeline"] == {
        "feature_kind": "raw",
        "action_scale": 0.05,
        "obs_norm": True,
        "norm_reward": False,
        "wrappers": {"training.wrappers.ActionScale": {"scale": 0.05}},
    }
    agent = training.load_agent(d)
    assert agent.spec == training_spec(ENV) and agent.action_scale == 0.05
    with pytest.raises(ValueError, match="ArmParams.m2"):
        evaluate_suite(agent, "shoulder-heldout", 1, env_kwargs={"params": HEAVIER})


def test_an_expert_of_another_arm_is_made_for_it(expert_jit_warm):
    """The closed-loop expert's arm is its spec's (``params=`` sets it): it solves for that arm and is evaluated
    on it; the open-loop expert replays the default arm's optima and refuses another."""
    expert = training.load_agent("closed-loop-expert", env_id=ENV, params=HEAVIER)
    assert expert.spec == env_spec(ENV, params=HEAVIER) and expert.params == HEAVIER
    tasks = list(load_suite("shoulder-heldout", 2).tasks)
    res = evaluate(expert, ENV, tasks, J_star=[1.0, 1.0], J_star_tol=[1.0, 1.0], env_kwargs={"params": HEAVIER})
    assert res.aggregate["success_rate"] == 1.0
    with pytest.raises(ValueError, match="J_star"):  # the cached optima are of the default arm
        evaluate(expert, ENV, tasks, env_kwargs={"params": HEAVIER})
    with pytest.raises(ValueError, match="open-loop expert replays optima of .* default arm"):
        training.load_agent("open-loop-expert", env_id=env_spec(ENV, params=HEAVIER))
