"""Compiled kernels (numba ``@njit(cache=True)``) of the arm's time stepping: the one implementation that the
single env, the vector env and :mod:`rr_env.integrators` (hence the expert's replay checks) run.

Everything here works on plain floats and C-contiguous float64 arrays; the arm enters as its inertia constants
``(al, be, de) = (alpha, beta, delta)`` of eq. (4) and the index ``act`` of the actuated joint (0 = shoulder,
i.e. passive elbow; 1 = elbow, i.e. passive shoulder).  The formulas are those of :mod:`rr_env.dynamics` and of
the readable NumPy references of ``tests/rr_env/integrators_reference.py`` (test-only), which
``tests/rr_env/test_kernels.py`` checks these kernels against to 1e-12 per step.

Kernels never raise on bad numbers: a step that does not converge or leaves the finite range reports it through
an integer status (:data:`OK`, :data:`NOT_CONVERGED`, :data:`NON_FINITE`) and returns its input state.  Division
follows IEEE (``error_model="numpy"``: 1/0 is inf, not ``ZeroDivisionError``), and ``cos(inf)`` is NaN, not
``math domain error``.  Callers validate their inputs (finite, right shapes and dtypes) before calling.

Batched kernels come in two flavours with the same arithmetic: ``*_serial`` (a plain loop) and ``*_parallel``
(``prange`` over the states, run on numba's thread pool, see :func:`use_parallel`).  With the midpoint rule both
advance two states at a time, their Newton iterations interleaved (the parts of :func:`midpoint_step`, per state
in the same order: the same results as :func:`advance_state` state by state, faster: ``results/bench_env.md``).

The environments' autoresets run here too (:func:`sample_rows`): each sub-environment's numpy ``Generator`` is
called through its bit generator's C function ``next_double`` (:func:`bit_generator_entry`), which is what
``Generator.random`` calls, so the draws and the generators' states are those of ``TaskSampler.sample``.
"""

from __future__ import annotations

import ctypes
import math
import os

import numba
import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

__all__ = [
    "OK",
    "NOT_CONVERGED",
    "NON_FINITE",
    "MIDPOINT",
    "RK4",
    "MIDPOINT_TOL",
    "MIDPOINT_MAX_ITER",
    "MAX_REFINE",
    "REFINEMENT_MARGIN",
    "PARALLEL_MIN_STATES",
    "accelerations",
    "surely_resolved",
    "refinement",
    "midpoint_step",
    "rk4_step",
    "advance_state",
    "advance_serial",
    "advance_parallel",
    "rollout_serial",
    "refinement_batch",
    "use_parallel",
    "wrap_angle",
    "apply_steps",
    "observations",
    "final_errors",
    "terminals",
    "rewards",
    "env_update",
    "bit_generator_entry",
    "uniform_draws",
    "sampled_task",
    "sampled_tasks",
    "sample_rows",
    "start_rows",
    "target_rows",
    "clip_actions",
    "warm_up",
]

OK = 0
"""Status: the step succeeded."""
NOT_CONVERGED = 1
"""Status: the implicit-midpoint Newton iteration did not converge in :data:`MIDPOINT_MAX_ITER` iterations."""
NON_FINITE = 2
"""Status: the iteration diverged or the new state is not finite (inf/NaN)."""

MIDPOINT = 0
"""Method code of the implicit midpoint rule."""
RK4 = 1
"""Method code of classical RK4."""

MIDPOINT_TOL = 1e-13
"""Relative tolerance of the midpoint Newton iteration (on the midpoint velocities, scaled by 1 + max |dtheta|)."""
MIDPOINT_MAX_ITER = 50
"""Iteration limit of the midpoint Newton iteration (3-5 iterations are typical)."""
MAX_REFINE = 256
"""Largest number of midpoint substeps the step refinement uses for one control step."""
PARALLEL_MIN_STATES = 256
"""Batches of at least this many states run on numba's thread pool (``prange``) when it has more than one thread:
below, a parallel launch costs more than it saves (the vector steps on 1 and 2 threads: ``results/bench_env.md``)."""

_FORKED = False

# GNU OpenMP (numba's default threading layer here) spins its idle threads; when the cores are shared with other
# processes, a 2-thread step then waits for a descheduled spinner, many times slower than one thread; the
# workqueue layer (or OMP_WAIT_POLICY=PASSIVE) does not (benchmarks/bench_env.py measures the vector steps on 1 and
# 2 threads: results/bench_env.md).  So workqueue is selected, unless the user has chosen a threading layer
# (NUMBA_THREADING_LAYER or numba.config.THREADING_LAYER).
if "NUMBA_THREADING_LAYER" not in os.environ and numba.config.THREADING_LAYER == "default":
    numba.config.THREADING_LAYER = "workqueue"


def _after_fork_in_child() -> None:  # a forked child must not reuse the parent's (GNU OpenMP) thread pool
    global _FORKED
    _FORKED = True


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def use_parallel(n: int) -> bool:
    """Whether a batch of ``n`` states should use the ``*_parallel`` kernels: ``n >= PARALLEL_MIN_STATES``, more
    than one numba thread (``numba.set_num_threads``), and not in a forked child process."""
    return n >= PARALLEL_MIN_STATES and not _FORKED and numba.get_num_threads() > 1


_JIT = dict(cache=True, error_model="numpy", nogil=True)


# ---------------------------------------------------------------------------------------------------------
# One state
# ---------------------------------------------------------------------------------------------------------
@njit(**_JIT)
def accelerations(al: float, be: float, de: float, act: int, th2: float, w1: float, w2: float, u: float):
    """Forward dynamics B^-1 (tau - n) of eq. (2)-(3): ``(ddtheta1, ddtheta2)`` [rad/s^2]."""
    c = math.cos(th2)
    s = math.sin(th2)
    b11 = al + 2.0 * be * c
    b12 = de + be * c
    b22 = de + 0.0 * c
    bs = be * s
    n1 = -bs * (2.0 * w1 * w2 + w2 * w2)
    n2 = bs * w1 * w1
    zero = 0.0 * u
    t1 = u if act == 0 else zero
    t2 = zero if act == 0 else u
    r1 = t1 - n1
    r2 = t2 - n2
    det = b11 * b22 - b12 * b12
    return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det


