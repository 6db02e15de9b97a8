"""The Gymnasium environments ``RRPassiveElbow-v0`` and ``RRPassiveShoulder-v0`` (one class, :class:`RRArmEnv`).

The env is a thin stateful shell over :mod:`rr_env.core` (the config, the action parsing, the observation, the
reward, the episode end and the final error, written once for this env and the natively batched
:mod:`rr_env.vector`), run with one row.
"""

from __future__ import annotations

import dataclasses
from numbers import Integral
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rr_env import core
from rr_env.core import (
    DEFAULT_ANGLE_TOL,
    DEFAULT_MAX_SPEED,
    DEFAULT_MAX_STEP_ANGLE,
    DEFAULT_MAX_TORQUE,
    DEFAULT_TERMINAL_PENALTY,
    DEFAULT_VELOCITY_TOL,
    OBS_NAMES,
    OBS_SIZE,
    EnvConfig,
)
from rr_env.params import ArmParams
from rr_env.rendering import ArmRenderer
from rr_env.tasks import PAPER_TASK_PASSIVE, Task, TaskSampler, implied_components, paper_task

__all__ = [
    "RRArmEnv",
    "OBS_SIZE",
    "OBS_NAMES",
    "observation_space",
    "coerce_task",
    "DEFAULT_MAX_TORQUE",
    "DEFAULT_MAX_STEP_ANGLE",
    "DEFAULT_MAX_SPEED",
    "DEFAULT_ANGLE_TOL",
    "DEFAULT_VELOCITY_TOL",
    "DEFAULT_TERMINAL_PENALTY",
]


