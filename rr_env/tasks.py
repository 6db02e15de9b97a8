"""Trajectory-planning tasks: an initial state, a (partly free) target state, a horizon and a number of steps.

A :class:`Task` is one episode of the environments and one problem of the expert::

    Task(x0=(theta1, theta2, dtheta1, dtheta2), xf=(theta1, theta2, dtheta1, dtheta2 or None), T=1.0, N=64,
         angles="modulo")

``None`` in ``xf`` marks a free component (initial-value problems of the paper); ``dt = T / N`` is the
control step.  ``angles`` says how fixed target angles count: ``"modulo"`` (the default, what the
environments score: the arm may stop any whole number of turns from the written value, see
:data:`ANGLE_MODES`) or ``"literal"`` (exactly the written value, as in the paper's problems).
:func:`paper_task` gives the paper's four problems, :class:`TaskSampler` a documented, seedable distribution of
tasks, and :func:`implied_components` checks a task against the conservation laws
of the passive shoulder (eq. 58 and 62) and tells which fixed target components are implied by them.

## Limits

| quantity | allowed | constant |
|----------|---------|----------|
| ``T`` | ``[1e-3, 1e3]`` s | :data:`T_RANGE` |
| ``N`` | integers ``1 .. 100_000`` (the env; the expert needs ``N >= 2``) | :data:`N_MAX` |
| each component of ``x0`` and ``xf`` | finite, ``|v| <= 1e6`` (rad or rad/s) | :data:`STATE_MAX` |

Beyond these the numbers stop meaning anything physical (a step of ``1e-8`` s or a horizon of hours for an
arm whose natural time scale is a second; angles whose float64 spacing exceeds 1e-10 rad), and a task is
rejected at construction instead of failing inside a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from numbers import Integral, Real
from typing import Any

import numpy as np

from rr_env import _kernels, dynamics
from rr_env.params import ArmParams

__all__ = [
    "Task",
    "PAPER_TASK_PASSIVE",
    "paper_task",
    "implied_components",
    "TaskSampler",
    "wrap_angle",
    "STATE_NAMES",
    "T_RANGE",
    "N_MAX",
    "STATE_MAX",
    "ANGLE_MODES",
    "angle_errors",
]

STATE_NAMES: tuple[str, str, str, str] = ("theta1", "theta2", "dtheta1", "dtheta2")
_TASK_KEYS = ("x0", "xf", "T", "N", "angles")

T_RANGE: tuple[float, float] = (1e-3, 1e3)
"""Allowed horizons T [s]."""
N_MAX = 100_000
"""Largest number of control steps N."""
STATE_MAX = 1e6
"""Largest magnitude of a state component (rad or rad/s) in x0 and xf."""


ANGLE_MODES: dict[str, str] = {
    "modulo": "a fixed target angle counts modulo 2 pi: theta(T) = theta_f + 2 pi k for any integer k (the angle "
    "error is wrapped to (-pi, pi]); the expert returns the lowest-energy winding k",
    "literal": "a fixed target angle counts as written: theta(T) = theta_f (the paper's problems)",
}
"""How fixed target angles of a :class:`Task` count (its ``angles`` field)."""


def wrap_angle(a):
    """Wrap an angle [rad] to (-pi, pi]: a float for a float, an array (elementwise) for an array."""
    if isinstance(a, np.ndarray):
        w = np.remainder(a + math.pi, 2.0 * math.pi) - math.pi
        return np.where(w == -math.pi, math.pi, w)
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def angle_errors(x: np.ndarray, xf: np.ndarray, angles: str = "modulo") -> np.ndarray:
    """``x - xf`` for states ``(..., 4)``, the two angle components wrapped to (-pi, pi] when ``angles`` is
    ``"modulo"`` (the environments' success test), as they are for ``"literal"``."""
    e = np.asarray(x, dtype=np.float64) - np.asarray(xf, dtype=np.float64)
    if angles == "modulo":
        e = e.copy()
        e[..., :2] = wrap_angle(e[..., :2])
    return e


def check_angles(value: Any, what: str = "Task.angles") -> str:
    """``value`` if it is one of :data:`ANGLE_MODES`, else ``ValueError`` naming ``what``."""
    if not isinstance(value, str) or value not in ANGLE_MODES:
        raise ValueError(f"{what} must be one of {sorted(ANGLE_MODES)}, got {value!r}")
    return value


def _real(value: Any, what: str) -> float:
    if type(value) is float and math.isfinite(value):  # the common case, without the abstract-class checks
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Real, np.floating, np.integer)):
        raise ValueError(f"{what} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return v


def _state(value: Any, what: str) -> float:
    v = _real(value, what)
    if abs(v) > STATE_MAX:
        raise ValueError(f"{what} must lie in [-{STATE_MAX:g}, {STATE_MAX:g}], got {value!r}")
    return v


def check_T(value: Any, what: str = "Task.T") -> float:
    """``value`` as a float horizon [s] in :data:`T_RANGE`, else ``ValueError`` naming ``what``."""
    T = _real(value, what)
    lo, hi = T_RANGE
    if not lo <= T <= hi:
        raise ValueError(f"{what} must lie in [{lo:g}, {hi:g}] s, got {value!r}")
    return T


def check_N(value: Any, what: str = "Task.N", minimum: int = 1) -> int:
    """``value`` as an int number of steps in ``[minimum, N_MAX]``, else ``ValueError`` naming ``what``."""
    if type(value) is int and minimum <= value <= N_MAX:  # the common case, without the abstract-class checks
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral) or not minimum <= int(value) <= N_MAX:
        raise ValueError(f"{what} must be an integer in [{minimum}, {N_MAX}], got {value!r}")
    return int(value)


