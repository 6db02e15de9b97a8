"""Perturbations of the environments: model error, sensor and actuator noise, delay, motor lag, pushes and starts
off the nominal, as Gymnasium wrappers of any rr_env env, each seeded and sized.

```python
import gymnasium as gym
from rr_env.perturbations import ActionDelay, ArmMismatch, perturb

env = ActionDelay(gym.make("RRPassiveShoulder-v0"), steps=1)     # the env applies the previous action
env = ArmMismatch(gym.make("RRPassiveElbow-v0"), rel=0.02)       # each episode on an arm 2 % off the nominal
env = perturb(gym.make("RRPassiveElbow-v0"), "push", 0.5)        # a family at a size (the table below)
obs, info = env.reset(seed=3, options={"task": task})            # the seed fixes the perturbation's draws
venv = gym.make_vec("RRPassiveElbow-v0", num_envs=8, vectorization_mode="sync",
                    wrappers=[lambda e: perturb(e, "obs-noise", 0.01)])
```

| wrapper | family | what the agent meets | size (:func:`perturb`) |
|---------|--------|----------------------|------------------------|
| :class:`ArmMismatch` | ``mismatch`` | the arm of each episode is the env's arm with every :class:`rr_env.ArmParams` field (masses, lengths, centre-of-mass distances, inertias) off by a relative ``rel``, each with a random sign | ``rel`` (0.01 = 1 %) |
| :class:`ObservationNoise` | ``obs-noise`` | Gaussian noise on the measured angles (observations 0-3 are cos/sin of the noisy angles) and velocities (4-5), fresh at every observation | std in rad and rad/s: ``angle_std = velocity_std = size`` |
| :class:`ActionNoise` | ``action-noise`` | Gaussian noise added to the torque, relative to the torque scale ``max_torque`` (the actuator saturates after it) | std as a fraction of ``max_torque`` |
| :class:`ActionDelay` | ``delay`` | the action of ``steps`` control steps earlier (zero torque before the first arrives) | ``steps`` |
| :class:`TorqueLag` | ``lag`` | a first-order motor response of time constant ``tau`` to the commanded torque | ``tau`` [s] |
| :class:`Push` | ``push`` | a velocity impulse of ``speed`` (the Euclidean norm over both joints) in a random direction at a random step | ``speed`` [rad/s] |
| :class:`StartOffset` | ``start`` | the episode starts off the task's ``x0``: every angle off by ``angle``, every velocity by ``velocity``, each with a random sign (the agent is told the task as given) | ``angle = velocity = size`` (rad, rad/s) |

**Seeding.**  Each wrapper has its own generator (not the env's ``np_random``, so the tasks an env draws do not
change): ``reset(seed=s)`` seeds it with ``(s, family)``, a reset without a seed continues it (fresh entropy
until the first seed).  The draws do not depend on the size -- the same standard normals, signs, steps and
directions scaled by it -- so a seed compares the sizes on common random numbers.  **Size zero** is the env
itself: the wrapper passes every call through untouched, bit for bit.

**What the wrappers report.**  The info of ``reset`` says what was drawn: ``"arm"`` (:class:`ArmMismatch`, the
episode's ArmParams), ``"push"`` (:class:`Push`: ``{"step", "delta_velocity"}``), ``"nominal_task"``
(:class:`StartOffset`: the task the agent was given; ``"task"`` is the one the env runs); at size zero, nothing.  The actuator wrappers
(:class:`ActionNoise`, :class:`ActionDelay`, :class:`TorqueLag`) put the action the env applied in each step's
``info["applied_action"]`` (before the env clips it to [-1, 1]).  The env's ``energy`` is the energy of the
torque applied, and its ``success`` is judged on the true state at the env's tolerances.

An action is checked (real, finite, shape ``(1,)``) and clipped to [-1, 1] as the env does
(:func:`rr_env.core.parse_action`) before a wrapper works with it, so a bad action is a ``ValueError`` at the step
it is given, never steps later.  The wrappers need a single env (``gym.make``); for many episodes at once, wrap
each sub-env of a ``SyncVectorEnv`` (``gym.make_vec(..., vectorization_mode="sync", wrappers=[...])``).
"""

