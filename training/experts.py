"""The expert agents: the optimal open-loop controls, TVLQR around the optimum, and the re-solving optimal feedback.

```python
from training.experts import ClosedLoopExpertAgent
agent = ClosedLoopExpertAgent("RRPassiveElbow-v0")       # an Agent (training.common.agent): batched over tasks
agent.reset(tasks)                                      # cold default expert.solve per task (or reset(tasks, solutions=...))
actions, _ = agent.predict(obs)                         # obs (n, 18) of the n episodes -> (n, 1) in [-1, 1]
```

| agent | acts by |
|-------|---------|
| :class:`OpenLoopExpertAgent` | u*_k / max_torque of each task's optimum at the control step k read from the observation |
| :class:`ClosedLoopExpertAgent` | TVLQR around each task's optimum, re-solving the rest of the task outside a trusted region (:class:`TVLQRController`) |
| :class:`ResolvingExpertAgent` | the optimum re-solved from every state (DAgger's oracle) |

They are :class:`training.common.agent.Agent` s like every other agent: built for the env they act in
(``max_torque`` from its :class:`training.common.spec.EnvSpec`), reset with one task per row.

## Reading the state from an observation

The observation carries cos/sin of both angles, both velocities and the fraction of time left
(:mod:`training.common.observation`).  The step index is ``k = N - round(N * time_left_fraction)``.  The
velocities are read directly.  An angle is known only modulo 2 pi from ``atan2(sin, cos)``; it is **unwrapped
to the representative closest to the nominal (optimal) angle at step k** (:func:`state_from_obs`).  This is
exact whenever the true angle is within pi of the nominal, which holds for every state the expert is meant to
act from (a state more than pi away from the plan is far outside any tracking regime anyway).

## The closed-loop expert: TVLQR around the optimum, re-solved when far from it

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
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from expert import Problem, Solution, SolverOptions, resolve, solve
from rr_env.integrators import midpoint_jacobians
from rr_env.envs import coerce_task
from rr_env.params import ArmParams
from rr_env.tasks import Task
from training.common.agent import Agent
from training.common.demonstrations import Demonstrations
from training.common.homotopy import motion_class
from training.common.observation import as_batch, state_from_obs, step_index
from training.common.references import DEFAULT_CACHE, OptimalReference, optimal_references, solution_from_reference
from training.common.rollout import collect
from training.common.spec import EnvSpec

__all__ = ["OpenLoopExpertAgent", "ClosedLoopExpertAgent", "ResolvingExpertAgent", "TVLQRController",
           "TVLQRWeights", "Plan", "MIN_RESOLVE_STEPS", "tvlqr_gains", "optimum_gains",
           "terminal_weights",
           "expert_demonstrations"]


# --------------------------------------------------------------------------------------------------------
# TVLQR along the optimum (the midpoint step's Jacobians: rr_env.integrators.midpoint_jacobians)
# --------------------------------------------------------------------------------------------------------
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


def optimum_gains(params: ArmParams, passive: str, solution: Solution, dt: float, weights: TVLQRWeights,
                  tolerances: np.ndarray) -> np.ndarray:
    """TVLQR gains ``K (N, 4)`` along an optimum on the env's midpoint map of step ``dt``, with
    ``Qf = terminal_weight / tol^2`` on the target components the solver imposes (0 on free or implied ones)."""
    x, u = np.asarray(solution.x, dtype=np.float64), np.asarray(solution.u, dtype=np.float64)
    Ak, Bk = midpoint_jacobians(params, passive, x, u, dt)
    return tvlqr_gains(Ak, Bk, dt, terminal_weights(solution, weights, tolerances), weights)


def terminal_weights(solution: Solution, weights: TVLQRWeights, tolerances: np.ndarray) -> np.ndarray:
    """``Qf (4, 4)``: ``terminal_weight / tol^2`` on the target components the solver imposes, 0 on the others."""
    imposed = np.array(solution.problem.solver_fixed, dtype=bool)
    return np.diag(np.where(imposed, weights.terminal_weight / np.asarray(tolerances, dtype=np.float64) ** 2, 0.0))


class Plan:
    """The trajectory a controller tracks from step ``k0``: nominal states ``x (M + 1, 4)``, torques ``u (M,)`` and
    TVLQR gains ``K (M, 4)``, of the optimum ``solution``.

    ``K`` is either given or computed by ``gains()`` when first read: a plan made by a re-solve acts at its first
    step by its first control (it starts at the state it was solved from) and is usually replaced by the next
    re-solve before its gains are needed (the re-solving expert re-solves at every step)."""

    def __init__(self, k0: int, x: np.ndarray, u: np.ndarray, K: np.ndarray | None, solution: Solution,
                 gains: Callable[[], np.ndarray] | None = None) -> None:
        if K is None and gains is None:
            raise ValueError("Plan needs its gains K or a function gains() that computes them")
        self.k0, self.x, self.u, self.solution = k0, x, u, solution
        self._K, self._gains = K, gains

    @property
    def K(self) -> np.ndarray:
        if self._K is None:
            self._K = self._gains()
        return self._K


def _finite_batch(obs: Any) -> tuple[np.ndarray, bool]:
    arr, single = as_batch(obs, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("obs must be finite")
    return arr, single


def _check_solution(task: Task, solution: Any) -> Solution:
    if not isinstance(solution, Solution):
        raise ValueError(f"solution must be an expert.Solution, got {type(solution).__name__}")
    if (solution.problem.N != task.N or not np.allclose(solution.problem.x0, task.x0)
            or abs(solution.problem.T - task.T) > 1e-12 * task.T):
        raise ValueError("solution is not a solution of this task (x0, T or N differ)")
    return solution


_DEFAULT_OPTIONS = SolverOptions()


class TVLQRController:
    """TVLQR on the env's implicit-midpoint map around one task's optimum, re-solving outside the trusted region.

    See the module docstring for the linearisation, the weights, the re-solve criterion and the rows.
    ``resolves`` counts the re-solves since construction (``resolve_failures`` the failed ones).
    """

    def __init__(self, passive: str, task: Task, solution: Solution, *, params: ArmParams,
                 weights: TVLQRWeights, resolve: bool, resolve_fallback: bool, tolerances: np.ndarray,
                 solver_options: SolverOptions | None) -> None:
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

    def _make_plan(self, k0: int, solution: Solution) -> Plan:
        x, u = np.asarray(solution.x, dtype=np.float64), np.asarray(solution.u, dtype=np.float64)

        def gains() -> np.ndarray:
            return optimum_gains(self.params, self.passive, solution, self.task.dt, self.weights, self.tolerances)

        return Plan(k0, x, u, None, solution, gains)

    def _resolve(self, plan: Plan, k: int, x: np.ndarray) -> Plan | None:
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

    def deviation(self, x: np.ndarray, k: int, plan: Plan | None = None,
                  weights: TVLQRWeights | None = None) -> float:
        """Scaled deviation ``d`` of state ``x`` at step ``k`` from the plan (trusted region: ``d <= 1``), with the
        trusted region's scales of ``weights`` (default: this controller's)."""
        plan = self.plan if plan is None else plan
        dx = np.asarray(x, dtype=np.float64) - plan.x[min(max(k - plan.k0, 0), plan.x.shape[0] - 1)]
        w = self.weights if weights is None else weights
        return float(max(np.max(np.abs(dx[:2])) / w.angle_scale, np.max(np.abs(dx[2:])) / w.velocity_scale))

    def act_state(self, x: np.ndarray, k: int, adopt: bool = True, plan: Plan | None = None) -> float:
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

    def state(self, obs: np.ndarray, plan: Plan | None = None) -> tuple[np.ndarray, int]:
        """The state ``(4,)`` and step (at most N - 1) of one observation ``(18,)``, unwrapped near ``plan``."""
        plan = self.plan if plan is None else plan
        x, k = state_from_obs(np.asarray(obs, dtype=np.float64)[None], self.task.N, plan.x, plan.k0)
        return x[0], int(min(k[0], self.task.N - 1))

    def torques(self, obs: np.ndarray, episode_start: Any = None) -> np.ndarray:
        """Torques ``(n,)`` [N m] (unclipped) for float64 observations ``(n, 18)`` of this task (module docstring)."""
        n = obs.shape[0]
        N = self.task.N
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.broadcast_to(
            np.asarray(episode_start, dtype=bool), (n,))
        k_all = np.minimum(step_index(obs, N), N - 1)
        if n == 1 and (starts[0] or k_all[0] == 0 or k_all[0] < self.plan.k0):
            self.plan = self.root
        u = np.empty(n)
        for i in range(n):
            plan = self.plan if k_all[i] >= self.plan.k0 and not starts[i] else self.root
            x, k = self.state(obs[i], plan)
            u[i] = self.act_state(x, k, adopt=(n == 1), plan=plan)
        return u


def _float32_actions(u: np.ndarray, max_torque: float) -> np.ndarray:
    """``clip(u / max_torque)`` rounded to float32, the env's action dtype, as ``(n, 1)``."""
    return np.clip(np.asarray(u) / max_torque, -1.0, 1.0).astype(np.float32).reshape(-1, 1)


