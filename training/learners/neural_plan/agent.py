"""The neural plan agent: at ``reset`` the gate picks a branch and its network gives the plan; TVLQR feedback late.

For a task of the family (:mod:`training.atlas.family`) the agent takes the task's key, mirrored into the half
``theta2(0) >= 0`` when it is not there (a key outside the box its atlas was built on is a ``ValueError`` at
``reset``: the networks would extrapolate there), asks the gate for the branch to follow and that branch's network
for the canonical torques ``U`` and final state (its fixed components replaced by the target, known exactly), and
acts as the plan library does (:class:`training.learners.plan_library.TaskPlan`): ``u_k = U_k - K_k (x - X_k)``
with the feedback from step ``feedback_from * N`` on, in the task's frame (the mirror, the base rotation and the time scale
undone).  The feedback's states ``X`` are the plan's own: the env's midpoint map run *backward* from the final
state under ``U`` (exact: the implicit midpoint rule is time-reversible, a backward step is a forward step of the
velocity-reversed state), so they end on the target and are consistent with the torques; ``K`` are the TVLQR
gains along them (:func:`training.atlas.grow.tail_gains`, the closed-loop expert's weights).  No solver runs and
no stored optimum is read while it acts: the plan is two small matrix chains of a fixed set of weights
(:class:`training.learners.neural_plan.model.NeuralPlan`), the feedback a 16-step recursion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rr_env import Task, TaskSampler
from rr_env.integrators import midpoint_step
from rr_env.params import ArmParams
from training.atlas.family import TaskFamily, family_of
from training.atlas.grow import GrowSettings, tail_gains
from training.atlas.store import require_atlas_env
from training.common.agent import Agent
from training.common.registry import read_agent_json
from training.common.spec import EnvSpec, env_spec, saved_spec, training_spec
from training.learners.neural_plan.model import NeuralPlan
from training.learners.plan_library import Prediction, TaskPlan

__all__ = ["NeuralPlanAgent", "KIND", "neural_plan_spec", "plan_tail"]

_REVERSE = np.array([1.0, 1.0, -1.0, -1.0])


def plan_tail(
    fam: TaskFamily, params: ArmParams, N: int, k0: int, p: np.ndarray, U: np.ndarray, x_final: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The canonical states ``X (N + 1 - k0, 4)`` from step ``k0`` to ``N`` of torques ``U`` ending at ``x_final``
    (the midpoint map run backward: ``x_k = R step(R x_{k+1}, u_k)``, ``R`` reversing the velocities) and the
    TVLQR gains ``K (N - k0, 4)`` along them."""
    dt = 1.0 / N
    X = np.empty((N + 1 - k0, 4))
    X[-1] = x_final
    for j in range(N - k0 - 1, -1, -1):
        X[j] = _REVERSE * midpoint_step(params, fam.passive, _REVERSE * X[j + 1], float(U[k0 + j]), dt)
    K = tail_gains(fam, GrowSettings(N=N, k0=k0, params=params), p, X, U)
    return X, K


KIND = "neural-plan"
"""The ``kind`` of a saved neural plan agent (``agent.json``)."""


def neural_plan_spec(env: str | EnvSpec, N: int, meta: dict | None = None) -> EnvSpec:
    """What a neural plan of ``N``-step tasks is made for: the spec its ``agent.json`` records, else ``env`` if it is
    a spec (with that N if it fixes none), else the registered env's default arm and settings and its default
    sampler's tasks with that N (the atlas's family)."""
    if meta is not None and "spec" in meta:
        return saved_spec(meta, "agent.json")[0]
    if isinstance(env, EnvSpec):
        return env if env.N is not None else env.with_N(N)
    return training_spec(env, sampler=TaskSampler(env_spec(env).passive, N=N))


