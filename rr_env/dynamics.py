"""The one implementation of the arm's physics (eq. 2-3 and 56-62 of the paper).

State ``x = (theta1, theta2, dtheta1, dtheta2)`` [rad, rad, rad/s, rad/s]; ``theta1`` is the angle of link 1
from the x axis, ``theta2`` the angle of link 2 relative to link 1.  The model is::

    B(theta2) ddtheta + n(theta2, dtheta) = tau,          n = C(theta, dtheta) dtheta

    B = [[alpha + 2 beta cos th2, delta + beta cos th2],
         [delta + beta cos th2,   delta             ]]
    n = [-beta sin th2 (2 dth1 dth2 + dth2^2),  beta sin th2 dth1^2]

and ``tau = (u, 0)`` for the passive elbow (shoulder actuated, Section 7.1), ``tau = (0, u)`` for the
passive shoulder (elbow actuated, Section 7.2).

Every function is vectorised: array arguments broadcast over any leading batch shape, the state's last
axis has length 4.  The ``*_c`` functions are the componentwise formulas; they accept Python floats (and then
use :mod:`math`) or NumPy arrays.  The time stepping of the envs, the vector env and
:mod:`rr_env.integrators` runs the same formulas compiled, in :mod:`rr_env._kernels` (tested against these).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from rr_env.params import ArmParams

__all__ = [
    "Passive",
    "PASSIVE_JOINTS",
    "actuated_index",
    "check_passive",
    "mass_matrix",
    "coriolis_matrix",
    "bias_forces",
    "joint_torques",
    "accelerations",
    "state_derivative",
    "kinetic_energy",
    "shoulder_momentum",
    "holonomic_offset",
    "holonomic_theta1",
]

Passive = Literal["elbow", "shoulder"]
PASSIVE_JOINTS: tuple[str, ...] = ("elbow", "shoulder")
Scalar = float | np.ndarray


def check_passive(passive: str) -> str:
    """Validate the name of the passive joint; return it."""
    if passive not in PASSIVE_JOINTS:
        raise ValueError(f"passive must be 'elbow' or 'shoulder', got {passive!r}")
    return passive


def actuated_index(passive: str) -> int:
    """Index (0 = shoulder, 1 = elbow) of the actuated joint: 0 for a passive elbow, 1 for a passive shoulder."""
    return 0 if check_passive(passive) == "elbow" else 1


def _cos_sin(x: Scalar) -> tuple[Scalar, Scalar]:
    if isinstance(x, float):
        return math.cos(x), math.sin(x)
    return np.cos(x), np.sin(x)


# ---------------------------------------------------------------------------------------------------------
# Componentwise kernels
# ---------------------------------------------------------------------------------------------------------
def mass_matrix_c(p: ArmParams, th2: Scalar) -> tuple[Scalar, Scalar, Scalar]:
    """Entries (B11, B12 = B21, B22) of the mass matrix, eq. (3)."""
    c, _ = _cos_sin(th2)
    return p.alpha + 2.0 * p.beta * c, p.delta + p.beta * c, p.delta + 0.0 * c


def bias_c(p: ArmParams, th2: Scalar, w1: Scalar, w2: Scalar) -> tuple[Scalar, Scalar]:
    """Coriolis/centrifugal forces n = C(theta, dtheta) dtheta, eq. (3)."""
    _, s = _cos_sin(th2)
    bs = p.beta * s
    return -bs * (2.0 * w1 * w2 + w2 * w2), bs * w1 * w1


def torques_c(passive: str, u: Scalar) -> tuple[Scalar, Scalar]:
    """Joint torques (tau1, tau2) for the actuated-joint torque ``u``."""
    zero = 0.0 * u
    return (u, zero) if actuated_index(passive) == 0 else (zero, u)


def accelerations_c(
    p: ArmParams, passive: str, th2: Scalar, w1: Scalar, w2: Scalar, u: Scalar
) -> tuple[Scalar, Scalar]:
    """Forward dynamics: joint accelerations B^-1 (tau - n)."""
    b11, b12, b22 = mass_matrix_c(p, th2)
    n1, n2 = bias_c(p, th2, w1, w2)
    t1, t2 = torques_c(passive, u)
    r1, r2 = t1 - n1, t2 - n2
    det = b11 * b22 - b12 * b12
    return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det


def kinetic_energy_c(p: ArmParams, th2: Scalar, w1: Scalar, w2: Scalar) -> Scalar:
    """Kinetic energy 1/2 dtheta^T B dtheta [J]."""
    b11, b12, b22 = mass_matrix_c(p, th2)
    return 0.5 * (b11 * w1 * w1 + 2.0 * b12 * w1 * w2 + b22 * w2 * w2)


def momentum_c(p: ArmParams, th2: Scalar, w1: Scalar, w2: Scalar) -> Scalar:
    """Generalised momentum conjugate to theta1, (alpha + 2 beta cos th2) dth1 + (delta + beta cos th2) dth2."""
    b11, b12, _ = mass_matrix_c(p, th2)
    return b11 * w1 + b12 * w2


# ---------------------------------------------------------------------------------------------------------
# Array API
# ---------------------------------------------------------------------------------------------------------
def _state(x: np.ndarray | list | tuple) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (4,):
        raise ValueError(f"a state has 4 components (theta1, theta2, dtheta1, dtheta2); got shape {x.shape}")
    return x


def mass_matrix(params: ArmParams, theta2: np.ndarray | float) -> np.ndarray:
    """Mass matrix B(theta2), shape ``(..., 2, 2)`` [kg m^2]."""
    b11, b12, b22 = mass_matrix_c(params, np.asarray(theta2, dtype=np.float64))
    return np.stack([np.stack([b11, b12], -1), np.stack([b12, b22], -1)], -2)


def coriolis_matrix(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Coriolis/centrifugal matrix C(theta, dtheta) of eq. (3), shape ``(..., 2, 2)``."""
    x = _state(x)
    bs = params.beta * np.sin(x[..., 1])
    w1, w2 = x[..., 2], x[..., 3]
    row1 = np.stack([-bs * w2, -bs * (w1 + w2)], -1)
    row2 = np.stack([bs * w1, 0.0 * bs], -1)
    return np.stack([row1, row2], -2)


