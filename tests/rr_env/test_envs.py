"""The single environments: API conformance, seeding, tasks, rewards and infos, and the error paths."""

import dataclasses
import inspect
import math
import os
import warnings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest

import rr_env
from rr_env import ArmParams, Task, TaskSampler, core, integrators, paper_task
from rr_env.envs import OBS_SIZE, RRArmEnv
from rr_env.vector import RRArmVectorEnv

IDS = list(rr_env.ENV_IDS.items())


@pytest.mark.parametrize("passive, env_id", IDS)
def test_passes_gymnasium_and_sb3_checkers(passive, env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    assert isinstance(env.unwrapped, RRArmEnv) and env.unwrapped.passive == passive
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert gym.make(f"rr_env:{env_id}").spec.max_episode_steps is None


@pytest.mark.parametrize("passive, env_id", IDS)
def test_same_seed_same_episode(passive, env_id):
    def episode(seed):
        env = gym.make(env_id)
        obs, info = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        done = False
        while not done:
            obs, r, done, trunc, info = env.step(env.action_space.sample() * 0.1)
            out.append(np.append(obs, r))
        # the next reset continues the seeded generator: the second task is reproducible too
        out.append(env.reset()[0])
        return out, info

    a, ia = episode(5)
    b, ib = episode(5)
    c, _ = episode(6)
    assert len(a) == 66 and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert ia["task"] == ib["task"] and ia["energy"] == ib["energy"]
    assert not np.array_equal(a[0], c[0])


def test_paper_task_replays_the_integrator_exactly():
    """Zero torque on problem 4: the env's states are the integrator's rollout, the energy is 0."""
    env = gym.make("RRPassiveShoulder-v0", task=4)
    env.reset(seed=0)
    base = env.unwrapped
    assert base.dt == 1 / 64 and base.max_torque == 400.0 and base.task == paper_task(4)
    X = integrators.rollout(ArmParams(), "shoulder", paper_task(4).x0, np.zeros(64), 1 / 64)
    for k in range(64):
        obs, r, term, trunc, info = env.step(np.zeros(1, dtype=np.float32))
        assert np.array_equal(base.state, X[k + 1]) and not trunc
        assert term == (k == 63)
    # free components (theta1, dtheta1 of problem 4) report 0.0, with the mask in info["fixed"]
    assert info["energy"] == 0.0 and info["final_error"][0] == 0.0 and info["final_error"][2] == 0.0
    assert info["fixed"].tolist() == [False, True, False, True] and info["fixed"].dtype == bool
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(1, dtype=np.float32))


def test_rewards_energy_success_and_wrapping():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.2, 0.2, (32, 1)).astype(np.float32)
    x0 = (0.3, -0.4, 0.5, 0.0)
    u = actions[:, 0].astype(np.float64) * 400.0
    X = integrators.rollout(ArmParams(), "elbow", x0, u, 0.5 / 32)
    xT = X[-1]
    # target = the reached state, with theta1 shifted by 2 pi: success (angle errors are wrapped)
    task = Task(x0, (xT[0] + 2 * math.pi, xT[1], xT[2], None), T=0.5, N=32)
    env = gym.make("RRPassiveElbow-v0")
    obs, info = env.reset(options={"task": task.to_dict()})
    total = 0.0
    for a in actions:
        obs, r, term, _, info = env.step(a)
        total += r
    energy = float(np.sum(u**2) * 0.5 / 32)
    assert info["energy"] == pytest.approx(energy) and total == pytest.approx(-energy, rel=1e-9)
    assert info["success"] and np.abs(info["final_error"]).max() < 1e-9 and info["final_error"][3] == 0.0
    assert not info["fixed"][3]
    assert obs[16] == 0.0 and obs[17] == 0.0
    # now miss theta2 by 0.1 rad: penalty terminal_penalty * (0.1 / angle_tol)^2 = 10 * 100
    env.reset(options={"task": Task(x0, (None, xT[1] + 0.1, None, None), T=0.5, N=32)})
    total = sum(env.step(a)[1] for a in actions)
    assert total == pytest.approx(-energy - 1000.0, rel=1e-6)


def test_observation_layout():
    env = gym.make("RRPassiveShoulder-v0")
    obs, info = env.reset(seed=3)
    t = info["task"]
    x = env.unwrapped.state
    assert obs.shape == (OBS_SIZE,) and obs.dtype == np.float32
    expected = [
        math.cos(x[0]),
        math.sin(x[0]),
        math.cos(x[1]),
        math.sin(x[1]),
        x[2],
        x[3],
        0.0,
        0.0,
        math.cos(t.xf[1]),
        math.sin(t.xf[1]),
        0.0,
        t.xf[3],
        0,
        1,
        0,
        1,
        1.0,
        t.T,
    ]
    assert np.allclose(obs, expected, atol=1e-6)
    obs, *_ = env.step(np.zeros(1, np.float32))
    assert obs[16] == pytest.approx(63 / 64) and obs[17] == pytest.approx(t.T * 63 / 64)


