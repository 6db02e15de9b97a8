"""Time stepping of the arm with the torque held constant over each control step.

``midpoint`` (default)
    The implicit midpoint rule ``x+ = x + dt f((x + x+)/2, u)`` (``substeps`` equal steps per control step;
    1, the default, is the expert's discretisation).  It is exactly the discretisation of the
    dynamics constraints that the paper's hat-function scheme (eq. 36-38) produces: piecewise-linear states,
    derivatives as difference quotients, everything else evaluated at the interval midpoint.  An optimal
    control sequence computed by :mod:`expert` at the same N therefore replays onto its target to solver
    tolerance.  Second order, symplectic; each step solves a 2x2 Newton system (the midpoint velocities)
    to round-off.
``rk4``
    Classical Runge-Kutta with ``substeps`` equal substeps per control step; fourth order.
``reference``
    :func:`scipy.integrate.solve_ivp` (DOP853, rtol = atol = 1e-12) over each control step; for tests.

All steppers are vectorised: states of shape ``(..., 4)``, torques of shape ``(...)``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from rr_env.dynamics import Scalar, _cos_sin, accelerations_c, actuated_index, state_derivative, torques_c
from rr_env.params import ArmParams

__all__ = ["Method", "METHODS", "MidpointDidNotConverge", "step", "rollout", "midpoint_step", "rk4_step", "reference_step"]

Method = Literal["midpoint", "rk4", "reference"]
METHODS: tuple[str, ...] = ("midpoint", "rk4", "reference")

MIDPOINT_TOL = 1e-13
"""Relative tolerance of the midpoint Newton iteration (on the midpoint velocities)."""
MIDPOINT_MAX_ITER = 50


class MidpointDidNotConverge(RuntimeError):
    """The implicit midpoint equations had no nearby solution (the step is far too large for the motion)."""


def _split(x: np.ndarray):
    if x.ndim == 1:
        return tuple(float(v) for v in x)
    return x[..., 0], x[..., 1], x[..., 2], x[..., 3]


def _join(comps, like: np.ndarray) -> np.ndarray:
    if like.ndim == 1:
        return np.array(comps, dtype=np.float64)
    return np.stack(np.broadcast_arrays(*comps), -1)


def _absmax(v: Scalar) -> float:
    return abs(v) if isinstance(v, float) else float(np.max(np.abs(v)))


def _midpoint_c(p: ArmParams, passive: str, th1, th2, w1, w2, u, dt: float):
    """Componentwise implicit midpoint step.

    Unknowns: midpoint velocities ``(a, b)``; ``th2m = th2 + dt/2 b``.  Equations (the dynamics multiplied
    by B, as in the constraints of eq. 43-44)::

        R = B(th2m) (w_new - w) / dt + n(th2m, (a, b)) - tau = 0,   w_new = 2 (a, b) - w
    """
    h = 0.5 * dt
    t1, t2 = torques_c(passive, u)
    al, be, de = p.alpha, p.beta, p.delta
    # Predictor: explicit half step for the midpoint velocities (close to the physical root of the
    # implicit equations, which have spurious roots far away when dt * speed is large).
    acc1, acc2 = accelerations_c(p, passive, th2 + h * w2, w1, w2, u)
    a, b = w1 + h * acc1, w2 + h * acc2
    scale = 1.0 + max(_absmax(w1), _absmax(w2))
    last = math.inf
    for _ in range(MIDPOINT_MAX_ITER):
        c, s = _cos_sin(th2 + h * b)
        b11 = al + 2.0 * be * c
        b12 = de + be * c
        da, db = a - w1, b - w2  # = dt/2 * accelerations
        bs, bc = be * s, be * c
        r1 = b11 * da + b12 * db - h * (t1 + bs * (2.0 * a * b + b * b))
        r2 = b12 * da + de * db - h * (t2 - bs * a * a)
        j11 = b11 - 2.0 * h * bs * b
        j12 = b12 - h * bs * (2.0 * da + db) - h * (h * bc * (2.0 * a * b + b * b) + 2.0 * bs * (a + b))
        j21 = b12 + 2.0 * h * bs * a
        j22 = de - h * bs * da + h * h * bc * a * a
        det = j11 * j22 - j12 * j21
        sa = (j22 * r1 - j12 * r2) / det
        sb = (j11 * r2 - j21 * r1) / det
        a = a - sa
        b = b - sb
        size = max(_absmax(sa), _absmax(sb))
        # Converged: the step, or the error left after it as the contraction rate theta = size / last
        # predicts it (theta / (1 - theta) * size, the stopping rule of Hairer & Wanner's implicit
        # Runge-Kutta codes), is below tolerance; or stalled at the round-off floor.
        theta = size / last
        if (size <= MIDPOINT_TOL * scale or (theta < 0.5 and last < math.inf and theta / (1.0 - theta) * size <= MIDPOINT_TOL * scale)
                or (size >= last and size <= 1e3 * MIDPOINT_TOL * scale)):
            break
        last = size
    else:
        raise MidpointDidNotConverge(
            f"implicit midpoint iteration did not converge in {MIDPOINT_MAX_ITER} iterations (dt={dt})"
        )
    if not (math.isfinite(_absmax(a)) and math.isfinite(_absmax(b))):
        raise MidpointDidNotConverge(f"implicit midpoint iteration diverged (dt={dt})")
    return th1 + dt * a, th2 + dt * b, 2.0 * a - w1, 2.0 * b - w2


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    return int(substeps)


def midpoint_step(params: ArmParams, passive: str, x: np.ndarray, u, dt, substeps: int = 1) -> np.ndarray:
    """``substeps`` implicit-midpoint steps covering ``dt`` [s] with constant actuated torque ``u`` [N m].

    ``dt`` may be an array over the batch (per-state step lengths).
    """
    n = _check_substeps(substeps)
    x = np.asarray(x, dtype=np.float64)
    uu = float(u) if x.ndim == 1 else np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-1])
    h = dt / n
    y = _split(x)
    for _ in range(n):
        y = _midpoint_c(params, passive, *y, uu, h)
    return _join(y, x)


def _deriv_c(p: ArmParams, passive: str, th1, th2, w1, w2, u):
    a1, a2 = accelerations_c(p, passive, th2, w1, w2, u)
    return w1, w2, a1, a2


def rk4_step(params: ArmParams, passive: str, x: np.ndarray, u, dt: float, substeps: int = 1) -> np.ndarray:
    """``substeps`` classical RK4 steps covering ``dt`` [s] with constant torque ``u``."""
    _check_substeps(substeps)
    x = np.asarray(x, dtype=np.float64)
    uu = float(u) if x.ndim == 1 else np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-1])
    y = _split(x)
    h = dt / substeps
    for _ in range(int(substeps)):
        k1 = _deriv_c(params, passive, *y, uu)
        k2 = _deriv_c(params, passive, *(yi + 0.5 * h * ki for yi, ki in zip(y, k1)), uu)
        k3 = _deriv_c(params, passive, *(yi + 0.5 * h * ki for yi, ki in zip(y, k2)), uu)
        k4 = _deriv_c(params, passive, *(yi + h * ki for yi, ki in zip(y, k3)), uu)
        y = tuple(yi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for yi, a, b, c, d in zip(y, k1, k2, k3, k4))
    return _join(y, x)


def reference_step(params: ArmParams, passive: str, x: np.ndarray, u, dt: float, rtol: float = 1e-12) -> np.ndarray:
    """Adaptive reference (scipy DOP853) over one step; loops over a batch.  For tests, not speed."""
    from scipy.integrate import solve_ivp

    x = np.asarray(x, dtype=np.float64)
    flat = x.reshape(-1, 4)
    uf = np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-1]).reshape(-1)
    out = np.empty_like(flat)
    for i in range(flat.shape[0]):
        sol = solve_ivp(
            lambda _t, y, ui=uf[i]: state_derivative(params, passive, y, ui),
            (0.0, dt), flat[i], method="DOP853", rtol=rtol, atol=rtol,
        )
        if not sol.success:
            raise RuntimeError(f"reference integration failed: {sol.message}")
        out[i] = sol.y[:, -1]
    return out.reshape(x.shape)


def step(params: ArmParams, passive: str, x: np.ndarray, u, dt: float, method: str = "midpoint", substeps: int = 1) -> np.ndarray:
    """Advance the state(s) ``x`` by one control step ``dt`` with the named method."""
    actuated_index(passive)  # validates
    if method == "midpoint":
        return midpoint_step(params, passive, x, u, dt, substeps)
    if method == "rk4":
        return rk4_step(params, passive, x, u, dt, substeps)
    if method == "reference":
        return reference_step(params, passive, x, u, dt)
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def rollout(params: ArmParams, passive: str, x0, u_seq, dt: float, method: str = "midpoint", substeps: int = 1) -> np.ndarray:
    """States ``(N + 1, ..., 4)`` from ``x0`` under the piecewise-constant torques ``u_seq`` of shape ``(N, ...)``."""
    x = np.asarray(x0, dtype=np.float64)
    u_seq = np.asarray(u_seq, dtype=np.float64)
    out = [x]
    for u in u_seq:
        x = step(params, passive, x, u, dt, method, substeps)
        out.append(x)
    return np.stack(out)