# --------------------------------------------------------------------------------------------------------
# The expert agents
# --------------------------------------------------------------------------------------------------------
class OpenLoopExpertAgent(Agent):
    """Replays u* / max_torque of each task's cold expert solve at the control step read from the observation.

    The solves come from :meth:`provide_references` (the evaluator's, e.g. a suite's stored ones), from
    ``reset(tasks, solutions=...)``, or else from :func:`training.common.references.optimal_references` (cold
    solves, cached in ``cache_dir``).
    """

    name = "open-loop-expert"

    def __init__(self, env: str | EnvSpec, *, max_torque: float | None = None,
                 cache_dir: str | None = None) -> None:
        super().__init__(env, max_torque=max_torque)
        other = self.spec.reference_mismatch()
        if other:
            raise ValueError(f"the open-loop expert replays optima of {self.env_id}'s default arm and discretisation, "
                             f"not of {self.spec.describe()} ({'; '.join(other)}): use the closed-loop expert with "
                             f"that env's spec")
        self.cache_dir = DEFAULT_CACHE if cache_dir is None else cache_dir
        self._given: dict[Task, np.ndarray] = {}
        self._u = np.zeros((0, 1))

    def provide_references(self, references: Sequence[OptimalReference]) -> None:
        self._given = {r.task: np.asarray(r.u_star, dtype=np.float64) for r in references
                       if np.size(r.u_star) == r.task.N}

    def reset(self, task, solutions: Sequence[Solution] | None = None) -> None:
        """Start one episode per task; ``solutions`` (one ``expert.Solution`` per task) give u* directly."""
        super().reset(task)
        if solutions is not None:
            if len(solutions) != len(self.tasks):
                raise ValueError(f"{len(solutions)} solutions for {len(self.tasks)} tasks")
            for t, s in zip(self.tasks, solutions):
                self._given[t] = np.asarray(_check_solution(t, s).u, dtype=np.float64)
        missing = [t for t in self.tasks if t not in self._given]
        if missing:
            for r in optimal_references(missing, self.env_id, self.cache_dir):
                self._given[r.task] = np.asarray(r.u_star, dtype=np.float64)
        self._u = np.zeros((len(self.tasks), max(t.N for t in self.tasks)))
        for i, t in enumerate(self.tasks):
            self._u[i, : t.N] = self.actions_from_torques(self._given[t])

    def act(self, obs, deterministic):
        return self._u[np.arange(len(obs)), self.step_index(obs)]


