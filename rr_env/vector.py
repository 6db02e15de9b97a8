"""A natively batched vector environment: ``num_envs`` arms advanced by one call of :func:`rr_env.integrators.step`.

``gym.make_vec("RRPassiveElbow-v0", num_envs=64, vectorization_mode="vector_entry_point")`` returns a
:class:`RRArmVectorEnv`.  It computes exactly what ``num_envs`` copies of :class:`rr_env.envs.RRArmEnv` compute
(same observations, rewards, infos, tasks and seeding as ``SyncVectorEnv``: sub-env ``i`` reset with seed
``seed + i`` draws the same tasks as a single env reset with that seed), up to the round-off of the batched
Newton iteration, without a Python loop over the environments in ``step``.
"""

from __future__ import annotations

import math
from numbers import Integral
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from rr_env import integrators
from rr_env.envs import (
    DEFAULT_MAX_SPEED,
    DEFAULT_MAX_STEP_ANGLE,
    DEFAULT_MAX_TORQUE,
    OBS_SIZE,
    advance,
    check_common_args,
    check_max_speed,
    check_max_step_angle,
    coerce_task,
    observation_space,
)
from rr_env.integrators import MidpointDidNotConverge
from rr_env.params import ArmParams
from rr_env.tasks import Task, TaskSampler, wrap_angle

__all__ = ["RRArmVectorEnv"]


