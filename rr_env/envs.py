"""The Gymnasium environments ``RRPassiveElbow-v0`` and ``RRPassiveShoulder-v0`` (one class, :class:`RRArmEnv`).

Shared pieces (action parsing, task coercion, the observation layout, the terminal error) live here as
functions so that the natively batched :mod:`rr_env.vector` computes exactly the same quantities.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rr_env import dynamics, integrators
from rr_env.integrators import MidpointDidNotConverge
from rr_env.params import ArmParams
from rr_env.tasks import PAPER_TASK_PASSIVE, Task, TaskSampler, implied_components, paper_task, wrap_angle

__all__ = ["RRArmEnv", "OBS_SIZE", "OBS_NAMES", "observation_space", "coerce_task", "advance", "refinement",
           "DEFAULT_MAX_TORQUE", "DEFAULT_MAX_STEP_ANGLE"]

DEFAULT_MAX_TORQUE = 400.0
"""Default torque limit [N m]: covers the paper's optima (about 330 N m peak in problem 1)."""

DEFAULT_MAX_SPEED = 50.0
"""Default joint-speed limit [rad/s]: about 3x the peak joint speed of the paper's optimal motions (16.5 rad/s)."""

DEFAULT_MAX_STEP_ANGLE = 1.0
"""Default step-refinement threshold [rad] of the midpoint integrator in the envs (see :func:`advance`)."""

OBS_NAMES: tuple[str, ...] = (
    "cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2", "dtheta1", "dtheta2",
    "target_cos_theta1", "target_sin_theta1", "target_cos_theta2", "target_sin_theta2",
    "target_dtheta1", "target_dtheta2",
    "fixed_theta1", "fixed_theta2", "fixed_dtheta1", "fixed_dtheta2",
    "time_left_fraction", "time_left",
)
OBS_SIZE = len(OBS_NAMES)
_ANGLE = (True, True, False, False)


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
            raise ValueError(
                f"paper problem {k} is for the passive {PAPER_TASK_PASSIVE[k]}, not the passive {passive}"
            )
        out = paper_task(k)
    else:
        raise ValueError(f"task must be a Task, a dict with keys x0, xf, T, N, or a paper problem number; got {task!r}")
    implied_components(out, passive, params)  # raises ValueError if unreachable
    return out


def target_observation(task: Task) -> list[float]:
    """Observation entries 6-15 (target and mask) of a task; free components are 0."""
    th1f, th2f, w1f, w2f = task.xf
    out = []
    for a in (th1f, th2f):
        out += [0.0, 0.0] if a is None else [math.cos(a), math.sin(a)]
    out += [0.0 if w1f is None else w1f, 0.0 if w2f is None else w2f]
    out += [1.0 if v is not None else 0.0 for v in task.xf]
    return out


MAX_REFINE = 256
"""Largest number of midpoint substeps the step refinement uses for one control step."""


def refinement(params: ArmParams, passive: str, x: np.ndarray, u, dt, max_step_angle: float | None):
    """Midpoint substeps needed so that no joint is predicted to turn more than ``max_step_angle`` per substep.

    The prediction is ``|dtheta| dt + |ddtheta| dt^2 / 2`` from the state at the start of the step (capped at
    :data:`MAX_REFINE`); 1 where the plain step is resolved, and always 1 when ``max_step_angle`` is None.
    Returns an int for a single state, an int array for a batch.
    """
    if max_step_angle is None:
        return 1 if np.ndim(x) == 1 else np.ones(np.shape(x)[:-1], dtype=np.int64)
    if np.ndim(x) == 1:
        th2, w1, w2 = float(x[1]), float(x[2]), float(x[3])
        a1, a2 = dynamics.accelerations_c(params, passive, th2, w1, w2, float(u))
        est = max(abs(w1) * dt + 0.5 * abs(a1) * dt * dt, abs(w2) * dt + 0.5 * abs(a2) * dt * dt)
        if not est <= max_step_angle:  # also NaN
            return MAX_REFINE if not math.isfinite(est) else min(MAX_REFINE, math.ceil(est / max_step_angle))
        return 1
    a1, a2 = dynamics.accelerations_c(params, passive, x[..., 1], x[..., 2], x[..., 3], np.asarray(u, dtype=np.float64))
    est = np.maximum(np.abs(x[..., 2]) * dt + 0.5 * np.abs(a1) * dt * dt, np.abs(x[..., 3]) * dt + 0.5 * np.abs(a2) * dt * dt)
    est = np.where(np.isfinite(est), est, np.inf)
    return np.minimum(MAX_REFINE, np.ceil(np.minimum(est / max_step_angle, MAX_REFINE))).astype(np.int64).clip(1)