def observation_space() -> spaces.Box:
    """The (single-env) observation space, see the table in :class:`RRArmEnv`."""
    inf = np.inf
    low = np.array([-1, -1, -1, -1, -inf, -inf, -1, -1, -1, -1, -inf, -inf, 0, 0, 0, 0, 0, 0], dtype=np.float32)
    high = np.array([1, 1, 1, 1, inf, inf, 1, 1, 1, 1, inf, inf, 1, 1, 1, 1, 1, inf], dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def coerce_task(task: Task | dict | int, passive: str, params: ArmParams) -> Task:
    """A :class:`Task` from a Task, a dict (:meth:`Task.from_dict`) or a paper problem number; checked for ``passive``.

    Raises ``ValueError`` for a paper problem of the other passive joint and for a task the passive shoulder cannot
    reach (:func:`rr_env.tasks.implied_components`).
    """
    if isinstance(task, Task):
        out = task
    elif isinstance(task, dict):
        out = Task.from_dict(task)
    elif isinstance(task, Integral) and not isinstance(task, bool):
        k = int(task)
        if k not in PAPER_TASK_PASSIVE:
            raise ValueError(f"paper task k must be one of {sorted(PAPER_TASK_PASSIVE)}, got {k}")
        if PAPER_TASK_PASSIVE[k] != passive:
            raise ValueError(f"paper problem {k} is for the passive {PAPER_TASK_PASSIVE[k]}, not the passive {passive}")
        out = paper_task(k)
    else:
        raise ValueError(f"task must be a Task, a dict with keys x0, xf, T, N, or a paper problem number; got {task!r}")
    implied_components(out, passive, params)  # raises ValueError if unreachable
    return out


class ConfigField:
    """An env attribute stored in the env's frozen :class:`rr_env.core.EnvConfig`; assigning it replaces the
    config (validated)."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, objtype=None):
        return self if obj is None else getattr(obj.config, self.name)

    def __set__(self, obj, value) -> None:
        obj.config = dataclasses.replace(obj.config, **{self.name: value})


def config_fields(cls):
    """Class decorator: one :class:`ConfigField` per field of :class:`rr_env.core.EnvConfig`."""
    for f in dataclasses.fields(EnvConfig):
        descriptor = ConfigField()
        descriptor.__set_name__(cls, f.name)
        setattr(cls, f.name, descriptor)
    return cls


@config_fields
class RRArmEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The planar horizontal two-link (RR) arm of the paper (no gravity, no friction) with one passive joint:
    `RRPassiveElbow-v0` (shoulder actuated, elbow passive, Section 7.1; controllable) and
    `RRPassiveShoulder-v0` (elbow actuated, shoulder passive, Section 7.2; the momentum of eq. 58 is conserved
    and, for zero momentum, the holonomic constraint of eq. 62 ties theta1 to theta2).

    An episode is one trajectory-planning task `rr_env.Task(x0, xf, T, N)`: start in `x0`, reach the fixed
    (non-`None`) components of the target `xf` at time `T`, spending as little energy `int u^2 dt` as possible
    (the paper's cost, eq. 7).  The episode has exactly `N` control steps of `dt = T / N`; the torque is held
    constant over each step and the state advanced by the implicit midpoint rule (the discretisation the
    paper's hat-function scheme produces, so the expert's optimal controls replay onto their targets).

    ## Action Space

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | torque of the actuated joint / `max_torque` | -1 | 1 | - |

    `Box(-1, 1, (1,), float32)`; the torque is `u = action * max_torque` [N m] (shoulder for the passive elbow,
    elbow for the passive shoulder).  Finite actions outside [-1, 1] are clipped (actuator saturation); NaN/inf,
    a shape other than `(1,)` or a non-real dtype (bool, complex, str, object, dict) raise `ValueError` naming
    `action` and leave the state unchanged.

    ## Observation Space

    `Box(float32, (18,))`:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | cos(theta1) | -1 | 1 | - |
    | 1 | sin(theta1) | -1 | 1 | - |
    | 2 | cos(theta2) | -1 | 1 | - |
    | 3 | sin(theta2) | -1 | 1 | - |
    | 4 | dtheta1 | -inf | inf | rad/s |
    | 5 | dtheta2 | -inf | inf | rad/s |
    | 6 | cos(target theta1) (0 if free) | -1 | 1 | - |
    | 7 | sin(target theta1) (0 if free) | -1 | 1 | - |
    | 8 | cos(target theta2) (0 if free) | -1 | 1 | - |
    | 9 | sin(target theta2) (0 if free) | -1 | 1 | - |
    | 10 | target dtheta1 (0 if free) | -inf | inf | rad/s |
    | 11 | target dtheta2 (0 if free) | -inf | inf | rad/s |
    | 12-15 | 1 if target theta1, theta2, dtheta1, dtheta2 is fixed, else 0 | 0 | 1 | - |
    | 16 | time left / T (1 at reset, 0 at the end) | 0 | 1 | - |
    | 17 | time left T - t | 0 | inf | s |

    theta1 is the angle of link 1 from the x axis, theta2 the angle of link 2 relative to link 1.  Velocities
    are not scaled (consider `VecNormalize` for learning).  The unwrapped state is `env.unwrapped.state`.

    ## Rewards

    Each step: `-u^2 dt` [J] (the energy increment of eq. 7).  At the final step additionally
    `-terminal_penalty * sum_i (e_i / tol_i)^2` over the fixed target components, with the errors
    `e_i = x_i(T) - xf_i` (angle errors wrapped to (-pi, pi] for a task with `angles="modulo"`, the default and
    every sampled task, since the observation only sees cos/sin; as written for `angles="literal"`, e.g. the
    paper's problems) and
    `tol_i = angle_tol` or `velocity_tol`: an error of one tolerance in one component costs `terminal_penalty` J.
    Rewards are in joules, like the paper's cost (problem 1's optimum at N = 64 spends 34528.7 J; the paper reports 34518.5 J).

    ## Info

    | key | when | meaning |
    |-----|------|---------|
    | `energy` | always | energy so far, `sum u^2 dt` [J] |
    | `time` | always | time t [s] |
    | `task` | always | the episode's `Task` |
    | `final_error` | final step | `(4,)` float64 errors e_i (angles wrapped for a modulo task); 0.0 for free components |
    | `fixed` | final step | `(4,)` bool mask of the fixed target components (where `final_error` is meaningful) |
    | `success` | final step | bool: every fixed component within its tolerance |
    | `is_success` | final step | the same bool, under the key SB3's `Monitor`, `EvalCallback` and `rollout/success_rate` read |
    | `integration_failed` | final step | bool: the integration failed (see Episode End) |
    | `overspeed` | final step | bool: a joint exceeded `max_speed` (see Episode End) |

    Flags are Python bools, `energy` and `time` Python floats, so identical runs give infos equal under
    `gymnasium.utils.env_checker.data_equivalence` and `SyncVectorEnv` batches them as bool/float arrays.

    ## Starting State

    The task's `x0`.  The task is, in order of precedence: `reset(options={"task": t})` (a `Task`, a dict with
    keys `x0, xf, T, N` and optionally `angles`, or a paper problem number 1-4), the constructor's `task`, or a draw from the
    `TaskSampler` (default `TaskSampler(passive)`, see `rr_env.tasks`) with the env's `np_random`, which
    `reset(seed=...)` seeds: the same seed gives the same episode.  A passive-shoulder task that contradicts the
    conserved momentum or the holonomic constraint, a paper problem of the other passive joint or bad options
    raise `ValueError` at reset; such a reset changes nothing (the generator is not seeded) except that the env
    then needs a successful reset before it steps, as a fresh one.

    ## Episode End

    The episode terminates (`terminated=True`) after exactly N steps, at t = T: the horizon is part of the task,
    so it is not a truncation, and no `TimeLimit` wrapper is registered.  `truncated` is always False.  If the
    integration fails (no convergence of the midpoint Newton iteration for absurd velocities or parameters,
    a non-finite state, or a failed scipy solve: `rr_env.integrators.IntegrationFailed`), the episode also terminates at once with `info["integration_failed"] = True`,
    the state left at its last valid value and the terminal penalty computed there.  Stepping after the end
    raises `RuntimeError` (call `reset()`).  A step that leaves a joint faster than `max_speed` (default
    50 rad/s) terminates the episode too, as a failure (`info["overspeed"] = True`, terminal penalty applied).

    ## Step refinement

    One implicit-midpoint step resolves the motion only while the joints turn by a fraction of a radian per
    step; beyond that (e.g. random full-torque actions at dt = 3/64 s) its Newton iteration can land on a
    spurious root and the arm gains absurd speeds (10^5 rad/s).  So a step whose predicted rotation
    `|dtheta| dt + |ddtheta| dt^2 / 2` of some joint exceeds `max_step_angle` (default 1 rad) is taken as
    `ceil(prediction / max_step_angle)` midpoint substeps (at most 256) with the same torque
    (`rr_env.integrators.refinement`).  Every step of
    the paper's problems at N = 64 stays below the threshold, so there the env is exactly the midpoint rule,
    i.e. the expert's discretisation; `max_step_angle=None` disables the refinement everywhere.

    ## Arguments

    ```python
    gym.make("rr_env:RRPassiveElbow-v0", task=None, sampler=None, params=ArmParams(), max_torque=400.0,
             integrator="midpoint", substeps=1, render_mode=None, angle_tol=1e-2, velocity_tol=1e-2,
             terminal_penalty=10.0, max_step_angle=1.0, max_speed=50.0)
    ```

    * `passive`: `"elbow"` or `"shoulder"` (set by the registered id).
    * `task`: fixed task for every reset (Task, dict or paper problem number of this passive joint), or None.
    * `sampler`: a `TaskSampler` with the same `passive`; default `TaskSampler(passive)`.
    * `params`: `ArmParams`; defaults are the paper's (alpha = 3.5, beta = 0.5, delta = 1.25).
    * `max_torque`: torque at action 1 [N m]; the default 400 covers the paper's optima (`rr_env.core.DEFAULT_MAX_TORQUE`).
    * `integrator`: `"midpoint"` (default), `"rk4"` or `"reference"` (scipy, slow).
    * `substeps`: integrator substeps per control step (midpoint and rk4); 1 keeps the midpoint rule identical to
      the expert's discretisation.
    * `max_step_angle` [rad] or None: the step-refinement threshold (see Step refinement).
    * `max_speed` [rad/s] or None: joint-speed limit; a step that ends faster terminates the episode as a
      failure with `info["overspeed"] = True` (default 50, a wide margin above the paper's optima: `rr_env.core.DEFAULT_MAX_SPEED`).
    * The settings other than `task`, `sampler` and `render_mode` are held in `env.unwrapped.config`, a frozen
      `rr_env.core.EnvConfig`; `env.unwrapped.max_torque` etc. read it, and assigning one replaces it (validated).
    * `render_mode`: None, `"rgb_array"` (numpy drawing, no pygame needed) or `"human"` (pygame window).
    * `angle_tol` [rad], `velocity_tol` [rad/s]: success tolerances and penalty scales.
    * `terminal_penalty` [J]: weight of the terminal penalty.

    ## Version History

    * v0: initial version.  Later in v0: `info["final_error"]` holds 0.0 instead of NaN for free components (NaN
      made identical runs compare unequal), with the mask in `info["fixed"]`; the flags are Python bools.  A
      reset that raises changes nothing and leaves the env needing a reset; `gym.make` adds no Gymnasium passive
      env checker (`disable_env_checker=True` in the registration: Gymnasium 1.4's checker marks itself checked
      before the first reset returns, so after a first reset that raised, the first step failed inside it; the
      env passes `gymnasium.utils.env_checker.check_env`, tested).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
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
    ) -> None:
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
        if sampler is None:
            sampler = TaskSampler(passive)
        elif not isinstance(sampler, TaskSampler) or sampler.passive != passive:
            raise ValueError(f"sampler must be a TaskSampler with passive={passive!r}, got {sampler!r}")
        self.sampler = sampler
        self.default_task = None if task is None else coerce_task(task, passive, params)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = observation_space()
        self._renderer = None
        self.task: Task | None = None
        self._ep = core.Episodes(1)
        self._action = np.zeros(1)
        self._dt = 1.0
        self._done = True

    # ----------------------------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state (theta1, theta2, dtheta1, dtheta2) [rad, rad, rad/s, rad/s] (a copy)."""
        return self._ep.x[0].copy()

    @property
    def dt(self) -> float:
        """The control step T / N of the current task [s]."""
        return self._dt

    @property
    def time(self) -> float:
        """Time since the start of the episode [s]."""
        return int(self._ep.k[0]) * self._dt

    @property
    def energy(self) -> float:
        """Energy spent so far, sum u^2 dt [J]."""
        return float(self._ep.energy[0])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._done = True  # until this reset succeeds: a reset that raises leaves an env that needs one
        task = None
        if options is not None:  # checked before anything changes (the generator is seeded after)
            if not isinstance(options, dict) or set(options) - {"task"}:
                raise ValueError(f"reset options may only contain the key 'task', got {options!r}")
            if options.get("task") is not None:
                task = coerce_task(options["task"], self.passive, self.params)
        super().reset(seed=seed)
        if task is None:
            task = self.default_task if self.default_task is not None else self.sampler.sample(self.np_random)
        self.task = task
        self._ep.set_tasks([0], [task])
        self._dt = float(self._ep.dt[0])
        self._done = False
        if self.render_mode == "human":
            self.render()
        return core.observation(self._ep)[0], {"energy": 0.0, "time": 0.0, "task": task}

    def final_error(self) -> np.ndarray:
        """Errors x_i - xf_i of the current state (angles wrapped to (-pi, pi]); 0 for free components."""
        ep = self._ep
        return core.final_error(self.config, ep.x, ep.xf, ep.fixed, ep.wrap)[0][0]

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode has ended; call reset() before step()")
        self._action[0] = core.parse_action(action)
        ep = self._ep
        obs = core.step(self.config, ep, self._action)[0]
        info = {"energy": float(ep.energy[0]), "time": int(ep.k[0]) * self._dt, "task": self.task}
        terminated = bool(ep.terminated[0])
        if terminated:
            self._done = True
            info["final_error"] = ep.error[0].copy()
            info["fixed"] = ep.fixed[0].copy()
            info["success"] = bool(ep.success[0])
            info["is_success"] = info["success"]  # the key SB3's Monitor / EvalCallback read
            info["integration_failed"] = bool(ep.status[0])
            info["overspeed"] = bool(ep.overspeed[0])
        if self.render_mode == "human":
            self.render()
        return obs, float(ep.reward[0]), terminated, False, info

    # ----------------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        if self._renderer is None:
            self._renderer = ArmRenderer(self.params, mode=self.render_mode, fps=self.metadata["render_fps"])
        target = None if self.task is None else self.task.xf
        return self._renderer.render(self._ep.x[0], target, self.time)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
