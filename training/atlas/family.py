"""The canonical task family of each arm: keys, windings, the mirror, and the literal problem of a key.

The horizontal arm without friction is invariant to a rotation of the base (``theta1``), to the mirror
``(theta, dtheta, u) -> (-theta, -dtheta, -u)`` and to time scaling (a motion of horizon ``T`` is one of horizon
1 with velocities times ``T``, torques times ``T**2`` and the energy times ``T**3``).  So every task of the env's
:class:`rr_env.TaskSampler` is one point ``key`` of a small box, and its optimum is the optimum of the canonical
literal problem of parameters ``p = key + 2 pi (winding)`` (``theta1(0) = 0``, ``T = 1``) for the winding the
motion reaches:

| passive | key (task) | p (canonical literal problem) | windings |
|---------|------------|-------------------------------|----------|
| elbow | ``theta2(0)``, ``wrap(theta1f - theta1(0))``, ``wrap(theta2f - theta2(0))`` [rad] | ``theta2(0)``, ``D1 = d1 + 2 pi k1``, ``D2 = d2 + 2 pi k2`` | ``(k1, k2)`` |
| shoulder | ``theta2(0)``, ``T dtheta1(0)``, ``T dtheta2(0)`` [rad], ``wrap(theta2f - theta2(0))`` | the same with ``D2 = d2 + 2 pi k2`` | ``(0, k2)`` |

(the plan library's keys, :func:`training.learners.plan_library.canonical_key`).  The mirror maps ``key`` to ``-key``
(``theta2(0)`` wrapped) and a winding ``k`` to ``-k``, so the atlas covers the half ``theta2(0) in [0, pi]``
(:meth:`TaskFamily.half`) and a task with ``theta2(0) < 0`` is looked up mirrored.

The *grid* of a family (:class:`Grid`) is a regular lattice over the half box of the sampler's keys, padded by a
few nodes beyond it on every side (so that what is fitted on it is as accurate at the box's edges as inside).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from expert import Problem
from rr_env import Task, TaskSampler
from rr_env.dynamics import actuated_index
from rr_env.params import ArmParams
from rr_env.tasks import wrap_angle

__all__ = ["TaskFamily", "Grid", "FAMILIES", "family_of", "swing_class"]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Grid:
    """A regular lattice: ``axes[d]`` the node coordinates of dimension ``d`` (equally spaced)."""

    axes: tuple[np.ndarray, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)

    @property
    def spacing(self) -> np.ndarray:
        return np.array([a[1] - a[0] for a in self.axes])

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def key(self, index: Sequence[int]) -> np.ndarray:
        """The key of the node of multi-index ``index``."""
        return np.array([a[i] for a, i in zip(self.axes, index)], dtype=np.float64)

    def flat(self, index: Sequence[int]) -> int:
        return int(np.ravel_multi_index(tuple(int(i) for i in index), self.shape))

    def unflat(self, flat: int) -> tuple[int, ...]:
        return tuple(int(i) for i in np.unravel_index(int(flat), self.shape))

    def nearest(self, key: np.ndarray) -> tuple[int, ...]:
        """The multi-index of the node nearest ``key`` (clipped into the grid)."""
        lo = np.array([a[0] for a in self.axes])
        i = np.rint((np.asarray(key, dtype=np.float64) - lo) / self.spacing).astype(int)
        return tuple(int(v) for v in np.clip(i, 0, np.array(self.shape) - 1))

    def neighbours(self, index: Sequence[int]) -> list[tuple[int, ...]]:
        """The nodes one step away along each axis (inside the grid), in a fixed order."""
        out = []
        for d in range(len(self.axes)):
            for step in (-1, 1):
                j = list(index)
                j[d] += step
                if 0 <= j[d] < len(self.axes[d]):
                    out.append(tuple(j))
        return out

    def keys(self) -> np.ndarray:
        """Every node's key, ``(size, d)`` in flat order."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)


