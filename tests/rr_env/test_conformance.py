"""Conformance with the ecosystem's own tests, over both environments.

Gymnasium 1.4 and stable-baselines3 2.9 do not ship their test suites in their wheels, so the relevant tests are
reimplemented here as faithfully as possible, with the env ids changed (upstream names in each docstring); the
comparisons use Gymnasium's own ``gymnasium.utils.env_checker.data_equivalence`` and ``check_env``.

Among them, the checks that the one batched env core made pass: infos of identical runs equal under
``data_equivalence`` (``info["final_error"]`` holds 0.0, not NaN, for free components, with the mask in
``info["fixed"]``), Python-bool flags, the ``task`` key in the native vector env's infos, and bit-identical
native vs ``SyncVectorEnv`` trajectories.
"""

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode

import rr_env
from rr_env.vector import RRArmVectorEnv

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize  # noqa: E402

from rr_env.sb3 import SB3VecEnvAdapter, make_sb3_vec_env  # noqa: E402

SEED = 0
NUM_STEPS = 150  # upstream uses 50 with short CartPole-like episodes; 150 covers two of our 64-step episodes
ENV_IDS = sorted(rr_env.ENV_IDS.values())
ELBOW, SHOULDER = rr_env.ENV_IDS["elbow"], rr_env.ENV_IDS["shoulder"]


# ---------------------------------------------------------------------------------------------------------
# Gymnasium: tests/envs/test_envs.py
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checker(env_id):
    """Gymnasium's ``check_env`` (tests/envs/test_envs.py::test_all_env_passive_env_checker's checks)."""
    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings():  # the velocity entries of the observation are unbounded, which it notes
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
        check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_determinism_rollout(env_id):
    """tests/envs/test_envs.py::test_env_determinism_rollout: two envs from the same spec and seed, the same
    actions -> equal observations, rewards, flags and infos (``data_equivalence``), across episode ends."""
    spec = gym.spec(env_id)
    env_1, env_2 = spec.make(disable_env_checker=True), spec.make(disable_env_checker=True)
    obs_1, info_1 = env_1.reset(seed=SEED)
    obs_2, info_2 = env_2.reset(seed=SEED)
    assert data_equivalence(obs_1, obs_2) and data_equivalence(info_1, info_2)
    env_1.action_space.seed(SEED)
    ended = 0
    for _ in range(NUM_STEPS):
        action = env_1.action_space.sample()
        obs_1, rew_1, term_1, trunc_1, info_1 = env_1.step(action)
        obs_2, rew_2, term_2, trunc_2, info_2 = env_2.step(action)
        assert data_equivalence(obs_1, obs_2)
        assert env_1.observation_space.contains(obs_1)
        assert rew_1 == rew_2 and term_1 == term_2 and trunc_1 == trunc_2
        assert data_equivalence(info_1, info_2), (info_1, info_2)
        if term_1 or trunc_1:
            ended += 1
            env_1.reset(seed=SEED)
            env_2.reset(seed=SEED)
    assert ended >= 1  # the final step's infos were compared


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_env(env_id):
    """tests/envs/test_envs.py::test_pickle_env: a pickled env continues exactly like the original."""
    env = gym.make(env_id)
    env.reset(seed=SEED)
    env.step(np.array([0.3], dtype=np.float32))
    pickled = pickle.loads(pickle.dumps(env))
    assert data_equivalence(env.reset(), pickled.reset())
    action = env.action_space.sample()
    assert data_equivalence(env.step(action), pickled.step(action))
    env.close()
    pickled.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spec_round_trip(env_id):
    """tests/envs/registration/test_env_spec.py (spec to JSON and back; ``gym.make(spec)`` recreates the env)."""
    env = gym.make(env_id, max_torque=250.0, task=None, angle_tol=0.02)
    spec = env.spec
    again = EnvSpec.from_json(spec.to_json())
    assert again == spec and again.entry_point == "rr_env.envs:RRArmEnv"
    assert again.vector_entry_point == "rr_env.vector:RRArmVectorEnv"
    remade = gym.make(again)
    assert remade.unwrapped.max_torque == 250.0 and remade.spec == spec
    assert data_equivalence(env.reset(seed=SEED), remade.reset(seed=SEED))
    a = np.array([-0.7], dtype=np.float32)
    assert data_equivalence(env.step(a), remade.step(a))
    # pickling keeps the spec (tests/envs/registration/test_env_spec.py::test_env_spec_pickling)
    assert pickle.loads(pickle.dumps(spec)) == spec


