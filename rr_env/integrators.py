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

**Step refinement** (``max_step_angle``, midpoint only; the environments use 1 rad): a step whose predicted
rotation ``|dtheta| dt + |ddtheta| dt^2 / 2`` of some joint exceeds ``max_step_angle`` is taken as
``ceil(prediction / max_step_angle)`` (at most :data:`MAX_REFINE`) times as many midpoint substeps, each state of
a batch with its own count (:func:`refinement`).  One midpoint step resolves the motion only while the joints
turn by a fraction of a radian per step; beyond that its Newton iteration can land on a spurious root.

Midpoint and RK4 run in the compiled kernels of :mod:`rr_env._kernels`, the same ones the environments use
(one implementation).  All steppers are vectorised: states of shape ``(..., 4)``, torques and step lengths
broadcastable to ``(...)``.  :func:`advance` reports failures per state (:class:`StepResult`, statuses in
:data:`STATUS_MESSAGES`) and never raises for them; :func:`step`, :func:`rollout` and the ``*_step`` functions
raise :class:`IntegrationFailed` (:class:`MidpointDidNotConverge` for the midpoint rule).  Invalid input (NaN/inf
states, torques or steps, wrong shapes, non-real dtypes, unknown methods) raises ``ValueError`` before anything
is computed.