class NeuralPlanAgent(Agent):
    """The neural plan policy (module docstring), acting in ``env`` (an env id: its default arm and settings; or an
    :class:`training.common.spec.EnvSpec`; a saved agent's ``meta`` records its spec).  ``ValueError`` naming both
    if that env's passive joint, arm or N is not the model's (its atlas's): its plans are optimal for that arm only."""

    name = KIND

    def __init__(
        self, model: NeuralPlan, env: str | EnvSpec, feedback_from: float = 0.75, meta: dict | None = None
    ) -> None:
        spec = neural_plan_spec(env, model.N, meta)
        if spec.passive != model.passive:
            raise ValueError(f"a neural plan of the passive {model.passive} cannot act in {spec.env_id}")
        require_atlas_env(
            model.passive, model.params, model.N, spec, what="the neural plan (its atlas)", other_what="the env"
        )
        super().__init__(spec)
        self.model, self.meta = model, dict(meta or {})
        self.family = family_of(model.passive)
        if not 0.0 <= float(feedback_from) <= 1.0:
            raise ValueError(f"feedback_from must lie in [0, 1], got {feedback_from!r}")
        self.feedback_from = float(feedback_from)
        self.feedback_step = int(round(self.feedback_from * model.N))
        self.plans: list[TaskPlan] = []
        self.branches: list[int] = []

    def prediction(self, task: Task) -> tuple[Prediction, int]:
        """The canonical plan of ``task`` as a :class:`training.learners.plan_library.Prediction` and its branch."""
        fam, m = self.family, self.model
        why = fam.covers(task)
        if why is not None:
            raise ValueError(f"task {task.to_dict()} is outside the neural plan's family: {why}")
        if task.N != m.N:
            raise ValueError(f"the neural plan is made for N = {m.N}, the task has N = {task.N}")
        key, sign = fam.half(fam.key(task))
        why = fam.outside(key, m.box)
        if why is not None:
            raise ValueError(
                f"task {task.to_dict()} is outside the box of keys the neural plan was built on, "
                f"{[list(b) for b in m.box]} ({', '.join(fam.key_names)}, mirrored into theta2(0) >= 0): {why}"
            )
        b, U, x_final = m.plan(key)
        p = key + fam.offset(m.windings[b])
        target = fam.problem(p, m.N, self.spec.params).xf
        x_final = np.array([x if v is None else v for x, v in zip(x_final, target)], dtype=np.float64)
        k0 = min(self.feedback_step, m.N - 1)
        X, K = plan_tail(fam, self.spec.params, m.N, k0, p, U, x_final)
        energy = float(np.sum(U * U) / m.N)
        return Prediction(entry=b, sign=sign, p=p, U=U, X=X, K=K, trust=0.0, energy=energy, distance=0.0), b

    def reset(self, task) -> None:
        super().reset(task)
        preds = [self.prediction(t) for t in self.tasks]
        self.plans = [TaskPlan(t, pred) for t, (pred, _) in zip(self.tasks, preds)]
        self.branches = [b for _, b in preds]

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        k = self.step_index(obs)
        N, k0 = self.model.N, min(self.feedback_step, self.model.N - 1)
        out = np.array([plan.torque(obs[i], int(k[i]), N, k0, self.feedback_step) for i, plan in enumerate(self.plans)])
        return self.actions_from_torques(out)

    def describe(self) -> dict:
        return {
            **super().describe(),
            "kind": KIND,
            "branches": len(self.model.windings),
            "pieces": len(self.model.plan_nets),
            "parameters": self.model.parameters,
            "dtype": self.model.dtype,
            "box": [list(b) for b in self.model.box],
            "feedback_from": self.feedback_from,
        }

    def save(self, path: str | Path) -> None:
        """Write ``model.npz`` into directory ``path`` (``agent.json`` is the trainer's)."""
        self.model.save(Path(path) / "model.npz")

    @classmethod
    def load(cls, path: str | Path) -> NeuralPlanAgent:
        """The agent saved in directory ``path``."""
        path = Path(path)
        meta = read_agent_json(path)
        if meta.get("kind") != KIND:
            raise ValueError(f"{path / 'agent.json'}: kind {meta.get('kind')!r}, not {KIND!r}")
        model = NeuralPlan.load(path / "model.npz")
        agent = cls(model, meta["env_id"], float(meta.get("feedback_from", 0.75)), meta)
        agent.spec_assumed = saved_spec(meta, str(path / "agent.json"))[1]
        return agent