def advance(
    params: ArmParams, passive: str, x: np.ndarray, u, dt, method: str, substeps: int,
    max_step_angle: float | None = None,
) -> np.ndarray:
    """One control step of the env(s): :func:`rr_env.integrators.step` with constant torque ``u``.

    ``substeps`` applies to ``"midpoint"`` and ``"rk4"`` alike.  For
    ``"midpoint"`` with ``max_step_angle`` set, states whose step is predicted to turn a joint by more than
    ``max_step_angle`` [rad] (see :func:`refinement`) are advanced with that many more midpoint substeps; states
    that stay within it (every step of the paper's problems at N = 64) get exactly one midpoint step, the
    expert's discretisation.  ``dt`` may be an array over the batch.
    """
    if method == "midpoint":
        m = refinement(params, passive, x, u, dt, max_step_angle)
        if np.ndim(x) == 1:
            return integrators.step(params, passive, x, u, dt, "midpoint", int(m) * substeps)
        m = m * substeps
        if np.all(m == 1):
            return integrators.step(params, passive, x, u, dt, "midpoint")
        # Substep j advances every state that needs more than j substeps, each with its own dt/m: as many
        # batched calls as the largest refinement, on shrinking subsets.
        x = np.array(x, dtype=np.float64)
        uu = np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-1])
        h = np.broadcast_to(np.asarray(dt, dtype=np.float64), x.shape[:-1]) / m
        for j in range(int(m.max())):
            sel = m > j
            x[sel] = integrators.step(params, passive, x[sel], uu[sel], h[sel], "midpoint")
        return x
    if method == "reference" and np.ndim(dt) > 0:  # per-state step lengths (vector env): one solve each
        x = np.asarray(x, dtype=np.float64)
        uu = np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-1])
        return np.stack([integrators.reference_step(params, passive, x[i], uu[i], float(dt[i])) for i in range(len(x))])
    return integrators.step(params, passive, x, u, dt, method, substeps)