from __future__ import annotations

import math
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields
from numbers import Integral, Real
from typing import Any

import gymnasium as gym
import numpy as np

from rr_env.core import parse_action
from rr_env.envs import RRArmEnv
from rr_env.params import ArmParams
from rr_env.tasks import Task

__all__ = [
    "ArmMismatch",
    "ObservationNoise",
    "ActionNoise",
    "ActionDelay",
    "TorqueLag",
    "Push",
    "StartOffset",
    "FAMILIES",
    "Family",
    "perturb",
    "mismatched_arm",
    "DEFAULT_PUSH_WINDOW",
    "MAX_DELAY",
]

MAX_DELAY = 1000
"""Largest action delay [control steps] :class:`ActionDelay` takes."""
DEFAULT_PUSH_WINDOW = (0.1, 0.75)
"""Where in the episode a :class:`Push` lands by default: a step drawn uniformly from this fraction of the N steps
(early enough for a controller to respond; a push in the last steps cannot be undone by anyone)."""
_FIELDS = tuple(f.name for f in fields(ArmParams))


def _size(value: Any, name: str, upper: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v < upper):
        bound = "" if upper == math.inf else f" and below {upper:g}"
        raise ValueError(f"{name} must be finite, >= 0{bound}, got {value!r}")
    return v


def _base(env: gym.Env, what: str) -> RRArmEnv:
    base = getattr(env, "unwrapped", None)
    if not isinstance(base, RRArmEnv):
        raise ValueError(
            f"{what} wraps a single rr_env env (gym.make('RRPassiveElbow-v0') or the shoulder's), got "
            f"{type(env).__name__}; for a vector env, wrap its sub-envs (vectorization_mode='sync')"
        )
    return base


def _action_array(a: float) -> np.ndarray:
    return np.array([a], dtype=np.float64)


class _Perturbation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The wrappers' common part: the base env, the generator and its seeding (module docstring)."""

    family: str = ""

    def __init__(self, env: gym.Env, **kwargs: Any) -> None:
        base = _base(env, type(self).__name__)
        gym.utils.RecordConstructorArgs.__init__(self, **kwargs)
        gym.Wrapper.__init__(self, env)
        self.base = base
        """The rr_env env under the wrappers (``env.unwrapped``)."""
        self._salt = zlib.crc32(self.family.encode())
        self.rng: np.random.Generator | None = None
        """The wrapper's own generator (module docstring: seeding)."""

    def _seed(self, seed: int | None) -> np.random.Generator:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (Integral, np.integer)) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
            self.rng = np.random.default_rng([int(seed), self._salt])
        elif self.rng is None:
            self.rng = np.random.default_rng()
        return self.rng


def mismatched_arm(params: ArmParams, rel: float, signs: np.ndarray) -> ArmParams:
    """``params`` with every field ``v`` replaced by ``v (1 + rel s)``, ``s`` the field's entry of ``signs`` (8
    numbers, in the order of ``ArmParams``'s fields; +-1 in :class:`ArmMismatch`).  ``ValueError`` (from
    ArmParams) if the arm is not one, e.g. a centre of mass beyond its link's end."""
    signs = np.asarray(signs, dtype=np.float64).reshape(-1)
    if signs.shape != (len(_FIELDS),):
        raise ValueError(f"signs must hold {len(_FIELDS)} numbers (one per ArmParams field), got {signs.shape}")
    return ArmParams(**{k: getattr(params, k) * (1.0 + rel * float(s)) for k, s in zip(_FIELDS, signs)})


