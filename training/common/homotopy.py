"""The homotopy class of a passive-elbow motion: what distinguishes neighbouring optima in kind.

A motion's class is ``(k, s)`` (``benchmarks/elbow_modes.py`` measures how often neighbouring tasks' optima differ
in it):

| part | meaning |
|------|---------|
| ``k`` | the winding: whole turns of the shoulder's final angle against a reference final angle (the diagonal windings of :mod:`expert.variants.windings`: the shoulder turning while the passive link keeps its orientation) |
| ``s`` | the sign of the passive link's largest swing away from the straight path (``theta2(t)`` minus the line from ``theta2(0)`` to ``theta2(T)``) |

Two motions of one task in the same class are homotopic in the sense that matters to a regression of the
controls: a policy that averages two classes' actions follows neither.  DAgger keeps its passive-elbow labels in
the demonstration's class with this label (:class:`training.learners.dagger.DAggerConfig`, ``class_consistent_labels``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["motion_class"]


def motion_class(x: np.ndarray, theta1_end: float) -> tuple[int, int]:
    """``(k, s)`` (module docstring) of a motion's states ``x`` ``(M + 1, 4)`` with continuous (unwrapped) angles:
    ``k`` the turns of its final shoulder angle against ``theta1_end`` [rad], ``s`` in {-1, 0, 1}."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 4 or x.shape[0] < 2:
        raise ValueError(f"x must hold at least two states (M + 1, 4), got shape {x.shape}")
    k = int(round((float(x[-1, 0]) - float(theta1_end)) / (2.0 * math.pi)))
    th2 = x[:, 1]
    dev = th2 - np.linspace(th2[0], th2[-1], len(th2))
    return k, int(np.sign(dev[np.argmax(np.abs(dev))]))