class ClosedLoopExpertAgent(Agent):
    """TVLQR around each task's optimum, re-solving the rest of the task outside the trusted region (module docstring).

    Each task's :class:`TVLQRController` starts from the task's full optimal :class:`expert.Solution`: from
    ``reset(tasks, solutions=...)``, else from the provided reference's u* through
    :func:`training.common.references.solution_from_reference` (a warm solve, checked against J*), else a cold
    solve.  ``angle_tol`` / ``velocity_tol`` are the env's success tolerances (the terminal weight's scale).
    """

    name = "closed-loop-expert"

    def __init__(self, env: str | EnvSpec, *, max_torque: float | None = None, params: ArmParams | None = None,
                 solver_options: SolverOptions | None = None, weights: TVLQRWeights = TVLQRWeights(),
                 resolve: bool = True, resolve_fallback: bool = False, angle_tol: float = 1e-2,
                 velocity_tol: float = 1e-2) -> None:
        super().__init__(env, max_torque=max_torque)
        if params is not None:  # the arm is the spec's: one setting, in one place
            if not isinstance(params, ArmParams):
                raise ValueError(f"params must be an rr_env.ArmParams, got {type(params).__name__}")
            if isinstance(env, EnvSpec) and params != env.params:
                raise ValueError(f"params {params} contradict the spec's arm {env.params}")
            self.spec = dataclasses.replace(self.spec, params=params)
        if not isinstance(weights, TVLQRWeights):
            raise ValueError(f"weights must be a TVLQRWeights, got {type(weights).__name__}")
        self.params = self.spec.params
        self.solver_options = solver_options
        self.weights, self.resolve, self.resolve_fallback = weights, bool(resolve), bool(resolve_fallback)
        self.tolerances = np.array([angle_tol, angle_tol, velocity_tol, velocity_tol], dtype=np.float64)
        self._given: dict[Task, OptimalReference] = {}
        self._solutions: dict[Task, Solution] = {}
        self.controllers: list[TVLQRController] = []
        self.last_trusted = np.zeros(0, dtype=bool)
        """After ``predict``: per row, whether the state was inside the expert's trusted region of its (possibly
        just re-solved) plan, i.e. whether the action is TVLQR on an optimal plan and not an extrapolation."""

    def provide_references(self, references: Sequence[OptimalReference]) -> None:
        self._given = {r.task: r for r in references}

    def solution(self, task: Task) -> Solution:
        """The optimal Solution used for ``task`` (cached per agent)."""
        if task not in self._solutions:
            ref = self._given.get(task)
            if ref is not None and np.size(ref.u_star) == task.N and self.params == ArmParams():
                self._solutions[task] = solution_from_reference(ref, self.passive)  # (references: the default arm)
            else:
                self._solutions[task] = solve(Problem.from_task(task, self.passive, self.params))
        return self._solutions[task]

    def controller(self, task: Task, solution: Solution) -> TVLQRController:
        """A fresh controller of ``task`` around ``solution``."""
        task = coerce_task(task, self.passive, self.params)
        return TVLQRController(self.passive, task, _check_solution(task, solution), params=self.params,
                               weights=self.weights, resolve=self.resolve, resolve_fallback=self.resolve_fallback,
                               tolerances=self.tolerances, solver_options=self.solver_options)

    def reset(self, task, solutions: Sequence[Solution] | None = None) -> None:
        """Start one episode per task; ``solutions`` (one ``expert.Solution`` per task) are used as the optima."""
        super().reset(task)
        if solutions is not None and len(solutions) != len(self.tasks):
            raise ValueError(f"{len(solutions)} solutions for {len(self.tasks)} tasks")
        self.controllers = [self.controller(t, self.solution(t) if solutions is None else solutions[i])
                            for i, t in enumerate(self.tasks)]

    @property
    def resolves(self) -> int:
        """Re-solves of the current batch's controllers since the last reset."""
        return int(sum(c.resolves for c in self.controllers))

    def act(self, obs, deterministic):
        if len(obs) != len(self.controllers):
            raise ValueError(f"reset with {len(self.controllers)} tasks but predict got {len(obs)} observations")
        out = np.empty((len(obs), 1))
        trusted = np.empty(len(obs), dtype=bool)
        for i, (c, o) in enumerate(zip(self.controllers, obs)):
            row = np.asarray(o, dtype=np.float64)[None]
            if not np.all(np.isfinite(row)):
                raise ValueError("obs must be finite")
            out[i, 0] = float(_float32_actions(c.torques(row), self.max_torque)[0, 0])
            x, k = c.state(o)
            trusted[i] = c.deviation(x, k, c.plan) <= 1.0
        self.last_trusted = trusted
        return out


