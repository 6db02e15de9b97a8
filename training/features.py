"""Observation features for learned agents: pure functions of the env's 18-float observation.

The columns are read by name (:mod:`training.common.observation`).  The env's observation (see
:class:`rr_env.envs.RRArmEnv`) gives the state as cos/sin and velocities and the
target as cos/sin, velocities and a mask.  A network must learn the angle *errors* from products of those;
the ``"errors"`` feature set adds them explicitly:

| index | feature | unit |
|-------|---------|------|
| 0-17 | the env's observation | - |
| 18, 19 | mask_i * sin(theta_i - target theta_i), i = 1, 2 | - |
| 20, 21 | mask_i * (1 - cos(theta_i - target theta_i)) | - |
| 22, 23 | mask_i * (dtheta_i - target dtheta_i) | rad/s |
| 24, 25 | the two angle errors wrapped to (-pi, pi] (mask * atan2 of 18/19 over 1 - 20/21) | rad |

The ``"invariant"`` set keeps only what the optimal action can depend on.  Neither env's dynamics depends on
theta1 (only theta2 enters B, C and n), and the targets fix theta1, if at all, through the error
theta1 - target theta1; so the absolute theta1 and target theta1 are dropped, and the errors are also given
per second of time left (the average rate the rest of the task needs):

| index | feature | unit |
|-------|---------|------|
| 0, 1 | cos theta2, sin theta2 | - |
| 2, 3 | dtheta1, dtheta2 | rad/s |
| 4, 5 | target dtheta1, dtheta2 (0 if free) | rad/s |
| 6-9 | the mask of fixed target components | - |
| 10, 11 | time left / T, time left | -, s |
| 12-19 | features 18-25 of ``"errors"`` | |
| 20-23 | the two angle errors and two velocity errors divided by (time left + 0.05 s) | 1/s, rad/s^2 |

The ``"terminal"`` set adds to ``"invariant"`` the scale of the correction that the last steps must make: to
cancel an angle error ``e`` and a velocity error ``dv`` in the time ``tau`` left, the acceleration needed is of
order ``e / tau^2`` and ``dv / tau`` -- a gain that grows without bound at the end, which the ``+ 0.05 s`` rates
above cap at ~1/0.05 s:

| index | feature | unit |
|-------|---------|------|
| 0-23 | the ``"invariant"`` features | |
| 24, 25 | the two angle errors divided by (time left + 0.01 s)^2 | 1/s^2 |
| 26, 27 | the two velocity errors divided by (time left + 0.01 s) | 1/s^2 |

## Mirror symmetry

Both envs are symmetric under the reflection ``(theta, dtheta, u) -> (-theta, -dtheta, -u)``: the mass matrix
depends on cos theta2 only and the Coriolis terms are odd, so ``f(-x, -u) = -f(x, u)`` and the env's midpoint
step maps a reflected state and torque to the reflected next state, with the same energy.  An optimal
trajectory reflected is therefore the optimal trajectory of the reflected task, and the task sampler's ranges
are symmetric: :func:`mirror_observations` doubles a demonstration set for free (``BCConfig.mirror``).

Every learned agent stores the name of its feature set; the same function runs in training (a VecEnv or
Gymnasium wrapper, :mod:`training.wrappers`) and in ``predict``, so there is nothing to keep in sync.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from training.common.observation import (
    COS,
    FIXED_ANGLE,
    FIXED_VELOCITY,
    MIRROR_SIGNS,
    OBS_SIZE,
    SIN,
    TARGET_COS,
    TARGET_SIN,
    TARGET_VELOCITY,
    TIME_LEFT,
    VELOCITY,
    as_batch,
    columns,
)

__all__ = [
    "FEATURE_SETS",
    "FeatureSet",
    "features",
    "feature_size",
    "angle_errors",
    "velocity_errors",
    "mirror_observations",
    "MIRROR_SIGNS",
]

FeatureSet = Literal["raw", "errors", "invariant", "terminal"]
FEATURE_SETS: tuple[str, ...] = ("raw", "errors", "invariant", "terminal")

_INVARIANT_STATE = columns("cos_theta2", "sin_theta2", "dtheta1", "dtheta2")
_INVARIANT_TARGET = columns(
    "target_dtheta1",
    "target_dtheta2",
    "fixed_theta1",
    "fixed_theta2",
    "fixed_dtheta1",
    "fixed_dtheta2",
    "time_left_fraction",
    "time_left",
)
_TIME_LEFT = slice(TIME_LEFT, TIME_LEFT + 1)


def mirror_observations(obs: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reflected observations ``(n, 18)`` and actions ``(n, k)`` (module docstring, "Mirror symmetry")."""
    o = np.asarray(obs, dtype=np.float32)
    if o.ndim != 2 or o.shape[1] != OBS_SIZE:
        raise ValueError(f"observations must have shape (n, {OBS_SIZE}), got {o.shape}")
    return o * MIRROR_SIGNS, -np.asarray(actions, dtype=np.float32)


def angle_errors(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sin e, cos e, e)`` of the two angle errors ``e_i = theta_i - target theta_i`` (masked: 0 if free), each ``(n, 2)``."""
    o = np.asarray(obs, dtype=np.float64)
    c, s = o[:, COS], o[:, SIN]
    ct, st = o[:, TARGET_COS], o[:, TARGET_SIN]
    m = o[:, FIXED_ANGLE]
    sin_e = (s * ct - c * st) * m
    cos_e = np.where(m > 0, c * ct + s * st, 1.0)
    return sin_e, cos_e, np.arctan2(sin_e, cos_e) * m


def velocity_errors(obs: np.ndarray) -> np.ndarray:
    """``mask_i * (dtheta_i - target dtheta_i)`` ``(n, 2)`` [rad/s], in the observations' dtype."""
    return (obs[:, VELOCITY] - obs[:, TARGET_VELOCITY]) * obs[:, FIXED_VELOCITY]


def features(obs: np.ndarray, kind: str = "errors") -> np.ndarray:
    """Features ``(n, F)`` float32 of observations ``(n, 18)`` (or ``(18,)`` -> ``(F,)``), feature set ``kind``."""
    if kind not in FEATURE_SETS:
        raise ValueError(f"feature set must be one of {FEATURE_SETS}, got {kind!r}")
    o2, single = as_batch(obs)
    if kind == "raw":
        out = o2
    else:
        sin_e, cos_e, e = angle_errors(o2)
        dv = velocity_errors(o2)
        err = np.concatenate([sin_e, 1.0 - cos_e, dv, e], axis=1)
        if kind == "errors":
            out = np.concatenate([o2, err], axis=1).astype(np.float32)
        else:
            rate = np.concatenate([e, dv], axis=1) / (o2[:, _TIME_LEFT] + 0.05)
            parts = [o2[:, _INVARIANT_STATE], o2[:, _INVARIANT_TARGET], err, rate]
            if kind == "terminal":
                tau = o2[:, _TIME_LEFT] + 0.01
                parts += [e / tau**2, dv / tau]
            out = np.concatenate(parts, axis=1).astype(np.float32)
    return out[0] if single else out


def feature_size(kind: str) -> int:
    """Number of features of the set ``kind``."""
    return int(features(np.zeros((1, OBS_SIZE), dtype=np.float32), kind).shape[1])