class ArmMismatch(_Perturbation):
    """Model mismatch: every episode runs on an arm whose eight :class:`rr_env.ArmParams` fields are each off the
    nominal arm's by the relative error ``rel`` (``v (1 +- rel)``, the sign drawn per field and episode).

    The nominal arm is the env's at construction; the agent is meant to be told that one (it acts for the arm it
    was made for).  Each ``reset`` sets the env's arm (``env.unwrapped.params``) to the draw and says so in
    ``info["arm"]``.  ``rel`` is in [0, 1/3): the centres of mass of the default arm (halfway along the links)
    stay on their links.  (``l2`` does not enter the dynamics, which depend on ``alpha``, ``beta``, ``delta``
    only; it is drawn for the drawing.)
    """

    family = "mismatch"

    def __init__(self, env: gym.Env, rel: float) -> None:
        super().__init__(env, rel=rel)
        self.rel = _size(rel, "rel", 1.0 / 3.0)
        self.nominal = self.base.params
        """The arm the env was made with."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        rng = self._seed(seed)
        signs = rng.choice((-1.0, 1.0), size=len(_FIELDS))
        if self.rel == 0.0:
            return self.env.reset(seed=seed, options=options)
        self.base.params = mismatched_arm(self.nominal, self.rel, signs)
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "arm": self.base.params}


class ObservationNoise(_Perturbation):
    """Sensor noise: each observation's angles (entries 0-3, cos/sin) and velocities (4-5) are those of the true
    state plus Gaussian noise of ``angle_std`` [rad] and ``velocity_std`` [rad/s], drawn afresh for every
    observation (reset's included); the target and time entries are exact.  The env judges the true state."""

    family = "obs-noise"

    def __init__(self, env: gym.Env, angle_std: float, velocity_std: float) -> None:
        super().__init__(env, angle_std=angle_std, velocity_std=velocity_std)
        self.angle_std = _size(angle_std, "angle_std")
        self.velocity_std = _size(velocity_std, "velocity_std")

    def _noisy(self, obs: np.ndarray) -> np.ndarray:
        z = self.rng.standard_normal(4)
        if self.angle_std == 0.0 and self.velocity_std == 0.0:
            return obs
        x = self.base.state
        th = x[:2] + self.angle_std * z[:2]
        out = np.array(obs, dtype=np.float32, copy=True)
        out[0:4] = (math.cos(th[0]), math.sin(th[0]), math.cos(th[1]), math.sin(th[1]))
        out[4:6] = x[2:] + self.velocity_std * z[2:]
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._seed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return self._noisy(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._noisy(obs), reward, terminated, truncated, info


class _Actuator(_Perturbation):
    """An actuator perturbation: the agent's action (checked and clipped) becomes :meth:`applied`."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._seed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        self._start()
        return obs, info

    def _start(self) -> None:
        """Called after each reset."""

    def applied(self, a: float) -> float:
        """The action the env applies when the agent sends ``a`` (in [-1, 1])."""
        raise NotImplementedError

    def step(self, action):
        if self.passthrough:
            return self.env.step(action)
        a = self.applied(parse_action(action))
        obs, reward, terminated, truncated, info = self.env.step(_action_array(a))
        return obs, reward, terminated, truncated, {**info, "applied_action": a}

    passthrough = False


class ActionNoise(_Actuator):
    """Actuator noise: the env applies the agent's action plus Gaussian noise of ``std`` (in actions, i.e. a
    fraction of ``max_torque``: 0.01 at 400 N m is 4 N m), then saturates it to [-1, 1] as always.  The energy is
    that of the torque applied, noise included."""

    family = "action-noise"

    def __init__(self, env: gym.Env, std: float) -> None:
        super().__init__(env, std=std)
        self.std = _size(std, "std")
        self.passthrough = self.std == 0.0

    def applied(self, a: float) -> float:
        return a + self.std * float(self.rng.standard_normal())


class ActionDelay(_Actuator):
    """Action delay: the env applies the action the agent sent ``steps`` control steps earlier; before the first
    one arrives (the first ``steps`` steps of an episode) it applies zero torque.  ``steps`` = 0 is the env."""

    family = "delay"

    def __init__(self, env: gym.Env, steps: int) -> None:
        super().__init__(env, steps=steps)
        if isinstance(steps, bool) or not isinstance(steps, (Integral, np.integer)) or not 0 <= steps <= MAX_DELAY:
            raise ValueError(f"steps must be an integer in [0, {MAX_DELAY}], got {steps!r}")
        self.steps = int(steps)
        self.passthrough = self.steps == 0
        self._queue: deque[float] = deque()

    def _start(self) -> None:
        self._queue = deque([0.0] * self.steps)

    def applied(self, a: float) -> float:
        self._queue.append(a)
        return self._queue.popleft()


class TorqueLag(_Actuator):
    """A first-order motor response: the torque ``y`` follows the commanded action ``a`` by
    ``tau dy/dt = a - y``, from ``y = 0`` at the start of the episode.  Over a control step of ``dt`` with ``a``
    held, the env applies the step's mean torque, ``a + (y0 - a) (tau / dt) (1 - exp(-dt / tau))`` (the exact
    impulse of the lagged torque), and ``y`` ends the step at ``a + (y0 - a) exp(-dt / tau)``.  ``tau`` [s] = 0 is
    the env (no lag)."""

    family = "lag"

    def __init__(self, env: gym.Env, tau: float) -> None:
        super().__init__(env, tau=tau)
        self.tau = _size(tau, "tau")
        self.passthrough = self.tau == 0.0
        self.y = 0.0
        """The motor's torque / ``max_torque`` now."""

    def _start(self) -> None:
        self.y = 0.0

    def applied(self, a: float) -> float:
        r = self.base.dt / self.tau
        decay = math.exp(-r)
        mean = a + (self.y - a) * (-math.expm1(-r) / r)
        self.y = a + (self.y - a) * decay
        return mean