REFINEMENT_MARGIN = 1e-6
"""Relative margin of :func:`surely_resolved` below ``max_step_angle`` (the rounding it covers is ~1e-12)."""


@njit(**_JIT)
def surely_resolved(
    al: float, be: float, de: float, act: int, w1: float, w2: float, u: float, dt: float, max_step_angle: float
) -> bool:
    """True only if :func:`refinement` returns 1 for these arguments at every ``th2``: its test without cos/sin.

    With ``|cos|, |sin| <= 1``: ``|B11| <= |alpha| + 2 |beta|``, ``|B12| <= |delta| + |beta|``, ``B22 = delta``,
    ``|tau_i - n_i| <= |tau_i| + |beta| (2 |w1 w2| + w2^2)`` resp. ``|beta| w1^2``, and ``det B = alpha delta -
    delta^2 - beta^2 cos^2 th2 >= alpha delta - delta^2 - beta^2 = det_min``, so ``|ddtheta_i| <= (|adj B| |tau -
    n|)_i / det_min``.  If the prediction ``|dtheta| dt + |ddtheta| dt^2 / 2`` so bounded is at most ``max_step_angle
    (1 - REFINEMENT_MARGIN)`` for both joints, refinement's own prediction is below ``max_step_angle``: its rounding
    errors are relative, ~20 ulp, except the determinant's, which is below ``5 ulp * (|B11| delta + B12^2)``,
    i.e. ``5e3 ulp`` of ``det_min`` since this test requires ``det_min >= 1e-3 (|B11| delta + B12^2)`` (else
    False; the paper's arm has 0.29).  False also when unsure, for non-finite inputs and for ``max_step_angle <
    1e-200`` (where underflow would spoil relative errors).
    """
    if not max_step_angle >= 1e-200:
        return False
    aal, abe, ade = abs(al), abs(be), abs(de)
    b11 = aal + 2.0 * abe  # >= |B11|
    b12 = ade + abe  # >= |B12|
    det_min = al * de - de * de - be * be
    if not det_min >= 1e-3 * (b11 * ade + b12 * b12):
        return False
    aw1, aw2, au = abs(w1), abs(w2), abs(u)
    r1 = (au if act == 0 else 0.0) + abe * (2.0 * aw1 * aw2 + aw2 * aw2)  # >= |tau1 - n1|
    r2 = (0.0 if act == 0 else au) + abe * aw1 * aw1  # >= |tau2 - n2|
    h = 0.5 * dt * dt
    e1 = aw1 * dt + (ade * r1 + b12 * r2) / det_min * h
    e2 = aw2 * dt + (b11 * r2 + b12 * r1) / det_min * h
    limit = max_step_angle * (1.0 - REFINEMENT_MARGIN)
    return e1 <= limit and e2 <= limit


@njit(**_JIT)
def refinement(
    al: float,
    be: float,
    de: float,
    act: int,
    th2: float,
    w1: float,
    w2: float,
    u: float,
    dt: float,
    max_step_angle: float,
) -> int:
    """Midpoint substeps so that no joint is predicted to turn more than ``max_step_angle`` [rad] per substep.

    The prediction is ``|dtheta| dt + |ddtheta| dt^2 / 2`` from the state at the start of the step; the result is
    ``ceil(prediction / max_step_angle)`` capped at :data:`MAX_REFINE` (also for a non-finite prediction), and 1
    where the plain step is resolved.  ``max_step_angle <= 0`` means no refinement (always 1).
    """
    if not max_step_angle > 0.0:
        return 1
    if surely_resolved(al, be, de, act, w1, w2, u, dt, max_step_angle):
        return 1  # what the test below returns, known without its cos/sin
    a1, a2 = accelerations(al, be, de, act, th2, w1, w2, u)
    e1 = abs(w1) * dt + 0.5 * abs(a1) * dt * dt
    e2 = abs(w2) * dt + 0.5 * abs(a2) * dt * dt
    est = e1 if e1 > e2 else e2
    if est <= max_step_angle:
        return 1
    if not (math.isfinite(e1) and math.isfinite(e2)):
        return MAX_REFINE
    r = est / max_step_angle
    if r >= MAX_REFINE:
        return MAX_REFINE
    return int(math.ceil(r))


_ITERATING = -1  # a Newton iteration that has neither converged nor failed


@njit(inline="always", **_JIT)
def midpoint_start(al: float, be: float, de: float, act: int, th2: float, w1: float, w2: float, u: float, dt: float):
    """The start of :func:`midpoint_step`'s Newton iteration: ``(a, b, tol)``, the explicit half-step predictor of
    the midpoint velocities and the stopping tolerance ``MIDPOINT_TOL * (1 + max |w|)``."""
    h = 0.5 * dt
    acc1, acc2 = accelerations(al, be, de, act, th2 + h * w2, w1, w2, u)
    return w1 + h * acc1, w2 + h * acc2, MIDPOINT_TOL * (1.0 + max(abs(w1), abs(w2)))


@njit(inline="always", **_JIT)
def midpoint_iteration(
    al: float,
    be: float,
    de: float,
    act: int,
    th2: float,
    w1: float,
    w2: float,
    u: float,
    dt: float,
    a: float,
    b: float,
    last: float,
    tol: float,
):
    """One Newton iteration of :func:`midpoint_step` from the midpoint velocities ``(a, b)`` and the previous step
    size ``last`` (inf at first): ``(a, b, size, state)``, ``state`` :data:`OK` (converged), :data:`NON_FINITE` or
    -1 (go on)."""
    h = 0.5 * dt
    zero = 0.0 * u
    t1 = u if act == 0 else zero
    t2 = zero if act == 0 else u
    th2m = th2 + h * b
    c = math.cos(th2m)
    s = math.sin(th2m)
    b11 = al + 2.0 * be * c
    b12 = de + be * c
    da = a - w1  # = dt/2 * accelerations
    db = b - w2
    bs = be * s
    bc = be * c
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
    if not (math.isfinite(sa) and math.isfinite(sb)):
        return a, b, last, NON_FINITE
    size = max(abs(sa), abs(sb))
    theta = size / last
    if (
        size <= tol
        or (theta < 0.5 and last < math.inf and theta / (1.0 - theta) * size <= tol)
        or (size >= last and size <= 1e3 * tol)
    ):
        return a, b, size, OK
    return a, b, size, _ITERATING