def _four(value: Any, name: str) -> tuple:
    if isinstance(value, (str, bytes)):
        raise ValueError(f"Task.{name} must be a sequence of 4 numbers, got {value!r}")
    try:
        items = tuple(value)
    except TypeError:
        raise ValueError(f"Task.{name} must be a sequence of 4 numbers, got {value!r}") from None
    if len(items) != 4:
        raise ValueError(f"Task.{name} must have 4 components {STATE_NAMES}, got {len(items)}: {value!r}")
    return items


@dataclass(frozen=True)
class Task:
    """One trajectory-planning problem: reach (the fixed components of) ``xf`` from ``x0`` in ``T`` seconds.

    | field | meaning | unit |
    |-------|---------|------|
    | ``x0`` | initial state (theta1, theta2, dtheta1, dtheta2) | rad, rad, rad/s, rad/s |
    | ``xf`` | target state, ``None`` for a free component | same |
    | ``T``  | horizon, in ``[1e-3, 1e3]`` | s |
    | ``N``  | number of control steps, an integer in ``[1, 100_000]``; the control step is ``dt = T / N`` | - |
    | ``angles`` | how fixed target angles count: ``"modulo"`` (default; any whole number of turns from the written value, as the environments score it) or ``"literal"`` (:data:`ANGLE_MODES`) | - |

    Numbers may be Python or numpy scalars; state components must be finite with ``|v| <= 1e6``.  Invalid
    values raise ``ValueError`` naming the field and the allowed range: wrong length, NaN/inf, out of range,
    ``N`` not an integer, or a target without any fixed component (limits in the module docstring).
    """

    x0: tuple[float, float, float, float]
    xf: tuple[float | None, float | None, float | None, float | None]
    T: float = 1.0
    N: int = 64
    angles: str = "modulo"

    def __post_init__(self) -> None:
        check_angles(self.angles)
        x0 = tuple(_state(v, f"Task.x0[{i}] ({STATE_NAMES[i]})") for i, v in enumerate(_four(self.x0, "x0")))
        xf = tuple(
            None if v is None else _state(v, f"Task.xf[{i}] ({STATE_NAMES[i]})")
            for i, v in enumerate(_four(self.xf, "xf"))
        )
        if all(v is None for v in xf):
            raise ValueError("Task.xf must fix at least one component (all four are None)")
        T = check_T(self.T, "Task.T")
        N = check_N(self.N, "Task.N")
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "xf", xf)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "N", N)

    @property
    def dt(self) -> float:
        """Control step T / N [s]."""
        return self.T / self.N

    @property
    def fixed(self) -> tuple[bool, bool, bool, bool]:
        """Which target components are fixed (not ``None``)."""
        return tuple(v is not None for v in self.xf)  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict with the keys ``x0, xf, T, N, angles`` (free components as ``None``)."""
        return {"x0": list(self.x0), "xf": list(self.xf), "T": self.T, "N": self.N, "angles": self.angles}

    def literal(self, winding: tuple[int, int] = (0, 0)) -> Task:
        """The task with literal angles whose target is this one's turned by ``winding`` = (k1, k2) whole turns:
        ``theta_i(T) = xf_i + 2 pi k_i`` for each fixed angle (``k_i`` must be 0 for a free one)."""
        xf = list(self.xf)
        for i, k in enumerate(winding):
            if isinstance(k, bool) or not isinstance(k, Integral):
                raise ValueError(f"winding must be two integers (k1, k2), got {winding!r}")
            if k and xf[i] is None:
                raise ValueError(f"winding k{i + 1} = {k} turns a free target angle ({STATE_NAMES[i]} is None)")
            if k:
                xf[i] = xf[i] + 2.0 * math.pi * int(k)
        return Task(x0=self.x0, xf=tuple(xf), T=self.T, N=self.N, angles="literal")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Task:
        """Inverse of :meth:`to_dict`; ``x0`` and ``xf`` are required, ``T``, ``N`` and ``angles`` default to 1.0,
        64 and ``"modulo"``."""
        if not isinstance(d, dict):
            raise ValueError(f"a task dict must be a dict, got {type(d).__name__}")
        unknown = sorted(set(d) - set(_TASK_KEYS))
        if unknown:
            raise ValueError(f"unknown task keys {unknown}; a task dict has the keys {list(_TASK_KEYS)}")
        missing = [k for k in ("x0", "xf") if k not in d]
        if missing:
            raise ValueError(f"task dict is missing the keys {missing}")
        return cls(**d)


PAPER_TASK_PASSIVE: dict[int, str] = {1: "elbow", 2: "elbow", 3: "shoulder", 4: "shoulder"}
"""Which joint is passive in each of the paper's problems."""

