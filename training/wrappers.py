"""Reward, observation and action wrappers for learning, as SB3 ``VecEnv`` wrappers and as Gymnasium wrappers.

The env itself is never changed: ``info["energy"]`` stays the paper's cost and ``info["success"]`` the env's
tolerance test; evaluation (:mod:`training.evaluate`) always runs the plain env.  Both forms compute the same
numbers from the same pure functions, so a config's ``env_wrapper`` list (rl-zoo3 style, Gymnasium wrappers on
single envs) means the same on the native batched vector env (:func:`wrap_vec_env`).

| wrapper | VecEnv form | Gymnasium form | what |
|---------|-------------|----------------|------|
| features | :class:`VecFeatureObservation` | :class:`FeatureObservation` | observation -> :func:`training.features.features` |
| action scale | :class:`VecActionScale` | :class:`ActionScale` | agent action a in [-1, 1] -> env action ``scale * a`` (a lower torque range for the policy) |
| reward | :class:`VecShapedReward` | :class:`ShapedReward` | the learning reward of :class:`RewardConfig` |
| residual | :class:`VecResidualAction` | - | env action ``clip(base(obs) + a, -1, 1)``: the learner corrects a fixed agent (residual PPO, :mod:`training.learners.ppo`) |

## The learning reward (:class:`RewardConfig`)

Per step ``r = -energy_scale * (u^2 dt) + F`` with the potential-based shaping
``F = gamma * Phi(s') - Phi(s)``, ``Phi(s) = -shaping_weight * (sum_i m_i 2 (1 - cos e_i) + velocity_weight *
sum_i m_i (dtheta_i - target_i)^2)`` over the fixed target components (``m_i`` the mask, ``e_i`` the angle
errors), and ``Phi = 0`` at the end of the episode (so the shaping sums to ``-Phi(s_0)``, independent of the
policy: the optimal policy is unchanged, Ng et al. 1999).  At the last step the terminal term is added:
``"env"``: ``-energy_scale * terminal_penalty * sum_i (e_i / tol_i)^2`` (the env's own penalty, rescaled: the
whole reward is then ``energy_scale`` times the env's), or ``"log"``: ``-terminal_weight * log(1 + sum_i
(e_i / tol_i)^2)``; plus ``success_bonus`` if the env reports success.  Overspeed and integration failures end
the episode through the env, with its terminal term computed at the last valid state.
"""

from __future__ import annotations

from training.common.extras import require

require("stable_baselines3", by="training.wrappers")

import math  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper  # noqa: E402

from rr_env.sb3 import SB3VecEnvAdapter  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.features import FEATURE_SETS, angle_errors, feature_size, features, velocity_errors  # noqa: E402

__all__ = [
    "RewardConfig",
    "potential",
    "terminal_reward",
    "VecFeatureObservation",
    "VecActionScale",
    "VecShapedReward",
    "VecResidualAction",
    "FeatureObservation",
    "ActionScale",
    "ShapedReward",
    "wrap_vec_env",
    "WRAPPERS",
]


@dataclass(frozen=True)
class RewardConfig:
    """The learning reward (module docstring)."""

    energy_scale: float = 1.0
    """Reward per joule of energy spent (the env uses 1)."""
    terminal: str = "env"
    """``"env"`` (the env's quadratic penalty times ``energy_scale``) or ``"log"``."""
    terminal_weight: float = 1.0
    """Weight of the ``"log"`` terminal term."""
    success_bonus: float = 0.0
    """Added at the last step when the env reports success."""
    shaping_weight: float = 0.0
    """Weight of the potential (0: no shaping)."""
    velocity_weight: float = 0.01
    """Weight of the squared velocity errors [1/(rad/s)^2] in the potential."""
    gamma: float = 0.99
    """Discount of the shaping term; must equal the learner's gamma."""

    def __post_init__(self) -> None:
        if self.terminal not in ("env", "log"):
            raise ValueError(f"RewardConfig.terminal must be 'env' or 'log', got {self.terminal!r}")
        for name in ("energy_scale", "terminal_weight", "success_bonus", "shaping_weight", "velocity_weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"RewardConfig.{name} must be a non-negative number, got {v!r}")
        if not (isinstance(self.gamma, (int, float)) and 0.0 < self.gamma <= 1.0):
            raise ValueError(f"RewardConfig.gamma must be in (0, 1], got {self.gamma!r}")


def potential(obs: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """``Phi(s)`` of observations ``(n, 18)`` -> ``(n,)`` (module docstring)."""
    o = np.asarray(obs, dtype=np.float64)
    if cfg.shaping_weight == 0.0:
        return np.zeros(len(o))
    _, cos_e, _ = angle_errors(o)
    dv = velocity_errors(o)
    return -cfg.shaping_weight * (np.sum(2.0 * (1.0 - cos_e), axis=1) + cfg.velocity_weight * np.sum(dv * dv, axis=1))


def terminal_reward(
    final_error: np.ndarray, success: bool, tol: np.ndarray, terminal_penalty: float, cfg: RewardConfig
) -> float:
    """The terminal term of one episode from its ``final_error (4,)`` (NaN = free) and the env's tolerances."""
    e = np.asarray(final_error, dtype=np.float64)
    s = np.where(np.isnan(e), 0.0, e / tol)
    q = float(np.sum(s * s))
    if cfg.terminal == "env":
        r = -cfg.energy_scale * terminal_penalty * q
    else:
        r = -cfg.terminal_weight * math.log1p(q)
    return r + (cfg.success_bonus if success else 0.0)


def _env_tolerances(get) -> tuple[np.ndarray, float]:
    at, vt = float(get("angle_tol")), float(get("velocity_tol"))
    return np.array([at, at, vt, vt]), float(get("terminal_penalty"))


# --------------------------------------------------------------------------------------------------------
# VecEnv wrappers (native batched env through rr_env.sb3.SB3VecEnvAdapter)


class VecFeatureObservation(VecEnvWrapper):
    """Observations (and ``terminal_observation`` infos) mapped to the feature set ``kind``."""

    def __init__(self, venv: VecEnv, kind: str = "errors") -> None:
        if kind not in FEATURE_SETS:
            raise ValueError(f"feature set must be one of {FEATURE_SETS}, got {kind!r}")
        self.kind = kind
        space = spaces.Box(-np.inf, np.inf, (feature_size(kind),), dtype=np.float32)
        super().__init__(venv, observation_space=space)

    def reset(self) -> np.ndarray:
        return features(self.venv.reset(), self.kind)

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = features(info["terminal_observation"], self.kind)
        return features(obs, self.kind), rew, done, infos


class VecActionScale(VecEnvWrapper):
    """Agent actions in [-1, 1] sent to the env as ``scale * clip(a, -1, 1)``."""

    def __init__(self, venv: VecEnv, scale: float = 1.0) -> None:
        if not (isinstance(scale, (int, float)) and 0.0 < scale <= 1.0):
            raise ValueError(f"action scale must be in (0, 1], got {scale!r}")
        self.scale = float(scale)
        super().__init__(venv)

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.scale * np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0))

    def step_wait(self):
        return self.venv.step_wait()