def bias_forces(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """n = C(theta, dtheta) dtheta, shape ``(..., 2)`` [N m]."""
    x = _state(x)
    return np.stack(bias_c(params, x[..., 1], x[..., 2], x[..., 3]), -1)


def joint_torques(passive: str, u: np.ndarray | float) -> np.ndarray:
    """Joint torque vector tau, shape ``(..., 2)``, from the actuated joint's torque ``u`` [N m]."""
    return np.stack(torques_c(passive, np.asarray(u, dtype=np.float64)), -1)


def accelerations(params: ArmParams, passive: str, x: np.ndarray, u: np.ndarray | float) -> np.ndarray:
    """Joint accelerations ddtheta = B^-1 (tau - n), shape ``(..., 2)`` [rad/s^2]."""
    x = _state(x)
    return np.stack(
        accelerations_c(params, passive, x[..., 1], x[..., 2], x[..., 3], np.asarray(u, dtype=np.float64)), -1
    )


def state_derivative(params: ArmParams, passive: str, x: np.ndarray, u: np.ndarray | float) -> np.ndarray:
    """dx/dt = (dtheta1, dtheta2, ddtheta1, ddtheta2), shape ``(..., 4)``."""
    x = _state(x)
    a = accelerations(params, passive, x, u)
    return np.concatenate([x[..., 2:4], a], -1)


def kinetic_energy(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Kinetic energy 1/2 dtheta^T B(theta2) dtheta [J], shape ``(...)``."""
    x = _state(x)
    return np.asarray(kinetic_energy_c(params, x[..., 1], x[..., 2], x[..., 3]))


def shoulder_momentum(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Momentum conjugate to theta1, conserved when the shoulder is passive.

    ``(alpha + 2 beta cos th2) dth1 + (delta + beta cos th2) dth2``; eq. (58) reads ``momentum + c1 = 0``.
    """
    x = _state(x)
    return np.asarray(momentum_c(params, x[..., 1], x[..., 2], x[..., 3]))


def holonomic_offset(params: ArmParams, theta2: np.ndarray | float) -> np.ndarray:
    """Phi(theta2) = int_0^theta2 -(delta + beta cos s) / (alpha + 2 beta cos s) ds, continuous on the real line.

    With a passive shoulder and zero momentum (c1 = 0 in eq. 58), ``theta1 - Phi(theta2)`` is constant
    (the holonomic constraint of eq. 62, whose constant is c2).  Closed form, using
    ``int_0^t ds / (a + b cos s) = 2 / sqrt(a^2 - b^2) (t/2 + atan((k - 1) sin t / ((1 + k) + (1 - k) cos t)))``
    with ``k = sqrt((a - b) / (a + b))``, which is continuous in ``t`` (``a = alpha > b = 2 beta`` always).
    """
    t = np.asarray(theta2, dtype=np.float64)
    a, b = params.alpha, 2.0 * params.beta
    k = math.sqrt((a - b) / (a + b))
    integral = (
        2.0
        / math.sqrt(a * a - b * b)
        * (0.5 * t + np.arctan((k - 1.0) * np.sin(t) / ((1.0 + k) + (1.0 - k) * np.cos(t))))
    )
    return -0.5 * t + (0.5 * a - params.delta) * integral


def holonomic_theta1(params: ArmParams, x0: np.ndarray, theta2: np.ndarray | float) -> np.ndarray:
    """theta1 reached when theta2 reaches ``theta2`` from the state ``x0`` whose momentum is zero (eq. 62)."""
    x0 = _state(x0)
    return x0[..., 0] + holonomic_offset(params, theta2) - holonomic_offset(params, x0[..., 1])
