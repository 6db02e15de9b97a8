"""One agent interface for every controller of the benchmark, and the built-in baselines.

```python
agent = training.load_agent("closed-loop-expert", env_id="RRPassiveElbow-v0")   # or a saved agent's directory
agent.reset(tasks)                              # a Task or a list of n Tasks: one episode per task, batched
actions, _ = agent.predict(obs, deterministic=True)   # obs (n, 18) -> actions (n, 1) in [-1, 1]; (18,) -> (1,)
```

``predict`` follows SB3's signature (``state`` and ``episode_start`` are accepted and ignored; the second value
returned is always None), so an agent also works with SB3's ``evaluate_policy``.  Observations are the env's
raw 18-float observations (learned agents compute their own features); actions are the env's normalised
torque ``u / max_torque`` of the env ``env_id`` with its default ``max_torque``.

| name | class | what |
|------|-------|------|
| ``"zero"`` | :class:`ZeroAgent` | zero torque |
| ``"random"`` | :class:`RandomAgent` | uniform actions in [-1, 1] (seeded) |
| ``"open-loop-expert"`` | :class:`OpenLoopExpertAgent` | replays the optimal controls u* of a cold expert solve, step by step |
| ``"closed-loop-expert"`` | :class:`ClosedLoopExpertAgent` | ``training.experts.ClosedLoopExpert`` (TVLQR around u*, re-solving) |
| ``"resolving-expert"`` | :class:`ResolvingExpertAgent` | re-solves the rest of the task from every state: the optimal feedback u*(x, t) (DAgger's oracle) |
| a directory | BC, DAgger (:mod:`training.bc`), PPO (:mod:`training.ppo`) | a trained agent saved with ``agent.json`` |

Expert agents take the optimal references of the evaluator (:meth:`Agent.provide_references`) so that the
suite's stored solutions are replayed instead of solved again.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rr_env import Task

__all__ = ["Agent", "ZeroAgent", "RandomAgent", "OpenLoopExpertAgent", "ClosedLoopExpertAgent", "ResolvingExpertAgent",
           "BUILTIN_AGENTS",
           "load_agent", "as_task_list", "step_index"]


def as_task_list(task: Task | dict | Sequence[Task | dict]) -> list[Task]:
    """A list of Tasks from a Task, a task dict, or a sequence of either."""
    if isinstance(task, Task):
        return [task]
    if isinstance(task, dict):
        return [Task.from_dict(task)]
    out = []
    for t in task:
        out.append(t if isinstance(t, Task) else Task.from_dict(t))
    if not out:
        raise ValueError("reset needs at least one task")
    return out


def step_index(obs: np.ndarray, N: np.ndarray) -> np.ndarray:
    """Control step k of each observation from its ``time_left_fraction`` (obs[:, 16] = (N - k) / N)."""
    return np.clip(np.asarray(N) - np.rint(np.asarray(obs)[:, 16].astype(np.float64) * N).astype(np.int64), 0, None)


def _batch(obs: Any) -> tuple[np.ndarray, bool]:
    o = np.asarray(obs, dtype=np.float32)
    if o.ndim == 1:
        return o[None], True
    if o.ndim != 2 or o.shape[1] != 18:
        raise ValueError(f"observations must have shape (n, 18) or (18,), got {o.shape}")
    return o, False


class Agent:
    """Base class: ``reset(task)`` before each batch of episodes, ``predict(obs)`` every step."""

    name: str = "agent"

    def __init__(self, env_id: str) -> None:
        from training.suites import passive_of

        self.env_id = env_id.split(":", 1)[-1]
        self.passive = passive_of(self.env_id)
        self.tasks: list[Task] = []

    def reset(self, task: Task | dict | Sequence[Task | dict]) -> None:
        """Start one episode per task (a Task or a list of n Tasks; then ``predict`` takes ``(n, 18)``)."""
        self.tasks = as_task_list(task)

    def provide_references(self, references: Sequence[Any]) -> None:
        """Optimal references (:class:`training.suites.OptimalReference`) of the next ``reset``'s tasks; ignored by default."""

    def _act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        raise NotImplementedError

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Actions ``(n, 1)`` float64 in [-1, 1] for observations ``(n, 18)`` (``(1,)`` for ``(18,)``), and None."""
        o, single = _batch(obs)
        a = np.clip(np.asarray(self._act(o, deterministic), dtype=np.float64).reshape(len(o), 1), -1.0, 1.0)
        return (a[0] if single else a), None

    def describe(self) -> dict:
        """JSON-able description (name, kind, settings) for result files."""
        return {"name": self.name, "env_id": self.env_id}


class ZeroAgent(Agent):
    """Zero torque every step."""

    name = "zero"

    def _act(self, obs, deterministic):
        return np.zeros((len(obs), 1))


class RandomAgent(Agent):
    """Uniform actions in [-1, 1] from ``np.random.default_rng(seed)`` (re-seeded at construction only)."""

    name = "random"

    def __init__(self, env_id: str, seed: int = 0) -> None:
        super().__init__(env_id)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def _act(self, obs, deterministic):
        return self.rng.uniform(-1.0, 1.0, (len(obs), 1))

    def describe(self):
        return {**super().describe(), "seed": self.seed}


def _env_max_torque(env_id: str) -> float:
    import gymnasium as gym

    import rr_env  # noqa: F401

    env = gym.make(env_id)
    mt = float(env.unwrapped.max_torque)
    env.close()
    return mt


class OpenLoopExpertAgent(Agent):
    """Replays u* / max_torque of each task's cold expert solve at the control step read from the observation.

    The solves come from :meth:`provide_references` (the evaluator's, e.g. a suite's stored ones) or else from
    :func:`training.suites.optimal_references` (cold solves, cached in ``cache_dir``).
    """

    name = "open-loop-expert"

    def __init__(self, env_id: str, cache_dir: Path | str | None = None) -> None:
        super().__init__(env_id)
        from training.suites import DEFAULT_CACHE

        self.cache_dir = DEFAULT_CACHE if cache_dir is None else cache_dir
        self.max_torque = _env_max_torque(self.env_id)
        self._given: dict[Task, np.ndarray] = {}
        self._u = np.zeros((0, 1))
        self._N = np.zeros(0, dtype=np.int64)

    def provide_references(self, references):
        self._given = {r.task: np.asarray(r.u_star, dtype=np.float64) for r in references
                       if np.size(r.u_star) == r.task.N}

    def reset(self, task):
        super().reset(task)
        from training.suites import optimal_references

        missing = [t for t in self.tasks if t not in self._given]
        if missing:
            for r in optimal_references(missing, self.env_id, self.cache_dir):
                self._given[r.task] = np.asarray(r.u_star, dtype=np.float64)
        Nmax = max(t.N for t in self.tasks)
        self._u = np.zeros((len(self.tasks), Nmax))
        for i, t in enumerate(self.tasks):
            self._u[i, : t.N] = self._given[t] / self.max_torque
        self._N = np.array([t.N for t in self.tasks], dtype=np.int64)

    def _act(self, obs, deterministic):
        if len(obs) != len(self.tasks):
            raise ValueError(f"reset with {len(self.tasks)} tasks but predict got {len(obs)} observations")
        k = np.minimum(step_index(obs, self._N), self._N - 1)
        return self._u[np.arange(len(obs)), k]


class ClosedLoopExpertAgent(Agent):
    """``training.experts.ClosedLoopExpert`` (the datasets issue) behind the agent interface, one expert per task.

    From any state it acts by TVLQR around the optimal trajectory and re-solves the rest of the task when the
    state leaves the region where TVLQR is reliable (see :mod:`training.experts`).  Each expert is reset with
    the task's full optimal :class:`expert.Solution`: from the provided reference's u* through
    :func:`training.suites.solution_from_reference` (a warm solve, checked against J*), else a cold solve.
    ``kwargs`` go to ``ClosedLoopExpert`` (e.g. ``weights``, ``resolve``).
    """

    name = "closed-loop-expert"

    def __init__(self, env_id: str, **expert_kwargs: Any) -> None:
        super().__init__(env_id)
        from training.experts import ClosedLoopExpert

        self._cls = ClosedLoopExpert
        self._kwargs = expert_kwargs
        self._given: dict[Task, Any] = {}
        self._solutions: dict[Task, Any] = {}
        self._experts: list[Any] = []
        self.last_trusted = np.zeros(0, dtype=bool)
        """After ``predict``: per row, whether the state was inside the expert's trusted region of its (possibly
        just re-solved) plan, i.e. whether the action is TVLQR on an optimal plan and not an extrapolation."""

    def provide_references(self, references):
        self._given = {r.task: r for r in references}

    def solution(self, task: Task):
        """The optimal Solution used for ``task`` (cached per agent)."""
        from training.suites import solution_from_reference

        if task not in self._solutions:
            ref = self._given.get(task)
            if ref is not None and np.size(ref.u_star) == task.N:
                self._solutions[task] = solution_from_reference(ref, self.passive)
            else:
                from expert import Problem, solve

                self._solutions[task] = solve(Problem.from_task(task, self.passive))
        return self._solutions[task]

    def reset(self, task):
        super().reset(task)
        self._experts = []
        for t in self.tasks:
            e = self._cls(self.env_id, **self._kwargs)
            e.reset(t, solution=self.solution(t))
            self._experts.append(e)

    @property
    def resolves(self) -> int:
        """Re-solves of the current batch's experts since the last reset."""
        return int(sum(e.resolves for e in self._experts))

    def _act(self, obs, deterministic):
        from training.experts import state_from_obs

        if len(obs) != len(self._experts):
            raise ValueError(f"reset with {len(self._experts)} tasks but predict got {len(obs)} observations")
        out = np.empty((len(obs), 1))
        trusted = np.empty(len(obs), dtype=bool)
        for i, (e, o) in enumerate(zip(self._experts, obs)):
            out[i, 0] = float(np.asarray(e.predict(o, deterministic=True)[0]).reshape(-1)[0])
            plan = e.plan
            x, k = state_from_obs(o[None], e.task.N, plan.x, plan.k0)
            trusted[i] = e.deviation(x[0], int(min(k[0], e.task.N - 1)), plan) <= 1.0
        self.last_trusted = trusted
        return out