# ---------------------------------------------------------------------------------------------------------
# Gymnasium: tests/vector/test_vector_env.py (native vector env vs SyncVectorEnv, Sync vs Async)
# ---------------------------------------------------------------------------------------------------------
def _vector_pair(env_id, n=4, **kwargs):
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
    return native, sync


def _rollout_pair(a, b, steps=NUM_STEPS):
    """Reset both with SEED, step both with the same seeded random actions; yield both step results."""
    assert a.num_envs == b.num_envs
    assert a.single_observation_space == b.single_observation_space
    assert a.single_action_space == b.single_action_space
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    ra, rb = a.reset(seed=SEED), b.reset(seed=SEED)
    yield ra, rb
    a.action_space.seed(SEED)
    for _ in range(steps):
        actions = a.action_space.sample()
        assert actions in b.action_space
        yield a.step(actions), b.step(actions)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_native_vector_env_matches_sync_vector_env_to_round_off(env_id):
    """Native vector env vs ``SyncVectorEnv`` over the single env: same observations (to round-off), flags and
    the common info keys, with autoresets (NEXT_STEP) in between."""
    native, sync = _vector_pair(env_id)
    ends = 0
    for (oa, *ra), (ob, *rb) in _rollout_pair(native, sync):
        np.testing.assert_allclose(oa, ob, rtol=0, atol=1e-5)
        if len(ra) == 4:
            ends += int(np.sum(ra[1]))
            np.testing.assert_allclose(ra[0], rb[0], rtol=1e-9, atol=1e-9)
            assert np.array_equal(ra[1], rb[1]) and np.array_equal(ra[2], rb[2])
            for key in ("energy", "time", "_energy", "_time"):
                np.testing.assert_allclose(ra[3][key], rb[3][key], rtol=1e-9)
    assert ends > 0


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_native_vector_env_bit_identical_to_sync_vector_env(env_id):
    """Issue 10: after the compiled kernel, both run the same core: observations, rewards and flags bit-identical."""
    native, sync = _vector_pair(env_id)
    for (oa, *ra), (ob, *rb) in _rollout_pair(native, sync):
        assert np.array_equal(oa, ob)
        if len(ra) == 4:
            assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1]) and np.array_equal(ra[2], rb[2])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_native_vector_env_infos_equal_sync_vector_env(env_id):
    """tests/vector/test_vector_env.py::test_vector_env_equal's info check (``data_equivalence``), native vs sync."""
    native, sync = _vector_pair(env_id)
    for (_oa, *ra), (_ob, *rb) in _rollout_pair(native, sync):
        assert data_equivalence(ra[-1], rb[-1]), (ra[-1], rb[-1])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_equal_sync_async(env_id):
    """tests/vector/test_vector_env.py::test_vector_env_equal: ``AsyncVectorEnv`` and ``SyncVectorEnv`` over the
    single env give equal observations, rewards, flags and infos (``data_equivalence``)."""
    fns = [lambda: gym.make(env_id) for _ in range(2)]
    async_env = gym.vector.AsyncVectorEnv(fns, shared_memory=False)
    sync_env = gym.vector.SyncVectorEnv(fns)
    try:
        for (oa, *ra), (ob, *rb) in _rollout_pair(async_env, sync_env, steps=80):
            assert np.all(oa == ob)
            if len(ra) == 4:
                assert np.all(ra[0] == rb[0]) and np.all(ra[1] == rb[1]) and np.all(ra[2] == rb[2])
            assert data_equivalence(ra[-1], rb[-1])
    finally:
        async_env.close()
        sync_env.close()