_HALF_PI = 0.5 * math.pi
_PAPER_TASKS: dict[int, tuple[tuple, tuple]] = {
    # Problem 1, eq. (54): boundary-value rest-to-rest problem, passive elbow.
    1: ((0.0, -_HALF_PI, 0.0, 0.0), (_HALF_PI, -_HALF_PI, 0.0, 0.0)),
    # Problem 2, eq. (55): as problem 1 with dtheta1(T) free.
    2: ((0.0, -_HALF_PI, 0.0, 0.0), (_HALF_PI, -_HALF_PI, None, 0.0)),
    # Problem 3, eq. (59): passive shoulder, zero initial velocities, theta1(T) free.
    3: ((0.0, 0.0, 0.0, 0.0), (None, math.pi, 0.0, 0.0)),
    # Problem 4, eq. (77): passive shoulder, dtheta1(0) = 5 rad/s, theta1(T) and dtheta1(T) free.
    4: ((0.0, 0.0, 5.0, 0.0), (None, math.pi, None, 0.0)),
}


def paper_task(k: int, N: int = 64) -> Task:
    """The paper's problem ``k`` (1-4; eq. 54, 55, 59, 77) with T = 1 s and ``N`` control steps, its target
    angles literal (as the paper solves them: problem 1's shoulder turns a quarter turn, not five quarters back).

    Problems 1 and 2 are for the passive elbow, 3 and 4 for the passive shoulder (:data:`PAPER_TASK_PASSIVE`).
    """
    if isinstance(k, bool) or not isinstance(k, Integral) or int(k) not in _PAPER_TASKS:
        raise ValueError(f"paper task k must be one of {sorted(_PAPER_TASKS)}, got {k!r}")
    x0, xf = _PAPER_TASKS[int(k)]
    return Task(x0=x0, xf=xf, T=1.0, N=N, angles="literal")


def _close(a: float, b: float, rtol: float, scale: float, floor: float = 1.0) -> bool:
    return abs(a - b) <= rtol * (floor + abs(scale))