The readable NumPy formulas the kernels were written from (the tests' reference) live in
``tests/rr_env/integrators_reference.py``.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Literal, NamedTuple

import numpy as np

from rr_env import _kernels as K
from rr_env.dynamics import accelerations_c, actuated_index, state_derivative
from rr_env.params import ArmParams

__all__ = [
    "Method",
    "METHODS",
    "MAX_REFINE",
    "MAX_SUBSTEPS",
    "STATUS_MESSAGES",
    "OK",
    "NOT_CONVERGED",
    "NON_FINITE",
    "REFERENCE_FAILED",
    "IntegrationFailed",
    "MidpointDidNotConverge",
    "StepResult",
    "advance",
    "step",
    "rollout",
    "refinement",
    "midpoint_step",
    "rk4_step",
    "reference_step",
    "check_max_step_angle",
    "midpoint_jacobians",
]

Method = Literal["midpoint", "rk4", "reference"]
METHODS: tuple[str, ...] = ("midpoint", "rk4", "reference")

MIDPOINT_TOL = K.MIDPOINT_TOL
"""Relative tolerance of the midpoint Newton iteration (on the midpoint velocities)."""
MIDPOINT_MAX_ITER = K.MIDPOINT_MAX_ITER
MAX_REFINE = K.MAX_REFINE
"""Largest number of midpoint substeps the step refinement uses for one control step."""
MAX_SUBSTEPS = 10_000
"""Largest accepted ``substeps``."""

OK, NOT_CONVERGED, NON_FINITE = K.OK, K.NOT_CONVERGED, K.NON_FINITE
REFERENCE_FAILED = 3
"""Status: scipy's ``solve_ivp`` reported failure (``"reference"`` method)."""
STATUS_MESSAGES: dict[int, str] = {
    OK: "the step succeeded",
    NOT_CONVERGED: f"the implicit midpoint Newton iteration did not converge in {K.MIDPOINT_MAX_ITER} iterations",
    NON_FINITE: "the integration diverged (non-finite state)",
    REFERENCE_FAILED: "scipy's solve_ivp (DOP853) failed",
}
"""Meaning of the per-state statuses of :class:`StepResult`."""

_METHOD_CODES = {"midpoint": K.MIDPOINT, "rk4": K.RK4}


class IntegrationFailed(RuntimeError):
    """A control step could not be integrated (no nearby root of the implicit equations, divergence, or a failed
    reference solve).  ``status`` holds the per-state statuses (see :data:`STATUS_MESSAGES`) when known."""

    def __init__(self, message: str, status: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.status = status


class MidpointDidNotConverge(IntegrationFailed):
    """The implicit midpoint equations had no nearby solution (the step is far too large for the motion)."""


class StepResult(NamedTuple):
    """Result of :func:`advance`: the new states (the input state where a step failed) and the int8 statuses,
    shape ``x.shape[:-1]`` (0 = success, see :data:`STATUS_MESSAGES`)."""

    x: np.ndarray
    status: np.ndarray

    @property
    def success(self) -> bool:
        """Every state was advanced."""
        return not bool(np.any(self.status))


# ---------------------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------------------
def _check_method(method: str) -> str:
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    return method


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, Integral) or not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps must be a positive integer <= {MAX_SUBSTEPS}, got {substeps!r}")
    return int(substeps)


def check_max_step_angle(value: float | None) -> float | None:
    """Validate ``max_step_angle``: None (no refinement) or a positive finite number [rad]."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)) or not math.isfinite(value):
        raise ValueError(f"max_step_angle must be None or a finite real number, got {value!r}")
    if value <= 0.0:
        raise ValueError(f"max_step_angle must be positive, got {value!r}")
    return float(value)


def _real_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except Exception as exc:  # noqa: BLE001  (ragged lists and the like)
        raise ValueError(f"{name} must be an array of real numbers, got {value!r} ({exc})") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must hold real numbers (float or int dtype), got dtype {arr.dtype}: {value!r}")
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _prepare(params: ArmParams, passive: str, x, u, dt):
    """Validated C-contiguous float64 ``x (n, 4)``, ``u (n,)``, ``dt (n,)`` and the batch shape."""
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an rr_env.ArmParams, got {type(params).__name__}")
    actuated_index(passive)  # validates
    x = _real_array(x, "x")
    if x.shape[-1:] != (4,):
        raise ValueError(f"a state has 4 components (theta1, theta2, dtheta1, dtheta2); got shape {x.shape}")
    shape = x.shape[:-1]
    try:
        u = np.broadcast_to(_real_array(u, "u"), shape)
        dt = np.broadcast_to(_real_array(dt, "dt"), shape)
    except ValueError as exc:
        if "broadcast" not in str(exc):
            raise
        raise ValueError(f"u and dt must broadcast to the batch shape {shape}: {exc}") from None
    if np.any(dt <= 0.0):
        raise ValueError(f"dt must be positive, got {dt!r}")
    n = int(np.prod(shape, dtype=np.int64))
    return (
        np.ascontiguousarray(x.reshape(n, 4)),
        np.ascontiguousarray(u.reshape(n)),
        np.ascontiguousarray(dt.reshape(n)),
        shape,
    )


def _constants(params: ArmParams, passive: str) -> tuple[float, float, float, int]:
    return params.alpha, params.beta, params.delta, actuated_index(passive)


# ---------------------------------------------------------------------------------------------------------
# Public steppers
# ---------------------------------------------------------------------------------------------------------
def advance(
    params: ArmParams,
    passive: str,
    x,
    u,
    dt,
    method: str = "midpoint",
    substeps: int = 1,
    max_step_angle: float | None = None,
) -> StepResult:
    """One control step ``dt`` [s] of the state(s) ``x`` with constant actuated torque ``u`` [N m]; never raises for
    an integration failure (the failed states are returned unchanged, with their status).

    ``substeps`` applies to midpoint and RK4; ``max_step_angle`` [rad] (midpoint only) enables the step refinement
    (module docstring).  ``dt`` may vary over the batch.
    """
    _check_method(method)
    m = _check_substeps(substeps)
    msa = check_max_step_angle(max_step_angle)
    if (
        method != "reference"
        and type(x) is np.ndarray
        and x.shape == (4,)
        and x.dtype == np.float64
        and isinstance(params, ArmParams)
        and isinstance(u, (float, int, np.floating, np.integer))
        and isinstance(dt, (float, int, np.floating, np.integer))
        and not isinstance(u, bool)
        and not isinstance(dt, bool)
    ):  # one state: the scalar kernel, without array set-up
        th1, th2, w1, w2 = x.tolist()
        uf, dtf = float(u), float(dt)
        if all(map(math.isfinite, (th1, th2, w1, w2, uf, dtf))) and dtf > 0.0:
            *y, st = K.advance_state(
                *_constants(params, passive), _METHOD_CODES[method], m, msa or 0.0, th1, th2, w1, w2, uf, dtf
            )
            return StepResult(np.array(y), np.array(st, dtype=np.int8))
    xs, us, dts, shape = _prepare(params, passive, x, u, dt)  # validates (raises ValueError)
    out = np.empty_like(xs)
    status = np.zeros(len(xs), dtype=np.int8)
    if method == "reference":
        for i in range(len(xs)):
            try:
                out[i] = reference_step(params, passive, xs[i], float(us[i]), float(dts[i]))
            except IntegrationFailed as exc:
                out[i], status[i] = xs[i], int(exc.status)
    else:
        kernel = K.advance_parallel if K.use_parallel(len(xs)) else K.advance_serial
        kernel(
            *_constants(params, passive),
            _METHOD_CODES[method],
            m,
            msa or 0.0,
            xs,
            us,
            dts,
            np.ones(len(xs), dtype=bool),
            out,
            status,
        )
    return StepResult(out.reshape(*shape, 4), status.reshape(shape))


def _raise_for(status: np.ndarray, method: str, what: str = "step") -> None:
    bad = np.flatnonzero(status)
    if len(bad):
        code = int(status.flat[bad[0]])
        cls = MidpointDidNotConverge if method == "midpoint" else IntegrationFailed
        raise cls(
            f"{method} {what} failed for {len(bad)} of {status.size} states: {STATUS_MESSAGES[code]}", status=status
        )


def step(
    params: ArmParams,
    passive: str,
    x,
    u,
    dt,
    method: str = "midpoint",
    substeps: int = 1,
    max_step_angle: float | None = None,
) -> np.ndarray:
    """Advance the state(s) ``x`` by one control step ``dt`` with the named method (see :func:`advance`).

    Raises :class:`IntegrationFailed` (:class:`MidpointDidNotConverge` for ``"midpoint"``) if any state fails.
    """
    res = advance(params, passive, x, u, dt, method, substeps, max_step_angle)
    _raise_for(res.status, method)
    return res.x


def midpoint_step(params: ArmParams, passive: str, x, u, dt, substeps: int = 1) -> np.ndarray:
    """``substeps`` implicit-midpoint steps covering ``dt`` [s] with constant actuated torque ``u`` [N m]."""
    return step(params, passive, x, u, dt, "midpoint", substeps)


def rk4_step(params: ArmParams, passive: str, x, u, dt, substeps: int = 1) -> np.ndarray:
    """``substeps`` classical RK4 steps covering ``dt`` [s] with constant torque ``u``."""
    return step(params, passive, x, u, dt, "rk4", substeps)


def reference_step(params: ArmParams, passive: str, x, u, dt: float, rtol: float = 1e-12) -> np.ndarray:
    """Adaptive reference (scipy DOP853) over one step; loops over a batch.  For tests, not speed.

    Raises :class:`IntegrationFailed` (status :data:`REFERENCE_FAILED` or :data:`NON_FINITE`) on failure.
    """
    from scipy.integrate import solve_ivp

    xs, us, dts, shape = _prepare(params, passive, x, u, dt)
    out = np.empty_like(xs)
    for i in range(xs.shape[0]):
        with np.errstate(all="ignore"):
            sol = solve_ivp(
                lambda _t, y, ui=us[i]: state_derivative(params, passive, y, ui),
                (0.0, float(dts[i])),
                xs[i],
                method="DOP853",
                rtol=rtol,
                atol=rtol,
            )
        if not sol.success:
            raise IntegrationFailed(f"reference integration failed: {sol.message}", status=np.int8(REFERENCE_FAILED))
        out[i] = sol.y[:, -1]
        if not np.isfinite(out[i]).all():
            raise IntegrationFailed("reference integration diverged (non-finite state)", status=np.int8(NON_FINITE))
    return out.reshape(*shape, 4)


def rollout(
    params: ArmParams,
    passive: str,
    x0,
    u_seq,
    dt,
    method: str = "midpoint",
    substeps: int = 1,
    max_step_angle: float | None = None,
) -> np.ndarray:
    """States ``(N + 1, ..., 4)`` from ``x0`` under the piecewise-constant torques ``u_seq`` of shape ``(N, ...)``.

    Midpoint and RK4 run the whole sequence in one compiled call.  Raises :class:`IntegrationFailed` if a step fails.
    """
    if (
        method == "midpoint"
        and substeps == 1
        and max_step_angle is None
        and type(x0) is np.ndarray
        and x0.shape == (4,)
        and x0.dtype == np.float64
        and type(u_seq) is np.ndarray
        and u_seq.ndim == 1
        and u_seq.dtype == np.float64
        and type(dt) is float
        and dt > 0.0
        and type(params) is ArmParams
        and np.isfinite(x0).all()
        and np.isfinite(u_seq).all()
        and math.isfinite(dt)
    ):
        # the common case of a solver's guess (one float64 state and torque sequence): valid as given
        m, msa, shape, N = 1, None, (), u_seq.shape[0]
        xs, us, dts = np.ascontiguousarray(x0).reshape(1, 4), np.ascontiguousarray(u_seq).reshape(N, 1), np.full(1, dt)
    else:
        _check_method(method)
        m = _check_substeps(substeps)
        msa = check_max_step_angle(max_step_angle)
        u_seq = _real_array(u_seq, "u_seq")
        if u_seq.ndim == 0:
            raise ValueError(f"u_seq must have a leading time axis (shape (N, ...)), got a scalar {u_seq!r}")
        xs, _, dts, shape = _prepare(params, passive, x0, 0.0, dt)
        N = u_seq.shape[0]
        try:
            us = np.ascontiguousarray(np.broadcast_to(u_seq, (N, *shape)).reshape(N, len(xs)))
        except ValueError:
            raise ValueError(
                f"u_seq must have shape (N, ...) broadcastable to (N, {shape}), got {u_seq.shape}"
            ) from None
        if method == "reference":
            out = [xs]
            for k in range(N):
                out.append(step(params, passive, out[-1], us[k], dts, "reference"))
            return np.stack(out).reshape(N + 1, *shape, 4)
    out = np.empty((N + 1, len(xs), 4))
    status = np.zeros(len(xs), dtype=np.int8)
    K.rollout_serial(*_constants(params, passive), _METHOD_CODES[method], m, msa or 0.0, xs, us, dts, out, status)
    _raise_for(status, method, "rollout")
    return out.reshape(N + 1, *shape, 4)


def refinement(params: ArmParams, passive: str, x, u, dt, max_step_angle: float | None):
    """Midpoint substeps the step refinement uses for the state(s) ``x`` (1 where the plain step is resolved, and
    always 1 when ``max_step_angle`` is None): an int for a single state, an int64 array for a batch."""
    msa = check_max_step_angle(max_step_angle)
    xs, us, dts, shape = _prepare(params, passive, x, u, dt)
    out = np.ones(len(xs), dtype=np.int64)
    if msa is not None:
        K.refinement_batch(*_constants(params, passive), xs, us, dts, msa, out)
    return int(out[0]) if shape == () else out.reshape(shape)


def _f_jacobians(params: ArmParams, passive: str, xm: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``df/dx (n, 4, 4)`` and ``df/du (n, 4)`` of ``f = (dtheta, accelerations)`` by complex steps."""
    n = xm.shape[0]
    h = 1e-30
    A = np.zeros((n, 4, 4))
    A[:, 0, 2] = 1.0
    A[:, 1, 3] = 1.0
    th2, w1, w2 = (xm[:, i].astype(complex) for i in (1, 2, 3))
    uc = u.astype(complex)
    for col, args in (
        (1, (th2 + 1j * h, w1, w2, uc)),
        (2, (th2, w1 + 1j * h, w2, uc)),
        (3, (th2, w1, w2 + 1j * h, uc)),
    ):
        a1, a2 = accelerations_c(params, passive, *args)
        A[:, 2, col] = np.imag(a1) / h
        A[:, 3, col] = np.imag(a2) / h
    a1, a2 = accelerations_c(params, passive, th2, w1, w2, uc + 1j * h)
    b = np.zeros((n, 4))
    b[:, 2] = np.imag(a1) / h
    b[:, 3] = np.imag(a2) / h
    return A, b


def midpoint_jacobians(
    params: ArmParams, passive: str, x: np.ndarray, u: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians ``A_k = dx_{k+1}/dx_k (M, 4, 4)`` and ``B_k = dx_{k+1}/du_k (M, 4)`` of the implicit midpoint
    step (one substep, no refinement) along a trajectory ``x (M + 1, 4)`` of the torques ``u (M,)`` [N m].

    ``x[k+1]`` must be the midpoint step of ``x[k]`` under ``u[k]``.  By the implicit function theorem on
    ``x+ - x - dt f((x + x+)/2, u) = 0``, with ``A = df/dx`` and ``b = df/du`` at the midpoint,
    ``A_k = (I - dt/2 A)^-1 (I + dt/2 A)`` and ``B_k = (I - dt/2 A)^-1 dt b``; ``A`` and ``b`` by complex-step
    differentiation of :func:`rr_env.dynamics.accelerations_c`, exact to rounding.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    xm = 0.5 * (x[:-1] + x[1:])
    Af, bf = _f_jacobians(params, passive, xm, u)
    eye = np.eye(4)
    M = eye - 0.5 * dt * Af
    Ak = np.linalg.solve(M, eye + 0.5 * dt * Af)
    Bk = np.linalg.solve(M, dt * bf[..., None])[..., 0]
    return Ak, Bk
