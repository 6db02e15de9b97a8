"""SB3 models of any algorithm as agents: the training pipeline (features, frozen VecNormalize statistics, action
scale) replayed from a saved directory, a bare .zip with its rl-zoo3 hyperparameter file, and an rl-zoo3 run
directory; a bare .zip trained behind wrappers is refused instead of acting with 20x the torque."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import rr_env  # noqa: E402,F401
import training  # noqa: E402
import training.evaluate as evaluate_cli  # noqa: E402
from training.features import features  # noqa: E402
from training.suites import load_suite  # noqa: E402
from training.wrappers import ActionScale, FeatureObservation, ShapedReward  # noqa: E402

ENV = "RRPassiveShoulder-v0"
WRAPPERS = [
    {"training.wrappers.ShapedReward": {"energy_scale": 0.01, "terminal": "log", "gamma": 0.99}},
    {"training.wrappers.ActionScale": {"scale": 0.05}},
    {"training.wrappers.FeatureObservation": {"kind": "invariant"}},
]


def _make_env():
    env = ShapedReward(gym.make(ENV), energy_scale=0.01, terminal="log", gamma=0.99)
    return FeatureObservation(ActionScale(env, scale=0.05), kind="invariant")


@pytest.fixture(scope="module")
def sac():
    """A SAC trained for a few steps behind the wrappers and VecNormalize, as one's own script would."""
    venv = VecNormalize(DummyVecEnv([_make_env]), norm_reward=False)
    model = SAC(
        "MlpPolicy", venv, learning_starts=16, batch_size=16, buffer_size=500, seed=0, policy_kwargs={"net_arch": [8]}
    )
    model.learn(48)
    return model


def _expected(model, obs):
    """What the model does on the env's raw observations through its training pipeline."""
    venv = model.get_env()
    f = venv.normalize_obs(features(obs, "invariant").astype(np.float32))
    a, _ = model.predict(f.astype(np.float32), deterministic=True)
    return np.clip(0.05 * np.clip(a, -1, 1), -1, 1)


def _obs(n=3):
    tasks = load_suite("shoulder-heldout", n).tasks
    venv = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"tasks": list(tasks)})
    return obs, list(tasks)


def _same_actions(agent, model):
    obs, tasks = _obs()
    agent.reset(tasks)
    a, _ = agent.predict(obs, deterministic=True)
    np.testing.assert_allclose(a, _expected(model, obs), rtol=1e-6, atol=1e-7)


def test_a_model_saved_with_its_pipeline_acts_as_trained(sac, tmp_path, capsys):
    training.save_sb3_agent(sac, tmp_path / "runs" / "sac")
    meta = json.loads((tmp_path / "runs" / "sac" / "agent.json").read_text())
    assert (meta["algo"], meta["feature_kind"], meta["action_scale"], meta["obs_norm"]) == (
        "sac",
        "invariant",
        0.05,
        True,
    )
    agent = training.load_agent(tmp_path / "runs" / "sac")
    assert agent.env_id == ENV
    _same_actions(agent, sac)
    _same_actions(training.load_agent(sac), sac)  # the model in memory
    out = tmp_path / "sac.json"  # one command, the env and suite read from the agent
    assert evaluate_cli.main(["--agent", str(tmp_path / "runs" / "sac"), "--n", "2", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["agent"]["algo"] == "sac" and doc["suite"]["name"] == "shoulder-heldout"


def test_a_bare_zip_needs_its_wrappers_and_gets_them_from_its_hyperparameter_file(sac, tmp_path):
    sac.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="records no pipeline"):
        training.load_agent(tmp_path / "model.zip", env_id=ENV)
    with pytest.raises(ValueError, match="trained behind wrappers"):  # its observation is not the env's 18 floats
        training.load_agent(tmp_path / "model.zip", env_id=ENV, plain_env=True)
    sac.get_env().save(str(tmp_path / "model_vecnormalize.pkl"))
    hp = tmp_path / "sac.yml"
    hp.write_text(yaml.safe_dump({ENV: {"policy": "MlpPolicy", "normalize": True, "env_wrapper": WRAPPERS}}))
    agent = training.load_agent(tmp_path / "model.zip", env_id=ENV, hyperparams=hp)
    assert agent.algo == "sac" and agent.action_scale == 0.05
    _same_actions(agent, sac)


def test_an_rl_zoo3_run_directory_is_an_agent(sac, tmp_path):
    """The layout rl-zoo3 2.x writes: logs/<algo>/<env>_<n>/{<env>.zip, <env>/{args,config}.yml, vecnormalize.pkl}."""
    run = tmp_path / "logs" / "sac" / f"{ENV}_1"
    (run / ENV).mkdir(parents=True)
    sac.save(run / f"{ENV}.zip")
    sac.get_env().save(str(run / ENV / "vecnormalize.pkl"))
    od = "!!python/object/apply:collections.OrderedDict\n"
    (run / ENV / "args.yml").write_text(od + yaml.safe_dump([[["algo", "sac"], ["env", ENV], ["env_kwargs", None]]]))
    (run / ENV / "config.yml").write_text(
        od
        + yaml.safe_dump(
            [
                [
                    ["env_wrapper", WRAPPERS],
                    ["normalize", "{'norm_obs': True, 'norm_reward': False}"],
                    ["policy", "MlpPolicy"],
                ]
            ]
        )
    )
    agent = training.load_agent(run)
    assert (agent.env_id, agent.algo, agent.feature_kind) == (ENV, "sac", "invariant")
    _same_actions(agent, sac)
    with pytest.raises(ValueError, match="not 'RRPassiveElbow-v0'"):
        training.load_agent(run, env_id="RRPassiveElbow-v0")
    (run / ENV / "vecnormalize.pkl").unlink()
    with pytest.raises(ValueError, match="vecnormalize.pkl is missing"):
        training.load_agent(run)
    shutil.rmtree(run / ENV)
    with pytest.raises(ValueError, match="holds no agent.*no rl-zoo3 run"):
        training.load_agent(run)


def test_the_held_out_evaluation_callback_logs_every_point_at_its_step(tmp_path):
    """TensorBoard's heldout/* points and eval_curve.jsonl hold the same evaluations, at their env steps, the last
    included (any algorithm: here SAC; on the held-out suite, asked for)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from training.callbacks import HeldOutEvalCallback

    venv = VecNormalize(DummyVecEnv([_make_env]), norm_reward=False)
    model = SAC(
        "MlpPolicy",
        venv,
        learning_starts=8,
        batch_size=8,
        buffer_size=200,
        seed=0,
        policy_kwargs={"net_arch": [8]},
        tensorboard_log=str(tmp_path / "tb"),
    )
    cb = HeldOutEvalCallback(
        eval_freq=16, n_tasks=2, suite="shoulder-heldout", curve_path=tmp_path / "eval_curve.jsonl"
    )
    model.learn(40, callback=cb)
    rows = [json.loads(x) for x in (tmp_path / "eval_curve.jsonl").read_text().splitlines()]
    assert [r["timesteps"] for r in rows] == [0, 16, 32, 40] == [r["timesteps"] for r in cb.curve]
    (run,) = list((tmp_path / "tb").iterdir())
    acc = EventAccumulator(str(run))
    acc.Reload()
    assert [e.step for e in acc.Scalars("heldout/success_rate")] == [0, 16, 32, 40]
    assert [e.value for e in acc.Scalars("heldout/success_rate")] == [r["success_rate"] for r in rows]
