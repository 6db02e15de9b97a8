"""The batched vector env and the SB3 adapter agree with single environments."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rr_env
from rr_env import Task, TaskSampler, paper_task
from rr_env.vector import RRArmVectorEnv

IDS = list(rr_env.ENV_IDS.items())


def test_make_vec_returns_the_native_vector_env():
    v = gym.make_vec("rr_env:RRPassiveElbow-v0", num_envs=64, vectorization_mode="vector_entry_point")
    assert isinstance(v, RRArmVectorEnv) and v.num_envs == 64
    assert v.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = v.reset(seed=0)
    assert obs.shape == (64, 18) and v.observation_space.contains(obs)
    assert v.action_space.shape == (64, 1)
    v.close()


def _single_episodes(env_id, n, seed, actions, max_torque=60.0):
    """What n single envs seeded seed + i produce under the actions, resetting after termination (NEXT_STEP)."""
    envs = [gym.make(env_id, max_torque=max_torque) for _ in range(n)]
    obs = [np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])]
    rews, terms = [], []
    done = [False] * n
    for a in actions:
        o, r, t = [], [], []
        for i, e in enumerate(envs):
            if done[i]:
                oi, _ = e.reset()
                ri, ti = 0.0, False
            else:
                oi, ri, ti, _, _ = e.step(a[i])
            o.append(oi), r.append(ri), t.append(ti)
        done = t
        obs.append(np.stack(o)), rews.append(r), terms.append(t)
    return np.array(obs), np.array(rews), np.array(terms)


@pytest.mark.parametrize("passive, env_id", IDS)
def test_vector_env_matches_single_envs_across_autoresets(passive, env_id):
    n, steps = 5, 150  # > 2 episodes of 64 steps, so two autoresets per sub-env
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    o_s, r_s, t_s = _single_episodes(env_id, n, 10, actions)
    v = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_torque=60.0)
    obs, _ = v.reset(seed=10)
    o_v, r_v, t_v = [obs], [], []
    for a in actions:
        obs, r, t, tr, info = v.step(a)
        assert not tr.any() and info["_energy"].all()
        o_v.append(obs), r_v.append(r), t_v.append(t)
    assert np.array_equal(np.array(t_v), t_s) and t_s[63].all() and t_s[128].all()
    assert np.allclose(np.array(o_v), o_s, rtol=0, atol=1e-5)
    assert np.allclose(np.array(r_v), r_s, rtol=1e-9, atol=1e-9)


def test_same_step_mode_final_obs_and_info():
    task = Task((0.0, 0.0, 0.0, 0.0), (0.5, None, None, None), T=0.1, N=4)
    v = RRArmVectorEnv(3, "elbow", task=task, autoreset_mode=AutoresetMode.SAME_STEP)
    assert v.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs0, _ = v.reset(seed=0)
    for _k in range(4):
        obs, r, term, trunc, info = v.step(np.full((3, 1), 0.1, np.float32))
    assert term.all() and info["_final_obs"].all()
    assert np.array_equal(obs, obs0)  # already reset to the task's start
    fin = info["final_info"]
    assert fin["_success"].all() and not fin["success"].any() and fin["final_error"].shape == (3, 4)
    assert (fin["final_error"][:, 1:] == 0.0).all() and not fin["fixed"][:, 1:].any() and fin["fixed"][:, 0].all()
    assert fin["energy"][0] == pytest.approx(40.0**2 * 0.1)
    assert info["final_obs"][0][16] == 0.0 and v.task(1) == task


def test_reset_options_and_seeding():
    tasks = [paper_task(3), paper_task(4)]
    v = RRArmVectorEnv(2, "shoulder")
    v.reset(options={"tasks": [t.to_dict() for t in tasks]})
    assert [v.task(i) for i in range(2)] == tasks
    v.reset(options={"task": 4})
    assert v.task(0) == v.task(1) == paper_task(4)
    v.reset(seed=[7, 8])
    a = [v.task(i) for i in range(2)]
    v.reset(seed=7)
    assert (
        [v.task(i) for i in range(2)]
        == a
        == [TaskSampler("shoulder").sample(gym.utils.seeding.np_random(s)[0]) for s in (7, 8)]
    )
    with pytest.raises(ValueError, match="num_envs=2 tasks"):
        v.reset(options={"tasks": tasks[:1]})
    with pytest.raises(ValueError, match="holonomic constraint"):
        v.reset(options={"task": Task((0, 0, 0, 0), (0.0, math.pi, None, None))})
    with pytest.raises(ValueError, match="either 'task' or 'tasks'"):
        v.reset(options={"bogus": 1})


def test_bad_actions_raise_and_change_nothing():
    v = RRArmVectorEnv(4, "elbow")
    v.reset(seed=0)
    v.step(np.full((4, 1), 0.2))
    before = v.states
    bad = np.zeros((4, 1))
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="sub-env 2"):
        v.step(bad)
    with pytest.raises(ValueError, match=r"shape \(4, 1\)"):
        v.step(np.zeros((3, 1)))
    assert np.array_equal(v.states, before)
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        RRArmVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode must be NEXT_STEP or SAME_STEP"):
        RRArmVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)


def test_integration_failure_is_isolated():
    """A sub-env whose step cannot be integrated (absurd speed, put in by hand) ends alone, flagged, keeping its
    state; the others advance."""
    v = RRArmVectorEnv(3, "elbow")
    v.reset(options={"tasks": [Task((0, 0, w, 0), (1.0, None, None, None)) for w in (1.0, 1.0, 1.0)]})
    v._ep.x[1, 2] = 1e200
    before = v.states
    obs, r, term, trunc, info = v.step(np.zeros((3, 1)))
    assert term.tolist() == [False, True, False] and info["integration_failed"].tolist() == [False, True, False]
    assert info["_integration_failed"].tolist() == [False, True, False] and np.isfinite(r).all()
    assert np.array_equal(v.states[1], before[1]) and not np.array_equal(v.states[0], before[0])


def _sync_and_native(env_id, n, mode, **kwargs):
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)], autoreset_mode=mode)
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs)
    return sync, native


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("passive, env_id", IDS)
def test_native_vector_env_equals_sync_vector_env_bit_for_bit(passive, env_id, mode):
    """Same core => the native vector env returns exactly SyncVectorEnv's observations, rewards, flags and infos
    (keys, masks, dtypes, values, tasks), across autoresets, overspeed failures and episodes of different N."""
    from gymnasium.utils.env_checker import data_equivalence

    n = 4
    sampler = TaskSampler(passive, N=20)
    sync, native = _sync_and_native(env_id, n, mode, sampler=sampler, max_speed=8.0)
    rng = np.random.default_rng(0)
    a, b = sync.reset(seed=3), native.reset(seed=3)
    assert data_equivalence(a, b, exact=True)
    ends = overspeed = 0
    for _ in range(70):
        act = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        a, b = sync.step(act), native.step(act)
        assert data_equivalence(a, b, exact=True), (a, b)
        ends += int(a[2].sum())
        fin = a[4].get("final_info", a[4])
        overspeed += int(np.sum(fin.get("overspeed", 0)))
    assert ends > 4 and overspeed > 0
    sync.close(), native.close()


def test_sb3_adapter_matches_single_envs_and_trains():
    from stable_baselines3 import PPO

    from rr_env.sb3 import SB3VecEnvAdapter, make_sb3_vec_env

    n = 3
    tasks = [paper_task(1), Task((0.1, 0.2, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), T=0.5, N=8), paper_task(2)]
    adapter = make_sb3_vec_env("RRPassiveElbow-v0", num_envs=n, seed=0)
    adapter.set_options([{"task": t} for t in tasks])
    obs = adapter.reset()
    singles = [gym.make("RRPassiveElbow-v0") for t in tasks]
    # sub-env i is seeded 0 + i; its later (auto)resets draw from the sampler like a single env's reset()
    assert np.array_equal(
        obs, np.stack([e.reset(seed=i, options={"task": t})[0] for i, (e, t) in enumerate(zip(singles, tasks))])
    )
    rng = np.random.default_rng(0)
    seen_terminal = 0
    for _k in range(20):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        obs, rew, dones, infos = adapter.step(a)
        for i, e in enumerate(singles):
            o, r, term, _, info = e.step(a[i])
            assert dones[i] == term and rew[i] == pytest.approx(r, rel=1e-6)
            if term:
                seen_terminal += 1
                assert np.allclose(infos[i]["terminal_observation"], o, atol=1e-5)
                assert infos[i]["success"] == info["success"] and not infos[i]["TimeLimit.truncated"]
                assert infos[i]["energy"] == pytest.approx(info["energy"])
                o, _ = e.reset()  # SB3 semantics: the returned observation is the reset one
            assert np.allclose(obs[i], o, atol=1e-5)
    assert seen_terminal == 1  # sub-env 1 (N = 8) ended at step 8, then drew a 64-step task
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnvAdapter(RRArmVectorEnv(2))
    model = PPO(
        "MlpPolicy", make_sb3_vec_env("RRPassiveShoulder-v0", num_envs=4, seed=0), n_steps=64, seed=0, device="cpu"
    )
    model.learn(256)
    assert model.num_timesteps >= 256


def _step_big_vector_env(queue):
    v = RRArmVectorEnv(300, "elbow")
    v.reset(seed=0)
    obs, *_ = v.step(np.full((300, 1), 0.5, np.float32))
    queue.put(float(obs.sum()))


def test_forked_child_steps_a_big_vector_env_after_the_parent_used_the_thread_pool():
    """After fork the child runs the serial kernels (numba's thread pools are not fork-safe); same numbers."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    v = RRArmVectorEnv(300, "elbow")  # >= PARALLEL_MIN_STATES: the parent uses the parallel kernel (2 threads)
    v.reset(seed=0)
    expected = float(v.step(np.full((300, 1), 0.5, np.float32))[0].sum())
    queue = ctx.Queue()
    p = ctx.Process(target=_step_big_vector_env, args=(queue,))
    p.start()
    p.join(timeout=120)
    assert p.exitcode == 0 and queue.get(timeout=5) == expected


# ---------------------------------------------------------------------------------------------------------
# Autoresets in compiled passes: the same task stream, Task objects and generator states as single envs
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("passive, env_id", IDS)
def test_autoresets_draw_the_task_stream_of_single_envs_seeded_alike(passive, env_id):
    """Sub-env i of a vector env reset with seed s draws the tasks sampler.sample draws from seeding.np_random(s + i),
    in order, across autoresets at different times (episodes end at N or earlier by overspeed), and its generator
    ends in the same state."""
    from gymnasium.utils import seeding

    n, seed = 7, 20
    sampler = TaskSampler(passive, N=12)
    v = RRArmVectorEnv(n, passive, sampler=sampler, max_speed=6.0)
    _, info = v.reset(seed=seed)
    seen = [[t] for t in info["task"]]
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(150):
        _, _, term, _, info = v.step(rng.uniform(-1, 1, (n, 1)))
        ends += int(term.sum())
        for i, t in enumerate(info["task"]):
            if t is not seen[i][-1]:
                seen[i].append(t)
    assert ends > 3 * n and len({len(s) for s in seen}) > 1  # the sub-envs reset at different times
    for i in range(n):
        g = seeding.np_random(seed + i)[0]
        expected = [sampler.sample(g) for _ in seen[i]]
        assert seen[i] == expected and all(type(t) is Task and vars(t) == vars(e) for t, e in zip(seen[i], expected))
        assert repr(v._rngs[i].bit_generator.state) == repr(g.bit_generator.state)


def test_info_task_holds_tasks_equal_to_validated_ones_in_a_fresh_array():
    v = RRArmVectorEnv(5, "shoulder", sampler=TaskSampler("shoulder", N=3))
    _, first = v.reset(seed=1)
    for _ in range(4):
        _, _, _, _, info = v.step(np.zeros((5, 1), np.float32))
    tasks = info["task"]
    assert tasks.dtype == object and tasks.shape == (5,) and info["_task"].all()
    for t in tasks:
        ref = Task(**t.to_dict())
        assert type(t) is Task and t == ref and hash(t) == hash(ref) and vars(t) == vars(ref)
    tasks[:] = None  # the caller's array: the env keeps its own
    assert all(isinstance(v.task(i), Task) for i in range(5)) and first["task"][0] is not None


def test_pickled_and_copied_vector_envs_continue_alike():
    import copy
    import pickle

    from gymnasium.utils.env_checker import data_equivalence

    v = RRArmVectorEnv(6, "elbow", sampler=TaskSampler("elbow", N=5), max_speed=5.0)
    v.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(7):
        v.step(rng.uniform(-1, 1, (6, 1)))
    clones = [copy.deepcopy(v), pickle.loads(pickle.dumps(v))]
    for _ in range(12):
        a = rng.uniform(-1, 1, (6, 1))
        out = v.step(a)
        for c in clones:
            assert data_equivalence(out, c.step(a), exact=True)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_constructor_task_and_unseeded_resets_equal_sync_vector_env(mode):
    """Autoresets onto the constructor's task (one task's arrays reused) equal SyncVectorEnv's, and a caller that
    edits the returned arrays in place does not change which sub-envs reset."""
    from gymnasium.utils.env_checker import data_equivalence

    task = Task((0.1, -0.2, 0.0, 0.0), (0.5, None, 0.0, None), T=0.3, N=6)
    sync, native = _sync_and_native("RRPassiveElbow-v0", 3, mode, task=task)
    assert data_equivalence(sync.reset(seed=0), native.reset(seed=0), exact=True)
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        out_s, out_n = sync.step(a), native.step(a)
        assert data_equivalence(out_s, out_n, exact=True)
        out_s[2][:] = False  # the caller's arrays
        out_n[2][:] = False
    unseeded = RRArmVectorEnv(4, "shoulder", sampler=TaskSampler("shoulder", N=2))
    unseeded.reset(options={"task": paper_task(3, N=2)})  # no generator yet: created at the first autoreset
    for _ in range(3):
        unseeded.step(np.zeros((4, 1)))
    assert all(g is not None for g in unseeded._rngs) and unseeded.task(0) != paper_task(3, N=2)


class _FixedHorizonSampler(TaskSampler):
    """A TaskSampler subclass with its own draw (every horizon 0.25 s)."""

    def draw(self, rng):
        d = super().draw(rng)
        d[-1] = 0.25
        return d


def test_a_sampler_subclass_keeps_its_own_draw():
    sampler = _FixedHorizonSampler("shoulder", N=4)
    v = RRArmVectorEnv(3, "shoulder", sampler=sampler)
    _, info = v.reset(seed=0)
    for _ in range(9):
        _, _, _, _, info = v.step(np.zeros((3, 1)))
    assert all(t.T == 0.25 and type(t) is Task and t == Task(**t.to_dict()) for t in info["task"])
    assert v.task(0) != TaskSampler("shoulder", N=4).sample(gym.utils.seeding.np_random(0)[0])
