"""The agent interface: observations read by name from the env's own table, the step index, action scaling, the
registry behind load_agent (built-ins by name, saved agents by kind, entry points imported on first use)."""

import json

import gymnasium as gym
import numpy as np
import pytest

import rr_env
from rr_env.core import OBS_NAMES
from training import Agent, load_agent, register_agent, register_agent_kind
from training.agents import BUILTIN_AGENTS, RandomAgent, ZeroAgent
from training.common import observation as ob
from training.common import registry
from training.common.registry import agent_kinds, agent_names, resolve_entry_point
from training.features import MIRROR_SIGNS, features

ENV = "RRPassiveShoulder-v0"


def test_the_observation_columns_are_the_envs_own():
    assert ob.OBS_NAMES is OBS_NAMES and ob.OBS_SIZE == 18
    names = lambda cols: [OBS_NAMES[i] for i in range(18)[cols]]  # noqa: E731
    assert names(ob.COS) == ["cos_theta1", "cos_theta2"] and names(ob.SIN) == ["sin_theta1", "sin_theta2"]
    assert names(ob.VELOCITY) == ["dtheta1", "dtheta2"]
    assert names(ob.FIXED_ANGLE) == ["fixed_theta1", "fixed_theta2"]
    assert OBS_NAMES[ob.TIME_LEFT_FRACTION] == "time_left_fraction" and OBS_NAMES[ob.TIME_LEFT] == "time_left"
    assert MIRROR_SIGNS.tolist() == [1, -1, 1, -1, -1, -1, 1, -1, 1, -1, -1, -1, 1, 1, 1, 1, 1, 1]
    assert ob.columns("cos_theta1", "dtheta2") == slice(0, 6, 5)
    assert ob.columns("dtheta1", "cos_theta1", "time_left") == [4, 0, 17]


@pytest.mark.parametrize("N", [16, 64, 1000])
def test_the_step_index_of_every_step_of_an_episode(N):
    env = gym.make(ENV)
    obs, info = env.reset(seed=0, options={"task": rr_env.TaskSampler("shoulder", N=N).sample_many(1, 0)[0]})
    seen = [obs]
    for _ in range(N):
        obs, *_ = env.step(np.zeros(1))
        seen.append(obs)
    o = np.stack(seen)
    assert ob.step_index(o, N).tolist() == list(range(N + 1))
    assert ob.steps_left(o, N).tolist() == list(range(N, -1, -1))
    x, k = ob.state_from_obs(o, N, np.zeros((N + 1, 4)))
    assert k.tolist() == list(range(N + 1)) and np.all(np.abs(x[:, :2]) <= np.pi)


class _Constant(Agent):
    name = "constant"

    def act(self, obs, deterministic):
        return np.full((len(obs), 1), 3.0)


def test_the_agent_base_batches_scales_and_clips():
    a = _Constant(ENV)
    assert (a.env_id, a.passive, a.max_torque, a.spec.N) == (ENV, "shoulder", 400.0, None)
    act, state = a.predict(np.zeros(18, dtype=np.float32))
    assert act.shape == (1,) and act[0] == 1.0 and state is None
    a.action_scale = 0.05
    assert np.array_equal(a.predict(np.zeros((4, 18)))[0], np.full((4, 1), 0.05))
    with pytest.raises(ValueError, match="shape"):
        a.predict(np.zeros((2, 17)))
    assert a.actions_from_torques(np.array([200.0]))[0] == 0.5
    assert _Constant(ENV, max_torque=200.0).actions_from_torques(np.array([200.0]))[0] == 1.0
    with pytest.raises(ValueError, match="max_torque"):
        _Constant(ENV, max_torque=-1.0)


def test_load_agent_errors():
    with pytest.raises(ValueError, match="needs env_id"):
        load_agent("zero")
    with pytest.raises(ValueError, match="neither a built-in"):
        load_agent("no-such-agent", env_id=ENV)
    with pytest.raises(ValueError, match="unknown env id"):
        load_agent("zero", env_id="CartPole-v1")
    a = load_agent("random", env_id=ENV)
    act, state = a.predict(np.zeros(18, dtype=np.float32))
    assert act.shape == (1,) and state is None and -1 <= act[0] <= 1


def test_the_registry_holds_the_built_ins_and_the_saved_kinds(tmp_path, monkeypatch):
    monkeypatch.setattr(registry, "_AGENTS", dict(registry._AGENTS))  # this test's registrations end with it
    monkeypatch.setattr(registry, "_KINDS", dict(registry._KINDS))
    assert set(agent_names()) == set(BUILTIN_AGENTS) and {"bc", "dagger", "ppo"} <= set(agent_kinds())
    assert isinstance(load_agent("zero", env_id=ENV), ZeroAgent)
    assert load_agent("random", env_id=ENV, seed=3).seed == 3
    assert load_agent("zero", env_id=ENV, max_torque=100.0).max_torque == 100.0
    assert resolve_entry_point("training.agents:RandomAgent") is RandomAgent
    with pytest.raises(ValueError, match="entry point"):
        resolve_entry_point("no colon")
    # a learner of one's own registers its saved kind (an entry point string is imported on first use)
    register_agent_kind(
        "constant-test", lambda path: _Constant(json.loads((path / "agent.json").read_text())["env_id"])
    )
    register_agent("constant-test", _Constant)
    (tmp_path / "agent.json").write_text(json.dumps({"kind": "constant-test", "env_id": ENV}))
    assert isinstance(load_agent(tmp_path, env_id=ENV), _Constant)
    assert isinstance(load_agent("constant-test", env_id=ENV), _Constant)
    with pytest.raises(ValueError, match="trained on"):
        load_agent(tmp_path, env_id="RRPassiveElbow-v0")
    (tmp_path / "agent.json").write_text(json.dumps({"kind": "nope", "env_id": ENV}))
    with pytest.raises(ValueError, match="unknown agent kind 'nope'"):
        load_agent(tmp_path)


def test_features_read_the_same_columns_as_before():
    """The feature sets by name equal the former index arithmetic (the column layout of OBS_NAMES)."""
    o = np.random.default_rng(0).standard_normal((7, 18)).astype(np.float32)
    o[:, 12:16] = np.random.default_rng(1).integers(0, 2, (7, 4))
    ref_dv = (o[:, 4:6] - o[:, 10:12]) * o[:, 14:16]
    inv = features(o, "invariant")
    assert np.array_equal(inv[:, 0:4], o[:, 2:6]) and np.array_equal(inv[:, 4:12], o[:, 10:18])
    assert np.array_equal(inv[:, 16:18], ref_dv)
    assert features(o, "terminal").shape == (7, 28) and features(o, "errors").shape == (7, 26)
