"""The integrand G of the unconstrained variational problem (eq. 49-50 and 75), with its gradient and Hessian.

## Extended vector

The paper's extended vector (eq. 46-48, 68-69) has nine components; the integrand depends on it and on its
time derivative.  Here both are packed into one 18-vector ``z = (X, X')`` (index in brackets):

| index | symbol | meaning | unit |
|-------|--------|---------|------|
| 0-3   | X1..X4 = x1..x4 | theta1, theta2, dtheta1, dtheta2 | rad, rad, rad/s, rad/s |
| 4-8   | X5..X9 | integrals of the control and of the multipliers (``X_i(t_I) = 0``); G does not depend on them | - |
| 9-12  | X1'..X4' = v1..v4 | time derivatives of the states | rad/s, rad/s, rad/s^2, rad/s^2 |
| 13    | X5' = u | torque of the actuated joint | N m |
| 14-17 | X6'..X9' = lam1..lam4 | multipliers of c1..c4 below | - |

## Integrand

    G = u^2 + lam1 c1 + lam2 c2 + lam3 c3 + lam4 c4

    c1 = B11(x2) v3 + B12(x2) v4 - beta sin x2 (2 x3 x4 + x4^2) - S1 u    (eq. 43; eq. 74 for S1 = 0)
    c2 = B12(x2) v3 + delta  v4 + beta sin x2 x3^2              - S2 u    (eq. 44; eq. 67 for S2 = 1)
    c3 = v1 - x3,    c4 = v2 - x4                                         (eq. 42 / 64)

with ``B11 = alpha + 2 beta cos x2`` and ``B12 = delta + beta cos x2`` (eq. 3).  The two variants:

| passive    | (S1, S2) | G of the paper |
|------------|----------|----------------|
| ``"elbow"``    | (1, 0) | eq. (50): shoulder actuated, ``c2`` is the passive elbow's equation |
| ``"shoulder"`` | (0, 1) | eq. (75): elbow actuated; the holonomic constraint (70) after the Section 5.1 treatment applied twice is ``c1 = 0`` (eq. 74) |

The derivatives below were derived by hand; ``tests/expert/test_formulation.py`` checks them against finite
differences.  All functions are vectorised over a leading axis of ``M`` evaluation points (the interval
midpoints of the discretisation).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from rr_env.dynamics import actuated_index
from rr_env.params import ArmParams

__all__ = [
    "Coefficients",
    "coefficients",
    "NX",
    "constraints",
    "integrand",
    "gradient",
    "hessian",
    "hessian_entries",
    "HESSIAN_PATTERN",
    "IX_U",
    "IX_LAM",
]

NX = 9
"""Number of components of the extended vector X."""
IX_U = 13
"""Index of u = X5' in z = (X, X')."""
IX_LAM = 14
"""Index of lam1 = X6' in z = (X, X'); lam1..lam4 occupy 14..17."""


class Coefficients(NamedTuple):
    """Constants of G: the inertia constants of eq. (4) and the actuation pattern ``S = (S1, S2)``."""

    alpha: float
    beta: float
    delta: float
    S1: float
    S2: float


@functools.lru_cache(maxsize=256)
def coefficients(params: ArmParams, passive: str) -> Coefficients:
    """Constants of G for the arm ``params`` with the named ``passive`` joint ("elbow" or "shoulder")."""
    act = actuated_index(passive)
    return Coefficients(params.alpha, params.beta, params.delta, 1.0 if act == 0 else 0.0, 1.0 if act == 1 else 0.0)


def _split(z: np.ndarray):
    z = np.asarray(z, dtype=np.float64)
    if z.shape[-1] != 2 * NX:
        raise ValueError(f"z = (X, X') must have {2 * NX} components on its last axis, got shape {z.shape}")
    return z


def constraints(cf: Coefficients, z: np.ndarray) -> np.ndarray:
    """The four constraint functions (c1, c2, c3, c4) at the points ``z`` (shape ``(M, 18)``) -> ``(M, 4)``."""
    z = _split(z)
    x2, x3, x4 = z[..., 1], z[..., 2], z[..., 3]
    v1, v2, v3, v4, u = z[..., 9], z[..., 10], z[..., 11], z[..., 12], z[..., 13]
    co, s = np.cos(x2), np.sin(x2)
    b, d = cf.beta, cf.delta
    b11 = cf.alpha + 2.0 * b * co
    b12 = d + b * co
    c1 = b11 * v3 + b12 * v4 - b * s * (2.0 * x3 * x4 + x4 * x4) - cf.S1 * u
    c2 = b12 * v3 + d * v4 + b * s * x3 * x3 - cf.S2 * u
    return np.stack([c1, c2, v1 - x3, v2 - x4], -1)


def integrand(cf: Coefficients, z: np.ndarray) -> np.ndarray:
    """G(X, X') of eq. (50) / (75) at the points ``z`` -> ``(M,)``."""
    z = _split(z)
    c = constraints(cf, z)
    return z[..., IX_U] ** 2 + np.einsum("...j,...j->...", z[..., IX_LAM : IX_LAM + 4], c)


def _partials(cf: Coefficients, z: np.ndarray):
    """First partials of c1 and c2 with respect to their state and rate arguments."""
    x2, x3, x4 = z[..., 1], z[..., 2], z[..., 3]
    v3, v4 = z[..., 11], z[..., 12]
    co, s = np.cos(x2), np.sin(x2)
    b, d = cf.beta, cf.delta
    bs, bc = b * s, b * co
    q = 2.0 * x3 * x4 + x4 * x4
    return {
        "co": co,
        "s": s,
        "bs": bs,
        "bc": bc,
        "q": q,
        "b11": cf.alpha + 2.0 * bc,
        "b12": d + bc,
        # dc1/d(x2, x3, x4), dc2/d(x2, x3)
        "c1_x2": -2.0 * bs * v3 - bs * v4 - bc * q,
        "c1_x3": -2.0 * bs * x4,
        "c1_x4": -2.0 * bs * (x3 + x4),
        "c2_x2": -bs * v3 + bc * x3 * x3,
        "c2_x3": 2.0 * bs * x3,
    }


def gradient(cf: Coefficients, z: np.ndarray) -> np.ndarray:
    """dG/dz at the points ``z`` (shape ``(M, 18)``) -> ``(M, 18)``: first the 9 G_X, then the 9 G_X'."""
    z = _split(z)
    p = _partials(cf, z)
    l1, l2, l3, l4 = (z[..., IX_LAM + j] for j in range(4))
    g = np.zeros(z.shape, dtype=np.float64)
    g[..., 1] = l1 * p["c1_x2"] + l2 * p["c2_x2"]
    g[..., 2] = l1 * p["c1_x3"] + l2 * p["c2_x3"] - l3
    g[..., 3] = l1 * p["c1_x4"] - l4
    g[..., 9] = l3
    g[..., 10] = l4
    g[..., 11] = l1 * p["b11"] + l2 * p["b12"]
    g[..., 12] = l1 * p["b12"] + l2 * cf.delta
    g[..., IX_U] = 2.0 * z[..., IX_U] - cf.S1 * l1 - cf.S2 * l2
    g[..., IX_LAM : IX_LAM + 4] = constraints(cf, z)
    return g


HESSIAN_PATTERN: tuple[tuple[int, int], ...] = (
    (1, 1),
    (1, 2),
    (1, 3),
    (1, 11),
    (1, 12),
    (2, 2),
    (2, 3),
    (3, 3),
    (IX_U, IX_U),
    (IX_LAM, 1),
    (IX_LAM, 2),
    (IX_LAM, 3),
    (IX_LAM, 11),
    (IX_LAM, 12),
    (IX_LAM, IX_U),
    (IX_LAM + 1, 1),
    (IX_LAM + 1, 2),
    (IX_LAM + 1, 11),
    (IX_LAM + 1, 12),
    (IX_LAM + 1, IX_U),
    (IX_LAM + 2, 9),
    (IX_LAM + 2, 2),
    (IX_LAM + 3, 10),
    (IX_LAM + 3, 3),
)
"""The (row, column) pairs of the structurally non-zero entries of d^2 G/dz^2 (one of each symmetric pair)."""


def hessian_entries(cf: Coefficients, z: np.ndarray) -> np.ndarray:
    """The entries of d^2 G/dz^2 listed in :data:`HESSIAN_PATTERN`, shape ``(M, len(HESSIAN_PATTERN))``."""
    z = _split(z)
    p = _partials(cf, z)
    x3, x4 = z[..., 2], z[..., 3]
    v3, v4 = z[..., 11], z[..., 12]
    l1, l2 = z[..., IX_LAM], z[..., IX_LAM + 1]
    bs, bc, q = p["bs"], p["bc"], p["q"]
    one = np.ones_like(l1)
    cols = [
        # sum_j lam_j d^2 c_j (only c1, c2 are nonlinear)
        l1 * (-2.0 * bc * v3 - bc * v4 + bs * q) + l2 * (-bc * v3 - bs * x3 * x3),  # (x2, x2)
        l1 * (-2.0 * bc * x4) + l2 * (2.0 * bc * x3),  # (x2, x3)
        l1 * (-2.0 * bc * (x3 + x4)),  # (x2, x4)
        l1 * (-2.0 * bs) + l2 * (-bs),  # (x2, v3)
        l1 * (-bs),  # (x2, v4)
        l2 * (2.0 * bs),  # (x3, x3)
        l1 * (-2.0 * bs),  # (x3, x4)
        l1 * (-2.0 * bs),  # (x4, x4)
        2.0 * one,  # (u, u): d^2 u^2
        # cross terms lam_j x dc_j
        p["c1_x2"],
        p["c1_x3"],
        p["c1_x4"],
        p["b11"],
        p["b12"],
        -cf.S1 * one,
        p["c2_x2"],
        p["c2_x3"],
        p["b12"],
        cf.delta * one,
        -cf.S2 * one,
        one,
        -one,
        one,
        -one,
    ]
    return np.stack(cols, -1)


def hessian(cf: Coefficients, z: np.ndarray) -> np.ndarray:
    """d^2 G/dz^2 at the points ``z`` (shape ``(M, 18)``) -> ``(M, 18, 18)``, symmetric."""
    z = _split(z)
    E = hessian_entries(cf, z)
    H = np.zeros(z.shape + (2 * NX,), dtype=np.float64)
    for e, (i, j) in enumerate(HESSIAN_PATTERN):
        H[..., i, j] = E[..., e]
        H[..., j, i] = E[..., e]
    return H