def test_task_sources():
    env = gym.make("RRPassiveElbow-v0", task=2)
    assert env.reset(seed=1)[1]["task"] == paper_task(2)
    assert env.reset(options={"task": 1})[1]["task"] == paper_task(1)
    assert env.reset()[1]["task"] == paper_task(2)  # options apply to one reset only
    sampler = TaskSampler("elbow", T_range=(2.0, 2.0), N=10)
    env = gym.make("RRPassiveElbow-v0", sampler=sampler)
    _, info = env.reset(seed=0)
    assert info["task"] == sampler.sample_many(1, seed=0)[0] and env.unwrapped.dt == 0.2


def test_bad_actions_raise_and_change_nothing():
    env = gym.make("RRPassiveElbow-v0", task=1)
    env.reset()
    env.step(np.array([0.5], np.float32))
    base = env.unwrapped
    before, t_before, e_before = base.state, base.time, base.energy
    for bad, match in [
        (np.array([np.nan], np.float32), "finite"),
        (np.array([np.inf]), "finite"),
        (np.zeros(2, np.float32), r"shape \(1,\)"),
        (np.zeros((1, 1), np.float32), r"shape \(1,\)"),
        ("a", "array of real numbers"),
        ({"a": 1}, "array of real numbers"),
        (object(), "real numbers"),
        (np.array(["0.5"]), "real numbers"),
        (np.array([0.5 + 0j]), "real numbers"),
        (np.array([True]), "real numbers"),
        ([[0.1], [0.2, 0.3]], "array of real numbers"),
    ]:
        with pytest.raises(ValueError, match=match):
            base.step(bad)
        assert np.array_equal(base.state, before) and base.time == t_before and base.energy == e_before
    # finite actions outside [-1, 1] saturate
    s1 = gym.make("RRPassiveElbow-v0", task=1)
    s1.reset()
    s1.step(np.array([5.0], np.float32))
    s2 = gym.make("RRPassiveElbow-v0", task=1)
    s2.reset()
    s2.step(np.array([1.0], np.float32))
    assert np.array_equal(s1.unwrapped.state, s2.unwrapped.state)


def test_task_errors_at_reset_and_construction():
    env = gym.make("RRPassiveShoulder-v0")
    with pytest.raises(ValueError, match=r"holonomic constraint \(eq. 62\)"):
        env.reset(options={"task": Task((0, 0, 0, 0), (0.0, math.pi, None, None))})
    with pytest.raises(ValueError, match=r"conserved momentum \(eq. 58\)"):
        env.reset(options={"task": {"x0": [0, 0, 5, 0], "xf": [None, math.pi, 0.0, 0.0]}})
    with pytest.raises(ValueError, match="paper problem 1 is for the passive elbow"):
        gym.make("RRPassiveShoulder-v0", task=1)
    with pytest.raises(ValueError, match="unknown task keys"):
        env.reset(options={"task": {"x0": [0] * 4, "xf": [None, 1.0, None, None], "T0": 1}})
    with pytest.raises(ValueError, match="only contain the key 'task'"):
        env.reset(options={"seed": 1})
    for kwargs, match in [
        ({"max_torque": 0.0}, "max_torque must be positive"),
        ({"angle_tol": math.nan}, "angle_tol must be a finite"),
        ({"integrator": "euler"}, "integrator must be one of"),
        ({"substeps": 0}, "substeps must be a positive integer"),
        ({"sampler": TaskSampler("shoulder")}, "sampler must be a TaskSampler with passive='elbow'"),
        ({"render_mode": "ascii"}, "render_mode must be"),
        ({"terminal_penalty": -1.0}, "terminal_penalty must be non-negative"),
        ({"params": {"m1": 1}}, "params must be an rr_env.ArmParams"),
    ]:
        with pytest.raises(ValueError, match=match):
            RRArmEnv("elbow", **kwargs)
    with pytest.raises(ValueError, match="passive must be"):
        RRArmEnv("wrist")


def test_integration_failure_ends_the_episode():
    """A step the integrator cannot take (here: a state of absurd speed, put in by hand) ends the episode as an
    integration failure; the state keeps its last valid value and the reward stays finite."""
    env = gym.make("RRPassiveElbow-v0", task=1)
    env.reset()
    env.step(np.array([0.3], np.float32))
    base = env.unwrapped
    base._ep.x[0, 2] = 1e100
    before = base.state
    obs, r, term, trunc, info = env.step(np.array([0.3], np.float32))
    assert term and not trunc and info["integration_failed"] is True and info["success"] is False
    assert info["overspeed"] is False and np.array_equal(base.state, before) and np.isfinite(r)


