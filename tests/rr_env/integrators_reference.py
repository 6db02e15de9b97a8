"""Readable NumPy formulas the compiled integrators of :mod:`rr_env.integrators` were written from: the tests'
reference (test-only code; moved here from ``rr_env/integrators.py``).

| function | reference of |
|----------|--------------|
| :func:`midpoint_reference` | :func:`rr_env.integrators.midpoint_step` (implicit midpoint rule) |
| :func:`rk4_reference` | :func:`rr_env.integrators.rk4_step` (classical RK4) |
| :func:`refinement_reference` | :func:`rr_env.integrators.refinement` (step-refinement count) |
"""

from __future__ import annotations

import math

import numpy as np

from rr_env.dynamics import Scalar, _cos_sin, accelerations_c, torques_c
from rr_env.integrators import MAX_REFINE, MIDPOINT_MAX_ITER, MIDPOINT_TOL, MidpointDidNotConverge, _check_substeps
from rr_env.params import ArmParams

__all__ = ["midpoint_reference", "rk4_reference", "refinement_reference"]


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
    """Componentwise implicit midpoint step (reference formula for the tests; see :func:`rr_env._kernels.midpoint_step`).

    Unknowns: midpoint velocities ``(a, b)``; ``th2m = th2 + dt/2 b``.  Equations (the dynamics multiplied
    by B, as in the constraints of eq. 43-44)::

        R = B(th2m) (w_new - w) / dt + n(th2m, (a, b)) - tau = 0,   w_new = 2 (a, b) - w

    On a batch the stopping rule acts on the largest step over the batch (the kernel stops each state on its own,
    which changes results only at round-off level).
    """
    h = 0.5 * dt
    t1, t2 = torques_c(passive, u)
    al, be, de = p.alpha, p.beta, p.delta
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
        theta = size / last
        if (
            size <= MIDPOINT_TOL * scale
            or (theta < 0.5 and last < math.inf and theta / (1.0 - theta) * size <= MIDPOINT_TOL * scale)
            or (size >= last and size <= 1e3 * MIDPOINT_TOL * scale)
        ):
            break
        last = size
    else:
        raise MidpointDidNotConverge(
            f"implicit midpoint iteration did not converge in {MIDPOINT_MAX_ITER} iterations (dt={dt})"
        )
    if not (math.isfinite(_absmax(a)) and math.isfinite(_absmax(b))):
        raise MidpointDidNotConverge(f"implicit midpoint iteration diverged (dt={dt})")
    return th1 + dt * a, th2 + dt * b, 2.0 * a - w1, 2.0 * b - w2


def midpoint_reference(params: ArmParams, passive: str, x, u, dt, substeps: int = 1) -> np.ndarray:
    """NumPy implicit midpoint rule (reference formula for the tests; :func:`midpoint_step` runs the kernel)."""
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


def rk4_reference(params: ArmParams, passive: str, x, u, dt: float, substeps: int = 1) -> np.ndarray:
    """NumPy classical RK4 (reference formula for the tests; :func:`rk4_step` runs the kernel)."""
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


def refinement_reference(params: ArmParams, passive: str, x, u, dt, max_step_angle: float | None):
    """NumPy step-refinement count (reference formula for the tests; :func:`refinement` runs the kernel)."""
    if max_step_angle is None:
        return 1 if np.ndim(x) == 1 else np.ones(np.shape(x)[:-1], dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    a1, a2 = accelerations_c(params, passive, x[..., 1], x[..., 2], x[..., 3], np.asarray(u, dtype=np.float64))
    est = np.maximum(
        np.abs(x[..., 2]) * dt + 0.5 * np.abs(a1) * dt * dt, np.abs(x[..., 3]) * dt + 0.5 * np.abs(a2) * dt * dt
    )
    est = np.where(np.isfinite(est), est, np.inf)
    m = np.minimum(MAX_REFINE, np.ceil(np.minimum(est / max_step_angle, MAX_REFINE))).astype(np.int64).clip(1)
    return int(m) if m.ndim == 0 else m