@njit(inline="always", **_JIT)
def midpoint_end(th1: float, th2: float, w1: float, w2: float, dt: float, a: float, b: float, status: int):
    """The end of :func:`midpoint_step` once its iteration stopped with ``status`` at the midpoint velocities
    ``(a, b)``: ``(th1, th2, w1, w2, status)``, the input state with the status on failure."""
    if status == OK and not (math.isfinite(a) and math.isfinite(b)):
        status = NON_FINITE
    if status != OK:
        return th1, th2, w1, w2, status
    return th1 + dt * a, th2 + dt * b, 2.0 * a - w1, 2.0 * b - w2, OK


@njit(**_JIT)
def midpoint_step(
    al: float, be: float, de: float, act: int, th1: float, th2: float, w1: float, w2: float, u: float, dt: float
):
    """One implicit-midpoint step ``x+ = x + dt f((x + x+)/2, u)``: ``(th1, th2, w1, w2, status)``.

    Unknowns: the midpoint velocities ``(a, b)``, with ``th2m = th2 + dt/2 b``; equations (the dynamics
    multiplied by B, as in the constraints of eq. 43-44)::

        R = B(th2m) (w_new - w) / dt + n(th2m, (a, b)) - tau = 0,   w_new = 2 (a, b) - w

    solved by Newton's method from an explicit half-step predictor (close to the physical root; the implicit
    equations have spurious roots far away when dt * speed is large).  Stopping rule: the step, or the error left
    after it as the contraction rate theta = size / last predicts it (theta / (1 - theta) * size, the rule of
    Hairer & Wanner's implicit Runge-Kutta codes), is below ``MIDPOINT_TOL * (1 + max |w|)``; or the iteration
    stalled at the round-off floor.  On failure the input state is returned with the status.  The three parts
    (:func:`midpoint_start`, :func:`midpoint_iteration`, :func:`midpoint_end`) are also run interleaved for two
    states by :func:`advance_two`.
    """
    a, b, tol = midpoint_start(al, be, de, act, th2, w1, w2, u, dt)
    last = math.inf
    status = NOT_CONVERGED
    for _ in range(MIDPOINT_MAX_ITER):
        a, b, last, state = midpoint_iteration(al, be, de, act, th2, w1, w2, u, dt, a, b, last, tol)
        if state != _ITERATING:
            status = state
            break
    return midpoint_end(th1, th2, w1, w2, dt, a, b, status)


@njit(**_JIT)
def rk4_step(
    al: float, be: float, de: float, act: int, th1: float, th2: float, w1: float, w2: float, u: float, h: float
):
    """One classical RK4 step of length ``h``: ``(th1, th2, w1, w2)`` (the caller checks finiteness)."""
    k1a, k1b = accelerations(al, be, de, act, th2, w1, w2, u)
    k1 = (w1, w2, k1a, k1b)
    y2 = (th1 + 0.5 * h * k1[0], th2 + 0.5 * h * k1[1], w1 + 0.5 * h * k1[2], w2 + 0.5 * h * k1[3])
    k2a, k2b = accelerations(al, be, de, act, y2[1], y2[2], y2[3], u)
    k2 = (y2[2], y2[3], k2a, k2b)
    y3 = (th1 + 0.5 * h * k2[0], th2 + 0.5 * h * k2[1], w1 + 0.5 * h * k2[2], w2 + 0.5 * h * k2[3])
    k3a, k3b = accelerations(al, be, de, act, y3[1], y3[2], y3[3], u)
    k3 = (y3[2], y3[3], k3a, k3b)
    y4 = (th1 + h * k3[0], th2 + h * k3[1], w1 + h * k3[2], w2 + h * k3[3])
    k4a, k4b = accelerations(al, be, de, act, y4[1], y4[2], y4[3], u)
    k4 = (y4[2], y4[3], k4a, k4b)
    g = h / 6.0
    return (
        th1 + g * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        th2 + g * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        w1 + g * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        w2 + g * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
    )


@njit(**_JIT)
def advance_state(
    al: float,
    be: float,
    de: float,
    act: int,
    method: int,
    substeps: int,
    max_step_angle: float,
    th1: float,
    th2: float,
    w1: float,
    w2: float,
    u: float,
    dt: float,
):
    """One control step ``dt`` with constant torque ``u``: ``(th1, th2, w1, w2, status)``.

    ``method`` :data:`MIDPOINT`: ``refinement(...) * substeps`` equal midpoint substeps (``max_step_angle <= 0``:
    no refinement); :data:`RK4`: ``substeps`` RK4 steps.  On failure the input state is returned.
    """
    m = substeps
    if method == MIDPOINT:
        m = refinement(al, be, de, act, th2, w1, w2, u, dt, max_step_angle) * substeps
    h = dt / m
    y1, y2, y3, y4 = th1, th2, w1, w2
    for _ in range(m):
        if method == MIDPOINT:
            y1, y2, y3, y4, status = midpoint_step(al, be, de, act, y1, y2, y3, y4, u, h)
            if status != OK:
                return th1, th2, w1, w2, status
        else:
            y1, y2, y3, y4 = rk4_step(al, be, de, act, y1, y2, y3, y4, u, h)
    if not (math.isfinite(y1) and math.isfinite(y2) and math.isfinite(y3) and math.isfinite(y4)):
        return th1, th2, w1, w2, NON_FINITE
    return y1, y2, y3, y4, OK