def test_infos_are_plain_python_and_equal_across_identical_runs():
    from gymnasium.utils.env_checker import data_equivalence

    def run():
        env = gym.make("RRPassiveShoulder-v0", max_speed=3.0)
        env.reset(seed=3)
        env.action_space.seed(3)
        infos = []
        for _ in range(200):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            infos.append(info)
            if term:
                infos.append(env.reset()[1])
        return infos

    a, b = run(), run()
    finals = [i for i in a if "final_error" in i]
    assert finals and data_equivalence(a, b, exact=True)
    assert any(i["overspeed"] for i in finals)
    for i in finals:
        assert all(type(i[key]) is bool for key in ("success", "integration_failed", "overspeed"))
        assert type(i["energy"]) is float and type(i["time"]) is float


def test_midpoint_substeps_refine_the_motion():
    def final(substeps, integrator="midpoint"):
        env = gym.make("RRPassiveShoulder-v0", task=4, substeps=substeps, integrator=integrator, max_speed=None)
        env.reset()
        for _ in range(64):
            env.step(np.array([0.2], np.float32))
        return env.unwrapped.state

    ref = final(1, "reference")
    e1, e4 = (np.abs(final(s) - ref).max() for s in (1, 4))
    assert e4 < e1 / 10


def test_step_refinement_prevents_spurious_midpoint_roots():
    """Full-torque random actions at dt = 3/64 s: with the refinement the env tracks the scipy reference; one
    plain midpoint step per control step (max_step_angle=None) lands on spurious roots (absurd speeds)."""
    rng = np.random.default_rng(0)
    actions = rng.choice([-1.0, 1.0], size=(64, 1)).astype(np.float32)
    task = Task((0.5, 1.0, 1.0, -1.0), (None, 0.0, None, None), T=3.0, N=64)

    def final(**kwargs):
        env = gym.make("RRPassiveShoulder-v0", task=task, max_speed=None, **kwargs)
        env.reset()
        for a in actions[:16]:  # the motion is chaotic; 16 steps already reach 80 rad/s
            env.step(a)
        return env.unwrapped.state

    ref = final(integrator="reference")
    refined = final()
    plain = final(max_step_angle=None)
    assert np.abs(refined - ref).max() < 0.02 * (1 + np.abs(ref).max())
    assert np.abs(plain - ref).max() > 20 * np.abs(refined - ref).max()
    # at N = 64 on the paper's problem 1 with a bang-bang sequence no step is refined
    from rr_env.integrators import refinement

    x = np.array(paper_task(1).x0)
    for a in actions:
        assert refinement(ArmParams(), "elbow", x, 330.0 * float(a[0]), 1 / 64, 1.0) == 1
        x = integrators.step(ArmParams(), "elbow", x, 330.0 * float(a[0]), 1 / 64)