class VecResidualAction(VecEnvWrapper):
    """The learner's actions added to a fixed base agent's: the env receives ``clip(base(obs) + a, -1, 1)``
    (residual reinforcement learning: Silver et al. 2018, Johannink et al. 2019).

    It sits on the raw observations of an rr_env vector env (the :class:`rr_env.sb3.SB3VecEnvAdapter`, directly
    or under a ``VecMonitor``), reads the sub-envs' tasks there and resets ``base_agent`` with them whenever an
    episode starts (every sub-env at once: the base agent's plans are a function of the task, so the others'
    are unchanged).  A checkpoint (:mod:`training.common.checkpoint`) keeps the tasks and the last
    observations, not the agent: restored, the agent is reset on the tasks before the next step.
    """

    def __init__(self, venv: VecEnv, base_agent: Agent) -> None:
        super().__init__(venv)
        self.base_agent = base_agent
        self._obs: np.ndarray | None = None
        self._tasks: list | None = None
        self._adapter()  # fails now if there is no rr_env vector env below

    def _adapter(self) -> SB3VecEnvAdapter:
        v = self.venv
        while not isinstance(v, SB3VecEnvAdapter):
            v = getattr(v, "venv", None)
            if v is None:
                raise ValueError("VecResidualAction must wrap an rr_env vector env (rr_env.sb3.SB3VecEnvAdapter)")
        return v

    def _sync_tasks(self) -> None:
        vec = self._adapter().venv.unwrapped
        self._tasks = [vec.task(i) for i in range(self.num_envs)]
        self.base_agent.reset(self._tasks)

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        self._sync_tasks()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self.base_agent.tasks != self._tasks:  # a restored checkpoint: the agent's plans are another run's
            self.base_agent.reset(self._tasks)
        base, _ = self.base_agent.predict(self._obs)
        a = np.asarray(actions, dtype=np.float64).reshape(base.shape)
        self.venv.step_async(np.clip(base + a, -1.0, 1.0))

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = obs
        if np.any(done):
            self._sync_tasks()
        return obs, rew, done, infos


class VecShapedReward(VecEnvWrapper):
    """The learning reward of :class:`RewardConfig`; must wrap the raw 18-float observations.

    The env's own episode return stays available to a ``VecMonitor`` placed below this wrapper;
    ``infos[i]["env_reward"]`` carries the env's reward of every step.
    """

    def __init__(self, venv: VecEnv, cfg: RewardConfig | None = None, **kwargs: Any) -> None:
        super().__init__(venv)
        self.cfg = cfg if cfg is not None else RewardConfig(**kwargs)
        self.tol, self.terminal_penalty = _env_tolerances(lambda k: venv.get_attr(k)[0])
        self._energy = np.zeros(venv.num_envs)
        self._phi = np.zeros(venv.num_envs)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._energy[:] = 0.0
        self._phi = potential(obs, self.cfg)
        return obs

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        cfg = self.cfg
        energy = np.array([i["energy"] for i in infos])
        du = energy - self._energy
        phi_next = potential(obs, cfg)  # for done envs obs is the reset obs: its phi starts the next episode
        shaped = -cfg.energy_scale * du + np.where(done, 0.0, cfg.gamma * phi_next) - self._phi
        for i in np.flatnonzero(done).tolist():
            inf = infos[i]
            shaped[i] += terminal_reward(inf["final_error"], inf["success"], self.tol, self.terminal_penalty, cfg)
        for i, inf in enumerate(infos):
            inf["env_reward"] = float(rew[i])
        self._energy = np.where(done, 0.0, energy)
        self._phi = phi_next
        return obs, shaped.astype(np.float32), done, infos