# ---------------------------------------------------------------------------------------------------------
# Batches: x (n, 4), u (n,), dt (n,), active (n,) -> out (n, 4), status (n,)
# (Array-taking helpers are avoided inside the row loops: numba reference-counts every array argument of every
# call, which would cost more than the step itself; the row helpers below are inlined into the loops.)
# ---------------------------------------------------------------------------------------------------------
@njit(inline="always", **_JIT)
def _lane_start(al, be, de, act, substeps, max_step_angle, th2, w1, w2, u, dt, y1, y2, y3, y4):
    """A midpoint "lane": :func:`advance_state` (MIDPOINT) of one state ``(., th2, w1, w2)`` as data, advanced by
    :func:`_lane_tick` one Newton iteration at a time: ``(y1, y2, y3, y4, h, m, j, a, b, last, tol, iterations,
    state)`` with ``y`` the current substep's start (here ``y1..y4``, the state) or the result, ``h`` the substep,
    ``j`` of ``m``, and ``state`` -1 while iterating, else the final status (then ``y`` is meaningless on failure:
    the caller returns the input state)."""
    m = refinement(al, be, de, act, th2, w1, w2, u, dt, max_step_angle) * substeps
    h = dt / m
    a, b, tol = midpoint_start(al, be, de, act, y2, y3, y4, u, h)
    return y1, y2, y3, y4, h, m, 0, a, b, math.inf, tol, 0, _ITERATING


@njit(inline="always", **_JIT)
def _lane_tick(al, be, de, act, u, lane):
    """One Newton iteration of a lane (see :func:`_lane_start`), then, if its substep ended, the substep's end
    (:func:`midpoint_end`) and the next substep's start, or the lane's end (as :func:`advance_state` ends)."""
    y1, y2, y3, y4, h, m, j, a, b, last, tol, it, state = lane
    a, b, last, state = midpoint_iteration(al, be, de, act, y2, y3, y4, u, h, a, b, last, tol)
    it += 1
    if state == _ITERATING:
        if it < MIDPOINT_MAX_ITER:
            return y1, y2, y3, y4, h, m, j, a, b, last, tol, it, _ITERATING
        state = NOT_CONVERGED
    y1, y2, y3, y4, state = midpoint_end(y1, y2, y3, y4, h, a, b, state)
    if state == OK:
        j += 1
        if j < m:
            a, b, tol = midpoint_start(al, be, de, act, y2, y3, y4, u, h)
            return y1, y2, y3, y4, h, m, j, a, b, math.inf, tol, 0, _ITERATING
        if not (math.isfinite(y1) and math.isfinite(y2) and math.isfinite(y3) and math.isfinite(y4)):
            state = NON_FINITE
    return y1, y2, y3, y4, h, m, j, a, b, last, tol, it, state


@njit(inline="always", **_JIT)
def _advance_two(al, be, de, act, substeps, max_step_angle, p1, p2, p3, p4, pu, pdt, q1, q2, q3, q4, qu, qdt):
    """:func:`advance_state` (MIDPOINT) of the states ``p`` and ``q`` (torques ``pu``, ``qu``, steps ``pdt``,
    ``qdt``), their Newton iterations interleaved: two independent chains of dependent arithmetic keep the core
    busier than one, and each state runs exactly the arithmetic of advance_state (same results).  Returns
    ``(p1, p2, p3, p4, p_status, q1, q2, q3, q4, q_status)``."""
    p = _lane_start(al, be, de, act, substeps, max_step_angle, p2, p3, p4, pu, pdt, p1, p2, p3, p4)
    q = _lane_start(al, be, de, act, substeps, max_step_angle, q2, q3, q4, qu, qdt, q1, q2, q3, q4)
    while p[12] == _ITERATING or q[12] == _ITERATING:
        if p[12] == _ITERATING:
            p = _lane_tick(al, be, de, act, pu, p)
        if q[12] == _ITERATING:
            q = _lane_tick(al, be, de, act, qu, q)
    if p[12] == OK:  # else the input state, as advance_state returns on failure
        p1, p2, p3, p4 = p[0], p[1], p[2], p[3]
    if q[12] == OK:
        q1, q2, q3, q4 = q[0], q[1], q[2], q[3]
    return p1, p2, p3, p4, p[12], q1, q2, q3, q4, q[12]


@njit(**_JIT)
def advance_serial(al, be, de, act, method, substeps, max_step_angle, x, u, dt, active, out, status):
    """:func:`advance_state` for the active rows of ``x`` (the others are copied with status OK); with the midpoint
    rule, two active rows at a time (:func:`_advance_two`)."""
    pending = -1
    for i in range(x.shape[0]):
        if method == MIDPOINT and active[i] and pending < 0:
            pending = i
            continue
        y1, y2, y3, y4, st = x[i, 0], x[i, 1], x[i, 2], x[i, 3], OK
        if method == MIDPOINT and active[i]:
            k = pending
            (out[k, 0], out[k, 1], out[k, 2], out[k, 3], status[k], y1, y2, y3, y4, st) = _advance_two(
                al,
                be,
                de,
                act,
                substeps,
                max_step_angle,
                x[k, 0],
                x[k, 1],
                x[k, 2],
                x[k, 3],
                u[k],
                dt[k],
                y1,
                y2,
                y3,
                y4,
                u[i],
                dt[i],
            )
            pending = -1
        elif active[i]:
            y1, y2, y3, y4, st = advance_state(
                al, be, de, act, method, substeps, max_step_angle, y1, y2, y3, y4, u[i], dt[i]
            )
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = y1, y2, y3, y4
        status[i] = st
    if pending >= 0:
        k = pending
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], status[k] = advance_state(
            al, be, de, act, method, substeps, max_step_angle, x[k, 0], x[k, 1], x[k, 2], x[k, 3], u[k], dt[k]
        )