def test_overspeed_terminates_as_failure():
    """A joint faster than max_speed ends the episode at once, unsuccessfully, with the penalty applied."""
    env = gym.make("RRPassiveElbow-v0", task=1, max_speed=5.0)
    env.reset(seed=0)
    for k in range(64):  # noqa: B007 (k read after the loop)
        _, reward, terminated, truncated, info = env.step(np.array([1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated and k < 63
    assert info["overspeed"] and not info["success"]
    assert np.max(np.abs(env.unwrapped.state[2:])) > 5.0
    with pytest.raises(ValueError, match="max_speed"):
        gym.make("RRPassiveElbow-v0", max_speed=-1.0)


@pytest.mark.parametrize("integrator", ["midpoint", "rk4", "reference"])
@pytest.mark.parametrize("passive, env_id", IDS)
def test_core_replay_is_the_env_episode_bit_for_bit(passive, env_id, integrator):
    """``rr_env.core.replay`` (one compiled call per episode) returns exactly what ``reset`` and ``step`` return:
    observations, rewards, energies, times and the terminal flags, on full episodes, on episodes ended early by
    overspeed, and with actions beyond [-1, 1] (clipped) or fewer than N."""
    env = gym.make(env_id, integrator=integrator, max_speed=20.0)
    cfg = env.unwrapped.config
    rng = np.random.default_rng(1)
    early = 0
    for task in TaskSampler(passive).sample_many(4 if integrator == "reference" else 12, seed=2):
        for scale, n in ((0.2, task.N), (3.0, task.N), (0.5, task.N // 2)):
            actions = (rng.uniform(-1, 1, (n, 1)) * scale).astype(np.float32)
            r = core.replay(cfg, task, actions)
            obs, info = env.reset(options={"task": task})
            observations, rewards, energy, time, term = [obs], [], [0.0], [0.0], False
            for a in actions:
                obs, rew, term, trunc, info = env.step(a)
                observations.append(obs), rewards.append(rew), energy.append(info["energy"]), time.append(info["time"])
                if term:
                    break
            early += term and len(rewards) < task.N
            assert np.array_equal(np.array(observations), r.observations) and r.steps == len(rewards)
            assert np.array_equal(rewards, r.rewards) and np.array_equal(energy, r.energy)
            assert np.array_equal(time, r.time) and r.terminated == term
            assert np.array_equal(r.actions, np.clip(actions[: r.steps, 0].astype(np.float64), -1, 1))
            if term:
                assert np.array_equal(info["final_error"], r.final_error)
                assert (r.success, r.overspeed, r.integration_failed) == (
                    info["success"],
                    info["overspeed"],
                    info["integration_failed"],
                )
            else:
                assert not (r.success or r.overspeed or r.integration_failed)
    assert early > 0  # the overspeed path was taken


def test_core_replay_refuses_bad_actions():
    env = gym.make("RRPassiveElbow-v0")
    task = TaskSampler("elbow").sample_many(1, seed=0)[0]
    for bad in (np.full((4, 1), np.nan), np.zeros((4, 2)), "left", None):
        with pytest.raises(ValueError, match="actions"):
            core.replay(env.unwrapped.config, task, bad)


@pytest.mark.parametrize("passive, env_id", IDS)
def test_a_failed_reset_leaves_the_env_clean(passive, env_id):
    """A reset whose task raises its documented ``ValueError`` changes nothing (not the generator, even with a
    seed) and leaves the env needing a reset: the next ``reset(seed=0)`` and its steps are a fresh env's, through
    ``gym.make``'s default wrappers.  (Those leave out Gymnasium's passive checker: in Gymnasium 1.4 it marks itself
    checked before the first reset returns, so after a first reset that raises its first step fails inside the
    checker, whatever the env; ``check_env`` runs its checks in test_passes_gymnasium_and_sb3_checkers.)"""
    other = {"elbow": 4, "shoulder": 1}[passive]  # a paper problem of the other passive joint
    a = np.array([0.3], np.float32)

    def run(env):
        obs, info = env.reset(seed=0)
        steps = [env.step(a) for _ in range(3)]
        return obs, [s[0] for s in steps], [s[1] for s in steps]

    fresh = run(gym.make(env_id))
    for env in (gym.make(env_id), gym.make(env_id, render_mode="rgb_array")):
        with pytest.raises(ValueError, match=f"paper problem {other}"):
            env.reset(options={"task": other})
        again = run(env)
        assert np.array_equal(again[0], fresh[0]) and all(map(np.array_equal, again[1], fresh[1]))
        assert again[2] == fresh[2]
        # mid-episode: a failed reset ends nothing silently; the env wants a reset, as a fresh one
        with pytest.raises(ValueError):
            env.reset(seed=5, options={"task": other})
        with pytest.raises(RuntimeError, match="reset"):
            env.step(a)
        # ... and the failed seeded reset did not reseed: the next unseeded reset continues the seed-0 stream
        follow = gym.make(env_id)
        follow.reset(seed=0)
        assert np.array_equal(env.reset()[0], follow.reset()[0])


def test_a_failed_vector_reset_changes_nothing():
    """The vector env likewise: a reset whose tasks raise leaves the sub-envs' generators as they were and the
    env needing a reset."""

    venv, ref = RRArmVectorEnv(2, "elbow"), RRArmVectorEnv(2, "elbow")
    venv.reset(seed=1)
    ref.reset(seed=1)
    with pytest.raises(ValueError, match="paper problem 4"):
        venv.reset(seed=9, options={"tasks": [1, 4]})
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 1), np.float32))
    assert np.array_equal(venv.reset()[0], ref.reset()[0])


def test_the_env_settings_have_one_default_each():
    """RRArmEnv's and RRArmVectorEnv's keyword defaults are EnvConfig's field defaults (one setting, one place),
    and the registered ids override none of them."""
    fields = {f.name: f for f in dataclasses.fields(core.EnvConfig)}
    defaults = {n: (f.default_factory() if f.default is dataclasses.MISSING else f.default) for n, f in fields.items()}
    for cls in (RRArmEnv, RRArmVectorEnv):
        sig = inspect.signature(cls.__init__).parameters
        assert {n: sig[n].default for n in fields} == defaults, cls.__name__
    for env_id in rr_env.ENV_IDS.values():
        assert set(gym.spec(env_id).kwargs) <= {"passive"}, env_id