def _check_positive(name: str, value: Any, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    if float(value) < 0.0 or (float(value) == 0.0 and not allow_zero):
        raise ValueError(f"{name} must be {'non-negative' if allow_zero else 'positive'}, got {value!r}")
    return float(value)


def check_max_speed(value: float | None) -> float | None:
    """Validate ``max_speed``: None (no limit) or a positive number [rad/s]."""
    return None if value is None else _check_positive("max_speed", value)


def check_max_step_angle(value: float | None) -> float | None:
    """Validate ``max_step_angle``: None (no refinement) or a positive number [rad]."""
    return None if value is None else _check_positive("max_step_angle", value)


def check_common_args(
    passive: str, params: ArmParams, max_torque: float, integrator: str, substeps: int,
    angle_tol: float, velocity_tol: float, terminal_penalty: float,
) -> tuple[float, float, float, float, int]:
    """Validate the constructor arguments shared by the single and the vector env."""
    dynamics.check_passive(passive)
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an rr_env.ArmParams, got {type(params).__name__}")
    if integrator not in integrators.METHODS:
        raise ValueError(f"integrator must be one of {integrators.METHODS}, got {integrator!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, Integral) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    return (
        _check_positive("max_torque", max_torque),
        _check_positive("angle_tol", angle_tol),
        _check_positive("velocity_tol", velocity_tol),
        _check_positive("terminal_penalty", terminal_penalty, allow_zero=True),
        int(substeps),
    )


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
    elbow for the passive shoulder).  Finite actions outside [-1, 1] are clipped (actuator saturation); NaN/inf
    or a shape other than `(1,)` raise `ValueError` and leave the state unchanged.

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
    `e_i = x_i(T) - xf_i` (angle errors wrapped to (-pi, pi], since the observation only sees cos/sin) and
    `tol_i = angle_tol` or `velocity_tol`: an error of one tolerance in one component costs `terminal_penalty` J.
    Rewards are in joules, like the paper's cost (problem 1's optimum at N = 64 spends 34528.7 J; the paper reports 34518.5 J).

    ## Info

    | key | when | meaning |
    |-----|------|---------|
    | `energy` | always | energy so far, `sum u^2 dt` [J] |
    | `time` | always | time t [s] |
    | `task` | always | the episode's `Task` |
    | `final_error` | final step | `(4,)` float64 errors e_i (wrapped for angles); NaN for free components |
    | `success` | final step | every fixed component within its tolerance |
    | `integration_failed` | final step | the implicit midpoint iteration failed (see Episode End) |
    | `overspeed` | final step | a joint exceeded `max_speed` (see Episode End) |

    ## Starting State

    The task's `x0`.  The task is, in order of precedence: `reset(options={"task": t})` (a `Task`, a dict with
    keys `x0, xf, T, N`, or a paper problem number 1-4), the constructor's `task`, or a draw from the
    `TaskSampler` (default `TaskSampler(passive)`, see `rr_env.tasks`) with the env's `np_random`, which
    `reset(seed=...)` seeds: the same seed gives the same episode.  A passive-shoulder task that contradicts the
    conserved momentum or the holonomic constraint raises `ValueError` at reset.

    ## Episode End

    The episode terminates (`terminated=True`) after exactly N steps, at t = T: the horizon is part of the task,
    so it is not a truncation, and no `TimeLimit` wrapper is registered.  `truncated` is always False.  If the
    implicit midpoint iteration fails (absurd velocities for the step size, `MidpointDidNotConverge`) or the
    state becomes non-finite, the episode also terminates at once with `info["integration_failed"] = True`,
    the state left at its last valid value and the terminal penalty computed there.  Stepping after the end
    raises `RuntimeError` (call `reset()`).  A step that leaves a joint faster than `max_speed` (default
    50 rad/s) terminates the episode too, as a failure (`info["overspeed"] = True`, terminal penalty applied).

    ## Step refinement

    One implicit-midpoint step resolves the motion only while the joints turn by a fraction of a radian per
    step; beyond that (e.g. random full-torque actions at dt = 3/64 s) its Newton iteration can land on a
    spurious root and the arm gains absurd speeds (10^5 rad/s).  So a step whose predicted rotation
    `|dtheta| dt + |ddtheta| dt^2 / 2` of some joint exceeds `max_step_angle` (default 1 rad) is taken as
    `ceil(prediction / max_step_angle)` midpoint substeps (at most 256) with the same torque.  Every step of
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
    * `max_torque`: torque at action 1 [N m]; 400 covers the paper's optima (about 330 N m peak in problem 1).
    * `integrator`: `"midpoint"` (default), `"rk4"` or `"reference"` (scipy, slow).
    * `substeps`: integrator substeps per control step (midpoint and rk4); 1 keeps the midpoint rule identical to
      the expert's discretisation.
    * `max_step_angle` [rad] or None: the step-refinement threshold (see Step refinement).
    * `max_speed` [rad/s] or None: joint-speed limit; a step that ends faster terminates the episode as a
      failure with `info["overspeed"] = True` (default 50, about 3x the peak speed of the paper's optima).
    * `render_mode`: None, `"rgb_array"` (numpy drawing, no pygame needed) or `"human"` (pygame window).
    * `angle_tol` [rad], `velocity_tol` [rad/s]: success tolerances and penalty scales.
    * `terminal_penalty` [J]: weight of the terminal penalty.

    ## Version History

    * v0: initial version.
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
        angle_tol: float = 1e-2,
        velocity_tol: float = 1e-2,
        terminal_penalty: float = 10.0,
        max_step_angle: float | None = DEFAULT_MAX_STEP_ANGLE,
        max_speed: float | None = DEFAULT_MAX_SPEED,
    ) -> None:
        self.max_torque, self.angle_tol, self.velocity_tol, self.terminal_penalty, self.substeps = check_common_args(
            passive, params, max_torque, integrator, substeps, angle_tol, velocity_tol, terminal_penalty
        )
        self.max_step_angle = check_max_step_angle(max_step_angle)
        self.max_speed = check_max_speed(max_speed)
        self.passive = passive
        self.params = params
        self.integrator = integrator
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
        self._tolerances = (self.angle_tol, self.angle_tol, self.velocity_tol, self.velocity_tol)
        self._renderer = None
        self.task: Task | None = None
        self._x = np.zeros(4)
        self._T, self._N, self._dt = 1.0, 1, 1.0
        self._target_obs: list[float] = [0.0] * 10
        self._fixed_idx: list[int] = []
        self._k = 0
        self._energy = 0.0
        self._done = True

    # ----------------------------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state (theta1, theta2, dtheta1, dtheta2) [rad, rad, rad/s, rad/s] (a copy)."""
        return self._x.copy()

    @property
    def dt(self) -> float:
        """The control step T / N of the current task [s]."""
        return self._dt

    @property
    def time(self) -> float:
        """Time since the start of the episode [s]."""
        return self._k * self._dt

    @property
    def energy(self) -> float:
        """Energy spent so far, sum u^2 dt [J]."""
        return self._energy

    def _obs(self) -> np.ndarray:
        th1, th2, w1, w2 = self._x.tolist()
        left = (self._N - self._k) / self._N
        return np.array(
            [math.cos(th1), math.sin(th1), math.cos(th2), math.sin(th2), w1, w2, *self._target_obs, left, left * self._T],
            dtype=np.float32,
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        task = None
        if options is not None:
            if not isinstance(options, dict) or set(options) - {"task"}:
                raise ValueError(f"reset options may only contain the key 'task', got {options!r}")
            if options.get("task") is not None:
                task = coerce_task(options["task"], self.passive, self.params)
        if task is None:
            task = self.default_task if self.default_task is not None else self.sampler.sample(self.np_random)
        self.task = task
        self._x = np.array(task.x0, dtype=np.float64)
        self._T, self._N, self._dt = task.T, task.N, task.dt
        self._target_obs = target_observation(task)
        self._fixed_idx = [i for i, v in enumerate(task.xf) if v is not None]
        self._k = 0
        self._energy = 0.0
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._obs(), {"energy": 0.0, "time": 0.0, "task": task}

    def _parse_action(self, action) -> float:
        if type(action) is np.ndarray and action.shape == (1,):
            a = float(action[0])
        else:
            arr = np.asarray(action, dtype=np.float64) if not isinstance(action, str) else None
            if arr is None or arr.shape != (1,):
                shape = None if arr is None else arr.shape
                raise ValueError(f"action must have shape (1,) (the normalised torque), got {action!r} of shape {shape}")
            a = float(arr[0])
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {a!r}; the state is unchanged")
        return -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)

    def final_error(self) -> np.ndarray:
        """Errors x_i - xf_i of the current state (angles wrapped to (-pi, pi]); NaN for free components."""
        err = np.full(4, np.nan)
        x = self._x.tolist()
        for i in self._fixed_idx:
            e = x[i] - self.task.xf[i]
            err[i] = wrap_angle(e) if _ANGLE[i] else e
        return err

    def step(self, action):
        if self._done:
            raise RuntimeError("the episode has ended; call reset() before step()")
        a = self._parse_action(action)
        u = a * self.max_torque
        dt = self._dt
        failed = False
        try:
            x = advance(self.params, self.passive, self._x, u, dt, self.integrator, self.substeps, self.max_step_angle)
            if not math.isfinite(x[0] + x[1] + x[2] + x[3]):
                failed = True
        except MidpointDidNotConverge:
            failed = True
        if not failed:
            self._x = x
        overspeed = (not failed) and self.max_speed is not None and max(abs(x[2]), abs(x[3])) > self.max_speed
        self._k += 1
        cost = u * u * dt
        self._energy += cost
        reward = -cost
        info = {"energy": self._energy, "time": self._k * dt, "task": self.task}
        terminated = failed or overspeed or self._k >= self._N
        if terminated:
            self._done = True
            err = self.final_error()
            fixed = self._fixed_idx
            scaled = [err[i] / self._tolerances[i] for i in fixed]
            reward -= self.terminal_penalty * sum(s * s for s in scaled)
            info["final_error"] = err
            info["success"] = (not failed) and (not overspeed) and all(abs(s) <= 1.0 for s in scaled)
            info["integration_failed"] = failed
            info["overspeed"] = overspeed
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, False, info

    # ----------------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        if self._renderer is None:
            from rr_env.rendering import ArmRenderer

            self._renderer = ArmRenderer(self.params, mode=self.render_mode, fps=self.metadata["render_fps"])
        target = None if self.task is None else self.task.xf
        return self._renderer.render(self._x, target, self.time)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