class ResolvingExpertAgent(ClosedLoopExpertAgent):
    """The optimal feedback ``u*(x, t)``: from every state it re-solves the rest of the task and acts by its first
    optimal control (model-predictive, shrinking horizon), so every label is the optimum of the problem posed at
    that state.

    This is the consistent DAgger oracle.  The closed-loop expert's TVLQR, with its running tracking weights,
    acts differently from the optimum off the plan, so its labels and the demonstrations' disagree near the plan
    (measured: one DAgger round with those labels took the passive-shoulder BC agent from 45.5 % to 9.5 % success,
    with this oracle's to 50.5 %; README, "Targets (issue 8)").  Implementation: ``ClosedLoopExpert`` with no
    running weights and a trusted region of ``1e-6`` rad / ``1e-5`` rad/s, so it re-solves (warm-started from the
    previous plan) whenever the state is not on the plan; with fewer than ``MIN_RESOLVE_STEPS`` steps left it acts
    by TVLQR with the terminal weight only around the last re-solved plan.  ``last_trusted`` marks the rows whose
    action is a successful re-solve's, or (in the last steps) TVLQR within the closed-loop expert's default region.
    """

    name = "resolving-expert"
    ANGLE_SCALE = 1e-6
    VELOCITY_SCALE = 1e-5

    def __init__(self, env_id: str, **expert_kwargs: Any) -> None:
        from training.experts import TVLQRWeights

        expert_kwargs.setdefault("weights", TVLQRWeights(q_angle=0.0, q_velocity=0.0, angle_scale=self.ANGLE_SCALE,
                                                         velocity_scale=self.VELOCITY_SCALE))
        super().__init__(env_id, **expert_kwargs)

    def _act(self, obs, deterministic):
        from training.experts import MIN_RESOLVE_STEPS, TVLQRWeights, state_from_obs

        out = super()._act(obs, deterministic)
        default = TVLQRWeights()
        for i, (e, o) in enumerate(zip(self._experts, obs)):
            if self.last_trusted[i]:
                continue
            x, k = state_from_obs(o[None], e.task.N, e.plan.x, e.plan.k0)
            k = int(min(k[0], e.task.N - 1))
            if e.task.N - k < MIN_RESOLVE_STEPS:
                self.last_trusted[i] = e.deviation(x[0], k, e.plan, default) <= 1.0
        return out