@dataclass(frozen=True)
class TaskFamily:
    """The canonical family of one passive joint (module docstring)."""

    passive: str
    dim: int
    """Size of a key."""
    winding_axes: tuple[int, ...]
    """The key components a winding turns (elbow: both target angles; shoulder: the elbow's)."""
    box: tuple[tuple[float, float], ...]
    """The sampler's keys in the half ``theta2(0) >= 0``: ``(lo, hi)`` per component."""
    key_names: tuple[str, ...]
    """What each key component is (module docstring's table)."""

    # ---- keys
    def key(self, task: Task) -> np.ndarray:
        """The key of ``task`` (module docstring; not mirrored)."""
        x0, xf, T = task.x0, task.xf, float(task.T)
        d2 = float(wrap_angle(xf[1] - x0[1]))
        if self.passive == "elbow":
            return np.array([float(wrap_angle(x0[1])), float(wrap_angle(xf[0] - x0[0])), d2])
        return np.array([float(wrap_angle(x0[1])), x0[2] * T, x0[3] * T, d2])

    def outside(self, key: np.ndarray, box: Sequence[Sequence[float]]) -> str | None:
        """Why the half key ``key`` lies outside ``box`` (``(lo, hi)`` per component, ends included, a rounding's
        slack), naming the first component that does; None: it is inside."""
        for name, v, (lo, hi) in zip(self.key_names, np.asarray(key, dtype=np.float64), box):
            slack = 1e-9 * (float(hi) - float(lo)) + 1e-12
            if not float(lo) - slack <= v <= float(hi) + slack:
                return f"its key's {name} = {v:.6g} lies outside [{float(lo):.6g}, {float(hi):.6g}]"
        return None

    @staticmethod
    def mirror(key: np.ndarray) -> np.ndarray:
        """The mirror image of ``key`` (``-key``, ``theta2(0)`` wrapped)."""
        m = -np.asarray(key, dtype=np.float64)
        m[..., 0] = wrap_angle(m[..., 0])
        return m

    def half(self, key: np.ndarray) -> tuple[np.ndarray, float]:
        """``(key in the half theta2(0) >= 0, sign)``: the key itself and +1, or its mirror image and -1."""
        key = np.asarray(key, dtype=np.float64)
        return (key.copy(), 1.0) if key[0] >= 0.0 else (self.mirror(key), -1.0)

    def offset(self, winding: Sequence[int]) -> np.ndarray:
        """``p - key`` of a winding ``(k1, k2)``."""
        off = np.zeros(self.dim)
        if self.passive == "elbow":
            off[1], off[2] = TWO_PI * winding[0], TWO_PI * winding[1]
        else:
            if winding[0] != 0:
                raise ValueError(f"the passive shoulder's theta1(T) is free: winding {tuple(winding)} has k1 != 0")
            off[3] = TWO_PI * winding[1]
        return off

    def winding_of(self, key: np.ndarray, p: np.ndarray) -> tuple[int, int]:
        """The winding of parameters ``p`` of the task ``key``."""
        k = np.rint((np.asarray(p) - np.asarray(key)) / TWO_PI).astype(int)
        return (int(k[1]), int(k[2])) if self.passive == "elbow" else (0, int(k[3]))

    # ---- problems
    def canonical_task(self, p: np.ndarray, N: int) -> Task:
        """The canonical literal task of parameters ``p``: ``theta1(0) = 0``, ``T = 1``."""
        if self.passive == "elbow":
            return Task((0.0, p[0], 0.0, 0.0), (p[1], p[0] + p[2], 0.0, 0.0), 1.0, N, angles="literal")
        return Task((0.0, p[0], p[1], p[2]), (None, p[0] + p[3], None, 0.0), 1.0, N, angles="literal")

    def problem(self, p: np.ndarray, N: int, params: ArmParams) -> Problem:
        """The canonical literal problem of parameters ``p`` (the :meth:`canonical_task`'s)."""
        p = [float(v) for v in p]
        if self.passive == "elbow":
            return Problem(
                "elbow", (0.0, p[0], 0.0, 0.0), (p[1], p[0] + p[2], 0.0, 0.0), 1.0, N, params, angles="literal"
            )
        return Problem(
            "shoulder", (0.0, p[0], p[1], p[2]), (None, p[0] + p[3], None, 0.0), 1.0, N, params, angles="literal"
        )

    def actuated(self) -> int:
        return actuated_index(self.passive)

    def covers(self, task: Task) -> str | None:
        """Why ``task`` is not of the family (None: it is): the sampler's kind of task, angles modulo 2 pi."""
        fixed = tuple(v is not None for v in task.xf)
        if self.passive == "elbow":
            if fixed != (True, True, True, True) or any(task.x0[2:]) or any(task.xf[2:]):
                return "the passive elbow's family is rest to rest (x0 and xf velocities 0, every target fixed)"
        elif fixed != (False, True, False, True) or task.xf[3] != 0.0:
            return "the passive shoulder's family has theta1(T), dtheta1(T) free and dtheta2(T) = 0"
        if task.angles != "modulo":
            return "the family's tasks count target angles modulo 2 pi (the env's own tasks)"
        return None

    def grid(self, intervals: Sequence[int], pad: int, box: Sequence[Sequence[float]] | None = None) -> Grid:
        """The lattice over :attr:`box` (or a sub-box ``box``) with ``intervals[d]`` steps along component ``d``,
        extended by ``pad`` nodes beyond both ends of every component."""
        if len(intervals) != self.dim:
            raise ValueError(f"the {self.passive} family's grid takes {self.dim} interval counts, got {len(intervals)}")
        axes = []
        for (lo, hi), n in zip(self.box if box is None else box, intervals):
            h = (hi - lo) / n
            axes.append(lo + h * np.arange(-pad, n + pad + 1))
        return Grid(tuple(axes))


def swing_class(x: np.ndarray, passive: str) -> int:
    """The sign of the passive link's largest swing away from its straight path (``theta_passive(t)`` minus the
    line between its ends; :func:`training.common.homotopy.motion_class`'s ``s``), in {-1, 0, 1}."""
    j = 1 if passive == "elbow" else 0
    th = np.asarray(x, dtype=np.float64)[:, j]
    dev = th - np.linspace(th[0], th[-1], len(th))
    return int(np.sign(dev[np.argmax(np.abs(dev))]))


def _sampler_box(passive: str) -> tuple[tuple[float, float], ...]:
    s = TaskSampler(passive)
    if passive == "elbow":
        d = float(s.elbow_delta)
        return ((0.0, math.pi), (-d, d), (-d, d))
    v = max(abs(s.velocity_range[0]), abs(s.velocity_range[1])) * s.T_range[1]
    return ((0.0, math.pi), (-v, v), (-v, v), (-float(s.shoulder_delta), float(s.shoulder_delta)))


FAMILIES: dict[str, TaskFamily] = {
    "elbow": TaskFamily(
        "elbow",
        3,
        (1, 2),
        _sampler_box("elbow"),
        ("theta2(0)", "wrap(theta1f - theta1(0))", "wrap(theta2f - theta2(0))"),
    ),
    "shoulder": TaskFamily(
        "shoulder",
        4,
        (3,),
        _sampler_box("shoulder"),
        ("theta2(0)", "T dtheta1(0)", "T dtheta2(0)", "wrap(theta2f - theta2(0))"),
    ),
}
"""The families of the env's default samplers."""


def family_of(passive: str) -> TaskFamily:
    if passive not in FAMILIES:
        raise ValueError(f"passive must be 'elbow' or 'shoulder', got {passive!r}")
    return FAMILIES[passive]
