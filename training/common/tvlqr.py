"""TVLQR around an optimum on the env's own midpoint map, re-solving the rest of the task outside a trusted region:
the feedback of the closed-loop expert (:mod:`training.agents.experts`) and of the plan library (:mod:`training.learners.plan_library`).

| name | what |
|------|------|
| :class:`TVLQRWeights` | the Riccati weights and the trusted region |
| :func:`tvlqr_gains`, :func:`optimum_gains`, :func:`terminal_weights` | the gains ``K_k`` of ``delta u_k = -K_k delta x_k`` along a trajectory / an optimum |
| :class:`TrackingPlan` | the trajectory a controller tracks from a step on: states, torques, gains, its optimum |
| :class:`TVLQRController` | TVLQR on one task's plan, re-solved by :func:`expert.resolve` outside the trusted region |

## TVLQR around the optimum, re-solved when far from it

* **Linearisation.**  The env's step is the implicit midpoint rule ``x+ = x + dt f((x + x+)/2, u)``
  (:func:`rr_env.integrators.step`).  Along the nominal trajectory its exact derivatives follow from the
  implicit function theorem: with ``A = df/dx``, ``b = df/du`` at the nominal midpoint ``(x_k + x_k+1)/2``,
  ``A_k = (I - dt/2 A)^-1 (I + dt/2 A)`` and ``B_k = (I - dt/2 A)^-1 dt b``.  ``df/dx`` and ``df/du`` are
  evaluated by complex-step differentiation, exact to rounding (:func:`rr_env.integrators.midpoint_jacobians`).
* **Riccati.**  ``delta u_k = -K_k delta x_k`` from the backward recursion with

  | weight | value | why |
  |--------|-------|-----|
  | ``R`` | ``dt`` (per step) | the energy cost ``u^2 dt`` of eq. 7 |
  | ``Q`` | ``dt diag(q_angle, q_angle, q_velocity, q_velocity)``, defaults ``q_angle = 1e3``, ``q_velocity = 10`` | mild tracking along the way |
  | ``Qf`` | ``terminal_weight / tol_i^2`` on each target component the solver imposes, 0 on free/implied ones | the env's terminal penalty (``terminal_penalty / tol^2`` with ``terminal_penalty = 10 J``) times 10 |

* **Trusted region and re-solve.**  The scaled deviation from the plan at step k is
  ``d = max(|delta theta_i| / angle_scale, |delta dtheta_i| / velocity_scale)`` (defaults 0.05 rad and
  0.5 rad/s).  While ``d <= 1`` the TVLQR action is used.  When ``d > 1`` and at least 2 steps remain, the
  rest of the task is solved again from the current state (``expert.resolve`` of ``Problem(x0=x, xf, T - t,
  N - k)``, warm-started from the remaining nominal, no multistart fallback unless ``resolve_fallback``: the
  optimum ``expert.solve`` finds from that guess, without its second-order certificate, which a re-solve at
  every step does not need and which costs more than the warm solve itself); on success the new optimum and
  its TVLQR gains become the plan, and the action is its first control (the plan starts at the current state;
  the gains are computed when a later step first needs them).  A failed re-solve, or fewer than
  :data:`MIN_RESOLVE_STEPS` = 5 steps left (no ``Problem`` has N < 2, and the expert's workspace fails for
  N <= 4), keeps TVLQR on the current plan.  ``benchmarks/bench_datasets.py
  --closed-loop`` measures success and J/J* against the open-loop replay for a table of noise levels.
* **Rows.**  :meth:`TVLQRController.torques` acts on rows of one task: a single observation that triggers a
  re-solve makes the new optimum the plan for the following steps (the sequential episode case); in several
  rows a re-solve only gives that row's action.  ``episode_start`` (or step 0) returns to the reset plan.  The
  batched agent gives each task its own controller and each controller one row per step.  Its actions are
  rounded to float32 (the env's action dtype), as the expert's always were.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from expert import Problem, Solution, SolverOptions, resolve
from rr_env.integrators import midpoint_jacobians
from rr_env.params import ArmParams
from rr_env.tasks import Task
from training.common.observation import state_from_obs, step_index

__all__ = [
    "TVLQRWeights",
    "tvlqr_gains",
    "optimum_gains",
    "terminal_weights",
    "TrackingPlan",
    "TVLQRController",
    "MIN_RESOLVE_STEPS",
]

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


def optimum_gains(
    params: ArmParams, passive: str, solution: Solution, dt: float, weights: TVLQRWeights, tolerances: np.ndarray
) -> np.ndarray:
    """TVLQR gains ``K (N, 4)`` along an optimum on the env's midpoint map of step ``dt``, with
    ``Qf = terminal_weight / tol^2`` on the target components the solver imposes (0 on free or implied ones)."""
    x, u = np.asarray(solution.x, dtype=np.float64), np.asarray(solution.u, dtype=np.float64)
    Ak, Bk = midpoint_jacobians(params, passive, x, u, dt)
    return tvlqr_gains(Ak, Bk, dt, terminal_weights(solution, weights, tolerances), weights)


def terminal_weights(solution: Solution, weights: TVLQRWeights, tolerances: np.ndarray) -> np.ndarray:
    """``Qf (4, 4)``: ``terminal_weight / tol^2`` on the target components the solver imposes, 0 on the others."""
    imposed = np.array(solution.problem.solver_fixed, dtype=bool)
    return np.diag(np.where(imposed, weights.terminal_weight / np.asarray(tolerances, dtype=np.float64) ** 2, 0.0))


class TrackingPlan:
    """The trajectory a controller tracks from step ``k0``: nominal states ``x (M + 1, 4)``, torques ``u (M,)`` and
    TVLQR gains ``K (M, 4)``, of the optimum ``solution``.

    ``K`` is either given or computed by ``gains()`` when first read: a plan made by a re-solve acts at its first
    step by its first control (it starts at the state it was solved from) and is usually replaced by the next
    re-solve before its gains are needed (the re-solving expert re-solves at every step)."""

    def __init__(
        self,
        k0: int,
        x: np.ndarray,
        u: np.ndarray,
        K: np.ndarray | None,
        solution: Solution,
        gains: Callable[[], np.ndarray] | None = None,
    ) -> None:
        if K is None and gains is None:
            raise ValueError("TrackingPlan needs its gains K or a function gains() that computes them")
        self.k0, self.x, self.u, self.solution = k0, x, u, solution
        self._K, self._gains = K, gains

    @property
    def K(self) -> np.ndarray:
        if self._K is None:
            self._K = self._gains()
        return self._K


_DEFAULT_OPTIONS = SolverOptions()


class TVLQRController:
    """TVLQR on the env's implicit-midpoint map around one task's optimum, re-solving outside the trusted region.

    See the module docstring for the linearisation, the weights, the re-solve criterion and the rows.
    ``resolves`` counts the re-solves since construction (``resolve_failures`` the failed ones).
    """

    def __init__(
        self,
        passive: str,
        task: Task,
        solution: Solution,
        *,
        params: ArmParams,
        weights: TVLQRWeights,
        resolve: bool,
        resolve_fallback: bool,
        tolerances: np.ndarray,
        solver_options: SolverOptions | None,
    ) -> None:
        self.passive, self.task, self.params = passive, task, params
        self.weights, self.resolve, self.resolve_fallback = weights, bool(resolve), bool(resolve_fallback)
        self.tolerances = np.asarray(tolerances, dtype=np.float64)
        self.solver_options = solver_options
        self._resolve_options: tuple[SolverOptions | None, SolverOptions | None] = (None, None)
        self.root = self._make_plan(0, solution)
        self.plan = self.root
        self.resolves = 0
        self.resolve_failures = 0

    def _qf(self, solution: Solution) -> np.ndarray:
        return terminal_weights(solution, self.weights, self.tolerances)

    def _make_plan(self, k0: int, solution: Solution) -> TrackingPlan:
        x, u = np.asarray(solution.x, dtype=np.float64), np.asarray(solution.u, dtype=np.float64)

        def gains() -> np.ndarray:
            return optimum_gains(self.params, self.passive, solution, self.task.dt, self.weights, self.tolerances)

        return TrackingPlan(k0, x, u, None, solution, gains)

    def _resolve(self, plan: TrackingPlan, k: int, x: np.ndarray) -> TrackingPlan | None:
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
        guess = dataclasses.replace(
            s, problem=problem, t=problem.t, x=plan.x[j:], u=plan.u[j:], lam=s.lam[j:], multipliers=s.multipliers[j:]
        )
        base = self.solver_options if self.solver_options is not None else _DEFAULT_OPTIONS
        cached = self._resolve_options  # built once per options, not at every re-solve
        if cached[0] is not base or cached[1].fallback != self.resolve_fallback:
            self._resolve_options = (base, dataclasses.replace(base, fallback=self.resolve_fallback))
        opts = self._resolve_options[1]
        self.resolves += 1
        try:
            sol = resolve(problem, guess, opts)
        except Exception:  # noqa: BLE001 - a solver error on the remaining task: keep tracking the current plan
            self.resolve_failures += 1
            return None
        if not sol.success or not np.all(np.isfinite(sol.u)):
            self.resolve_failures += 1
            return None
        return self._make_plan(k, sol)

    def deviation(
        self, x: np.ndarray, k: int, plan: TrackingPlan | None = None, weights: TVLQRWeights | None = None
    ) -> float:
        """Scaled deviation ``d`` of state ``x`` at step ``k`` from the plan (trusted region: ``d <= 1``), with the
        trusted region's scales of ``weights`` (default: this controller's)."""
        plan = self.plan if plan is None else plan
        dx = np.asarray(x, dtype=np.float64) - plan.x[min(max(k - plan.k0, 0), plan.x.shape[0] - 1)]
        w = self.weights if weights is None else weights
        return float(max(np.max(np.abs(dx[:2])) / w.angle_scale, np.max(np.abs(dx[2:])) / w.velocity_scale))

    def act_state(self, x: np.ndarray, k: int, adopt: bool = True, plan: TrackingPlan | None = None) -> float:
        """Torque [N m] (unclipped) at step ``k`` from the true state ``x``; ``adopt`` a re-solved plan.

        ``plan`` defaults to the current plan (the reset plan for a step before the current plan's start).
        """
        if plan is None:
            plan = self.plan if k >= self.plan.k0 else self.root
        if self.resolve and self.deviation(x, k, plan) > 1.0:
            new = self._resolve(plan, k, x)
            if new is not None:
                if adopt:
                    self.plan = new
                return float(new.u[0])  # the optimum re-solved from x: its first control (its gains unused)
        j = min(max(k - plan.k0, 0), plan.u.shape[0] - 1)
        dx = np.asarray(x, dtype=np.float64) - plan.x[j]
        return float(plan.u[j] - plan.K[j] @ dx)

    def state(self, obs: np.ndarray, plan: TrackingPlan | None = None) -> tuple[np.ndarray, int]:
        """The state ``(4,)`` and step (at most N - 1) of one observation ``(18,)``, unwrapped near ``plan``."""
        plan = self.plan if plan is None else plan
        x, k = state_from_obs(np.asarray(obs, dtype=np.float64)[None], self.task.N, plan.x, plan.k0)
        return x[0], int(min(k[0], self.task.N - 1))

    def torques(self, obs: np.ndarray, episode_start: Any = None) -> np.ndarray:
        """Torques ``(n,)`` [N m] (unclipped) for float64 observations ``(n, 18)`` of this task (module docstring)."""
        n = obs.shape[0]
        N = self.task.N
        starts = (
            np.zeros(n, dtype=bool)
            if episode_start is None
            else np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
        )
        k_all = np.minimum(step_index(obs, N), N - 1)
        if n == 1 and (starts[0] or k_all[0] == 0 or k_all[0] < self.plan.k0):
            self.plan = self.root
        u = np.empty(n)
        for i in range(n):
            plan = self.plan if k_all[i] >= self.plan.k0 and not starts[i] else self.root
            x, k = self.state(obs[i], plan)
            u[i] = self.act_state(x, k, adopt=(n == 1), plan=plan)
        return u