# --------------------------------------------------------------------------------------------------------
# Gymnasium wrappers (single envs; the rl-zoo3 `env_wrapper` entries)


class FeatureObservation(gym.ObservationWrapper):
    """Gymnasium form of :class:`VecFeatureObservation`."""

    def __init__(self, env: gym.Env, kind: str = "errors") -> None:
        super().__init__(env)
        if kind not in FEATURE_SETS:
            raise ValueError(f"feature set must be one of {FEATURE_SETS}, got {kind!r}")
        self.kind = kind
        self.observation_space = spaces.Box(-np.inf, np.inf, (feature_size(kind),), dtype=np.float32)

    def observation(self, observation):
        return features(observation, self.kind)


class ActionScale(gym.ActionWrapper):
    """Gymnasium form of :class:`VecActionScale`."""

    def __init__(self, env: gym.Env, scale: float = 1.0) -> None:
        super().__init__(env)
        if not (isinstance(scale, (int, float)) and 0.0 < scale <= 1.0):
            raise ValueError(f"action scale must be in (0, 1], got {scale!r}")
        self.scale = float(scale)

    def action(self, action):
        return self.scale * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)


class ShapedReward(gym.Wrapper):
    """Gymnasium form of :class:`VecShapedReward` (wraps the raw observations)."""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        super().__init__(env)
        self.cfg = RewardConfig(**kwargs)
        self.tol, self.terminal_penalty = _env_tolerances(lambda k: getattr(env.unwrapped, k))
        self._energy = 0.0
        self._phi = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._energy = 0.0
        self._phi = float(potential(obs[None], self.cfg)[0])
        return obs, info

    def step(self, action):
        obs, rew, term, trunc, info = self.env.step(action)
        cfg = self.cfg
        du = info["energy"] - self._energy
        self._energy = info["energy"]
        phi_next = 0.0 if term else float(potential(obs[None], cfg)[0])
        r = -cfg.energy_scale * du + cfg.gamma * phi_next - self._phi
        if term:
            r += terminal_reward(info["final_error"], info["success"], self.tol, self.terminal_penalty, cfg)
        self._phi = phi_next
        info["env_reward"] = float(rew)
        return obs, float(r), term, trunc, info


WRAPPERS: dict[str, tuple[type, type]] = {
    "training.wrappers.FeatureObservation": (FeatureObservation, VecFeatureObservation),
    "training.wrappers.ActionScale": (ActionScale, VecActionScale),
    "training.wrappers.ShapedReward": (ShapedReward, VecShapedReward),
}
"""The Gymnasium wrappers a config may name, with their VecEnv forms."""


def _parse_wrapper_list(spec: Any) -> list[tuple[str, dict]]:
    if spec is None:
        return []
    items = spec if isinstance(spec, list) else [spec]
    out = []
    for it in items:
        if isinstance(it, str):
            out.append((it, {}))
        elif isinstance(it, dict) and len(it) == 1:
            ((name, kw),) = it.items()
            out.append((name, dict(kw or {})))
        else:
            raise ValueError(f"env_wrapper entries are a class path or {{class path: kwargs}}, got {it!r}")
    for name, _ in out:
        if name not in WRAPPERS:
            raise ValueError(f"unknown env_wrapper {name!r}; known: {sorted(WRAPPERS)}")
    return out


def wrap_vec_env(venv: VecEnv, env_wrapper: Any, gamma: float | None = None) -> VecEnv:
    """Apply a config's ``env_wrapper`` list (rl-zoo3 format) as the VecEnv forms.

    They are applied in the order reward, action scale, features whatever the list's order (the reward reads
    the raw observations).  The reward wrapper's ``gamma`` defaults to the learner's ``gamma`` when given.
    """
    order = ("training.wrappers.ShapedReward", "training.wrappers.ActionScale", "training.wrappers.FeatureObservation")
    for name, kw in sorted(_parse_wrapper_list(env_wrapper), key=lambda nk: order.index(nk[0])):
        vec_cls = WRAPPERS[name][1]
        if vec_cls is VecShapedReward:
            if gamma is not None:
                kw.setdefault("gamma", gamma)
            venv = VecShapedReward(venv, RewardConfig(**kw))
        else:
            venv = vec_cls(venv, **kw)
    return venv


def wrapper_settings(env_wrapper: Any) -> dict[str, dict]:
    """``{class path: kwargs}`` of a config's ``env_wrapper`` list (for agent metadata)."""
    return {name: kw for name, kw in _parse_wrapper_list(env_wrapper)}