def implied_components(
    task: Task, passive: str, params: ArmParams = ArmParams(), rtol: float = 1e-6
) -> tuple[int, ...]:
    """Indices of the target components that are fixed in ``task`` but implied by the conservation laws.

    With a passive elbow the arm is controllable: always ``()``.  With a passive shoulder the momentum
    ``p = (alpha + 2 beta cos th2) dth1 + (delta + beta cos th2) dth2`` is conserved (eq. 58, ``p = -c1``), and
    ``th1(T) = th1(0) + Phi(th2(T)) - Phi(th2(0)) + int_0^T p / (alpha + 2 beta cos th2) dt`` with
    ``Phi = rr_env.dynamics.holonomic_offset`` (eq. 62 for ``p = 0``).  Hence:

    * ``xf`` fixes th2, dth1 and dth2: dth1(T) is implied by ``p(x0) = p(xf)`` -> index 2 is returned; a fixed
      dth1 that disagrees (beyond ``rtol * (p_ref + |p|)``, ``p_ref = alpha / T``) raises ``ValueError``.
    * ``xf`` fixes th2 and dth1 but not dth2: dth2(T) follows from the momentum; if ``delta + beta cos th2f = 0``
      the fixed dth1 must match the momentum, else ``ValueError``.
    * ``xf`` fixes dth1 and dth2 but not th2: some ``cos th2 in [-1, 1]`` must satisfy ``p(x0) = p(xf)``, else
      ``ValueError``.
    * ``p(x0) = 0`` and ``xf`` fixes th1 and th2: th1(T) is implied by the holonomic constraint (eq. 62) ->
      index 0 is returned; a different th1 (compared modulo 2 pi for a ``"modulo"`` task, like the environments'
      angle errors, exactly for a ``"literal"`` one) raises ``ValueError``.  theta2 is taken to travel to the
      target value as written (another winding of theta2 moves the holonomic theta1 by a non-integer number of
      turns, so it is another task: :mod:`expert.variants.windings` tries it only where it is consistent).
    * ``p(x0) != 0`` and ``xf`` fixes th1 and th2: th1(T) lies within ``T p / (alpha + 2 beta)`` and
      ``T p / (alpha - 2 beta)`` of the holonomic part; a target outside (modulo 2 pi for a
      ``"modulo"`` task) raises ``ValueError``, one inside is a genuine constraint and is not returned.
    """
    check = dynamics.check_passive(passive)
    if check == "elbow":
        return ()
    x0 = task.x0
    th1f, th2f, w1f, w2f = task.xf
    al, be, de = params.alpha, params.beta, params.delta
    p0 = float(dynamics.momentum_c(params, x0[1], x0[2], x0[3]))
    implied: list[int] = []
    prefix = "task unreachable with a passive shoulder: "
    # Target angles count as the task says: modulo 2 pi (errors wrapped) or literally.
    turn = wrap_angle if task.angles == "modulo" else (lambda a: a)
    mod = " (mod 2 pi)" if task.angles == "modulo" else ""
    # Momentum comparisons are relative to p_ref = alpha / T (and angles are dimensionless), so the verdict does
    # not change when the arm's masses and inertias, or the task's time scale, are rescaled.
    p_ref = al / task.T

    if th2f is not None and w1f is not None:
        b11, b12, _ = dynamics.mass_matrix_c(params, th2f)
        if w2f is not None:
            required = (p0 - b12 * w2f) / b11
            if not _close(b11 * w1f + b12 * w2f, p0, rtol, p0, p_ref):
                raise ValueError(
                    prefix + f"the target's dtheta1 = {w1f!r} contradicts the conserved momentum (eq. 58) "
                    f"p(x0) = {p0!r}, which requires dtheta1(T) = {required!r} "
                    f"(given theta2(T) = {th2f!r}, dtheta2(T) = {w2f!r})"
                )
            implied.append(2)
        elif abs(b12) <= rtol * al and not _close(b11 * w1f, p0, rtol, p0, p_ref):
            raise ValueError(
                prefix + f"the target's dtheta1 = {w1f!r} contradicts the conserved momentum (eq. 58) "
                f"p(x0) = {p0!r}, which requires dtheta1(T) = {p0 / b11!r} at theta2(T) = {th2f!r}"
            )
    elif th2f is None and w1f is not None and w2f is not None:
        # p0 = alpha w1 + delta w2 + beta cos(th2) (2 w1 + w2): solve for cos(th2).
        coeff = be * (2.0 * w1f + w2f)
        rest = p0 - al * w1f - de * w2f
        if abs(coeff) <= rtol * (p_ref + abs(p0)):
            ok = _close(rest, 0.0, rtol, p0, p_ref)
        else:
            ok = abs(rest / coeff) <= 1.0 + rtol
        if not ok:
            raise ValueError(
                prefix + f"no theta2 gives the target's dtheta1 = {w1f!r}, dtheta2 = {w2f!r} the conserved "
                f"momentum (eq. 58) p(x0) = {p0!r}"
            )

    if th1f is not None and th2f is not None:
        holo = float(dynamics.holonomic_theta1(params, np.asarray(x0), th2f))
        if _close(p0, 0.0, rtol, 0.0, p_ref):
            if abs(turn(th1f - holo)) > rtol * (1.0 + abs(holo)):
                raise ValueError(
                    prefix + f"the target's theta1 = {th1f!r} contradicts the holonomic constraint (eq. 62) "
                    f"of the zero-momentum motion from x0, which requires theta1(T) = {holo!r}{mod} "
                    f"at theta2(T) = {th2f!r}"
                )
            implied.append(0)
        else:
            a, b = task.T * p0 / (al + 2.0 * be), task.T * p0 / (al - 2.0 * be)
            lo, hi = holo + min(a, b), holo + max(a, b)
            if hi - lo < 2.0 * math.pi or task.angles == "literal":
                mid = 0.5 * (lo + hi)
                dist = abs(turn(th1f - mid))
                if dist > 0.5 * (hi - lo) + rtol * (1.0 + abs(mid)):
                    raise ValueError(
                        prefix + f"the target's theta1 = {th1f!r} is outside the range [{lo!r}, {hi!r}]{mod} "
                        f"that the conserved momentum (eq. 58) p(x0) = {p0!r} allows in T = {task.T!r} s: "
                        f"theta1(T) = theta1(0) + Phi(theta2(T)) - Phi(theta2(0)) + int p / (alpha + 2 beta cos theta2) dt"
                    )
    return tuple(sorted(implied))