class Push(_Perturbation):
    """A push: once per episode, at a step ``k`` drawn uniformly from the fraction ``window`` of its N steps
    (default :data:`DEFAULT_PUSH_WINDOW`), the joint velocities jump by ``speed`` [rad/s] (the Euclidean norm of
    the change of (dtheta1, dtheta2)) in a direction drawn uniformly, just before step ``k`` is integrated: the
    agent's action of that step was chosen before the push, and the next observation shows it.  ``info["push"]``
    of the reset: ``{"step": k, "delta_velocity": (dv1, dv2)}``."""

    family = "push"

    def __init__(self, env: gym.Env, speed: float, window: tuple[float, float] = DEFAULT_PUSH_WINDOW) -> None:
        super().__init__(env, speed=speed, window=window)
        self.speed = _size(speed, "speed")
        try:
            lo, hi = (float(v) for v in window)
        except (TypeError, ValueError):
            raise ValueError(f"window must be a pair (start, end) of episode fractions, got {window!r}") from None
        if not 0.0 <= lo <= hi <= 1.0:
            raise ValueError(f"window must satisfy 0 <= start <= end <= 1 (fractions of the episode), got {window!r}")
        self.window = (lo, hi)
        self.push_step = -1
        self.delta_velocity = np.zeros(2)
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        rng = self._seed(seed)
        u, phi = rng.random(), 2.0 * math.pi * rng.random()
        obs, info = self.env.reset(seed=seed, options=options)
        N = self.base.task.N
        lo, hi = self.window
        self.push_step = min(int(math.floor(N * (lo + u * (hi - lo)))), N - 1)
        self.delta_velocity = self.speed * np.array([math.cos(phi), math.sin(phi)])
        self._k = 0
        if self.speed == 0.0:
            return obs, info
        return obs, {**info, "push": {"step": self.push_step, "delta_velocity": tuple(self.delta_velocity.tolist())}}

    def step(self, action):
        if self.speed > 0.0 and self._k == self.push_step:
            parse_action(action)  # a bad action changes nothing, as the env's own check promises
            self.base._ep.x[0, 2:] += self.delta_velocity  # noqa: SLF001 - the impulse on the env's own state
        self._k += 1
        return self.env.step(action)


