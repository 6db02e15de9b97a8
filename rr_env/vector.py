"""A natively batched vector environment: ``num_envs`` arms advanced by one compiled call of :func:`rr_env.core.step`.

``gym.make_vec("RRPassiveElbow-v0", num_envs=64, vectorization_mode="vector_entry_point")`` returns a
:class:`RRArmVectorEnv`.  It runs the same core as :class:`rr_env.envs.RRArmEnv`, so it returns exactly (bit for
bit) what ``SyncVectorEnv`` over ``num_envs`` single envs returns: observations, rewards, flags, infos, tasks
and seeding (sub-env ``i`` reset with seed ``seed + i`` draws the same tasks as a single env reset with that
seed), without a Python loop over the environments in ``step``.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from rr_env import core
from rr_env.core import (
    DEFAULT_ANGLE_TOL,
    DEFAULT_MAX_SPEED,
    DEFAULT_MAX_STEP_ANGLE,
    DEFAULT_MAX_TORQUE,
    DEFAULT_TERMINAL_PENALTY,
    DEFAULT_VELOCITY_TOL,
    EnvConfig,
)
from rr_env.envs import coerce_task, config_fields, observation_space
from rr_env.params import ArmParams
from rr_env.rendering import ArmRenderer
from rr_env.tasks import Task, TaskSampler

__all__ = ["RRArmVectorEnv"]


@config_fields
class RRArmVectorEnv(gym.vector.VectorEnv):
    """
    ## Description

    `num_envs` independent copies of `RRArmEnv` (see its docstring for the task, action, observation, reward and
    episode-end conventions) held as `(num_envs, 4)` state arrays and advanced together by one compiled call
    (`rr_env.core.step`, the same core as `RRArmEnv`'s).  Each sub-environment has its own task (drawn from the `TaskSampler` with its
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

    Exactly what `gymnasium.vector.SyncVectorEnv` over `RRArmEnv` returns (same keys, dtypes, masks and values;
    tested bit for bit): every key has a boolean mask `"_key"`.  Every step: `energy` [J] and `time` [s]
    (`(num_envs,)` float64) and `task` (object array of `Task`).  For the sub-envs that terminate in this step
    (mask = `terminated`; zeros elsewhere): `final_error` `(num_envs, 4)` float64 (0.0 for free components),
    `fixed` `(num_envs, 4)` bool (the fixed target components), and the bool arrays `success`,
    `integration_failed` and `overspeed` (a joint exceeded `max_speed`, default 50 rad/s; see `RRArmEnv`).
    A sub-env that is being reset (NEXT_STEP) reports its reset info: `energy` 0, `time` 0, its new `task`.

    ## Seeding and tasks

    `reset(seed=s)` seeds sub-env `i` with `s + i` (a list gives one seed per sub-env; None keeps the current
    generators).  Autoresets draw from each sub-env's generator in one compiled pass (`rr_env.core.Generators`):
    the same numbers, in the same order, as a single env's `TaskSampler.sample(np_random)`.  `reset(options={"task": t})` gives every sub-env the task `t`, `options={"tasks": [...]}` one
    task per sub-env, for this reset only; autoresets use the constructor's `task`, else the sampler.

    ## Arguments

    `num_envs` and the keyword arguments of `RRArmEnv` (`passive, task, sampler, params, max_torque,
    integrator, substeps, angle_tol, velocity_tol, terminal_penalty, max_step_angle, max_speed`; the shared ones
    are held in `config`, a frozen `rr_env.core.EnvConfig`), `render_mode` None or `"rgb_array"`
    (`render()` returns one frame per sub-env), and `autoreset_mode`.  `max_speed` [rad/s] or None: a sub-env
    whose joint ends a step faster terminates as a failure with `overspeed` True (default 50 rad/s).

    ## Threads

    Batches of at least `rr_env._kernels.PARALLEL_MIN_STATES` (256) sub-envs are stepped on numba's thread
    pool (`prange`); `numba.set_num_threads(1)` keeps them on one core.  The results do not depend on it.
    Unless you choose one (`NUMBA_THREADING_LAYER`), importing rr_env selects numba's `workqueue` layer, whose
    idle threads do not spin (GNU OpenMP's spin and made 2-thread steps several times slower than 1 thread on a
    shared machine); it does not support parallel kernels launched from several Python threads at once, so give
    each thread its own process, or call `numba.set_num_threads(1)` there.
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
        angle_tol: float = DEFAULT_ANGLE_TOL,
        velocity_tol: float = DEFAULT_VELOCITY_TOL,
        terminal_penalty: float = DEFAULT_TERMINAL_PENALTY,
        max_step_angle: float | None = DEFAULT_MAX_STEP_ANGLE,
        max_speed: float | None = DEFAULT_MAX_SPEED,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (Integral, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.config = EnvConfig(
            passive,
            params,
            max_torque,
            integrator,
            substeps,
            angle_tol,
            velocity_tol,
            terminal_penalty,
            max_step_angle,
            max_speed,
        )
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
        self.sampler = sampler
        self.default_task = None if task is None else coerce_task(task, passive, params)
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": 30, "autoreset_mode": mode}
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = observation_space()
        self.observation_space = batch_space(self.single_observation_space, n)
        self._generators = core.Generators(n)
        self._ep = core.Episodes(n)
        self._needs_reset = np.zeros(n, dtype=bool)
        self._resets = 0  # the number of sub-envs in _needs_reset
        self._all = np.ones(n, dtype=bool)
        self._is_reset = False
        self._renderer = None

    # ----------------------------------------------------------------------------------------------------
    @property
    def states(self) -> np.ndarray:
        """States ``(num_envs, 4)`` (theta1, theta2, dtheta1, dtheta2) (a copy)."""
        return self._ep.x.copy()

    @property
    def dt(self) -> np.ndarray:
        """Control steps ``(num_envs,)`` [s] of the current tasks."""
        return self._ep.dt.copy()

    def task(self, i: int) -> Task:
        """The current task of sub-env ``i``."""
        return self._ep.task[i]

    # ----------------------------------------------------------------------------------------------------
    @property
    def _rngs(self) -> list[np.random.Generator | None]:
        """The sub-envs' generators (None until seeded or first used)."""
        return self._generators.rngs

    def _reset_idx(self, idx: np.ndarray, tasks: Sequence[Task] | None = None) -> None:
        """Reset the sub-envs ``idx`` (int64 array) with the given tasks, the default task, or the sampler (drawing
        with each sub-env's generator: :class:`rr_env.core.Generators`)."""
        if tasks is not None:
            self._ep.set_tasks(idx, tasks)
        elif self.default_task is not None:
            self._ep.set_task(idx, self.default_task)
        else:
            self._ep.set_drawn(idx, self.sampler, self._generators)

    def _every_step_info(self) -> dict[str, Any]:
        ep = self._ep
        return {
            "energy": ep.energy.copy(),
            "_energy": self._all.copy(),
            "time": ep.k * ep.dt,
            "_time": self._all.copy(),
            "task": ep.task.copy(),
            "_task": self._all.copy(),
        }

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        n = self.num_envs
        self._is_reset = False  # until this reset succeeds: a reset that raises leaves an env that needs one
        seeds = None
        if seed is not None:
            seeds = [seed + i for i in range(n)] if isinstance(seed, (Integral, np.integer)) else list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or a list of num_envs={n} seeds, got {len(seeds)}")
        tasks = None
        if options is not None:  # checked before anything changes (the generators are seeded after)
            if (
                not isinstance(options, dict)
                or set(options) - {"task", "tasks"}
                or ("task" in options and "tasks" in options)
            ):
                raise ValueError(f"reset options may contain either 'task' or 'tasks', got {options!r}")
            if options.get("task") is not None:
                tasks = [coerce_task(options["task"], self.passive, self.params)] * n
            elif options.get("tasks") is not None:
                given = list(options["tasks"])
                if len(given) != n:
                    raise ValueError(f"options['tasks'] must hold num_envs={n} tasks, got {len(given)}")
                tasks = [coerce_task(t, self.passive, self.params) for t in given]
        if seeds is not None:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._generators.set(i, seeding.np_random(int(s))[0])
            super().reset(seed=seeds[0])
        self._reset_idx(np.arange(n), tasks)
        self._needs_reset[:] = False
        self._resets = 0
        self._is_reset = True
        return core.observation(self._ep), self._every_step_info()

    def _final_info(self, terminated: np.ndarray) -> dict[str, Any]:
        """The batched final-step infos of the terminating sub-envs (zeros elsewhere, as SyncVectorEnv)."""
        ep = self._ep
        mask = terminated.copy
        return {
            "final_error": ep.error.copy(),
            "_final_error": mask(),
            "fixed": ep.fixed_end.copy(),
            "_fixed": mask(),
            "success": ep.success.copy(),
            "_success": mask(),
            "is_success": ep.success.copy(),
            "_is_success": mask(),
            "integration_failed": ep.status.astype(bool),
            "_integration_failed": mask(),
            "overspeed": ep.overspeed.copy(),
            "_overspeed": mask(),
        }

    def step(self, actions):
        if not self._is_reset:
            raise RuntimeError("call reset() before step()")
        a = core.parse_actions(actions, self.num_envs)
        ep = self._ep
        resetting = self._needs_reset
        if self._resets:  # NEXT_STEP: these sub-envs ignore their action and start a new episode now; the step
            self._reset_idx(resetting.nonzero()[0])  # leaves them alone and returns their first observation
        np.logical_not(resetting, out=ep.active)
        obs = core.step(self.config, ep, a)
        rewards, terminated = ep.reward.copy(), ep.terminated.copy()
        info: dict[str, Any] = {}
        self._resets = 0
        if ep.ended:
            fin = self._final_info(terminated)
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                idx = terminated.nonzero()[0]
                fin.update(
                    {
                        "energy": np.where(terminated, ep.energy, 0.0),
                        "_energy": terminated.copy(),
                        "time": np.where(terminated, ep.k * ep.dt, 0.0),
                        "_time": terminated.copy(),
                        "task": np.where(terminated, ep.task, None),
                        "_task": terminated.copy(),
                    }
                )
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in idx.tolist():
                    final_obs[i] = obs[i].copy()
                info.update(
                    {
                        "final_obs": final_obs,
                        "_final_obs": terminated.copy(),
                        "final_info": fin,
                        "_final_info": terminated.copy(),
                    }
                )
                self._reset_idx(idx)
                core.observation(ep, idx, out=obs)
            else:
                info.update(fin)
                self._resets = ep.ended
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            np.copyto(self._needs_reset, terminated)
        info.update(self._every_step_info())
        return obs, rewards, terminated, np.zeros(self.num_envs, dtype=bool), info

    # ----------------------------------------------------------------------------------------------------
    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'.")
            return None
        if self._renderer is None:
            self._renderer = ArmRenderer(self.params, mode="rgb_array")
        frames = []
        for i in range(self.num_envs):
            task = self._ep.task[i]
            frames.append(self._renderer.frame(self._ep.x[i], None if task is None else task.xf))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
