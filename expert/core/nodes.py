"""Node values of the extended vector X1..X9 and the trajectories they stand for; the starts of a solve.

On the grid ``t_k = k h`` the extended vector is piecewise linear with node values ``X_k`` ``(N + 1, 9)``
(eq. 36): the states X1..X4 at the nodes, ``X5 = int u`` and ``X6..X9`` the integrals of the multipliers
(``X_0 = (x0, 0, 0, 0, 0, 0)``, eq. 51), so the torque ``u_k = (X5_{k+1} - X5_k) / h`` and the multipliers
``lam_k = (X6..9_{k+1} - X6..9_k) / h`` are constant on each interval.

| function | what |
|----------|------|
| :func:`nodes_from_trajectory` / :func:`trajectory_from_nodes` | states, torques and multipliers to node values and back |
| :func:`warm_nodes` | a solution of another horizon and target as node values of a problem's grid (:func:`expert.core.initial.warm_start`) |
| :func:`start_unknowns` | the unknowns ``X_1 .. X_N`` of a start, the fixed target components imposed (compiled) |
| :func:`node_trajectory`, :func:`energy` | node values, states, torques, multipliers and J of the unknowns (compiled) |
"""

from __future__ import annotations

import numpy as np
from numba import njit

from expert.core.system import NX
from expert.problem import Problem

__all__ = [
    "nodes_from_trajectory",
    "trajectory_from_nodes",
    "warm_nodes",
    "start_unknowns",
    "warm_nodes_kernel",
    "node_trajectory",
    "energy",
]


def nodes_from_trajectory(x: np.ndarray, u: np.ndarray, lam: np.ndarray, h: float) -> np.ndarray:
    """Node values ``(N + 1, 9)`` of X from states ``(N+1, 4)``, torques ``(N,)`` and multipliers ``(N, 4)``."""
    x = np.asarray(x, dtype=np.float64)
    N = x.shape[0] - 1
    X = np.zeros((N + 1, NX))
    X[:, :4] = x
    X[1:, 4] = np.cumsum(h * np.asarray(u, dtype=np.float64))
    X[1:, 5:] = np.cumsum(h * np.asarray(lam, dtype=np.float64).reshape(N, 4), axis=0)
    return X


def warm_nodes(x: np.ndarray, u: np.ndarray, lam: np.ndarray, r: float, problem: Problem) -> np.ndarray:
    """Node values ``(N + 1, 9)`` of a solution ``(x, u, lam)`` on ``problem``'s grid (the same N) of a horizon
    ``r`` times ``problem.T``: time-scaled and blended onto ``problem``'s initial state and fixed target
    components (:func:`expert.core.initial.warm_start`, compiled)."""
    fixed4 = np.array(problem.fixed)
    xf = np.array([0.0 if v is None else v for v in problem.xf], dtype=np.float64)
    return warm_nodes_kernel(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(lam, dtype=np.float64).reshape(-1, 4),
        float(r),
        np.asarray(problem.x0, dtype=np.float64),
        fixed4,
        xf,
        float(problem.h),
    )


def trajectory_from_nodes(X: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`nodes_from_trajectory`: states ``(N+1, 4)``, torques ``(N,)``, multipliers ``(N, 4)``."""
    d = np.diff(X, axis=0) / h
    return X[:, :4].copy(), d[:, 4].copy(), d[:, 5:].copy()


@njit(cache=True, nogil=True)
def start_unknowns(X, fixed, target):
    """The unknowns ``U`` ``(N, 9)`` of a start ``X`` ``(N + 1, 9)`` (nodes 1..N, a new array) with the fixed
    components of node N set to their ``target`` values (:meth:`expert.core.discretization.Workspace.start`)."""
    N = X.shape[0] - 1
    U = np.empty((N, NX))
    for k in range(N):
        for c in range(NX):
            U[k, c] = X[k + 1, c]
    for c in range(NX):
        if fixed[c]:
            U[N - 1, c] = target[c]
    return U


@njit(cache=True, nogil=True)
def warm_nodes_kernel(x, u, lam, r, x0, fixed4, xf, h):
    """Node values ``(N + 1, 9)`` of a warm start on the guess's own grid (:func:`warm_nodes`): states
    ``x`` ``(N+1, 4)``, torques ``u`` ``(N,)``, multipliers ``lam`` ``(N, 4)`` of a solution of horizon ``r`` times
    the problem's, time-scaled (velocities ``* r``, torques and multipliers ``* r**2``) and blended linearly in
    normalised time onto the problem's initial state ``x0`` and its fixed target components (``fixed4``, values
    ``xf``); the integrated columns as in :func:`nodes_from_trajectory`."""
    N = u.shape[0]
    X = np.zeros((N + 1, NX))
    d0 = np.empty(4)
    df = np.zeros(4)
    for i in range(4):
        sc = r if i >= 2 else 1.0
        d0[i] = x0[i] - x[0, i] * sc
        if fixed4[i]:
            df[i] = xf[i] - x[N, i] * sc
    for k in range(N + 1):
        s = k / N
        for i in range(4):
            sc = r if i >= 2 else 1.0
            X[k, i] = x[k, i] * sc + (1.0 - s) * d0[i] + s * df[i]
    for k in range(N):  # (v r) r, as numpy's u * r * r: the same floats as the uncompiled warm start
        X[k + 1, 4] = X[k, 4] + h * (u[k] * r * r)
        for i in range(4):
            X[k + 1, 5 + i] = X[k, 5 + i] + h * (lam[k, i] * r * r)
    return X


@njit(cache=True, nogil=True)
def node_trajectory(U, X0, h):
    """From the unknowns ``U`` ``(N, 9)``: all node values ``(N + 1, 9)``, states ``(N + 1, 4)``, torques ``(N,)``,
    multipliers ``(N, 4)`` (:func:`trajectory_from_nodes`) and the energy ``sum_k h u_k^2``."""
    N = U.shape[0]
    X = np.empty((N + 1, NX))
    X[0, :] = X0
    X[1:, :] = U
    x = X[:, :4].copy()
    u = np.empty(N)
    lam = np.empty((N, 4))
    J = 0.0
    for k in range(N):
        u[k] = (X[k + 1, 4] - X[k, 4]) / h
        J += h * u[k] * u[k]
        for i in range(4):
            lam[k, i] = (X[k + 1, 5 + i] - X[k, 5 + i]) / h
    return X, x, u, lam, J


@njit(cache=True, nogil=True)
def energy(U, X0, h):
    """``J = sum_k h u_k^2`` with ``u_k = (X5_{k+1} - X5_k) / h`` at the unknowns ``U`` ``(N, 9)``."""
    s = 0.0
    prev = X0[4]
    for k in range(U.shape[0]):
        d = U[k, 4] - prev
        s += d * d
        prev = U[k, 4]
    return s / h
