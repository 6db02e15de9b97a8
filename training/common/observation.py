"""Reading the env's 18-float observation by name (:data:`rr_env.core.OBS_NAMES`): columns, step index, state.

Every index into an observation in :mod:`training` comes from here, and every one of them from the env's own
observation table, so the two cannot drift apart.

| name | columns (``OBS_NAMES``) | unit |
|------|--------------------------|------|
| :data:`COS`, :data:`SIN` | ``cos_theta1``, ``cos_theta2`` / ``sin_theta1``, ``sin_theta2`` | - |
| :data:`VELOCITY` | ``dtheta1``, ``dtheta2`` | rad/s |
| :data:`TARGET_COS`, :data:`TARGET_SIN` | the target angles' cos / sin | - |
| :data:`TARGET_VELOCITY` | ``target_dtheta1``, ``target_dtheta2`` (0 if free) | rad/s |
| :data:`FIXED_ANGLE`, :data:`FIXED_VELOCITY` | the mask of fixed target components | - |
| :data:`TIME_LEFT_FRACTION` | ``time_left_fraction`` = (N - k) / N after k control steps | - |
| :data:`TIME_LEFT` | ``time_left`` | s |

| function | gives |
|----------|-------|
| :func:`step_index` | the control step k of each observation, ``N - round(N * time_left_fraction)`` |
| :func:`steps_left` | the control steps left, ``round(N * time_left_fraction)`` |
| :func:`state_from_obs` | states ``(n, 4)``: velocities as read, angles unwrapped to the representative nearest a nominal trajectory |
| :func:`as_batch` | observations as ``(n, 18)`` float32 (and whether one ``(18,)`` came in) |
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rr_env.core import OBS_NAMES, OBS_SIZE
from rr_env.tasks import wrap_angle

__all__ = [
    "OBS_NAMES",
    "OBS_SIZE",
    "INDEX",
    "columns",
    "COS",
    "SIN",
    "VELOCITY",
    "TARGET_COS",
    "TARGET_SIN",
    "TARGET_VELOCITY",
    "FIXED_ANGLE",
    "FIXED_VELOCITY",
    "TIME_LEFT_FRACTION",
    "TIME_LEFT",
    "MIRROR_SIGNS",
    "as_batch",
    "step_index",
    "steps_left",
    "state_from_obs",
]

INDEX: dict[str, int] = {name: i for i, name in enumerate(OBS_NAMES)}
"""Column of each observation entry."""


def columns(*names: str) -> slice | list[int]:
    """The columns of ``names`` as a slice when they are evenly spaced (a view), else a list of indices."""
    idx = [INDEX[n] for n in names]
    steps = {b - a for a, b in zip(idx, idx[1:])}
    if len(idx) == 1 or (len(steps) == 1 and steps.pop() > 0):
        step = idx[1] - idx[0] if len(idx) > 1 else 1
        return slice(idx[0], idx[-1] + 1, step)
    return idx


COS = columns("cos_theta1", "cos_theta2")
SIN = columns("sin_theta1", "sin_theta2")
VELOCITY = columns("dtheta1", "dtheta2")
TARGET_COS = columns("target_cos_theta1", "target_cos_theta2")
TARGET_SIN = columns("target_sin_theta1", "target_sin_theta2")
TARGET_VELOCITY = columns("target_dtheta1", "target_dtheta2")
FIXED_ANGLE = columns("fixed_theta1", "fixed_theta2")
FIXED_VELOCITY = columns("fixed_dtheta1", "fixed_dtheta2")
TIME_LEFT_FRACTION = INDEX["time_left_fraction"]
TIME_LEFT = INDEX["time_left"]

MIRROR_SIGNS = np.array(
    [-1 if n.startswith(("sin_", "target_sin_", "dtheta", "target_dtheta")) else 1 for n in OBS_NAMES], dtype=np.float32
)
"""Per observation entry, its sign under the reflection ``(theta, dtheta) -> (-theta, -dtheta)``: sines and
velocities flip; cosines, masks and times stay."""


def as_batch(obs: Any, dtype: Any = np.float32) -> tuple[np.ndarray, bool]:
    """Observations as an ``(n, 18)`` array of ``dtype``, and whether a single ``(18,)`` one was given."""
    o = np.asarray(obs, dtype=dtype)
    if o.ndim == 1 and o.shape[0] == OBS_SIZE:
        return o[None], True
    if o.ndim != 2 or o.shape[1] != OBS_SIZE:
        raise ValueError(f"observations must have shape (n, {OBS_SIZE}) or ({OBS_SIZE},), got {o.shape}")
    return o, False


def steps_left(obs: np.ndarray, N: Any) -> np.ndarray:
    """Control steps left of each observation ``(n, 18)`` of tasks with ``N`` steps (an int or ``(n,)``)."""
    return np.rint(np.asarray(obs)[:, TIME_LEFT_FRACTION].astype(np.float64) * N).astype(np.int64)


def step_index(obs: np.ndarray, N: Any) -> np.ndarray:
    """Control step ``k`` of each observation ``(n, 18)`` of tasks with ``N`` steps (an int or ``(n,)``), >= 0."""
    return np.clip(np.asarray(N) - steps_left(obs, N), 0, None)


def state_from_obs(obs: np.ndarray, N: int, x_nom: np.ndarray, k0: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """States ``(n, 4)`` and step indices ``(n,)`` from observations ``(n, 18)`` of a task with ``N`` steps.

    The velocities are read directly.  An angle is known only modulo 2 pi (``atan2(sin, cos)``); it is unwrapped
    to the representative nearest the nominal angle at step k, ``theta_nom[k] + wrap(atan2(s, c) - theta_nom[k])``,
    which is exact whenever the true angle is within pi of the nominal.  ``x_nom`` are the nominal states
    ``(M + 1, 4)`` from step ``k0`` on; steps outside are clamped into it.
    """
    obs = np.asarray(obs, dtype=np.float64)
    k = np.minimum(step_index(obs, N), N)
    j = (k - k0).clip(0, x_nom.shape[0] - 1)
    nom = x_nom[j]
    th = np.arctan2(obs[:, SIN], obs[:, COS])
    x = np.empty((obs.shape[0], 4))
    x[:, :2] = nom[:, :2] + wrap_angle(th - nom[:, :2])
    x[:, 2:] = obs[:, VELOCITY]
    return x, k
