"""The expert agents: the optimal open-loop controls, TVLQR around the optimum, and the re-solving optimal feedback.

```python
from training.agents.experts import ClosedLoopExpertAgent
agent = ClosedLoopExpertAgent("RRPassiveElbow-v0")       # an Agent (training.common.agent): batched over tasks
agent.reset(tasks)                                      # cold default expert.solve per task (or reset(tasks, solutions=...))
actions, _ = agent.predict(obs)                         # obs (n, 18) of the n episodes -> (n, 1) in [-1, 1]
```

| agent | acts by |
|-------|---------|
| :class:`OpenLoopExpertAgent` | u*_k / max_torque of each task's optimum at the control step k read from the observation |
| :class:`ClosedLoopExpertAgent` | TVLQR around each task's optimum, re-solving the rest of the task outside a trusted region (:class:`training.common.tvlqr.TVLQRController`) |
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

## The closed-loop expert

TVLQR around each task's optimum, re-solving the rest of the task outside a trusted region: the
controller, its weights and its re-solve criterion are :mod:`training.common.tvlqr`'s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from expert import Problem, Solution, SolverOptions, solve
from rr_env.envs import coerce_task
from rr_env.params import ArmParams
from rr_env.tasks import Task
from training.common.agent import Agent
from training.common.demonstrations import Demonstrations
from training.common.homotopy import motion_class
from training.common.references import DEFAULT_CACHE, OptimalReference, optimal_references, solution_from_reference
from training.common.rollout import collect
from training.common.spec import EnvSpec
from training.common.tvlqr import MIN_RESOLVE_STEPS, TVLQRController, TVLQRWeights

__all__ = ["OpenLoopExpertAgent", "ClosedLoopExpertAgent", "ResolvingExpertAgent", "expert_demonstrations"]


# --------------------------------------------------------------------------------------------------------
# TVLQR along the optimum (the midpoint step's Jacobians: rr_env.integrators.midpoint_jacobians)
# --------------------------------------------------------------------------------------------------------


def _check_solution(task: Task, solution: Any) -> Solution:
    if not isinstance(solution, Solution):
        raise ValueError(f"solution must be an expert.Solution, got {type(solution).__name__}")
    if (
        solution.problem.N != task.N
        or not np.allclose(solution.problem.x0, task.x0)
        or abs(solution.problem.T - task.T) > 1e-12 * task.T
    ):
        raise ValueError("solution is not a solution of this task (x0, T or N differ)")
    return solution


def _check_tol(name: str, value: Any) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.floating, np.integer))
        or not 0 < value < np.inf
    ):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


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

    def __init__(self, env: str | EnvSpec, *, max_torque: float | None = None, cache_dir: str | None = None) -> None:
        super().__init__(env, max_torque=max_torque)
        other = self.spec.reference_mismatch()
        if other:
            raise ValueError(
                f"the open-loop expert replays optima of {self.env_id}'s default arm and discretisation, "
                f"not of {self.spec.describe()} ({'; '.join(other)}): use the closed-loop expert with "
                f"that env's spec"
            )
        self.cache_dir = DEFAULT_CACHE if cache_dir is None else cache_dir
        self._given: dict[Task, np.ndarray] = {}
        self._u = np.zeros((0, 1))

    def provide_references(self, references: Sequence[OptimalReference]) -> None:
        self._given = {
            r.task: np.asarray(r.u_star, dtype=np.float64) for r in references if np.size(r.u_star) == r.task.N
        }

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

    Each task's :class:`training.common.tvlqr.TVLQRController` starts from the task's full optimal :class:`expert.Solution`: from
    ``reset(tasks, solutions=...)``, else from the provided reference's u* through
    :func:`training.common.references.solution_from_reference` (a warm solve, checked against J*), else a cold
    solve.  ``angle_tol`` [rad] / ``velocity_tol`` [rad/s] scale the terminal weight: by default the spec's env
    success tolerances (``EnvSpec.config``).
    """

    name = "closed-loop-expert"

    def __init__(
        self,
        env: str | EnvSpec,
        *,
        max_torque: float | None = None,
        params: ArmParams | None = None,
        solver_options: SolverOptions | None = None,
        weights: TVLQRWeights = TVLQRWeights(),
        resolve: bool = True,
        resolve_fallback: bool = False,
        angle_tol: float | None = None,
        velocity_tol: float | None = None,
    ) -> None:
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
        config = self.spec.config  # the env's tolerances unless given: one setting, in one place
        angle_tol = config.angle_tol if angle_tol is None else _check_tol("angle_tol", angle_tol)
        velocity_tol = config.velocity_tol if velocity_tol is None else _check_tol("velocity_tol", velocity_tol)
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
        return TVLQRController(
            self.passive,
            task,
            _check_solution(task, solution),
            params=self.params,
            weights=self.weights,
            resolve=self.resolve,
            resolve_fallback=self.resolve_fallback,
            tolerances=self.tolerances,
            solver_options=self.solver_options,
        )

    def reset(self, task, solutions: Sequence[Solution] | None = None) -> None:
        """Start one episode per task; ``solutions`` (one ``expert.Solution`` per task) are used as the optima."""
        super().reset(task)
        if solutions is not None and len(solutions) != len(self.tasks):
            raise ValueError(f"{len(solutions)} solutions for {len(self.tasks)} tasks")
        self.controllers = [
            self.controller(t, self.solution(t) if solutions is None else solutions[i])
            for i, t in enumerate(self.tasks)
        ]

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

    def __init__(
        self,
        env: str | EnvSpec,
        *,
        max_torque: float | None = None,
        params: ArmParams | None = None,
        solver_options: SolverOptions | None = None,
        weights: TVLQRWeights | None = None,
        resolve: bool = True,
        resolve_fallback: bool = False,
        angle_tol: float | None = None,
        velocity_tol: float | None = None,
    ) -> None:
        if weights is None:
            weights = TVLQRWeights(
                q_angle=0.0, q_velocity=0.0, angle_scale=self.ANGLE_SCALE, velocity_scale=self.VELOCITY_SCALE
            )
        super().__init__(
            env,
            max_torque=max_torque,
            params=params,
            solver_options=solver_options,
            weights=weights,
            resolve=resolve,
            resolve_fallback=resolve_fallback,
            angle_tol=angle_tol,
            velocity_tol=velocity_tol,
        )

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
        path = np.vstack([visited[: k + 1], plan.x[k - plan.k0 + 1 :]])
        if not np.all(np.isfinite(path)):  # a step not seen (a batch started mid-episode): no judgement
            return None
        return motion_class(path, c.root.x[-1, 0])


def expert_demonstrations(env: str | EnvSpec, references: Sequence[OptimalReference]) -> Demonstrations:
    """Expert demonstrations by stepping the env with each reference's u* (what a generated dataset holds)."""
    agent = OpenLoopExpertAgent(env)
    return collect(agent.spec, [r.task for r in references], agent, agent, beta=1.0, references=references)
