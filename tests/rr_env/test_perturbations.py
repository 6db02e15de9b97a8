"""rr_env.perturbations: each perturbation does what it says, on the env's own physics; size zero is the env bit for
bit; a seed reproduces a perturbed episode; bad sizes and envs are refused."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import rr_env  # noqa: F401
from rr_env import ArmParams, TaskSampler
from rr_env.perturbations import (
    FAMILIES,
    ActionDelay,
    ActionNoise,
    ArmMismatch,
    ObservationNoise,
    Push,
    StartOffset,
    TorqueLag,
    perturb,
)

ELBOW, SHOULDER = "RRPassiveElbow-v0", "RRPassiveShoulder-v0"
TASK = TaskSampler("elbow").sample_many(1, seed=5)[0]
STASK = TaskSampler("shoulder").sample_many(1, seed=5)[0]


def _actions(n: int, seed: int = 0, scale: float = 0.2) -> np.ndarray:
    return (scale * np.random.default_rng(seed).uniform(-1, 1, size=(n, 1))).astype(np.float32)


def _episode(env: gym.Env, task, actions, seed: int | None = 0):
    """(observations, rewards, infos, states) of one episode of ``env`` stepped with ``actions``."""
    obs, info = env.reset(seed=seed, options={"task": task})
    O, R, I, X = [obs], [], [info], [env.unwrapped.state]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        O.append(obs), R.append(r), I.append(info), X.append(env.unwrapped.state)
        if term or trunc:
            break
    return np.array(O), np.array(R), I, np.array(X)


@pytest.mark.parametrize("family", list(FAMILIES))
def test_size_zero_is_the_env_itself_bit_for_bit(family):
    acts = _actions(TASK.N, seed=1)
    plain = _episode(gym.make(ELBOW), TASK, acts)
    wrapped = _episode(perturb(gym.make(ELBOW), family, 0), TASK, acts)
    assert data_equivalence(plain[0], wrapped[0]) and data_equivalence(plain[1], wrapped[1])
    assert np.array_equal(plain[3], wrapped[3])
    for a, b in zip(plain[2], wrapped[2]):
        assert data_equivalence(a, b)


@pytest.mark.parametrize(
    "family, size", [("mismatch", 0.05), ("obs-noise", 0.01), ("action-noise", 0.01), ("push", 1.0), ("start", 0.1)]
)
def test_a_seed_reproduces_the_episode_and_another_seed_draws_another(family, size):
    acts = _actions(TASK.N, seed=2)
    a = _episode(perturb(gym.make(ELBOW), family, size), TASK, acts, seed=3)
    b = _episode(perturb(gym.make(ELBOW), family, size), TASK, acts, seed=3)
    c = _episode(perturb(gym.make(ELBOW), family, size), TASK, acts, seed=4)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[3], b[3]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[3], c[3]) or not np.array_equal(a[0], c[0])
    # the wrapper's own generator: the env's (the tasks it draws) is the plain env's
    env = perturb(gym.make(ELBOW), family, size)
    env.reset(seed=11)
    plain = gym.make(ELBOW)
    plain.reset(seed=11)
    assert env.unwrapped.task.T == plain.unwrapped.task.T


@pytest.mark.parametrize("steps", [1, 2])
def test_a_delay_applies_the_action_of_steps_before_and_zero_torque_until_the_first_arrives(steps):
    acts = _actions(TASK.N, seed=3)
    delayed = _episode(ActionDelay(gym.make(ELBOW), steps=steps), TASK, acts)
    shifted = np.concatenate([np.zeros((steps, 1), dtype=np.float32), acts[:-steps]])
    plain = _episode(gym.make(ELBOW), TASK, shifted)
    assert np.array_equal(delayed[3], plain[3]) and np.array_equal(delayed[1], plain[1])
    applied = [i["applied_action"] for i in delayed[2][1:]]
    assert applied[:steps] == [0.0] * steps and applied[steps:] == [float(a[0]) for a in acts[:-steps]]


def test_the_mismatched_arm_is_off_by_rel_in_every_field_and_the_dynamics_are_those_of_that_arm():
    env = ArmMismatch(gym.make(ELBOW), rel=0.05)
    acts = _actions(TASK.N, seed=4)
    obs, rew, infos, x = _episode(env, TASK, acts, seed=7)
    arm = infos[0]["arm"]
    nominal = ArmParams()
    for k, v in arm.to_dict().items():
        assert abs(v / getattr(nominal, k) - 1.0) == pytest.approx(0.05, rel=1e-12)
    assert env.unwrapped.params == arm and env.nominal == nominal
    on_that_arm = _episode(gym.make(ELBOW, params=arm), TASK, acts)
    assert np.array_equal(x, on_that_arm[3]) and np.array_equal(rew, on_that_arm[1])
    on_nominal = _episode(gym.make(ELBOW), TASK, acts)
    assert np.max(np.abs(x - on_nominal[3])) > 1e-3  # another arm moves otherwise
    # a new arm per episode, of the same nominal
    _, info2 = env.reset(seed=8, options={"task": TASK})
    assert info2["arm"] != arm and env.nominal == nominal


def test_observation_noise_is_on_the_measured_state_only_and_of_the_given_spread():
    std_a, std_v = 0.02, 0.3
    env = ObservationNoise(gym.make(SHOULDER), angle_std=std_a, velocity_std=std_v)
    acts = _actions(STASK.N, seed=5, scale=0.002)
    obs, rew, _, x = _episode(env, STASK, acts, seed=1)
    plain = _episode(gym.make(SHOULDER), STASK, acts)
    assert np.array_equal(x, plain[3]) and np.array_equal(rew, plain[1])  # the motion and the score: unchanged
    assert np.array_equal(obs[:, 6:], plain[0][:, 6:])  # target and time entries exact
    d_angle = np.array(
        [np.angle(np.exp(1j * (np.arctan2(obs[:, 2 * j + 1], obs[:, 2 * j]) - x[:, j]))) for j in range(2)]
    ).ravel()
    d_vel = (obs[:, 4:6] - x[:, 2:]).ravel()
    assert np.std(d_angle) == pytest.approx(std_a, rel=0.15) and abs(np.mean(d_angle)) < 3 * std_a / math.sqrt(130)
    assert np.std(d_vel) == pytest.approx(std_v, rel=0.15)


def test_action_noise_adds_its_spread_to_the_torque_and_the_energy_is_of_the_torque_applied():
    env = ActionNoise(gym.make(ELBOW), std=0.05)
    acts = _actions(TASK.N, seed=6)
    _, rew, infos, x = _episode(env, TASK, acts, seed=2)
    applied = np.array([i["applied_action"] for i in infos[1:]])
    noise = applied - acts[:, 0].astype(np.float64)
    assert np.std(noise) == pytest.approx(0.05, rel=0.25)
    replay = _episode(gym.make(ELBOW), TASK, np.clip(applied, -1, 1).reshape(-1, 1))
    assert np.array_equal(x, replay[3]) and np.array_equal(rew, replay[1])
    assert infos[-1]["energy"] == pytest.approx(np.sum((400.0 * np.clip(applied, -1, 1)) ** 2) * TASK.dt, rel=1e-12)


def test_the_torque_lag_is_a_first_order_response_of_its_time_constant():
    tau = 0.1
    env = TorqueLag(gym.make(ELBOW), tau=tau)
    env.reset(seed=0, options={"task": TASK})
    dt = TASK.dt
    applied = []
    for _ in range(20):
        _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
        applied.append(info["applied_action"])
    # the step's mean of 0.5 (1 - exp(-t / tau)) over [k dt, (k + 1) dt]
    for k, a in enumerate(applied):
        t0, t1 = k * dt, (k + 1) * dt
        exact = 0.5 * (1.0 - tau / dt * (math.exp(-t0 / tau) - math.exp(-t1 / tau)))
        assert a == pytest.approx(exact, rel=1e-12)
    assert env.y == pytest.approx(0.5 * (1.0 - math.exp(-20 * dt / tau)), rel=1e-12)
    assert 0.0 < applied[0] < applied[-1] < 0.5


def test_a_push_changes_the_velocities_by_its_speed_once_at_its_step_inside_the_window():
    speed = 0.8
    env = Push(gym.make(ELBOW), speed=speed)
    acts = _actions(TASK.N, seed=7)
    obs, info = env.reset(seed=5, options={"task": TASK})
    k, dv = info["push"]["step"], np.array(info["push"]["delta_velocity"])
    assert int(0.1 * TASK.N) <= k < int(0.75 * TASK.N) and np.linalg.norm(dv) == pytest.approx(speed, rel=1e-12)
    plain = gym.make(ELBOW)
    plain.reset(options={"task": TASK})
    for j in range(TASK.N):
        if j == k:  # the plain env given the same impulse at the same step: the same motion from there on
            plain.unwrapped._ep.x[0, 2:] += dv
        o1, *_ = env.step(acts[j])
        o2, *_ = plain.step(acts[j])
        assert np.array_equal(env.unwrapped.state, plain.unwrapped.state) and np.array_equal(o1, o2)
    unpushed = _episode(gym.make(ELBOW), TASK, acts)[3]
    assert np.array_equal(unpushed[k], _episode(Push(gym.make(ELBOW), speed=speed), TASK, acts, seed=5)[3][k])
    # the same draws at every size (common random numbers): the step and the direction
    _, other = Push(gym.make(ELBOW), speed=2 * speed).reset(seed=5, options={"task": TASK})
    assert other["push"]["step"] == k and np.allclose(other["push"]["delta_velocity"], 2 * dv, rtol=1e-12)


def test_a_start_off_the_nominal_runs_the_offset_task_and_reports_the_nominal_one():
    env = StartOffset(gym.make(SHOULDER), angle=0.05, velocity=0.2)
    obs, info = env.reset(seed=3, options={"task": STASK})
    assert info["nominal_task"] == STASK and info["task"].xf == STASK.xf and info["task"].T == STASK.T
    off = np.array(info["task"].x0) - np.array(STASK.x0)
    assert np.allclose(np.abs(off), [0.05, 0.05, 0.2, 0.2], rtol=1e-12)
    assert np.array_equal(env.unwrapped.state, np.array(info["task"].x0))
    # the env's own task when none is given: offset too, and its generator's tasks unchanged
    _, info = env.reset(seed=12)
    plain = gym.make(SHOULDER)
    _, pinfo = plain.reset(seed=12)
    assert info["nominal_task"] == pinfo["task"] and info["task"] != pinfo["task"]


def test_bad_sizes_envs_and_actions_are_refused():
    for make, match in (
        (lambda e: ArmMismatch(e, rel=-0.1), "rel"),
        (lambda e: ArmMismatch(e, rel=0.5), "rel"),
        (lambda e: ObservationNoise(e, angle_std=math.nan, velocity_std=0.1), "angle_std"),
        (lambda e: ActionNoise(e, std=True), "std"),
        (lambda e: ActionDelay(e, steps=1.5), "steps"),
        (lambda e: TorqueLag(e, tau=-1.0), "tau"),
        (lambda e: Push(e, speed=1.0, window=(0.8, 0.2)), "window"),
        (lambda e: StartOffset(e, angle=math.inf, velocity=0.0), "angle"),
    ):
        with pytest.raises(ValueError, match=match):
            make(gym.make(ELBOW))
    with pytest.raises(ValueError, match="unknown perturbation family"):
        perturb(gym.make(ELBOW), "wind", 1.0)
    with pytest.raises(ValueError, match="whole steps"):
        perturb(gym.make(ELBOW), "delay", 1.5)
    with pytest.raises(ValueError, match="single rr_env env"):
        ActionDelay(gym.make_vec(ELBOW, num_envs=2, vectorization_mode="vector_entry_point"), steps=1)
    with pytest.raises(ValueError, match="single rr_env env"):
        ActionDelay(gym.make("CartPole-v1"), steps=1)
    env = ActionDelay(gym.make(ELBOW), steps=2)
    env.reset(seed=0, options={"task": TASK})
    with pytest.raises(ValueError, match="finite"):  # at the step it is sent, not two steps later
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