def _accepts(fn, name: str) -> bool:
    import inspect

    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


BUILTIN_AGENTS = {"zero": ZeroAgent, "random": RandomAgent, "open-loop-expert": OpenLoopExpertAgent,
                  "closed-loop-expert": ClosedLoopExpertAgent, "resolving-expert": ResolvingExpertAgent}


def load_agent(path_or_name: str | Path, env_id: str | None = None, **kwargs: Any) -> Agent:
    """A built-in agent by name (:data:`BUILTIN_AGENTS`; needs ``env_id``) or a saved agent from its directory.

    A saved agent's directory holds ``agent.json`` (``{"kind": "bc" | "dagger" | "ppo", "env_id": ..., ...}``)
    and the files of its kind; ``env_id``, if given, must match the saved one.  ``kwargs`` go to a built-in's
    constructor.
    """
    if isinstance(path_or_name, str) and path_or_name in BUILTIN_AGENTS:
        if env_id is None:
            raise ValueError(f"the built-in agent {path_or_name!r} needs env_id")
        return BUILTIN_AGENTS[path_or_name](env_id, **kwargs)
    path = Path(path_or_name)
    meta_path = path / "agent.json"
    if not meta_path.is_file():
        raise ValueError(
            f"{str(path_or_name)!r} is neither a built-in agent ({', '.join(BUILTIN_AGENTS)}) "
            f"nor a directory with agent.json"
        )
    meta = json.loads(meta_path.read_text())
    if env_id is not None and meta.get("env_id") != env_id.split(":", 1)[-1]:
        raise ValueError(f"agent {path} was trained on {meta.get('env_id')!r}, not {env_id!r}")
    kind = meta.get("kind")
    if kind in ("bc", "dagger"):
        from training.bc import MLPAgent

        return MLPAgent.load(path)
    if kind == "ppo":
        from training.ppo import PPOAgent

        return PPOAgent.load(path)
    raise ValueError(f"{meta_path}: unknown agent kind {kind!r}")