@njit(parallel=True, **_JIT)
def advance_parallel(al, be, de, act, method, substeps, max_step_angle, x, u, dt, active, out, status):
    """:func:`advance_serial` with ``prange`` over pairs of rows (same arithmetic, same results)."""
    n = x.shape[0]
    for p in prange((n + 1) // 2):
        i, k = 2 * p, 2 * p + 1
        if method == MIDPOINT and k < n and active[i] and active[k]:
            (
                out[i, 0],
                out[i, 1],
                out[i, 2],
                out[i, 3],
                status[i],
                out[k, 0],
                out[k, 1],
                out[k, 2],
                out[k, 3],
                status[k],
            ) = _advance_two(
                al,
                be,
                de,
                act,
                substeps,
                max_step_angle,
                x[i, 0],
                x[i, 1],
                x[i, 2],
                x[i, 3],
                u[i],
                dt[i],
                x[k, 0],
                x[k, 1],
                x[k, 2],
                x[k, 3],
                u[k],
                dt[k],
            )
        else:
            for r in range(i, min(k + 1, n)):
                y1, y2, y3, y4, st = x[r, 0], x[r, 1], x[r, 2], x[r, 3], OK
                if active[r]:
                    y1, y2, y3, y4, st = advance_state(
                        al, be, de, act, method, substeps, max_step_angle, y1, y2, y3, y4, u[r], dt[r]
                    )
                out[r, 0], out[r, 1], out[r, 2], out[r, 3] = y1, y2, y3, y4
                status[r] = st


@njit(**_JIT)
def refinement_batch(al, be, de, act, x, u, dt, max_step_angle, out):
    """:func:`refinement` for every row of ``x``; writes the int64 array ``out``."""
    for i in range(x.shape[0]):
        out[i] = refinement(al, be, de, act, x[i, 1], x[i, 2], x[i, 3], u[i], dt[i], max_step_angle)


@njit(**_JIT)
def rollout_serial(al, be, de, act, method, substeps, max_step_angle, x0, u, dt, out, status):
    """States ``out (N + 1, n, 4)`` from ``x0 (n, 4)`` under the torques ``u (N, n)``; a state whose step ``k``
    fails keeps its last state from then on and gets the status of that step."""
    n = x0.shape[0]
    for i in range(n):
        for j in range(4):
            out[0, i, j] = x0[i, j]
        status[i] = OK
    for k in range(u.shape[0]):
        for i in range(n):
            y1, y2, y3, y4 = out[k, i, 0], out[k, i, 1], out[k, i, 2], out[k, i, 3]
            if status[i] == OK:
                y1, y2, y3, y4, st = advance_state(
                    al, be, de, act, method, substeps, max_step_angle, y1, y2, y3, y4, u[k, i], dt[i]
                )
                status[i] = st
            out[k + 1, i, 0], out[k + 1, i, 1], out[k + 1, i, 2], out[k + 1, i, 3] = y1, y2, y3, y4


# ---------------------------------------------------------------------------------------------------------
# The environments' core (see rr_env.core for the conventions; one row = one sub-environment).  Each batch function
# is one pass over the rows, each row by a scalar row function (``_..._one``, inlined); env_update runs the row
# functions in sequence in one pass, then the observations, so the fused step is their composition row by row.
# ---------------------------------------------------------------------------------------------------------
_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(**_JIT)
def wrap_angle(a: float) -> float:
    """``a`` wrapped to (-pi, pi] [rad]; equal to :func:`rr_env.tasks.wrap_angle` (``math.remainder``, exact)."""
    w = np.fmod(a, _TWO_PI)  # exact (C fmod)
    if w > _PI:
        w -= _TWO_PI  # exact: the result is the IEEE remainder, which is representable
    elif w <= -_PI:
        w += _TWO_PI
    return w


@njit(inline="always", **_JIT)
def _applied_one(active, ok, x1, x2, x3, x4, y1, y2, y3, y4, k, energy, u, dt):
    """One row of :func:`apply_steps`: ``(x1, x2, x3, x4, k, energy)`` after it."""
    if not active:
        return x1, x2, x3, x4, k, energy
    if ok:
        x1, x2, x3, x4 = y1, y2, y3, y4
    return x1, x2, x3, x4, k + 1, energy + u * u * dt


@njit(**_JIT)
def apply_steps(active, y, status, u, x, k, energy, dt):
    """Active rows: take the new state ``y`` unless the step failed (status != 0), count the step, add ``u^2 dt``."""
    for i in range(x.shape[0]):
        x[i, 0], x[i, 1], x[i, 2], x[i, 3], k[i], energy[i] = _applied_one(
            active[i],
            status[i] == OK,
            x[i, 0],
            x[i, 1],
            x[i, 2],
            x[i, 3],
            y[i, 0],
            y[i, 1],
            y[i, 2],
            y[i, 3],
            k[i],
            energy[i],
            u[i],
            dt[i],
        )


@njit(inline="always", **_JIT)
def _terminal_one(active, failed, w1, w2, k, N, max_speed):
    """``(terminated, overspeed)`` of one row (:func:`terminals`)."""
    fast = active and (not failed) and max(abs(w1), abs(w2)) > max_speed
    return active and (failed or fast or k >= N), fast


@njit(**_JIT)
def terminals(active, status, x, k, N, max_speed, terminated, overspeed):
    """Active rows: ``overspeed`` = a joint faster than ``max_speed`` after a successful step; ``terminated`` =
    the step failed, overspeed, or the N-th step was taken.  Inactive rows: both False."""
    for i in range(x.shape[0]):
        terminated[i], overspeed[i] = _terminal_one(active[i], status[i] != OK, x[i, 2], x[i, 3], k[i], N[i], max_speed)


@njit(inline="always", **_JIT)
def _error_one(on, fixed, x, xf, wrap, tol):
    """One component of :func:`final_errors`: ``(error, (error / tol)^2, within)``; ``(0, 0, True)`` unless ``on``
    and ``fixed``."""
    if not (on and fixed):
        return 0.0, 0.0, True
    e = x - xf
    if wrap:
        e = wrap_angle(e)
    s = e / tol
    return e, s * s, abs(s) <= 1.0


@njit(**_JIT)
def final_errors(rows, x, xf, fixed, wrap, tol, err, penalty, within):
    """Rows where ``rows`` is True: ``err`` = ``x - xf`` on the fixed components (angles wrapped to (-pi, pi] where
    ``wrap`` is True, the task's ``angles == "modulo"``; 0 elsewhere),
    ``penalty`` = ``sum (err / tol)^2``, ``within`` = every fixed ``|err| <= tol``.  Other rows: 0, 0, False."""
    for i in range(x.shape[0]):
        p = 0.0
        ok = True
        for j in range(4):
            e, q, w = _error_one(rows[i], fixed[i, j], x[i, j], xf[i, j], j < 2 and wrap[i], tol[j])
            err[i, j] = e
            p += q
            ok = ok and w
        penalty[i] = p
        within[i] = rows[i] and ok


@njit(inline="always", **_JIT)
def _reward_one(active, u, dt, terminated, penalty, terminal_penalty):
    """The reward of one row (:func:`rewards`)."""
    r = 0.0
    if active:
        r = -(u * u * dt)
        if terminated:
            r -= terminal_penalty * penalty
    return r


@njit(**_JIT)
def rewards(active, u, dt, terminated, penalty, terminal_penalty, out):
    """Active rows: ``-u^2 dt``, minus ``terminal_penalty * penalty`` where terminated.  Inactive rows: 0."""
    for i in range(u.shape[0]):
        out[i] = _reward_one(active[i], u[i], dt[i], terminated[i], penalty[i], terminal_penalty)


@njit(**_JIT)
def observations(rows, x, target, k, N, T, obs):
    """Writes ``obs[i]`` (18 float32 entries, layout in rr_env.envs) for the row indices ``rows``.  The cos and sin
    of an angle are taken together (one ``sincos`` call: a quarter faster than ``cos`` and ``sin``; glibc's returns
    their values bit for bit, tests/rr_env/test_kernels.py checks it)."""
    for i in rows:
        th1, th2 = x[i, 0], x[i, 1]
        c1, s1 = math.cos(th1), math.sin(th1)
        c2, s2 = math.cos(th2), math.sin(th2)
        obs[i, 0] = c1
        obs[i, 1] = s1
        obs[i, 2] = c2
        obs[i, 3] = s2
        obs[i, 4] = x[i, 2]
        obs[i, 5] = x[i, 3]
        for j in range(10):
            obs[i, 6 + j] = target[i, j]
        left = (N[i] - k[i]) / N[i]
        obs[i, 16] = left
        obs[i, 17] = left * T[i]


@njit(**_JIT)
def env_update(
    max_speed,
    terminal_penalty,
    tol,
    y,
    u,
    x,
    k,
    energy,
    xf,
    fixed,
    wrap,
    target,
    T,
    N,
    dt,
    active,
    reward,
    terminated,
    status,
    overspeed,
    success,
    err,
    fixed_end,
    obs,
):
    """The env step of every active row once the new states ``y`` and their statuses (in ``status``, from
    :func:`advance_serial` / :func:`advance_parallel` or the scipy reference) are known, in place, row by row:
    :func:`apply_steps`, :func:`terminals`, :func:`final_errors` (if terminated), :func:`rewards` for the torques
    ``u``, success, ``fixed_end`` (the mask ``fixed`` if terminated, else False); then :func:`observations` of all
    rows.  Returns the number of terminated rows."""
    ended = 0
    for i in range(x.shape[0]):
        act, st = active[i], status[i]
        x[i, 0], x[i, 1], x[i, 2], x[i, 3], k[i], energy[i] = _applied_one(
            act,
            st == OK,
            x[i, 0],
            x[i, 1],
            x[i, 2],
            x[i, 3],
            y[i, 0],
            y[i, 1],
            y[i, 2],
            y[i, 3],
            k[i],
            energy[i],
            u[i],
            dt[i],
        )
        term, fast = _terminal_one(act, st != OK, x[i, 2], x[i, 3], k[i], N[i], max_speed)
        terminated[i], overspeed[i] = term, fast
        p = 0.0  # final_errors
        ok = True
        for j in range(4):
            e, q, w = _error_one(term, fixed[i, j], x[i, j], xf[i, j], j < 2 and wrap[i], tol[j])
            err[i, j] = e
            p += q
            ok = ok and w
            fixed_end[i, j] = term and fixed[i, j]
        reward[i] = _reward_one(act, u[i], dt[i], term, p, terminal_penalty)
        success[i] = term and ok and st == OK and not fast
        ended += term
    observations(np.arange(x.shape[0]), x, target, k, N, T, obs)
    return ended


@njit(**_JIT)
def replay_row(
    al,
    be,
    de,
    act,
    method,
    substeps,
    max_step_angle,
    max_speed,
    terminal_penalty,
    tol,
    actions,
    max_torque,
    x,
    k,
    energy,
    xf,
    fixed,
    wrap,
    target,
    T,
    N,
    dt,
    active,
    reward,
    terminated,
    status,
    overspeed,
    success,
    err,
    fixed_end,
    obs_out,
    reward_out,
    energy_out,
):
    """One episode of a one-row batch under the clipped actions ``actions (n,)``, in one call: at each step the
    two kernels of ``rr_env.core.step`` (:func:`advance_serial`, :func:`env_update`, the serial path a one-row
    batch takes) with the torque ``actions[s] * max_torque``, until the episode terminates or the actions run
    out.  Writes the observations after each step to ``obs_out[s + 1]``, the rewards to ``reward_out[s]`` and the
    energies to ``energy_out[s + 1]``; returns the number of steps taken.  The row's episode arrays hold the last
    step's outputs, as after ``core.step``."""
    y = np.empty((1, 4))
    u = np.empty(1)
    obs = np.empty((1, obs_out.shape[1]), dtype=np.float32)
    steps = 0
    for s in range(actions.shape[0]):
        u[0] = actions[s] * max_torque
        advance_serial(al, be, de, act, method, substeps, max_step_angle, x, u, dt, active, y, status)
        env_update(
            max_speed,
            terminal_penalty,
            tol,
            y,
            u,
            x,
            k,
            energy,
            xf,
            fixed,
            wrap,
            target,
            T,
            N,
            dt,
            active,
            reward,
            terminated,
            status,
            overspeed,
            success,
            err,
            fixed_end,
            obs,
        )
        for j in range(obs.shape[1]):
            obs_out[s + 1, j] = obs[0, j]
        reward_out[s] = reward[0]
        energy_out[s + 1] = energy[0]
        steps = s + 1
        if terminated[0]:
            break
    return steps


# ---------------------------------------------------------------------------------------------------------
# Episode starts (autoresets): the sampler's draws from many generators, its tasks, the rows of new episodes
# ---------------------------------------------------------------------------------------------------------
def bit_generator_entry(rng: np.random.Generator) -> tuple[int, int]:
    """``(address of next_double, address of the state)`` of ``rng``'s bit generator (its ``ctypes`` interface), the
    entry point :func:`uniform_draws` calls; valid as long as ``rng`` lives."""
    c = rng.bit_generator.ctypes
    return ctypes.cast(c.next_double, ctypes.c_void_p).value, c.state_address


@intrinsic
def _next_double(typingctx, fn, state):
    """``fn(state)`` for the addresses (integers) of a bit generator's ``double next_double(void *state)`` and state."""
    if not (isinstance(fn, types.Integer) and isinstance(state, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.DoubleType(), [ptr]).as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], ptr)])

    return types.float64(fn, state), codegen