class RRArmVectorEnv(gym.vector.VectorEnv):
    """
    ## Description

    `num_envs` independent copies of `RRArmEnv` (see its docstring for the task, action, observation, reward and
    episode-end conventions) held as `(num_envs, 4)` state arrays and advanced together by one call of
    `rr_env.integrators.step`.  Each sub-environment has its own task (drawn from the `TaskSampler` with its
    own generator, or given) and its own step counter; tasks may have different T and N.

    ## Spaces

    `single_action_space = Box(-1, 1, (1,), float32)`, `action_space = Box(-1, 1, (num_envs, 1), float32)`
    (actions of shape `(num_envs,)` are accepted too); `single_observation_space` is `RRArmEnv`'s 18-vector,
    `observation_space` its batch `(num_envs, 18)`.  Rewards are float64 `(num_envs,)`.

    ## Autoreset

    `autoreset_mode=AutoresetMode.NEXT_STEP` (the Gymnasium 1.x default, recorded in
    `metadata["autoreset_mode"]`): the step on which sub-env `i` terminates returns its final observation;
    the next `step` ignores its action and resets it (reward 0, terminated False, info `energy` 0).
    `AutoresetMode.SAME_STEP` (used by `rr_env.sb3.SB3VecEnvAdapter`): a terminating sub-env is reset in the
    same step, the returned observation is the reset one, and the terminal observation and info are in
    `info["final_obs"]` (object array) and `info["final_info"]`, masked by `info["_final_obs"]`.
    `AutoresetMode.DISABLED` is not supported.

    ## Info

    Gymnasium's batched form: every key has a boolean mask `"_key"`.  `energy` [J] and `time` [s] are
    `(num_envs,)` arrays every step; `final_error` `(num_envs, 4)` (NaN for free components), `success` and
    `integration_failed` are set (mask True) for the sub-envs that terminate in this step.  The tasks are not
    put into the infos (building Task objects would cost a loop); `task(i)` returns sub-env `i`'s task.

    ## Seeding and tasks

    `reset(seed=s)` seeds sub-env `i` with `s + i` (a list gives one seed per sub-env; None keeps the current
    generators).  `reset(options={"task": t})` gives every sub-env the task `t`, `options={"tasks": [...]}` one
    task per sub-env, for this reset only; autoresets use the constructor's `task`, else the sampler.

    ## Arguments

    `num_envs` and the keyword arguments of `RRArmEnv` (`passive, task, sampler, params, max_torque,
    integrator, substeps, angle_tol, velocity_tol, terminal_penalty, max_step_angle`), `render_mode` None or `"rgb_array"`
    (`render()` returns one frame per sub-env), and `autoreset_mode`.
    """

    def __init__(
        self,
        num_envs: int = 1,
        passive: str = "elbow",
        task: Task | dict | int | None = None,
        sampler: TaskSampler | None = None,
        params: ArmParams = ArmParams(),
        max_torque: float = DEFAULT_MAX_TORQUE,
        integrator: str = "midpoint",
        substeps: int = 1,
        render_mode: str | None = None,
        angle_tol: float = 1e-2,
        velocity_tol: float = 1e-2,
        terminal_penalty: float = 10.0,
        max_step_angle: float | None = DEFAULT_MAX_STEP_ANGLE,
        max_speed: float | None = DEFAULT_MAX_SPEED,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, Integral) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.max_torque, self.angle_tol, self.velocity_tol, self.terminal_penalty, self.substeps = check_common_args(
            passive, params, max_torque, integrator, substeps, angle_tol, velocity_tol, terminal_penalty
        )
        self.max_step_angle = check_max_step_angle(max_step_angle)
        self.max_speed = check_max_speed(max_speed)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode must be an AutoresetMode, got {autoreset_mode!r}") from None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {mode}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if sampler is None:
            sampler = TaskSampler(passive)
        elif not isinstance(sampler, TaskSampler) or sampler.passive != passive:
            raise ValueError(f"sampler must be a TaskSampler with passive={passive!r}, got {sampler!r}")
        self.num_envs = n = int(num_envs)
        self.passive, self.params, self.integrator, self.sampler = passive, params, integrator, sampler
        self.default_task = None if task is None else coerce_task(task, passive, params)
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": 30, "autoreset_mode": mode}
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = observation_space()
        self.observation_space = batch_space(self.single_observation_space, n)
        self._tol = np.array([self.angle_tol, self.angle_tol, self.velocity_tol, self.velocity_tol])
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._x = np.zeros((n, 4))
        self._x0 = np.zeros((n, 4))
        self._xf = np.full((n, 4), np.nan)
        self._fixed = np.zeros((n, 4), dtype=bool)
        self._T = np.ones(n)
        self._N = np.ones(n, dtype=np.int64)
        self._dt = np.ones(n)
        self._inv_N = np.ones(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._energy = np.zeros(n)
        self._target_obs = np.zeros((n, 10))
        self._needs_reset = np.zeros(n, dtype=bool)
        self._all = np.ones(n, dtype=bool)
        self._is_reset = False
        self._renderer = None

    # ----------------------------------------------------------------------------------------------------
    @property
    def states(self) -> np.ndarray:
        """States ``(num_envs, 4)`` (theta1, theta2, dtheta1, dtheta2) (a copy)."""
        return self._x.copy()

    @property
    def dt(self) -> np.ndarray:
        """Control steps ``(num_envs,)`` [s] of the current tasks."""
        return self._dt.copy()

    def task(self, i: int) -> Task:
        """The current task of sub-env ``i``."""
        xf = [None if math.isnan(v) else float(v) for v in self._xf[i]]
        return Task(tuple(float(v) for v in self._x0[i]), tuple(xf), float(self._T[i]), int(self._N[i]))

    # ----------------------------------------------------------------------------------------------------
    def _set_tasks(self, idx: np.ndarray, x0: np.ndarray, xf: np.ndarray, T: np.ndarray, N: np.ndarray) -> None:
        self._x[idx] = x0
        self._x0[idx] = x0
        self._xf[idx] = xf
        fixed = ~np.isnan(xf)
        self._fixed[idx] = fixed
        self._T[idx] = T
        self._N[idx] = N
        self._dt[idx] = T / N
        self._inv_N[idx] = 1.0 / N
        self._k[idx] = 0
        self._energy[idx] = 0.0
        ang = np.where(fixed[:, :2], xf[:, :2], 0.0)
        tgt = np.zeros((len(T), 10))
        tgt[:, 0:4:2] = np.where(fixed[:, :2], np.cos(ang), 0.0)
        tgt[:, 1:4:2] = np.where(fixed[:, :2], np.sin(ang), 0.0)
        tgt[:, 4:6] = np.where(fixed[:, 2:], xf[:, 2:], 0.0)
        tgt[:, 6:10] = fixed
        self._target_obs[idx] = tgt

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(None)
        return self._rngs[i]

    def _reset_idx(self, idx: np.ndarray, tasks: Sequence[Task] | None = None) -> None:
        """Reset the sub-envs ``idx`` (int array) with the given tasks, the default task, or the sampler."""
        if tasks is None and self.default_task is not None:
            tasks = [self.default_task] * len(idx)
        if tasks is not None:
            x0 = np.array([t.x0 for t in tasks], dtype=np.float64).reshape(-1, 4)
            xf = np.array([[np.nan if v is None else v for v in t.xf] for t in tasks], dtype=np.float64).reshape(-1, 4)
            T = np.array([t.T for t in tasks], dtype=np.float64)
            N = np.array([t.N for t in tasks], dtype=np.int64)
        else:
            draws = np.stack([self.sampler.draw(self._rng(i)) for i in idx.tolist()])
            x0, xf, T = self.sampler.task_arrays(draws)
            N = np.full(len(idx), self.sampler.N, dtype=np.int64)
        self._set_tasks(idx, x0, xf, T, N)

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is not None:
            seeds = [seed + i for i in range(n)] if isinstance(seed, Integral) else list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or a list of num_envs={n} seeds, got {len(seeds)}")
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i], _ = seeding.np_random(int(s))
            super().reset(seed=seeds[0])
        tasks = None
        if options is not None:
            if not isinstance(options, dict) or set(options) - {"task", "tasks"} or ("task" in options and "tasks" in options):
                raise ValueError(f"reset options may contain either 'task' or 'tasks', got {options!r}")
            if options.get("task") is not None:
                tasks = [coerce_task(options["task"], self.passive, self.params)] * n
            elif options.get("tasks") is not None:
                given = list(options["tasks"])
                if len(given) != n:
                    raise ValueError(f"options['tasks'] must hold num_envs={n} tasks, got {len(given)}")
                tasks = [coerce_task(t, self.passive, self.params) for t in given]
        self._reset_idx(np.arange(n), tasks)
        self._needs_reset[:] = False
        self._is_reset = True
        return self._observations(), {"energy": self._energy.copy(), "_energy": self._all.copy(),
                                      "time": np.zeros(n), "_time": self._all.copy()}

    def _observations(self) -> np.ndarray:
        x = self._x
        obs = np.empty((self.num_envs, OBS_SIZE), dtype=np.float32)
        ang = x[:, :2]
        obs[:, 0:4:2] = np.cos(ang)
        obs[:, 1:4:2] = np.sin(ang)
        obs[:, 4:6] = x[:, 2:4]
        obs[:, 6:16] = self._target_obs
        left = 1.0 - self._k * self._inv_N
        obs[:, 16] = left
        obs[:, 17] = left * self._T
        return obs

    def _parse_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64) if not isinstance(actions, str) else np.zeros(0)
        n = self.num_envs
        if a.shape == (n, 1):
            a = a[:, 0]
        elif a.shape != (n,):
            raise ValueError(f"actions must have shape ({n}, 1) (or ({n},)), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"actions must be finite: sub-env {i} got {a[i]!r} ({int(bad.sum())} bad); nothing was stepped")
        return np.clip(a, -1.0, 1.0)

    def _advance(self, x: np.ndarray, u: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """New states and a mask of sub-envs whose integration failed (those keep their state)."""
        if len(x) == 1:  # the float fast path of a single state
            try:
                new = advance(self.params, self.passive, x[0], float(u[0]), float(dt[0]), self.integrator,
                              self.substeps, self.max_step_angle)[None]
                failed = ~np.isfinite(new).all(axis=1)
            except MidpointDidNotConverge:
                new, failed = x.copy(), np.ones(1, dtype=bool)
            if failed[0]:
                new = x.copy()
            return new, failed
        try:
            new = advance(self.params, self.passive, x, u, dt, self.integrator, self.substeps, self.max_step_angle)
        except MidpointDidNotConverge:
            # Rare: find the culprits one by one so the others still advance.
            new = x.copy()
            failed = np.zeros(len(x), dtype=bool)
            for i in range(len(x)):
                try:
                    new[i] = advance(self.params, self.passive, x[i], float(u[i]), float(dt[i]), self.integrator,
                                     self.substeps, self.max_step_angle)
                except MidpointDidNotConverge:
                    failed[i] = True
        else:
            failed = np.zeros(len(x), dtype=bool)
        bad = ~np.isfinite(new).all(axis=1)
        failed |= bad
        if failed.any():
            new[failed] = x[failed]
        return new, failed

    def step(self, actions):
        if not self._is_reset:
            raise RuntimeError("call reset() before step()")
        a = self._parse_actions(actions)
        n = self.num_envs
        u = a * self.max_torque
        resetting = self._needs_reset
        any_reset = bool(resetting.any())
        active = ~resetting if any_reset else self._all
        rewards = np.zeros(n)
        failed = np.zeros(n, dtype=bool)
        if not any_reset:
            self._x, failed = self._advance(self._x, u, self._dt)
            self._k += 1
            cost = u * u * self._dt
        else:
            act = np.flatnonzero(active)
            if len(act):
                self._x[act], failed[act] = self._advance(self._x[act], u[act], self._dt[act])
            self._k[act] += 1
            cost = np.where(active, u * u * self._dt, 0.0)
            self._reset_idx(np.flatnonzero(resetting))
        self._energy += cost
        rewards -= cost
        if self.max_speed is not None:
            overspeed = active & ~failed & (np.max(np.abs(self._x[:, 2:]), axis=1) > self.max_speed)
        else:
            overspeed = np.zeros(n, dtype=bool)
        terminated = active & (failed | overspeed | (self._k >= self._N))
        info: dict[str, Any] = {}
        final_obs = None
        if terminated.any():
            err = self._x - self._xf
            err[:, :2] = wrap_angle(err[:, :2])
            err[~self._fixed] = np.nan
            scaled = np.where(self._fixed, err / self._tol, 0.0)
            penalty = self.terminal_penalty * np.sum(scaled * scaled, axis=1)
            rewards -= np.where(terminated, penalty, 0.0)
            success = terminated & ~failed & ~overspeed & np.all(np.abs(scaled) <= 1.0, axis=1)
            fin = {
                "final_error": np.where(terminated[:, None], err, np.nan), "_final_error": terminated.copy(),
                "success": success, "_success": terminated.copy(),
                "integration_failed": failed & terminated, "_integration_failed": terminated.copy(),
                "overspeed": overspeed, "_overspeed": terminated.copy(),
            }
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                obs_final = self._observations()
                fin.update({"energy": self._energy.copy(), "_energy": terminated.copy(),
                            "time": self._k * self._dt, "_time": terminated.copy()})
                final_obs = np.full(n, None, dtype=object)
                for i in np.flatnonzero(terminated).tolist():
                    final_obs[i] = obs_final[i]
                info["final_obs"], info["_final_obs"] = final_obs, terminated.copy()
                info["final_info"], info["_final_info"] = fin, terminated.copy()
                self._reset_idx(np.flatnonzero(terminated))
            else:
                info.update(fin)
                self._needs_reset = terminated
        elif self.autoreset_mode == AutoresetMode.NEXT_STEP and any_reset:
            self._needs_reset = np.zeros(n, dtype=bool)
        info["energy"], info["_energy"] = self._energy.copy(), self._all.copy()
        info["time"], info["_time"] = self._k * self._dt, self._all.copy()
        return self._observations(), rewards, terminated, np.zeros(n, dtype=bool), info

    # ----------------------------------------------------------------------------------------------------
    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'.")
            return None
        if self._renderer is None:
            from rr_env.rendering import ArmRenderer

            self._renderer = ArmRenderer(self.params, mode="rgb_array")
        frames = []
        for i in range(self.num_envs):
            xf = [None if math.isnan(v) else float(v) for v in self._xf[i]]
            frames.append(self._renderer.frame(self._x[i], xf))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
