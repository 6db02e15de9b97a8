"""Expert agents with an SB3-style interface: the optimal open-loop controls and a closed-loop TVLQR expert.

    from training.experts import ClosedLoopExpert, OpenLoopExpert
    agent = ClosedLoopExpert("RRPassiveElbow-v0")
    env = gym.make("RRPassiveElbow-v0")
    obs, info = env.reset(seed=0)
    agent.reset(info["task"])                       # cold default expert.solve (or reset(task, solution=sol))
    while True:
        action, _ = agent.predict(obs)              # float32 (1,), u / max_torque clipped to [-1, 1]
        obs, r, terminated, truncated, info = env.step(action)
        if terminated or truncated: break

Both agents are reset with one task and then act for that task; ``predict`` takes one observation ``(18,)``
or a batch ``(n, 18)`` (all of the current task) and returns actions ``(1,)`` or ``(n, 1)``.

## Reading the state from an observation

The observation (see :class:`rr_env.envs.RRArmEnv`) carries cos/sin of both angles, both velocities and the
fraction of time left.  The step index is ``k = round(N (1 - obs[16]))``.  The velocities are read directly.
An angle is known only modulo 2 pi from ``atan2(sin, cos)``; it is **unwrapped to the representative closest
to the nominal (optimal) angle at step k**: ``theta = theta_nom[k] + wrap(atan2(s, c) - theta_nom[k])``.
This is exact whenever the true angle is within pi of the nominal, which holds for every state the expert is
meant to act from (a state more than pi away from the plan is far outside any tracking regime anyway).

## ClosedLoopExpert: TVLQR around the optimum, re-solved when far from it

* **Linearisation.**  The env's step is the implicit midpoint rule ``x+ = x + dt f((x + x+)/2, u)``
  (:func:`rr_env.integrators.step`).  Along the nominal trajectory its exact derivatives follow from the
  implicit function theorem: with ``A = df/dx``, ``b = df/du`` at the nominal midpoint ``(x_k + x_k+1)/2``,
  ``A_k = (I - dt/2 A)^-1 (I + dt/2 A)`` and ``B_k = (I - dt/2 A)^-1 dt b``.  ``df/dx`` and ``df/du`` are
  evaluated by complex-step differentiation of :func:`rr_env.dynamics.accelerations_c`, exact to rounding
  (tests compare ``A_k``, ``B_k`` with finite differences of :func:`rr_env.integrators.step`).
* **Riccati.**  ``delta u_k = -K_k delta x_k`` from the backward recursion with

  | weight | value | why |
  |--------|-------|-----|
  | ``R`` | ``dt`` (per step) | the energy cost ``u^2 dt`` of eq. 7 |
  | ``Q`` | ``dt diag(q_angle, q_angle, q_velocity, q_velocity)``, defaults ``q_angle = 1e3``, ``q_velocity = 10`` | mild tracking along the way |
  | ``Qf`` | ``terminal_weight / tol_i^2`` on each target component the solver imposes, 0 on free/implied ones | the env's terminal penalty (``terminal_penalty / tol^2`` with ``terminal_penalty = 10 J``) times 10 |

* **Trusted region and re-solve.**  The scaled deviation from the plan at step k is
  ``d = max(|delta theta_i| / angle_scale, |delta dtheta_i| / velocity_scale)`` (defaults 0.05 rad and
  0.5 rad/s).  While ``d <= 1`` the TVLQR action is used.  When ``d > 1`` and at least 2 steps remain, the
  rest of the task is solved again from the current state (``expert.solve`` of ``Problem(x0=x, xf, T - t,
  N - k)``, warm-started from the remaining nominal, no multistart fallback unless ``resolve_fallback``); on
  success the new optimum and its TVLQR gains become the plan.  A failed re-solve, or fewer than
  :data:`MIN_RESOLVE_STEPS` = 5 steps left (no ``Problem`` has N < 2, and the expert's workspace fails for
  N <= 4), keeps TVLQR on the current plan.  ``benchmarks/bench_datasets.py
  --closed-loop`` measures success and J/J* against the open-loop replay for a table of noise levels.
* **Batches.**  Each row of a batch is acted on independently from the current plan (rows may be at different
  steps).  A single observation (shape ``(18,)`` or ``(1, 18)``) that triggers a re-solve makes the new
  optimum the plan for the following steps, which is the sequential episode case; in a batch of several
  rows a re-solve only gives that row's action.  ``episode_start`` (or step 0) returns to the reset plan.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401 - registers the environments
from rr_env import dynamics
from rr_env.envs import DEFAULT_MAX_TORQUE, OBS_SIZE, coerce_task
from rr_env.params import ArmParams
from rr_env.tasks import Task, wrap_angle

__all__ = ["OpenLoopExpert", "ClosedLoopExpert", "TVLQRWeights", "linearize_midpoint", "tvlqr_gains",
           "state_from_obs", "env_settings"]


def env_settings(env_id: str, max_torque: float | None = None) -> tuple[str, float]:
    """``(passive, max_torque)`` of a registered env id (``max_torque`` defaults to the env's)."""
    try:
        spec = gym.spec(env_id)
    except Exception as exc:  # gymnasium raises several error types for unknown ids
        raise ValueError(f"unknown env id {env_id!r}; registered rr_env ids: {sorted(rr_env.ENV_IDS.values())}") from exc
    passive = spec.kwargs.get("passive")
    if passive not in ("elbow", "shoulder"):
        raise ValueError(f"{env_id!r} is not an rr_env environment (ids: {sorted(rr_env.ENV_IDS.values())})")
    mt = spec.kwargs.get("max_torque", DEFAULT_MAX_TORQUE) if max_torque is None else max_torque
    if isinstance(mt, bool) or not isinstance(mt, (int, float)) or not math.isfinite(mt) or mt <= 0:
        raise ValueError(f"max_torque must be a positive number [N m], got {max_torque!r}")
    return passive, float(mt)


def state_from_obs(obs: np.ndarray, N: int, x_nom: np.ndarray, k0: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """States ``(n, 4)`` and step indices ``(n,)`` from observations ``(n, 18)`` (module docstring).

    ``x_nom`` are the nominal states ``(M + 1, 4)`` from step ``k0`` on; steps outside are clamped into it.
    """
    obs = np.asarray(obs, dtype=np.float64)
    k = np.rint(N * (1.0 - obs[:, 16])).astype(np.int64).clip(0, N)
    j = (k - k0).clip(0, x_nom.shape[0] - 1)
    nom = x_nom[j]
    th = np.arctan2(obs[:, [1, 3]], obs[:, [0, 2]])
    x = np.empty((obs.shape[0], 4))
    x[:, :2] = nom[:, :2] + wrap_angle(th - nom[:, :2])
    x[:, 2:] = obs[:, 4:6]
    return x, k


# --------------------------------------------------------------------------------------------------------
# Linearisation of the implicit midpoint step and TVLQR
# --------------------------------------------------------------------------------------------------------
def _f_jacobians(params: ArmParams, passive: str, xm: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``df/dx (n, 4, 4)`` and ``df/du (n, 4)`` of ``f = (dtheta, accelerations)`` by complex steps."""
    n = xm.shape[0]
    h = 1e-30
    A = np.zeros((n, 4, 4))
    A[:, 0, 2] = 1.0
    A[:, 1, 3] = 1.0
    th2, w1, w2 = (xm[:, i].astype(complex) for i in (1, 2, 3))
    uc = u.astype(complex)
    for col, args in ((1, (th2 + 1j * h, w1, w2, uc)), (2, (th2, w1 + 1j * h, w2, uc)),
                      (3, (th2, w1, w2 + 1j * h, uc))):
        a1, a2 = dynamics.accelerations_c(params, passive, *args)
        A[:, 2, col] = np.imag(a1) / h
        A[:, 3, col] = np.imag(a2) / h
    a1, a2 = dynamics.accelerations_c(params, passive, th2, w1, w2, uc + 1j * h)
    b = np.zeros((n, 4))
    b[:, 2] = np.imag(a1) / h
    b[:, 3] = np.imag(a2) / h
    return A, b


def linearize_midpoint(params: ArmParams, passive: str, x: np.ndarray, u: np.ndarray, dt: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians ``A_k (M, 4, 4)``, ``B_k (M, 4)`` of the implicit midpoint step along ``x (M+1, 4)``, ``u (M,)``.

    ``x[k+1]`` must be the midpoint step of ``x[k]`` under ``u[k]`` (a nominal trajectory); the derivative
    follows from the implicit function theorem on ``x+ - x - dt f((x + x+)/2, u) = 0``.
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


MIN_RESOLVE_STEPS = 5
"""Fewest remaining steps for which the rest of the task is re-solved.  A ``Problem`` needs N >= 2, and the
NumPy expert's banded workspace fails (AssertionError) for N <= 4 (the compiled-kernel expert does not), so
the last 4 steps use TVLQR only; any exception from a re-solve is caught and counted in ``resolve_failures``."""


@dataclass(frozen=True)
class TVLQRWeights:
    """Weights of the closed-loop expert's Riccati recursion and its trusted region (module docstring)."""

    q_angle: float = 1e3
    """Running weight on angle deviations, times dt [J / rad^2 / s]."""
    q_velocity: float = 10.0
    """Running weight on velocity deviations, times dt."""
    terminal_weight: float = 100.0
    """``Qf = terminal_weight / tol^2`` on imposed target components [J]."""
    angle_scale: float = 0.05
    """Trusted region: re-solve when an angle leaves the plan by more than this [rad] ..."""
    velocity_scale: float = 0.5
    """... or a velocity by more than this [rad/s]."""


def tvlqr_gains(Ak: np.ndarray, Bk: np.ndarray, dt: float, Qf: np.ndarray, weights: TVLQRWeights) -> np.ndarray:
    """Gains ``K (M, 4)`` of ``delta u_k = -K_k delta x_k`` by the backward Riccati recursion."""
    M = Ak.shape[0]
    Q = dt * np.diag([weights.q_angle, weights.q_angle, weights.q_velocity, weights.q_velocity])
    R = dt
    P = np.array(Qf, dtype=np.float64)
    K = np.zeros((M, 4))
    for k in range(M - 1, -1, -1):
        A, B = Ak[k], Bk[k]
        PB = P @ B
        K[k] = (PB @ A) / (R + B @ PB)
        Acl = A - np.outer(B, K[k])
        P = Q + A.T @ P @ Acl
        P = 0.5 * (P + P.T)
    return K


# --------------------------------------------------------------------------------------------------------
# Agents
# --------------------------------------------------------------------------------------------------------
def _as_batch(obs: Any) -> tuple[np.ndarray, bool]:
    arr = np.asarray(obs, dtype=np.float64)
    single = arr.ndim == 1
    arr = arr.reshape(1, -1) if single else arr
    if arr.ndim != 2 or arr.shape[1] != OBS_SIZE:
        raise ValueError(f"obs must have shape ({OBS_SIZE},) or (n, {OBS_SIZE}), got {np.shape(obs)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("obs must be finite")
    return arr, single


@dataclass
class _Plan:
    k0: int
    x: np.ndarray   # (M + 1, 4) nominal states from step k0
    u: np.ndarray   # (M,)
    K: np.ndarray   # (M, 4)
    solution: Any


class OpenLoopExpert:
    """Replays the optimal torques of a cold default :func:`expert.solve`: action ``u_k / max_torque`` at step k.

    ``reset(task, solution=None)`` solves the task (or takes a precomputed ``expert.Solution`` of it);
    ``predict`` reads the step index from the observation's time-left fraction and ignores everything else.
    """

    def __init__(self, env_id: str = "RRPassiveElbow-v0", *, max_torque: float | None = None,
                 params: ArmParams | None = None, solver_options: Any = None) -> None:
        self.env_id = env_id
        self.passive, self.max_torque = env_settings(env_id, max_torque)
        if params is not None and not isinstance(params, ArmParams):
            raise ValueError(f"params must be an rr_env.ArmParams, got {type(params).__name__}")
        self.params = ArmParams() if params is None else params
        self.solver_options = solver_options
        self.task: Task | None = None
        self.solution: Any = None

    def reset(self, task: Task | dict, solution: Any = None) -> None:
        """Prepare for ``task`` (a Task or its dict): solve it cold, or use ``solution`` (an ``expert.Solution`` of it)."""
        from expert import Problem, Solution, solve

        task = coerce_task(task, self.passive, self.params)
        problem = Problem.from_task(task, self.passive, self.params)
        if solution is None:
            solution = solve(problem, options=self.solver_options)
        elif not isinstance(solution, Solution):
            raise ValueError(f"solution must be an expert.Solution, got {type(solution).__name__}")
        elif (solution.problem.N != task.N or not np.allclose(solution.problem.x0, task.x0)
              or abs(solution.problem.T - task.T) > 1e-12 * task.T):
            raise ValueError("solution is not a solution of this task (x0, T or N differ)")
        self.task, self.solution = task, solution
        self._after_reset()

    def _after_reset(self) -> None:
        pass

    def _check_reset(self) -> Task:
        if self.task is None:
            raise RuntimeError("call reset(task) before predict()")
        return self.task

    def _actions(self, u: np.ndarray, single: bool) -> np.ndarray:
        a = np.clip(u / self.max_torque, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        return a[0] if single else a

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """Actions ``(1,)`` or ``(n, 1)`` float32 for observations ``(18,)`` or ``(n, 18)``; returns ``(action, None)``."""
        task = self._check_reset()
        arr, single = _as_batch(obs)
        k = np.rint(task.N * (1.0 - arr[:, 16])).astype(np.int64).clip(0, task.N - 1)
        return self._actions(self.solution.u[k], single), None


class ClosedLoopExpert(OpenLoopExpert):
    """TVLQR on the env's implicit-midpoint map around the optimum, re-solving outside the trusted region.

    See the module docstring for the linearisation, the weights, the re-solve criterion and batching.
    ``resolves`` counts the re-solves since the last ``reset`` (``resolve_failures`` the failed ones).
    """

    def __init__(self, env_id: str = "RRPassiveElbow-v0", *, max_torque: float | None = None,
                 params: ArmParams | None = None, solver_options: Any = None,
                 weights: TVLQRWeights = TVLQRWeights(), resolve: bool = True, resolve_fallback: bool = False,
                 angle_tol: float = 1e-2, velocity_tol: float = 1e-2) -> None:
        super().__init__(env_id, max_torque=max_torque, params=params, solver_options=solver_options)
        if not isinstance(weights, TVLQRWeights):
            raise ValueError(f"weights must be a TVLQRWeights, got {type(weights).__name__}")
        self.weights = weights
        self.resolve = bool(resolve)
        self.resolve_fallback = bool(resolve_fallback)
        self.tolerances = np.array([angle_tol, angle_tol, velocity_tol, velocity_tol], dtype=np.float64)
        self.resolves = 0
        self.resolve_failures = 0

    # -- plans -------------------------------------------------------------------------------------------
    def _qf(self, solution: Any) -> np.ndarray:
        imposed = np.array(solution.problem.solver_fixed, dtype=bool)
        return np.diag(np.where(imposed, self.weights.terminal_weight / self.tolerances ** 2, 0.0))

    def _make_plan(self, k0: int, solution: Any) -> _Plan:
        dt = self.task.dt
        Ak, Bk = linearize_midpoint(self.params, self.passive, solution.x, solution.u, dt)
        K = tvlqr_gains(Ak, Bk, dt, self._qf(solution), self.weights)
        return _Plan(k0, np.asarray(solution.x, dtype=np.float64), np.asarray(solution.u, dtype=np.float64), K, solution)

    def _after_reset(self) -> None:
        self._root = self._make_plan(0, self.solution)
        self.plan = self._root
        self.resolves = 0
        self.resolve_failures = 0

    def _resolve(self, plan: _Plan, k: int, x: np.ndarray) -> _Plan | None:
        from expert import Problem, SolverOptions, solve

        task = self.task
        left = task.N - k
        if left < MIN_RESOLVE_STEPS:
            return None
        try:
            problem = Problem(self.passive, tuple(float(v) for v in x), task.xf, left * task.dt, left, self.params)
        except ValueError:
            return None
        j = k - plan.k0
        s = plan.solution
        guess = dataclasses.replace(s, problem=problem, t=problem.t, x=plan.x[j:], u=plan.u[j:],
                                    lam=s.lam[j:], multipliers=s.multipliers[j:])
        base = self.solver_options if self.solver_options is not None else SolverOptions()
        opts = dataclasses.replace(base, fallback=self.resolve_fallback)
        self.resolves += 1
        try:
            sol = solve(problem, guess=guess, options=opts)
        except Exception:  # noqa: BLE001 - a solver error on the remaining task: keep tracking the current plan
            self.resolve_failures += 1
            return None
        if not sol.success or not np.all(np.isfinite(sol.u)):
            self.resolve_failures += 1
            return None
        return self._make_plan(k, sol)

    # -- acting --------------------------------------------------------------------------------------------
    def deviation(self, x: np.ndarray, k: int, plan: _Plan | None = None,
                  weights: TVLQRWeights | None = None) -> float:
        """Scaled deviation ``d`` of state ``x`` at step ``k`` from the plan (trusted region: ``d <= 1``), with the
        trusted region's scales of ``weights`` (default: this expert's)."""
        plan = self.plan if plan is None else plan
        dx = np.asarray(x, dtype=np.float64) - plan.x[min(max(k - plan.k0, 0), plan.x.shape[0] - 1)]
        w = self.weights if weights is None else weights
        return float(max(np.max(np.abs(dx[:2])) / w.angle_scale, np.max(np.abs(dx[2:])) / w.velocity_scale))

    def act_state(self, x: np.ndarray, k: int, adopt: bool = True, plan: _Plan | None = None) -> float:
        """Torque [N m] (unclipped) at step ``k`` from the true state ``x``; ``adopt`` a re-solved plan.

        ``plan`` defaults to the current plan (the reset plan for a step before the current plan's start).
        """
        if plan is None:
            plan = self.plan if k >= self.plan.k0 else self._root
        if self.resolve and self.deviation(x, k, plan) > 1.0:
            new = self._resolve(plan, k, x)
            if new is not None:
                plan = new
                if adopt:
                    self.plan = new
        j = min(max(k - plan.k0, 0), plan.u.shape[0] - 1)
        dx = np.asarray(x, dtype=np.float64) - plan.x[j]
        return float(plan.u[j] - plan.K[j] @ dx)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        task = self._check_reset()
        arr, single = _as_batch(obs)
        n = arr.shape[0]
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
        k_all = np.rint(task.N * (1.0 - arr[:, 16])).astype(np.int64).clip(0, task.N - 1)
        if n == 1 and (starts[0] or k_all[0] == 0 or k_all[0] < self.plan.k0):
            self.plan = self._root
        u = np.empty(n)
        for i in range(n):
            plan = self.plan if k_all[i] >= self.plan.k0 and not starts[i] else self._root
            x, k = state_from_obs(arr[i:i + 1], task.N, plan.x, plan.k0)
            u[i] = self.act_state(x[0], int(min(k[0], task.N - 1)), adopt=(n == 1), plan=plan)
        return self._actions(u, single), None