class ResolvingExpertAgent(ClosedLoopExpertAgent):
    """The optimal feedback ``u*(x, t)``: from every state it re-solves the rest of the task and acts by its first
    optimal control (model-predictive, shrinking horizon), so every label is the optimum of the problem posed at
    that state.

    This is the consistent DAgger oracle.  The closed-loop expert's TVLQR, with its running tracking weights,
    acts differently from the optimum off the plan, so its labels and the demonstrations' disagree near the plan
    (measured: one DAgger round with those labels took the passive-shoulder BC agent from 45.5 % to 9.5 % success,
    with this oracle's to 50.5 %; README, "Targets").  Implementation: the closed-loop expert with no running
    weights and a trusted region of ``1e-6`` rad / ``1e-5`` rad/s, so it re-solves (warm-started from the
    previous plan) whenever the state is not on the plan; with fewer than ``MIN_RESOLVE_STEPS`` steps left it acts
    by TVLQR with the terminal weight only around the last re-solved plan.  ``last_trusted`` marks the rows whose
    action is a successful re-solve's, or (in the last steps) TVLQR within the closed-loop expert's default region.
    """

    name = "resolving-expert"
    ANGLE_SCALE = 1e-6
    VELOCITY_SCALE = 1e-5
    last_in_class: np.ndarray
    """After ``predict``: per row, whether the label belongs to a motion in the homotopy class ``(k, s)`` of the
    task's optimum (:attr:`last_classes` equal to :attr:`root_classes`, or not judged); always True on the passive
    shoulder."""
    last_classes: list
    """After ``predict``: per row, the class ``(k, s)`` (:func:`training.common.homotopy.motion_class`) of the
    label's motion -- the states visited since the reset, then the current plan -- on the passive elbow; None
    where it is not judged (the passive shoulder, or a batch started mid-episode)."""
    root_classes: list
    """Per task of the last reset, the class of its optimum (None on the passive shoulder)."""

    def __init__(self, env: str | EnvSpec, *, max_torque: float | None = None, params: ArmParams | None = None,
                 solver_options: SolverOptions | None = None, weights: TVLQRWeights | None = None,
                 resolve: bool = True, resolve_fallback: bool = False, angle_tol: float = 1e-2,
                 velocity_tol: float = 1e-2) -> None:
        if weights is None:
            weights = TVLQRWeights(q_angle=0.0, q_velocity=0.0, angle_scale=self.ANGLE_SCALE,
                                   velocity_scale=self.VELOCITY_SCALE)
        super().__init__(env, max_torque=max_torque, params=params, solver_options=solver_options, weights=weights,
                         resolve=resolve, resolve_fallback=resolve_fallback, angle_tol=angle_tol,
                         velocity_tol=velocity_tol)

    def reset(self, task, solutions: Sequence[Solution] | None = None) -> None:
        super().reset(task, solutions)
        elbow = self.passive == "elbow"
        self._visited = [np.full((c.task.N + 1, 4), np.nan) for c in self.controllers]
        self.root_classes = [motion_class(c.root.x, c.root.x[-1, 0]) if elbow else None for c in self.controllers]
        self.last_classes = [None] * len(self.controllers)
        self.last_in_class = np.ones(len(self.controllers), dtype=bool)

    def act(self, obs, deterministic):
        out = super().act(obs, deterministic)
        default = TVLQRWeights()
        elbow = self.passive == "elbow"
        classes: list = [None] * len(obs)
        in_class = np.ones(len(obs), dtype=bool)
        for i, (c, o) in enumerate(zip(self.controllers, obs)):
            if self.last_trusted[i] and not elbow:
                continue
            x, k = c.state(o)
            if elbow:
                classes[i] = self._label_class(i, c, x, k)
                in_class[i] = classes[i] is None or classes[i] == self.root_classes[i]
            if not self.last_trusted[i] and c.task.N - k < MIN_RESOLVE_STEPS:
                self.last_trusted[i] = c.deviation(x, k, c.plan, default) <= 1.0
        self.last_classes, self.last_in_class = classes, in_class
        return out

    def _label_class(self, i: int, c: TVLQRController, x: np.ndarray, k: int) -> tuple[int, int] | None:
        """The class of row ``i``'s label at step ``k`` (:attr:`last_classes`), recording its state ``x``."""
        visited = self._visited[i]
        visited[k] = x
        plan = c.plan if k >= c.plan.k0 else c.root
        path = np.vstack([visited[: k + 1], plan.x[k - plan.k0 + 1:]])
        if not np.all(np.isfinite(path)):  # a step not seen (a batch started mid-episode): no judgement
            return None
        return motion_class(path, c.root.x[-1, 0])


def expert_demonstrations(env: str | EnvSpec, references: Sequence[OptimalReference]) -> Demonstrations:
    """Expert demonstrations by stepping the env with each reference's u* (what a generated dataset holds)."""
    agent = OpenLoopExpertAgent(env)
    return collect(agent.spec, [r.task for r in references], agent, agent, beta=1.0, references=references)
