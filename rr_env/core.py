"""The environments' core, written once: one frozen config and pure batched functions over ``(n, 4)`` states.

In the style of Gymnasium's functional envs (``phys2d``): :class:`EnvConfig` holds the settings both
environments share, and the functions below map arrays of ``n`` sub-environments (rows) to arrays.
:class:`rr_env.envs.RRArmEnv` calls them with ``n = 1``, :class:`rr_env.vector.RRArmVectorEnv` with ``n =
num_envs``, so both compute the same numbers (bit for bit).

| function | maps | to |
|----------|------|----|
| :func:`parse_actions` | user actions | ``(n,)`` float64 in [-1, 1] (or ``ValueError``) |
| :func:`target_observation` | targets ``xf``, mask ``fixed`` | ``(n, 10)`` observation entries 6-15 |
| :func:`initial` | tasks | :class:`Episodes` at t = 0 |
| :func:`transition` | states, actions, dt | new states and per-state statuses (the integrator) |
| :func:`terminal` | new states, statuses, step counts | ``terminated``, ``overspeed`` |
| :func:`final_error` | states, targets | ``(n, 4)`` errors (0 for free components), penalty sums, within tolerance |
| :func:`reward` | actions, dt, terminated, penalty sums | ``-u^2 dt`` minus the terminal penalty |
| :func:`observation` | :class:`Episodes` | ``(n, 18)`` float32 observations |
| :func:`step` | :class:`Episodes`, actions | all of the above, fused in two compiled calls (in place) |
| :func:`replay` | one task, a sequence of actions | the whole episode (:class:`Replay`): :func:`step` at each action, in one compiled call |

The compiled kernels of :mod:`rr_env._kernels` implement each of them once (one pass over the rows each);
:func:`step` runs the same kernels in sequence, without Python in between.

Episodes start with :meth:`Episodes.set_tasks` (given tasks) or, for the vector env's autoresets,
:meth:`Episodes.set_drawn`: one compiled pass draws each row's task with the row's own numpy generator
(:class:`Generators`; the numbers and generator states of ``TaskSampler.sample``) and starts the rows; the
``Task`` objects of ``info["task"]`` are then built without validation (the sampler's tasks are valid).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from numbers import Integral, Real
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from rr_env import _kernels as K
from rr_env import dynamics, integrators
from rr_env.params import ArmParams
from rr_env.tasks import Task, TaskSampler

__all__ = [
    "DEFAULT_MAX_TORQUE",
    "DEFAULT_MAX_SPEED",
    "DEFAULT_MAX_STEP_ANGLE",
    "DEFAULT_ANGLE_TOL",
    "DEFAULT_VELOCITY_TOL",
    "DEFAULT_TERMINAL_PENALTY",
    "OBS_NAMES",
    "OBS_SIZE",
    "EnvConfig",
    "Episodes",
    "parse_action",
    "parse_actions",
    "target_observation",
    "initial",
    "transition",
    "terminal",
    "final_error",
    "reward",
    "observation",
    "step",
    "Replay",
    "replay",
]

DEFAULT_MAX_TORQUE = 400.0
"""Default torque limit [N m]: above the peak torques of the paper's optima (problem 1's unconstrained peak:
``results/torque_limits.md``)."""

DEFAULT_MAX_SPEED = 50.0
"""Default joint-speed limit [rad/s]: a wide margin above the joint speeds of the paper's optimal motions
(``python -m expert paper`` writes their trajectories)."""

DEFAULT_MAX_STEP_ANGLE = 1.0
"""Default step-refinement threshold [rad] of the midpoint integrator in the envs (see rr_env.integrators)."""

DEFAULT_ANGLE_TOL = 1e-2
"""Default success tolerance [rad] of the final angle errors (and the terminal penalty's angle scale)."""

DEFAULT_VELOCITY_TOL = 1e-2
"""Default success tolerance [rad/s] of the final velocity errors (and the terminal penalty's velocity scale)."""

DEFAULT_TERMINAL_PENALTY = 10.0
"""Default weight [J] of the terminal penalty per squared tolerance of final error."""

OBS_NAMES: tuple[str, ...] = (
    "cos_theta1",
    "sin_theta1",
    "cos_theta2",
    "sin_theta2",
    "dtheta1",
    "dtheta2",
    "target_cos_theta1",
    "target_sin_theta1",
    "target_cos_theta2",
    "target_sin_theta2",
    "target_dtheta1",
    "target_dtheta2",
    "fixed_theta1",
    "fixed_theta2",
    "fixed_dtheta1",
    "fixed_dtheta2",
    "time_left_fraction",
    "time_left",
)
OBS_SIZE = len(OBS_NAMES)


def _check_positive(name: str, value: Any, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    if float(value) < 0.0 or (float(value) == 0.0 and not allow_zero):
        raise ValueError(f"{name} must be {'non-negative' if allow_zero else 'positive'}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class EnvConfig:
    """The settings shared by :class:`rr_env.envs.RRArmEnv` and :class:`rr_env.vector.RRArmVectorEnv` (the
    keyword arguments of ``gym.make`` other than ``task``, ``sampler`` and ``render_mode``).  Invalid values raise
    ``ValueError`` naming the argument."""

    passive: str = "elbow"
    """The passive joint: ``"elbow"`` (shoulder actuated) or ``"shoulder"`` (elbow actuated)."""
    params: ArmParams = field(default_factory=ArmParams)
    """The arm (``ArmParams``; defaults are the paper's: alpha = 3.5, beta = 0.5, delta = 1.25)."""
    max_torque: float = DEFAULT_MAX_TORQUE
    """Torque at action 1 [N m]."""
    integrator: str = "midpoint"
    """``"midpoint"`` (the expert's discretisation), ``"rk4"`` or ``"reference"`` (scipy, slow)."""
    substeps: int = 1
    """Integrator substeps per control step (midpoint and rk4)."""
    angle_tol: float = DEFAULT_ANGLE_TOL
    """Success tolerance and penalty scale of the angle errors [rad]."""
    velocity_tol: float = DEFAULT_VELOCITY_TOL
    """Success tolerance and penalty scale of the velocity errors [rad/s]."""
    terminal_penalty: float = DEFAULT_TERMINAL_PENALTY
    """Terminal penalty [J] per squared tolerance of error."""
    max_step_angle: float | None = DEFAULT_MAX_STEP_ANGLE
    """Step-refinement threshold [rad] of the midpoint rule, or None (no refinement)."""
    max_speed: float | None = DEFAULT_MAX_SPEED
    """Joint-speed limit [rad/s] whose excess ends the episode as a failure, or None (no limit)."""

    def __post_init__(self) -> None:
        dynamics.check_passive(self.passive)
        if not isinstance(self.params, ArmParams):
            raise ValueError(f"params must be an rr_env.ArmParams, got {type(self.params).__name__}")
        if not isinstance(self.integrator, str) or self.integrator not in integrators.METHODS:
            raise ValueError(f"integrator must be one of {integrators.METHODS}, got {self.integrator!r}")
        s = self.substeps
        if isinstance(s, bool) or not isinstance(s, (Integral, np.integer)) or not 1 <= s <= integrators.MAX_SUBSTEPS:
            raise ValueError(f"substeps must be a positive integer <= {integrators.MAX_SUBSTEPS}, got {s!r}")
        set_ = lambda name, v: object.__setattr__(self, name, v)  # noqa: E731  (frozen dataclass)
        set_("substeps", int(s))
        set_("max_torque", _check_positive("max_torque", self.max_torque))
        set_("angle_tol", _check_positive("angle_tol", self.angle_tol))
        set_("velocity_tol", _check_positive("velocity_tol", self.velocity_tol))
        set_("terminal_penalty", _check_positive("terminal_penalty", self.terminal_penalty, allow_zero=True))
        if self.max_step_angle is not None:
            set_("max_step_angle", _check_positive("max_step_angle", self.max_step_angle))
        if self.max_speed is not None:
            set_("max_speed", _check_positive("max_speed", self.max_speed))

    @property
    def tolerances(self) -> tuple[float, float, float, float]:
        """Per-component tolerances (angle, angle, velocity, velocity)."""
        return (self.angle_tol, self.angle_tol, self.velocity_tol, self.velocity_tol)

    @cached_property
    def arm(self) -> tuple[float, float, float, int]:
        """The kernels' arm arguments ``(alpha, beta, delta, actuated joint index)``."""
        p = self.params
        return (p.alpha, p.beta, p.delta, dynamics.actuated_index(self.passive))

    @cached_property
    def integrator_args(self) -> tuple:
        """The integrator kernels' leading arguments (alpha, beta, delta, actuated joint, method code, substeps,
        max_step_angle or 0), see :func:`rr_env._kernels.advance_serial`."""
        method = K.MIDPOINT if self.integrator == "midpoint" else K.RK4
        return (*self.arm, method, self.substeps, self.max_step_angle or 0.0)

    @cached_property
    def episode_args(self) -> tuple:
        """The episode kernels' leading arguments (max_speed or inf, terminal_penalty, tolerances (4,)), see
        :func:`rr_env._kernels.env_update`."""
        return (
            math.inf if self.max_speed is None else self.max_speed,
            self.terminal_penalty,
            np.array(self.tolerances),
        )


# ---------------------------------------------------------------------------------------------------------
# Actions and targets
# ---------------------------------------------------------------------------------------------------------
def _real_actions(actions: Any, name: str) -> np.ndarray:
    if isinstance(actions, np.ndarray):
        arr = actions
    elif isinstance(actions, (str, bytes, dict)) or actions is None:
        raise ValueError(
            f"{name} must be an array of real numbers, got {type(actions).__name__} {actions!r}; nothing was stepped"
        )
    else:
        try:
            arr = np.asarray(actions)
        except Exception:  # noqa: BLE001  (ragged sequences and the like)
            raise ValueError(f"{name} must be an array of real numbers, got {actions!r}; nothing was stepped") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(
            f"{name} must hold real numbers (a float or int array), got dtype {arr.dtype} "
            f"({actions!r}); nothing was stepped"
        )
    return arr


def parse_action(action: Any) -> float:
    """The single env's action: a real array of shape ``(1,)`` -> a float clipped to [-1, 1].

    ``ValueError`` for another shape, a non-real dtype (bool, complex, str, object), NaN or inf.
    """
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":  # the hot path
        a = float(action[0])
    else:
        arr = _real_actions(action, "action")
        if arr.shape != (1,):
            raise ValueError(
                f"action must have shape (1,) (the normalised torque), got {action!r} of shape "
                f"{arr.shape}; nothing was stepped"
            )
        a = float(arr[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {a!r}; the state is unchanged")
    return -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)


def parse_actions(actions: Any, n: int) -> np.ndarray:
    """The vector env's actions: a real array of shape ``(n, 1)`` or ``(n,)`` -> ``(n,)`` float64 in [-1, 1].

    ``ValueError`` (naming the first bad sub-env) for another shape, a non-real dtype, NaN or inf.
    """
    if (
        type(actions) is np.ndarray
        and actions.dtype in _FAST_ACTION_DTYPES
        and actions.size == n
        and (actions.shape == (n, 1) or actions.ndim == 1)
    ):  # the hot path: one compiled pass
        a = np.empty(n)
        if K.clip_actions(actions.reshape(n), a) < 0:
            return a
    arr = _real_actions(actions, "actions")
    if arr.shape == (n, 1):
        arr = arr[:, 0]
    elif arr.shape != (n,):
        raise ValueError(f"actions must have shape ({n}, 1) (or ({n},)), got {arr.shape}; nothing was stepped")
    a = arr.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"actions must be finite: sub-env {i} got {a[i]!r} ({int(bad.sum())} bad); nothing was stepped"
        )
    return np.clip(a, -1.0, 1.0, out=a)


_FAST_ACTION_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def target_observation(xf: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """Observation entries 6-15 ``(n, 10)``: cos/sin of the target angles, the target velocities (0 where free),
    and the mask of fixed components.  ``xf`` may hold anything (e.g. NaN) where ``fixed`` is False."""
    xf = np.where(fixed, xf, 0.0)
    out = np.zeros((len(xf), 10))
    K.target_rows(
        np.arange(len(xf)), np.cos(xf[:, :2]), np.sin(xf[:, :2]), xf, np.ascontiguousarray(fixed, dtype=bool), out
    )
    return out


_ZERO = 0.0  # one float object for the sampler's constant components of every Task


def _tasks_from_arrays(rows: np.ndarray, x0: np.ndarray, xf: np.ndarray, T: np.ndarray, N: int, out: np.ndarray):
    """``out[rows[j]]`` = ``Task(x0[j], xf[j], T[j], N)`` (NaN in ``xf``: free, ``None``) for values already known
    valid (drawn by a ``TaskSampler``), skipping the validation; angles modulo 2 pi."""
    new = object.__new__
    for i, a, b, t in zip(rows.tolist(), x0.tolist(), xf.tolist(), T.tolist()):
        task = new(Task)
        v = task.__dict__  # what the frozen dataclass's __init__ stores
        v["x0"], v["xf"], v["T"], v["N"], v["angles"] = (
            tuple(a),
            tuple(None if c != c else c for c in b),
            t,
            N,
            "modulo",
        )
        out[i] = task


def _tasks_unchecked(rows: np.ndarray, values: np.ndarray, sampler: TaskSampler, out: np.ndarray) -> None:
    """``out[rows[j]]`` = the :class:`Task` of ``sampler`` whose numbers are row ``j`` of ``values`` (the layout of
    :func:`rr_env._kernels.sample_rows`: elbow theta1(0), theta2(0), theta1(T), theta2(T), T; shoulder theta1(0),
    theta2(0), dtheta1(0), dtheta2(0), theta2(T), T), skipping the validation (too slow for thousands of
    autoresets per second): equal to the ``Task(x0, xf, T, N)`` that ``sampler.sample`` returns."""
    new, N, z = object.__new__, sampler.N, _ZERO
    if sampler.passive == "elbow":
        for i, (a, b, c, d, t) in zip(rows.tolist(), values.tolist()):
            task = new(Task)
            v = task.__dict__  # what the frozen dataclass's __init__ stores
            v["x0"], v["xf"], v["T"], v["N"], v["angles"] = (a, b, z, z), (c, d, z, z), t, N, "modulo"
            out[i] = task
    else:
        for i, (a, b, c, d, e, t) in zip(rows.tolist(), values.tolist()):
            task = new(Task)
            v = task.__dict__
            v["x0"], v["xf"], v["T"], v["N"], v["angles"] = (a, b, c, d), (None, e, None, z), t, N, "modulo"
            out[i] = task


class Generators:
    """The numpy Generators of ``n`` rows and their bit generators' C entry points, so that one compiled call
    (:func:`rr_env._kernels.uniform_draws`) draws from many of them.

    :meth:`draw` returns exactly ``np.stack([sampler.draw(rngs[i]) for i in rows])`` and leaves every generator in
    the state those calls leave it in: ``Generator.random(k)`` is ``k`` calls of its bit generator's
    ``next_double``, and the kernel makes those calls.  A missing generator (``None``) is created from fresh
    entropy when first drawn from, as ``gymnasium.utils.seeding.np_random(None)`` does.  A copy or a pickle holds
    copies of the generators (same states) with their own entry points.  Not thread-safe (the kernel does not take
    the generators' locks), like the environments.
    """

    def __init__(self, n: int) -> None:
        self.rngs: list[np.random.Generator | None] = [None] * n
        """The generators (read-only: set them with :meth:`set`)."""
        self._next_double = np.zeros(n, dtype=np.uint64)
        self._state = np.zeros(n, dtype=np.uint64)
        self._unset = n

    def set(self, i: int, rng: np.random.Generator) -> None:
        """Row ``i`` draws with ``rng`` from now on."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if self.rngs[i] is None:
            self._unset -= 1
        self.rngs[i] = rng
        self._next_double[i], self._state[i] = K.bit_generator_entry(rng)

    def rng(self, i: int) -> np.random.Generator:
        """The generator of row ``i`` (created from fresh entropy if missing)."""
        if self.rngs[i] is None:
            self.set(i, seeding.np_random(None)[0])
        return self.rngs[i]

    def entry(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bit generators' entry points ``(next_double, state)`` ``(n,)`` uint64 (all rows, see
        :func:`rr_env._kernels.bit_generator_entry`), after creating the missing generators of ``rows``."""
        if self._unset:
            for i in rows.tolist():
                self.rng(i)
        return self._next_double, self._state

    def draw(self, sampler: TaskSampler, rows: np.ndarray) -> np.ndarray:
        """``(len(rows), k)``: the stacked ``sampler.draw(rngs[i])`` for the int64 row indices ``rows``."""
        lo, width = sampler.bounds
        out = np.empty((len(rows), len(lo)))
        K.uniform_draws(*self.entry(rows), rows, lo, width, out)
        return out

    def __getstate__(self) -> dict:
        return {"rngs": self.rngs}

    def __setstate__(self, state: dict) -> None:
        self.__init__(len(state["rngs"]))
        for i, rng in enumerate(state["rngs"]):
            if rng is not None:
                self.set(i, rng)


# ---------------------------------------------------------------------------------------------------------
# Episode state
# ---------------------------------------------------------------------------------------------------------
class Episodes:
    """The batched state of ``n`` episodes (rows): arm states, clocks, energies and tasks as arrays, plus the
    outputs of the last :func:`step`.  The arrays are the core's inputs; the environments own one each."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.x = np.zeros((n, 4))
        """Arm states (theta1, theta2, dtheta1, dtheta2)."""
        self.k = np.zeros(n, dtype=np.int64)
        """Steps taken in the episode."""
        self.energy = np.zeros(n)
        """Energy spent so far [J]."""
        self.xf = np.zeros((n, 4))
        """Targets (0 for free components)."""
        self.fixed = np.zeros((n, 4), dtype=bool)
        """Mask of the fixed target components."""
        self.wrap = np.ones(n, dtype=bool)
        """Rows whose angle errors are wrapped to (-pi, pi]: the task's ``angles`` is ``"modulo"``."""
        self.T = np.ones(n)
        self.N = np.ones(n, dtype=np.int64)
        self.dt = np.ones(n)
        self.target = np.zeros((n, 10))
        """Observation entries 6-15 (:func:`target_observation`)."""
        self.task = np.full(n, None, dtype=object)
        """The :class:`Task` of each row."""
        self.active = np.ones(n, dtype=bool)
        """Rows that the next :func:`step` advances (the others wait for an autoreset)."""
        # Outputs of the last step.
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=bool)
        self.status = np.zeros(n, dtype=np.int8)
        self.overspeed = np.zeros(n, dtype=bool)
        self.success = np.zeros(n, dtype=bool)
        self.error = np.zeros((n, 4))
        self.fixed_end = np.zeros((n, 4), dtype=bool)
        """``fixed`` of the rows that terminated (False elsewhere)."""
        self.ended = 0
        """The number of rows that terminated."""

    def set_tasks(self, idx: np.ndarray | Sequence[int], tasks: Sequence[Task]) -> None:
        """Start the episodes ``idx`` on ``tasks`` (t = 0, zero energy)."""
        x0 = np.array([t.x0 for t in tasks], dtype=np.float64).reshape(-1, 4)
        fixed = np.array([[v is not None for v in t.xf] for t in tasks], dtype=bool).reshape(-1, 4)
        xf = np.array([[0.0 if v is None else v for v in t.xf] for t in tasks], dtype=np.float64).reshape(-1, 4)
        T = np.array([t.T for t in tasks], dtype=np.float64)
        N = np.array([t.N for t in tasks], dtype=np.int64)
        wrap = np.array([t.angles == "modulo" for t in tasks], dtype=bool)
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        K.start_rows(idx, x0, xf, fixed, wrap, T, N, *self._starts)
        self._start_targets(idx, xf[:, :2])
        for i, t in zip(idx.tolist(), tasks):
            self.task[i] = t

    def set_task(self, idx: np.ndarray, task: Task) -> None:
        """Start the episodes ``idx`` (int64 indices) on the same ``task`` (its arrays built once)."""
        one = Episodes(1)
        one.set_tasks([0], [task])
        m = len(idx)
        rep = lambda a: np.repeat(a, m, axis=0)  # noqa: E731
        K.start_rows(idx, rep(one.x), rep(one.xf), rep(one.fixed), rep(one.wrap), rep(one.T), rep(one.N), *self._starts)
        self._start_targets(idx, rep(one.xf[:, :2]))
        self.task[idx] = one.task[0]

    def set_sampled(self, idx: np.ndarray, sampler: TaskSampler, draws: np.ndarray) -> None:
        """Start the episodes ``idx`` on the tasks of stacked ``TaskSampler.draw`` results (no Task validation)."""
        x0, xf, T = sampler.task_arrays(draws)
        m = len(T)
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        K.start_rows(
            idx, x0, xf, ~np.isnan(xf), np.ones(m, dtype=bool), T, np.full(m, sampler.N, dtype=np.int64), *self._starts
        )
        self._start_targets(idx, xf[:, :2])
        _tasks_from_arrays(idx, x0, xf, T, sampler.N, self.task)

    def set_drawn(self, idx: np.ndarray, sampler: TaskSampler, generators: Generators) -> None:
        """Start the episodes ``idx`` (int64 indices) on tasks of ``sampler`` drawn with their generators: the
        tasks and generator states of ``set_sampled(idx, sampler, generators.draw(sampler, idx))``, in one compiled
        pass (:func:`rr_env._kernels.sample_rows`) plus the ``Task`` objects.  A subclass of ``TaskSampler`` takes
        that path (its own ``draw`` and ``task_arrays``, each generator called from Python)."""
        if type(sampler) is not TaskSampler:
            rngs = [generators.rng(i) for i in idx.tolist()]
            self.set_sampled(idx, sampler, np.array([sampler.draw(g) for g in rngs]).reshape(len(idx), -1))
            return
        lo, width = sampler.bounds
        values, angles = np.empty((len(idx), len(lo))), np.empty((len(idx), 2))
        K.sample_rows(
            sampler.passive == "shoulder",
            *generators.entry(idx),
            idx,
            lo,
            width,
            sampler.N,
            values,
            angles,
            *self._starts,
        )
        self._start_targets(idx, angles)
        _tasks_unchecked(idx, values, sampler, self.task)

    @property
    def _starts(self) -> tuple:
        """The episode arrays :func:`rr_env._kernels.start_rows` and ``sample_rows`` write."""
        return (self.x, self.xf, self.fixed, self.wrap, self.T, self.N, self.dt, self.k, self.energy, self.active)

    @property
    def _steps(self) -> tuple:
        """The episode arrays :func:`rr_env._kernels.env_update` and ``replay_row`` read and write, in their order."""
        return (
            self.x, self.k, self.energy, self.xf, self.fixed, self.wrap, self.target, self.T, self.N, self.dt,
            self.active, self.reward, self.terminated, self.status, self.overspeed, self.success, self.error,
            self.fixed_end,
        )  # fmt: skip

    def _start_targets(self, idx: np.ndarray, angles: np.ndarray) -> None:
        """The target entries of the observations of the rows ``idx`` just started on target angles ``angles``
        ``(m, 2)`` (row ``j`` for ``idx[j]``; anything where free); cos/sin by NumPy, as :func:`target_observation`."""
        K.target_rows(idx, np.cos(angles), np.sin(angles), self.xf, self.fixed, self.target)


# ---------------------------------------------------------------------------------------------------------
# Pure batched functions
# ---------------------------------------------------------------------------------------------------------
def initial(tasks: Sequence[Task]) -> Episodes:
    """Episodes at t = 0 on the given tasks (state ``x0``, zero energy)."""
    ep = Episodes(len(tasks))
    ep.set_tasks(np.arange(len(tasks)), tasks)
    return ep


def transition(cfg: EnvConfig, x: np.ndarray, actions: np.ndarray, dt: np.ndarray) -> integrators.StepResult:
    """New states and statuses after one control step with torques ``actions * max_torque`` (the integrator
    ``cfg.integrator`` with ``cfg.substeps`` and the step refinement ``cfg.max_step_angle``)."""
    return integrators.advance(
        cfg.params,
        cfg.passive,
        x,
        actions * cfg.max_torque,
        dt,
        cfg.integrator,
        cfg.substeps,
        cfg.max_step_angle if cfg.integrator == "midpoint" else None,
    )


def terminal(cfg: EnvConfig, x: np.ndarray, status: np.ndarray, k: np.ndarray, N: np.ndarray):
    """``(terminated, overspeed)`` after a step to ``x`` with statuses ``status`` and step counts ``k``: the
    integration failed, a joint is faster than ``cfg.max_speed``, or the N-th step was taken."""
    n = len(x)
    terminated, overspeed = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    K.terminals(
        np.ones(n, dtype=bool),
        np.asarray(status, dtype=np.int8),
        np.ascontiguousarray(x, dtype=np.float64),
        np.asarray(k, dtype=np.int64),
        np.asarray(N, dtype=np.int64),
        cfg.episode_args[0],
        terminated,
        overspeed,
    )
    return terminated, overspeed


def final_error(cfg: EnvConfig, x: np.ndarray, xf: np.ndarray, fixed: np.ndarray, wrap: np.ndarray | None = None):
    """``(error (n, 4), penalty (n,), within (n,))``: the errors ``x_i - xf_i`` (angles wrapped to (-pi, pi] in
    the rows where ``wrap`` is True, every row if None: tasks with ``angles="modulo"``; 0 for free components),
    ``sum_i (e_i / tol_i)^2`` over the fixed components, and all of them within tolerance."""
    n = len(x)
    err, penalty, within = np.zeros((n, 4)), np.zeros(n), np.zeros(n, dtype=bool)
    wrap = np.ones(n, dtype=bool) if wrap is None else np.ascontiguousarray(wrap, dtype=bool)
    K.final_errors(
        np.ones(n, dtype=bool),
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(xf, dtype=np.float64),
        np.ascontiguousarray(fixed, dtype=bool),
        wrap,
        cfg.episode_args[2],
        err,
        penalty,
        within,
    )
    return err, penalty, within


def reward(
    cfg: EnvConfig, actions: np.ndarray, dt: np.ndarray, terminated: np.ndarray, penalty: np.ndarray
) -> np.ndarray:
    """Rewards ``-u^2 dt`` [J], minus ``terminal_penalty * penalty`` where the episode ends."""
    n = len(actions)
    out = np.zeros(n)
    K.rewards(
        np.ones(n, dtype=bool),
        np.asarray(actions, dtype=np.float64) * cfg.max_torque,
        np.asarray(dt, dtype=np.float64),
        np.asarray(terminated, dtype=bool),
        np.asarray(penalty, dtype=np.float64),
        cfg.terminal_penalty,
        out,
    )
    return out


def observation(ep: Episodes, rows: np.ndarray | None = None, out: np.ndarray | None = None) -> np.ndarray:
    """Observations ``(n, 18)`` float32 of the episodes; with ``rows`` (int indices) only those rows of ``out``
    (a new array if None) are written."""
    if out is None:
        out = np.zeros((ep.n, OBS_SIZE), dtype=np.float32)
    rows = np.arange(ep.n) if rows is None else np.asarray(rows, dtype=np.int64)
    K.observations(rows, ep.x, ep.target, ep.k, ep.N, ep.T, out)
    return out


def step(cfg: EnvConfig, ep: Episodes, actions: np.ndarray) -> np.ndarray:
    """One step of every active episode, in place, in two compiled calls; returns the observations.

    ``actions``: ``(n,)`` float64 from :func:`parse_action(s)`.  The integrator kernel behind :func:`transition`
    (``prange`` over large batches), then one kernel running those behind :func:`terminal`, :func:`final_error`
    (terminated rows), :func:`reward` and :func:`observation` in sequence.  A failed step keeps the state.  The
    outputs land in ``ep.reward``, ``ep.terminated``, ``ep.status``, ``ep.overspeed``, ``ep.success``, ``ep.error``
    and ``ep.fixed_end`` (zeros for rows that did not terminate), and their count in ``ep.ended``.  Inactive rows
    (``ep.active`` False) are not advanced and get zero outputs.
    """
    u = actions * cfg.max_torque
    if cfg.integrator == "reference":
        y, status = transition(cfg, ep.x, actions, ep.dt)
        np.copyto(ep.status, np.where(ep.active, status, 0))
    else:
        y = np.empty_like(ep.x)
        kernel = K.advance_parallel if K.use_parallel(ep.n) else K.advance_serial
        kernel(*cfg.integrator_args, ep.x, u, ep.dt, ep.active, y, ep.status)
    obs = np.empty((ep.n, OBS_SIZE), dtype=np.float32)
    ep.ended = K.env_update(
        *cfg.episode_args,
        y,
        u,
        *ep._steps,
        obs,
    )
    return obs


@dataclass(frozen=True)
class Replay:
    """One episode of a single env replayed by :func:`replay`: what ``reset(options={"task": task})`` and
    ``step(actions[s])`` return at each step, as arrays (``steps + 1`` entries from the reset, ``steps`` from the
    steps)."""

    observations: np.ndarray
    """``(steps + 1, 18)`` float32: the reset's observation, then each step's."""
    actions: np.ndarray
    """``(steps,)`` float64: the actions taken, clipped to [-1, 1] as the env clips them."""
    rewards: np.ndarray
    """``(steps,)`` [J]."""
    energy: np.ndarray
    """``(steps + 1,)`` [J]: ``info["energy"]`` after the reset and after each step."""
    time: np.ndarray
    """``(steps + 1,)`` [s]: ``info["time"]``."""
    terminated: bool
    """The last step ended the episode (N steps taken, the integration failed or a joint was too fast)."""
    final_error: np.ndarray
    """``(4,)``: ``info["final_error"]`` of the terminal step (0 for free components); zeros if not terminated."""
    success: bool
    integration_failed: bool
    overspeed: bool

    @property
    def steps(self) -> int:
        """Steps taken: ``len(actions)``, or fewer when the episode terminated before the actions ran out."""
        return len(self.rewards)


def replay(cfg: EnvConfig, task: Task, actions: Any) -> Replay:
    """The episode of a single env with settings ``cfg`` reset to ``task`` and stepped with ``actions`` ``(n, 1)``
    or ``(n,)`` (normalised torques) until it terminates or the actions run out: bit for bit what
    :class:`rr_env.envs.RRArmEnv` returns, with the steps of :func:`step` in one compiled call
    (:func:`rr_env._kernels.replay_row`; the ``"reference"`` integrator steps from Python).  ``ValueError`` for
    actions that are not finite reals of one of those shapes."""
    n = len(actions) if hasattr(actions, "__len__") else -1
    if n < 0:
        raise ValueError(f"actions must be an array of shape (n, 1) or (n,), got {type(actions).__name__}")
    a = parse_actions(actions, n)
    ep = initial([task])
    obs = np.empty((n + 1, OBS_SIZE), dtype=np.float32)
    observation(ep, out=obs[:1])
    rewards, energy = np.zeros(n), np.zeros(n + 1)
    if cfg.integrator == "reference":
        steps = 0
        for s in range(n):
            obs[s + 1] = step(cfg, ep, a[s : s + 1])[0]
            rewards[s], energy[s + 1], steps = ep.reward[0], ep.energy[0], s + 1
            if ep.terminated[0]:
                break
    else:
        steps = K.replay_row(
            *cfg.integrator_args,
            *cfg.episode_args,
            a,
            float(cfg.max_torque),
            *ep._steps,
            obs,
            rewards,
            energy,
        )
    done = steps > 0 and bool(ep.terminated[0])
    dt = float(ep.dt[0])
    return Replay(
        observations=obs[: steps + 1],
        actions=a[:steps],
        rewards=rewards[:steps],
        energy=energy[: steps + 1],
        time=np.arange(steps + 1) * dt,
        terminated=done,
        final_error=ep.error[0].copy() if done else np.zeros(4),
        success=done and bool(ep.success[0]),
        integration_failed=done and bool(ep.status[0]),
        overspeed=done and bool(ep.overspeed[0]),
    )