@njit(cache=True, error_model="numpy")  # keeps the GIL: it advances numpy generators
def uniform_draws(next_double, state, rows, lo, width, out):
    """``out[j] = lo + width * g.random(len(lo))`` for the generator ``g`` of row ``i = rows[j]``, given by its
    :func:`bit_generator_entry` ``(next_double[i], state[i])``: ``Generator.random(k)`` fills its result with ``k``
    calls of ``next_double`` in order, so this draws the same numbers and leaves ``g`` in the same state."""
    for j in range(rows.shape[0]):
        i = rows[j]
        for c in range(lo.shape[0]):
            out[j, c] = lo[c] + width[c] * _next_double(next_double[i], state[i])


@njit(**_JIT)
def sampled_task(shoulder, d0, d1, d2, d3, d4, d5):
    """One task of ``TaskSampler`` (its class table) from its uniform numbers ``d0..d5`` (elbow: th1, th2, d1, d2,
    T and an unused d5; shoulder: th1, th2, w1, w2, d2, T): ``(x0 (4 floats), xf (4 floats, NaN = free), T)``."""
    if shoulder:
        return d0, d1, d2, d3, math.nan, d1 + d4, math.nan, 0.0, d5
    return d0, d1, 0.0, 0.0, d0 + d2, d1 + d3, 0.0, 0.0, d4