# ---------------------------------------------------------------------------------------------------------
# stable-baselines3: tests/test_vec_envs.py over the adapter
# ---------------------------------------------------------------------------------------------------------
N_ENVS = 3


def _adapter(env_id, **kwargs):
    passive = "elbow" if env_id == ELBOW else "shoulder"
    return SB3VecEnvAdapter(RRArmVectorEnv(N_ENVS, passive=passive, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs))


@pytest.mark.parametrize("wrapper", [None, VecNormalize, VecMonitor])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vecenv_custom_calls(env_id, wrapper):
    """tests/test_vec_envs.py::test_vecenv_custom_calls: seed, render, env_method, get/set_attr with indices."""
    vec_env = _adapter(env_id, render_mode="rgb_array")
    if wrapper is not None:
        vec_env = wrapper(vec_env)
    vec_env.seed(0)
    vec_env.reset()
    explicit = vec_env.render(mode="rgb_array")
    implicit = vec_env.render()
    assert explicit is not None and np.array_equal(explicit, implicit)
    with pytest.warns(UserWarning):
        vec_env.render(mode="something_else")

    tasks = vec_env.env_method("task", 0, indices=None)  # a method of the batched env, once per index
    assert len(tasks) == N_ENVS and all(t == tasks[0] for t in tasks)
    setattr_results = [vec_env.set_attr("current_step", i, indices=i) for i in range(N_ENVS)]
    assert setattr_results == [None] * N_ENVS
    assert vec_env.get_attr("current_step") == list(range(N_ENVS))
    assert len(vec_env.env_method("task", 1, indices=[0, 2])) == 2
    assert vec_env.set_attr("current_step", 42, indices=None) is None
    assert vec_env.get_attr("current_step") == [42] * N_ENVS
    vec_env.reset()
    assert vec_env.set_attr("current_step", 12, indices=[0, 1]) is None
    assert vec_env.get_attr("current_step") == [12, 12, 42]
    assert vec_env.get_attr("current_step", indices=[0, 1]) == [12, 12]
    assert vec_env.get_attr("current_step", indices=[0, 2]) == [12, 42]
    vec_env.set_attr("current_step", 7, indices=[0, -1])
    assert vec_env.get_attr("current_step") == [7, 12, 7] and vec_env.get_attr("current_step", indices=[-1]) == [7]
    # Gymnasium's wrapper-attribute methods through env_method (what SB3's docs recommend)
    assert vec_env.env_method("set_wrapper_attr", "current_step", 5, indices=1) == [None]
    assert vec_env.env_method("get_wrapper_attr", "current_step") == [7, 5, 7]
    assert vec_env.has_attr("current_step") and not vec_env.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        vec_env.get_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        vec_env.env_method("set_wrapper_attr", "no_such_attribute", 1, force=False)
    # attributes of the one batched env are shared: all indices or a clear error
    vec_env.env_method("set_wrapper_attr", "max_torque", 200.0)
    assert vec_env.get_attr("max_torque") == [200.0] * N_ENVS
    with pytest.raises(ValueError, match="shared by all 3 sub-envs"):
        vec_env.set_attr("max_torque", 100.0, indices=[0])
    with pytest.raises(ValueError, match="indices"):
        vec_env.get_attr("max_torque", indices=[N_ENVS])
    assert vec_env.get_attr("max_torque") == [200.0] * N_ENVS
    vec_env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vecenv_terminal_obs_and_infos(env_id):
    """tests/test_vec_envs.py::test_vecenv_terminal_obs: 'terminal_observation' exactly on done, the reset
    observation returned; plus the env's final infos, ``overspeed`` included."""
    vec_env = _adapter(
        env_id,
        task=rr_env.Task((0, 0, 0, 0), (1.0, 0.5, 0, 0) if env_id == ELBOW else (None, 0.5, None, 0), T=1.0, N=5),
    )
    first = vec_env.reset()
    for step in range(1, 6):
        obs, rewards, dones, infos = vec_env.step(np.zeros((N_ENVS, 1), dtype=np.float32))
        assert rewards.dtype == np.float32 and len(infos) == N_ENVS
        assert np.all(dones == (step == 5))
        for info in infos:
            assert ("terminal_observation" in info) == (step == 5)
            if step == 5:
                assert set(info) >= {"final_error", "success", "integration_failed", "overspeed", "energy"}
                assert type(info["overspeed"]) is bool and info["overspeed"] is False
                assert info["terminal_observation"][16] == 0.0  # no time left
    assert np.array_equal(obs, first)  # same task again after the autoreset
    fast = _adapter(env_id, max_speed=0.5)
    fast.reset()
    for _ in range(64):
        _, _, dones, infos = fast.step(np.ones((N_ENVS, 1), dtype=np.float32))
        if dones.any():
            break
    assert all(infos[i]["overspeed"] is True for i in np.flatnonzero(dones))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vecenv_wrapper_stacks(env_id):
    """VecNormalize / VecMonitor / VecCheckNan stacked over the adapter (tests/test_vec_normalize.py,
    tests/test_vec_monitor.py, tests/test_vec_check_nan.py): episodes reported, normalised observations finite,
    attribute access through the stack."""
    base = make_sb3_vec_env(env_id, num_envs=N_ENVS, seed=SEED)
    vec_env = VecCheckNan(VecNormalize(VecMonitor(base)), raise_exception=True)
    obs = vec_env.reset()
    assert obs.shape == (N_ENVS, 18) and np.all(np.isfinite(obs))
    episodes = []
    rng = np.random.default_rng(SEED)
    for _ in range(140):
        obs, rewards, dones, infos = vec_env.step(rng.uniform(-0.2, 0.2, (N_ENVS, 1)).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
        episodes += [i["episode"] for i, d in zip(infos, dones) if d]
    assert len(episodes) >= N_ENVS and all(set(e) >= {"r", "l", "t"} for e in episodes)
    assert vec_env.get_attr("passive") == [base.venv.passive] * N_ENVS
    assert vec_env.env_method("get_wrapper_attr", "num_envs") == [N_ENVS] * N_ENVS
    with pytest.raises(ValueError):  # VecCheckNan refuses NaN actions before the env sees them
        vec_env.step(np.full((N_ENVS, 1), np.nan, dtype=np.float32))
    vec_env.close()


def test_failed_reset_does_not_keep_its_options():
    """A ``set_options`` whose reset raises must not stick: the next ``reset()`` works."""
    vec_env = make_sb3_vec_env(SHOULDER, num_envs=2, seed=SEED)
    vec_env.reset()
    states = vec_env.venv.states
    vec_env.set_options({"task": rr_env.Task((0, 0, 0, 0), (0.5, 3.14159, 0, 0))})  # contradicts eq. 62
    with pytest.raises(ValueError, match="unreachable"):
        vec_env.reset()
    assert np.array_equal(vec_env.venv.states, states)  # the batched env was not touched
    obs = vec_env.reset()
    assert obs.shape == (2, 18)
    vec_env.set_options({"task": 3})
    vec_env.reset()
    assert vec_env.venv.task(0) == vec_env.venv.task(1) == rr_env.paper_task(3)
    for bad in ({"tasks": [3, 3]}, [{"task": 3}], "task", {"task": 3, "seed": 1}):
        with pytest.raises(ValueError):
            vec_env.set_options(bad)
    for bad in (-1, 1.5, "0"):
        with pytest.raises(ValueError, match="seed"):
            vec_env.seed(bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(env_id="CartPole-v1"), "env_id"),
        (dict(num_envs=0), "num_envs"),
        (dict(seed=-1), "seed"),
        (dict(max_torque=-1.0), "max_torque"),
    ],
)
def test_make_sb3_vec_env_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_sb3_vec_env(**kwargs)


def test_missing_train_extra_names_the_install_command():
    code = (
        "import sys\nsys.modules['stable_baselines3'] = None  # as if the package were not installed\n"
        "try:\n    import rr_env.sb3\nexcept ImportError as e:\n    print(e)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "pip install 'rr-underactuated[train]'" in proc.stdout, proc.stdout + proc.stderr
