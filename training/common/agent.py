"""The one agent interface of :mod:`training`: batched over tasks, SB3's ``predict``, the env's own settings.

```python
agent.reset(tasks)                                    # a Task or a list of n Tasks: one episode per task
actions, _ = agent.predict(obs, deterministic=True)   # obs (n, 18) -> actions (n, 1) in [-1, 1]; (18,) -> (1,)
```

Every controller of the benchmark is an :class:`Agent`: the baselines, the experts, the learned agents.  Row i
of a batch is the episode of ``tasks[i]`` (rows may be at different steps).  ``predict`` follows SB3's signature
(``state`` and ``episode_start`` are accepted and ignored; the second value returned is always None), so an
agent also works with SB3's ``evaluate_policy``.  A subclass implements :meth:`Agent.act` (the policy on a batch of
float32 observations; ``predict`` batches, scales, clips and casts around it); any function ``obs -> action`` is
an agent through :class:`CallableAgent` (``training.load_agent(fn, env_id=...)``).  docs/agents.md walks through
it, with SB3 models of any algorithm, rl-zoo3 runs and one's own row of the benchmark table.

| what | where |
|------|-------|
| the env it acts for | :attr:`Agent.spec` (:class:`training.common.spec.EnvSpec`: env id, passive joint, ``max_torque``, arm, other env settings, N and T range of its tasks); the evaluator refuses an env or tasks that differ |
| where it came from | :attr:`Agent.files` (set by :func:`training.load_agent`: the path and sha256 of the files it was loaded from), :attr:`Agent.spec_assumed` (what was assumed of an ``agent.json`` of an earlier release) |
| observations | the env's raw 18 floats, read by name (:mod:`training.common.observation`); learned agents compute their features |
| the step index | :meth:`Agent.step_index` (from ``time_left_fraction`` and each task's N) |
| actions | the policy's ``a``: ``(n, 1)`` or ``(n,)`` finite real numbers (anything else is an :class:`AgentOutputError`), clipped to [-1, 1] (the rows clipped: :attr:`Agent.last_clipped`), times :attr:`Agent.action_scale` (a lower torque range): the env's normalised torque ``u / max_torque``; :meth:`Agent.actions_from_torques` divides torques [N m] by ``max_torque`` |
| optimal references | :meth:`Agent.provide_references` (the evaluator's, e.g. a suite's stored solves; ignored by default) |
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rr_env import Task
from training.common.observation import as_batch, step_index
from training.common.spec import EnvSpec, env_spec

__all__ = ["Agent", "CallableAgent", "AgentOutputError", "check_actions", "as_task_list"]


class AgentOutputError(ValueError):
    """An agent's actions are not ``(n, 1)`` / ``(n,)`` finite real numbers for ``n`` observations.

    ``rows``: the rows at fault (None: the whole output, e.g. its shape).  The evaluator adds the agent's name,
    the task and the step (``agent``, ``task``, ``step``) and the tasks finished before (``partial``, an
    :class:`training.evaluate.EvalResult`)."""

    def __init__(
        self,
        message: str,
        *,
        rows: Any = None,
        agent: str | None = None,
        task: int | None = None,
        step: int | None = None,
        partial: Any = None,
    ) -> None:
        super().__init__(message)
        self.rows = None if rows is None else [int(r) for r in rows]
        self.agent, self.task, self.step, self.partial = agent, task, step, partial


def _describe_output(a: Any) -> str:
    arr = a if isinstance(a, np.ndarray) else None
    if arr is None:
        try:
            arr = np.asarray(a)
        except Exception:  # noqa: BLE001 - ragged lists and the like
            return type(a).__name__
    return f"{type(a).__name__} of shape {arr.shape} and dtype {arr.dtype}"


def check_actions(a: Any, n: int, *, what: str = "the agent") -> np.ndarray:
    """``a`` as float64 ``(n, 1)`` if it is ``(n, 1)`` or ``(n,)`` finite real numbers (ints or floats, not bools,
    strings, objects or complex numbers); else :class:`AgentOutputError` saying what ``what`` returned."""
    try:
        arr = np.asarray(a)
    except Exception:  # noqa: BLE001 - ragged sequences
        raise AgentOutputError(f"{what} returned {type(a).__name__}, not an array of {n} actions") from None
    kind = arr.dtype.kind
    if kind not in "iuf":
        raise AgentOutputError(
            f"{what} returned {_describe_output(a)}: not real numbers (expected ({n}, 1) or ({n},) floats)"
        )
    if arr.shape not in ((n, 1), (n,)):
        raise AgentOutputError(
            f"{what} returned an array of shape {arr.shape} for {n} observations; expected ({n}, 1) or ({n},)"
        )
    out = arr.astype(np.float64).reshape(n, 1)
    bad = ~np.isfinite(out[:, 0])
    if bad.any():
        rows = np.flatnonzero(bad)
        raise AgentOutputError(
            f"{what} returned {float(out[rows[0], 0])} in row {int(rows[0])}: actions must be finite "
            f"(not finite in {len(rows)} of {n} rows)",
            rows=rows,
        )
    return out


def as_task_list(task: Task | dict | Sequence[Task | dict]) -> list[Task]:
    """A list of Tasks from a Task, a task dict, or a non-empty sequence of either."""
    if isinstance(task, Task):
        return [task]
    if isinstance(task, dict):
        return [Task.from_dict(task)]
    out = [t if isinstance(t, Task) else Task.from_dict(t) for t in task]
    if not out:
        raise ValueError("reset needs at least one task")
    return out


class Agent:
    """Base class: ``reset(tasks)`` before each batch of episodes, ``predict(obs)`` every step (module docstring).

    ``env`` is the env id (its default settings; ``max_torque`` overrides the torque limit) or an
    :class:`EnvSpec`.
    """

    name: str = "agent"
    action_scale: float = 1.0
    """Policy action 1 is env action ``action_scale`` (1: the env's full torque range)."""
    files: dict | None = None
    """``{"path", "sha256", "n_files"}`` of the files it was loaded from (:func:`training.load_agent`), or None."""
    spec_assumed: str | None = None
    """What was assumed of its :attr:`spec` (an ``agent.json`` of an earlier release), or None: recorded."""

    def __init__(self, env: str | EnvSpec, *, max_torque: float | None = None) -> None:
        if isinstance(env, EnvSpec):
            if max_torque is not None and max_torque != env.max_torque:
                raise ValueError(f"max_torque {max_torque!r} contradicts the spec's {env.max_torque:g} N m")
            self.spec = env
        else:
            self.spec = env_spec(env, max_torque=max_torque)
        self.tasks: list[Task] = []
        self.last_clipped = np.zeros(0, dtype=bool)
        """After :meth:`predict`: per row, whether the policy's action lay beyond [-1, 1] and was clipped."""

    @property
    def env_id(self) -> str:
        return self.spec.env_id

    @property
    def passive(self) -> str:
        return self.spec.passive

    @property
    def max_torque(self) -> float:
        return self.spec.max_torque

    def reset(self, task: Task | dict | Sequence[Task | dict]) -> None:
        """Start one episode per task (a Task or a list of n Tasks; then ``predict`` takes ``(n, 18)``)."""
        self.tasks = as_task_list(task)

    def provide_references(self, references: Sequence[Any]) -> None:
        """Optimal references (:class:`training.common.references.OptimalReference`) of the next ``reset``'s tasks;
        ignored by default."""

    def step_index(self, obs: np.ndarray) -> np.ndarray:
        """Control step of each row of ``obs`` (row i an episode of ``tasks[i]``), at most N - 1."""
        N = np.array([t.N for t in self.tasks], dtype=np.int64)
        if len(obs) != len(N):
            raise ValueError(f"reset with {len(N)} tasks but predict got {len(obs)} observations")
        return np.minimum(step_index(obs, N), N - 1)

    def actions_from_torques(self, u: np.ndarray) -> np.ndarray:
        """Env actions for torques ``u`` [N m]: ``u / max_torque`` (not clipped)."""
        return np.asarray(u, dtype=np.float64) / self.max_torque

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        """The policy: actions ``(n, 1)`` or ``(n,)`` (before :attr:`action_scale`) for float32 observations
        ``(n, 18)``, row i an episode of ``tasks[i]``.  What a subclass implements (module docstring)."""
        raise NotImplementedError(f"{type(self).__name__} must implement act(obs, deterministic)")

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Actions ``(n, 1)`` float64 in [-1, 1] for observations ``(n, 18)`` (``(1,)`` float64 for ``(18,)``), and
        None: :meth:`act` on float32 observations (checked: :func:`check_actions`), clipped to [-1, 1] (the rows
        clipped in :attr:`last_clipped`), times :attr:`action_scale`."""
        o, single = as_batch(obs)
        a = check_actions(self.act(o, deterministic), len(o), what=f"{type(self).__name__}.act")
        self.last_clipped = np.abs(a[:, 0]) > 1.0
        a = np.clip(a, -1.0, 1.0)
        if self.action_scale != 1.0:
            a = np.clip(self.action_scale * a, -1.0, 1.0)
        return (a[0] if single else a), None

    def describe(self) -> dict:
        """JSON-able description (name, kind, settings) for result files: with the spec it is made for, the files
        it was loaded from (their sha256) and what was assumed of an earlier release's record."""
        out = {"name": self.name, "env_id": self.env_id, "spec": self.spec.to_dict()}
        if self.files is not None:
            out["files"] = dict(self.files)
        if self.spec_assumed is not None:
            out["spec_assumed"] = self.spec_assumed
        return out


class CallableAgent(Agent):
    """Any function ``obs -> action`` as an :class:`Agent`, e.g. ``CallableAgent("RRPassiveShoulder-v0", policy)``.

    ``fn`` gets float32 observations ``(n, 18)`` (the raw env observation, a batch of n episodes; with
    ``batched=False`` one ``(18,)`` observation per call) and returns the env's actions ``(n, 1)`` or ``(n,)``
    (with ``batched=False``: a number, ``(1,)`` or ``(1, 1)`` per observation) in [-1, 1] (torque /
    ``max_torque``); a returned tuple, as SB3's ``predict`` gives, counts by its first element.  Anything else
    (another shape, a string, a bool, inf, NaN) is an :class:`AgentOutputError`.  It is called once per step for
    the whole batch (``batched=False``: once per row).  ``seed``: the training seed of the policy, recorded in
    its description (:func:`training.score.benchmark_row` takes one evaluation per seed).
    """

    name = "callable"

    def __init__(
        self,
        env: str | EnvSpec,
        fn: Any,
        *,
        batched: bool = True,
        name: str | None = None,
        max_torque: float | None = None,
        seed: int | None = None,
    ) -> None:
        if not callable(fn):
            raise ValueError(f"CallableAgent needs a callable obs -> action, got {type(fn).__name__}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"seed must be an integer (the policy's training seed) or None, got {seed!r}")
        super().__init__(env, max_torque=max_torque)
        self.fn, self.batched = fn, bool(batched)
        self.seed = None if seed is None else int(seed)
        self.name = name or getattr(fn, "__qualname__", None) or getattr(fn, "__name__", None) or type(fn).__name__

    @staticmethod
    def _first(a: Any) -> Any:
        return a[0] if isinstance(a, tuple) else a

    def act(self, obs: np.ndarray, deterministic: bool) -> Any:
        if self.batched:
            return self._first(self.fn(obs))
        rows = []
        for i, o in enumerate(obs):
            a = self._first(self.fn(o))
            try:
                arr = np.asarray(a)
            except Exception:  # noqa: BLE001 - ragged sequences
                arr = np.empty((0,))
            if arr.shape not in ((), (1,), (1, 1)):
                raise AgentOutputError(
                    f"{self.name} (unbatched) returned {_describe_output(a)} for one observation "
                    f"(row {i}); expected a number, (1,) or (1, 1)",
                    rows=[i],
                )
            rows.append(arr.reshape(1))
        return np.concatenate(rows)  # checked by predict (dtype, finite) like a batched output

    def describe(self) -> dict:
        module = getattr(self.fn, "__module__", None)
        return {
            **super().describe(),
            "kind": "callable",
            "callable": f"{module}:{self.name}" if module else self.name,
            **({"seed": self.seed} if self.seed is not None else {}),
        }