@njit(**_JIT)
def sampled_tasks(shoulder, d, x0, xf, T):
    """:func:`sampled_task` of each row of the stacked ``TaskSampler.draw`` results ``d`` into ``x0`` ``(m, 4)``,
    ``xf`` ``(m, 4)`` (NaN for the free components) and ``T`` ``(m,)``."""
    for j in range(d.shape[0]):
        d5 = d[j, 5] if shoulder else 0.0
        (x0[j, 0], x0[j, 1], x0[j, 2], x0[j, 3], xf[j, 0], xf[j, 1], xf[j, 2], xf[j, 3], T[j]) = sampled_task(
            shoulder, d[j, 0], d[j, 1], d[j, 2], d[j, 3], d[j, 4], d5
        )


@njit(cache=True, error_model="numpy")  # keeps the GIL: it advances numpy generators
def sample_rows(
    shoulder,
    next_double,
    state,
    rows,
    lo,
    width,
    N,
    values,
    angles,
    x_,
    xf_,
    fixed_,
    wrap_,
    T_,
    N_,
    dt_,
    k_,
    energy_,
    active_,
):
    """Start the episodes ``rows[j]`` on new tasks of a ``TaskSampler`` (bounds ``lo``, ``width``, ``N`` steps): each
    row draws its numbers with its own generator as :func:`uniform_draws` does, :func:`sampled_task` makes them a
    task, and the episode starts as in :func:`start_rows` (angles modulo 2 pi).  Row ``j`` of ``values`` gets the
    task's numbers that are not the sampler's constants (elbow: theta1(0), theta2(0), theta1(T), theta2(T), T;
    shoulder: theta1(0), theta2(0), dtheta1(0), dtheta2(0), theta2(T), T; the others are 0.0 or free), from which
    the ``Task`` objects are built, and row ``j`` of ``angles`` its target angles (0.0 where free), whose cos/sin
    :func:`target_rows` takes for the observation."""
    k = lo.shape[0]
    for j in range(rows.shape[0]):
        i = rows[j]
        f, s = next_double[i], state[i]
        d0 = lo[0] + width[0] * _next_double(f, s)
        d1 = lo[1] + width[1] * _next_double(f, s)
        d2 = lo[2] + width[2] * _next_double(f, s)
        d3 = lo[3] + width[3] * _next_double(f, s)
        d4 = lo[4] + width[4] * _next_double(f, s)
        d5 = lo[5] + width[5] * _next_double(f, s) if k == 6 else 0.0
        a0, a1, a2, a3, b0, b1, b2, b3, T = sampled_task(shoulder, d0, d1, d2, d3, d4, d5)
        if shoulder:
            values[j, 0], values[j, 1], values[j, 2], values[j, 3], values[j, 4], values[j, 5] = a0, a1, a2, a3, b1, T
        else:
            values[j, 0], values[j, 1], values[j, 2], values[j, 3], values[j, 4] = a0, a1, b0, b1, T
        x_[i, 0], x_[i, 1], x_[i, 2], x_[i, 3] = a0, a1, a2, a3
        for c, v in enumerate((b0, b1, b2, b3)):
            fixed_[i, c] = v == v  # not NaN
            xf_[i, c] = v if v == v else 0.0
        angles[j, 0], angles[j, 1] = xf_[i, 0], xf_[i, 1]
        wrap_[i] = True
        T_[i] = T
        N_[i] = N
        dt_[i] = T / N
        k_[i] = 0
        energy_[i] = 0.0
        active_[i] = True