def _pair(value: Any, name: str, positive: bool = False) -> tuple[float, float]:
    try:
        items = tuple(value) if not isinstance(value, (str, bytes)) else ()
    except TypeError:
        items = ()
    if len(items) != 2:
        raise ValueError(f"TaskSampler.{name} must be a pair (low, high), got {value!r}")
    lo, hi = (_real(v, f"TaskSampler.{name}") for v in items)
    if lo > hi:
        raise ValueError(f"TaskSampler.{name} must have low <= high, got {value!r}")
    if positive and lo <= 0.0:
        raise ValueError(f"TaskSampler.{name} must be positive, got {value!r}")
    if name == "T_range" and not (T_RANGE[0] <= lo and hi <= T_RANGE[1]):
        raise ValueError(f"TaskSampler.T_range must lie within [{T_RANGE[0]:g}, {T_RANGE[1]:g}] s, got {value!r}")
    if name != "T_range" and max(abs(lo), abs(hi)) > STATE_MAX / 4:
        raise ValueError(f"TaskSampler.{name} must lie within [-{STATE_MAX / 4:g}, {STATE_MAX / 4:g}], got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class TaskSampler:
    """A seedable distribution of tasks for one passive joint.

    All draws are uniform and independent, in the order of the table (so a seed fixes the sequence):

    | passive    | component    | distribution                                   | unit  |
    |------------|--------------|------------------------------------------------|-------|
    | both       | theta1(0), theta2(0) | U[``angle_range``] = U[-pi, pi]        | rad   |
    | elbow      | dtheta1(0), dtheta2(0) | 0 (rest to rest)                     | rad/s |
    | elbow      | theta1(T)    | theta1(0) + d1, d1 ~ U[-``elbow_delta``, ``elbow_delta``] = U[-pi/2, pi/2] | rad |
    | elbow      | theta2(T)    | theta2(0) + d2, d2 ~ U[-``elbow_delta``, ``elbow_delta``] | rad   |
    | elbow      | dtheta1(T), dtheta2(T) | 0                                    | rad/s |
    | shoulder   | dtheta1(0), dtheta2(0) | U[``velocity_range``] = U[-2, 2]     | rad/s |
    | shoulder   | theta1(T), dtheta1(T) | free (``None``): fixed by the conservation laws | - |
    | shoulder   | theta2(T)    | theta2(0) + d2, d2 ~ U[-``shoulder_delta``, ``shoulder_delta``] = U[-pi, pi] | rad |
    | shoulder   | dtheta2(T)   | 0                                              | rad/s |
    | both       | T            | U[``T_range``] = U[1, 3]                       | s     |
    | both       | N            | ``N`` = 64 (fixed)                             | -     |

    The shoulder tasks are always reachable (they fix no component the conservation laws determine).
    """

    passive: str
    T_range: tuple[float, float] = (1.0, 3.0)
    N: int = 64
    angle_range: tuple[float, float] = (-math.pi, math.pi)
    elbow_delta: float = 0.5 * math.pi
    shoulder_delta: float = math.pi
    velocity_range: tuple[float, float] = (-2.0, 2.0)

    def __post_init__(self) -> None:
        dynamics.check_passive(self.passive)
        object.__setattr__(self, "T_range", _pair(self.T_range, "T_range", positive=True))
        object.__setattr__(self, "angle_range", _pair(self.angle_range, "angle_range"))
        object.__setattr__(self, "velocity_range", _pair(self.velocity_range, "velocity_range"))
        for name in ("elbow_delta", "shoulder_delta"):
            v = _real(getattr(self, name), f"TaskSampler.{name}")
            if not 0.0 <= v <= STATE_MAX / 4:
                raise ValueError(f"TaskSampler.{name} must lie in [0, {STATE_MAX / 4:g}], got {v!r}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "N", check_N(self.N, "TaskSampler.N"))

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, width)``: lower bounds and widths of the uniform numbers of one task, in the order of the class
        table (elbow: th1, th2, d1, d2, T; shoulder: th1, th2, w1, w2, d2, T) [rad, rad/s, s]."""
        a_lo, a_hi = self.angle_range
        t_lo, t_hi = self.T_range
        if self.passive == "elbow":
            d = self.elbow_delta
            lo, hi = (a_lo, a_lo, -d, -d, t_lo), (a_hi, a_hi, d, d, t_hi)
        else:
            v_lo, v_hi = self.velocity_range
            d = self.shoulder_delta
            lo, hi = (a_lo, a_lo, v_lo, v_lo, -d, t_lo), (a_hi, a_hi, v_hi, v_hi, d, t_hi)
        return np.array(lo), np.array(hi) - np.array(lo)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The raw uniform numbers of one task (elbow: th1, th2, d1, d2, T; shoulder: th1, th2, w1, w2, d2, T):
        ``lo + width * rng.random(k)`` (:attr:`bounds`)."""
        lo, width = self.bounds
        return lo + width * rng.random(lo.shape[0])

    def task_arrays(self, draws: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched tasks from stacked :meth:`draw` results ``(n, k)``: ``x0 (n, 4)``, ``xf (n, 4)`` (NaN = free), ``T (n,)``.

        Used by the vector environment to reset many sub-environments without validating :class:`Task` objects
        (one compiled pass, ``rr_env._kernels.sampled_tasks``); row ``i`` equals ``sample`` with the generator that
        produced ``draws[i]``.
        """
        d = np.ascontiguousarray(draws, dtype=np.float64)
        k = self.bounds[0].shape[0]
        if d.ndim != 2 or d.shape[1] != k:
            raise ValueError(f"draws must have shape (n, {k}) (stacked TaskSampler.draw results), got {d.shape}")
        n = d.shape[0]
        x0, xf, T = np.empty((n, 4)), np.empty((n, 4)), np.empty(n)
        _kernels.sampled_tasks(self.passive == "shoulder", d, x0, xf, T)
        return x0, xf, T

    def sample(self, rng: np.random.Generator) -> Task:
        """Draw one task with ``rng`` (see the class docstring for the distribution)."""
        d = [float(v) for v in self.draw(rng)]
        if self.passive == "elbow":
            th1, th2, d1, d2, T = d
            x0 = (th1, th2, 0.0, 0.0)
            xf = (th1 + d1, th2 + d2, 0.0, 0.0)
        else:
            th1, th2, w1, w2, d2, T = d
            x0 = (th1, th2, w1, w2)
            xf = (None, th2 + d2, None, 0.0)
        return Task(x0=x0, xf=xf, T=T, N=self.N)

    def sample_many(self, n: int, seed: int) -> list[Task]:
        """A reproducible suite of ``n`` tasks drawn with ``np.random.default_rng(seed)`` (``seed`` an int >= 0)."""
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, Integral) or int(seed) < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        rng = np.random.default_rng(int(seed))
        return [self.sample(rng) for _ in range(int(n))]