class StartOffset(_Perturbation):
    """A start off the nominal: each episode's task (given in ``reset(options={"task": ...})``, or the env's own)
    starts from ``x0 + (+-angle, +-angle, +-velocity, +-velocity)`` [rad, rad/s], each sign drawn per component
    and episode.  ``info["task"]`` is the task the env runs, ``info["nominal_task"]`` the one the agent was given.
    ``ValueError`` if the offset start cannot reach the target (a passive-shoulder task whose target fixes what
    the conservation laws determine)."""

    family = "start"

    def __init__(self, env: gym.Env, angle: float, velocity: float) -> None:
        super().__init__(env, angle=angle, velocity=velocity)
        self.angle = _size(angle, "angle")
        self.velocity = _size(velocity, "velocity")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        rng = self._seed(seed)
        signs = rng.choice((-1.0, 1.0), size=4)
        obs, info = self.env.reset(seed=seed, options=options)
        if self.angle == 0.0 and self.velocity == 0.0:
            return obs, info
        nominal: Task = info["task"]
        x0 = np.asarray(nominal.x0) + signs * np.array([self.angle, self.angle, self.velocity, self.velocity])
        task = Task(x0=tuple(x0.tolist()), xf=nominal.xf, T=nominal.T, N=nominal.N, angles=nominal.angles)
        obs, info = self.env.reset(options={"task": task})
        return obs, {**info, "nominal_task": nominal}


@dataclass(frozen=True)
class Family:
    """A perturbation family: ``make(env, size)`` wraps an env in it at a size (:func:`perturb`)."""

    name: str
    make: Callable[[gym.Env, float], gym.Env]
    unit: str
    """The size's unit."""
    size: str
    """What the size is."""
    changes_optimum: bool
    """The perturbed episode's optimum is not the nominal task's (another arm or start): its J* must be solved
    for the arm and start the env ran; otherwise the task's own optimum is the reference."""
    integer: bool = False
    """Sizes are whole numbers (control steps)."""


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("mismatch", lambda e, s: ArmMismatch(e, rel=s), "-", "relative error of every ArmParams field", True),
        Family(
            "obs-noise",
            lambda e, s: ObservationNoise(e, angle_std=s, velocity_std=s),
            "rad, rad/s",
            "std of the angle and velocity noise",
            False,
        ),
        Family("action-noise", lambda e, s: ActionNoise(e, std=s), "max_torque", "std of the torque noise", False),
        Family("delay", lambda e, s: ActionDelay(e, steps=int(s)), "steps", "action delay", False, integer=True),
        Family("lag", lambda e, s: TorqueLag(e, tau=s), "s", "time constant of the motor's first-order lag", False),
        Family("push", lambda e, s: Push(e, speed=s), "rad/s", "velocity impulse at a random step", False),
        Family(
            "start",
            lambda e, s: StartOffset(e, angle=s, velocity=s),
            "rad, rad/s",
            "offset of every component of the start",
            True,
        ),
    )
}
"""The perturbation families by name (the module docstring's table)."""


def perturb(env: gym.Env, family: str, size: float) -> gym.Env:
    """``env`` wrapped in the perturbation ``family`` (a key of :data:`FAMILIES`) at ``size`` (the module
    docstring's table); ``ValueError`` for an unknown family or a bad size."""
    if family not in FAMILIES:
        raise ValueError(f"unknown perturbation family {family!r}; known: {', '.join(FAMILIES)}")
    f = FAMILIES[family]
    if f.integer and (isinstance(size, bool) or float(size) != int(size)):
        raise ValueError(f"{family} sizes are whole {f.unit}, got {size!r}")
    return f.make(env, size)