@njit(**_JIT)
def start_rows(rows, x0, xf, fixed, wrap, T, N, x_, xf_, fixed_, wrap_, T_, N_, dt_, k_, energy_, active_):
    """Start the episodes ``rows[j]`` (arrays with a trailing ``_``: the episodes' state, see rr_env.core.Episodes)
    on the tasks ``j``: state ``x0``, target ``xf`` (0.0 where not ``fixed``), ``wrap``, ``T``, ``N``,
    ``dt = T / N``, step 0, energy 0, active.  The observation's target entries are left to :func:`target_rows`."""
    for j in range(rows.shape[0]):
        i = rows[j]
        for c in range(4):
            x_[i, c] = x0[j, c]
            f = fixed[j, c]
            fixed_[i, c] = f
            xf_[i, c] = xf[j, c] if f else 0.0
        wrap_[i] = wrap[j]
        T_[i] = T[j]
        N_[i] = N[j]
        dt_[i] = T[j] / N[j]
        k_[i] = 0
        energy_[i] = 0.0
        active_[i] = True


@njit(**_JIT)
def target_rows(rows, cos, sin, xf, fixed, target):
    """Observation entries 6-15 of row ``i = rows[j]`` from its target ``xf[i]`` (0.0 where free) and mask
    ``fixed[i]``, with the cos/sin of its target angles in row ``j`` of ``cos``, ``sin`` ``(m, 2)`` (computed by the
    caller): cos, sin of each fixed target angle, the target velocities, the mask as 1.0/0.0; 0.0 where free."""
    for j in range(rows.shape[0]):
        i = rows[j]
        for a in range(2):
            f = fixed[i, a]
            target[i, 2 * a] = cos[j, a] if f else 0.0
            target[i, 2 * a + 1] = sin[j, a] if f else 0.0
            target[i, 4 + a] = xf[i, 2 + a]
        for c in range(4):
            target[i, 6 + c] = 1.0 if fixed[i, c] else 0.0


@njit(**_JIT)
def clip_actions(a, out):
    """``out = a`` (float32 or float64) as float64 clipped to [-1, 1]; returns -1, or the index of the first action
    that is not finite (``out`` is then incomplete)."""
    for i in range(a.shape[0]):
        v = np.float64(a[i])
        if not math.isfinite(v):
            return i
        if v < -1.0:
            v = -1.0
        elif v > 1.0:
            v = 1.0
        out[i] = v
    return -1


def warm_up(parallel: bool = True) -> None:
    """Compile (or load from numba's cache) every kernel with the argument types the package uses.

    Called once per test session (tests/conftest.py) and by ``benchmarks/bench_env.py --compile-time``; otherwise
    each kernel compiles on its first call.
    """
    x = np.zeros((1, 4))
    x[0, 2] = 1.0
    u, dt = np.zeros(1), np.full(1, 0.01)
    yes = np.ones(1, dtype=bool)
    out, status = np.empty((1, 4)), np.zeros(1, dtype=np.int8)
    args = (3.5, 0.5, 1.25, 0, MIDPOINT, 1, 1.0)
    advance_serial(*args, x, u, dt, yes, out, status)
    rollout_serial(*args, x, np.zeros((2, 1)), dt, np.empty((3, 1, 4)), status)
    refinement_batch(3.5, 0.5, 1.25, 0, x, u, dt, 1.0, np.ones(1, dtype=np.int64))
    tol = np.full(4, 0.01)
    k, N = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64)
    err, pen, within = np.zeros((1, 4)), np.zeros(1), np.zeros(1, dtype=bool)
    final_errors(yes, x, x, yes.reshape(1, 1).repeat(4, 1), yes, tol, err, pen, within)
    terminals(yes, status, x, k, N, 50.0, within.copy(), within.copy())
    rewards(yes, u, dt, within, pen, 10.0, np.zeros(1))
    obs = np.zeros((1, 18), dtype=np.float32)
    observations(np.zeros(1, dtype=np.int64), x, np.zeros((1, 10)), k, N, dt, obs)
    state = (
        x.copy(),
        k.copy(),
        np.zeros(1),
        x.copy(),
        yes.reshape(1, 1).repeat(4, 1),
        yes,
        np.zeros((1, 10)),
        np.ones(1),
        N,
        dt,
        yes,
    )
    outputs = (
        np.zeros(1),
        np.zeros(1, dtype=bool),
        status,
        np.zeros(1, dtype=bool),
        np.zeros(1, dtype=bool),
        np.zeros((1, 4)),
        np.zeros((1, 4), dtype=bool),
        obs,
    )
    env_update(50.0, 10.0, tol, out, u, *state, *outputs)
    rng = np.random.default_rng(0)  # a throwaway generator for the draws
    f, st = bit_generator_entry(rng)
    entry, rows = (np.array([f], dtype=np.uint64), np.array([st], dtype=np.uint64)), np.zeros(1, dtype=np.int64)
    draws, x0, xf, T = np.empty((1, 6)), np.empty((1, 4)), np.empty((1, 4)), np.empty(1)
    uniform_draws(*entry, rows, np.zeros(6), np.ones(6), draws)
    sampled_tasks(True, draws, x0, xf, T)
    ep = (
        x.copy(),
        x.copy(),
        yes.reshape(1, 1).repeat(4, 1),
        yes.copy(),
        np.ones(1),
        N.copy(),
        dt.copy(),
        k.copy(),
        np.zeros(1),
        yes.copy(),
    )
    sample_rows(True, *entry, rows, np.zeros(6), np.ones(6), 64, np.empty((1, 6)), np.empty((1, 2)), *ep)
    start_rows(rows, x0, xf, ep[2], yes, T, N, *ep)
    target_rows(rows, np.ones((1, 2)), np.zeros((1, 2)), ep[1], ep[2], np.zeros((1, 10)))
    for dtype in (np.float32, np.float64):
        clip_actions(np.zeros(1, dtype=dtype), np.empty(1))
    if parallel:
        advance_parallel(*args, x, u, dt, yes, out, status)
