"""The handover curve: where an agent loses a task, measured by handing the last ``m`` steps to the re-solving expert.

    from training.handover import handover_curve
    points = handover_curve(agent, "RRPassiveElbow-v0", suite.tasks, suite.references, ms=(0, 1, 2, 4, 8, 16, 32))

For each ``m`` every task is rolled out with the agent's actions for the steps ``0 .. N - m - 1`` and the
:class:`training.agents.experts.ResolvingExpertAgent`'s for the last ``m`` (it re-solves the rest of the task from the
state the agent left, while at least 5 steps remain, then follows that plan with TVLQR feedback); ``m = 0`` is the
agent alone.  A curve that rises at ``m = 1, 2`` says the agent brings the arm close all the way and loses the
final, high-gain correction; one that rises only at large ``m`` says its error is made early, where the passive
elbow's second-order nonholonomy lets it be corrected only along the motion (docs/experiments/handover.md).  The
benchmark draws this curve for every learned agent (``OUT/plots/handover.png``, ``handover`` in each evaluation
file); ``benchmarks/handover.py`` prints it for one agent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from rr_env import Task
from training.agents.experts import ResolvingExpertAgent
from training.common.agent import Agent
from training.common.observation import step_index
from training.common.references import OptimalReference
from training.evaluate import evaluate

__all__ = ["HandoverAgent", "HandoverPoint", "handover_curve", "DEFAULT_HANDOVER"]

DEFAULT_HANDOVER = (0, 1, 2, 4, 8, 16, 32)
"""The numbers of final steps handed over in the benchmark's curves."""


class HandoverAgent(Agent):
    """``agent`` for the steps ``k < N - m`` of each episode, the re-solving expert for the last ``m``."""

    def __init__(self, agent: Agent, m: int) -> None:
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 0:
            raise ValueError(f"m (steps handed over) must be an integer >= 0, got {m!r}")
        super().__init__(agent.spec)
        self.agent, self.m = agent, int(m)
        self.expert = ResolvingExpertAgent(agent.spec)
        self.name = f"{getattr(agent, 'name', 'agent')}+last-{self.m}-resolving-expert"

    def provide_references(self, references: Sequence[OptimalReference]) -> None:
        self.agent.provide_references(references)
        self.expert.provide_references(references)

    def reset(self, task) -> None:
        super().reset(task)
        self.agent.reset(self.tasks)
        self.expert.reset(self.tasks)

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        N = np.array([t.N for t in self.tasks])
        late = step_index(obs, N) >= N - self.m
        a = np.asarray(self.agent.predict(obs, deterministic=deterministic)[0], dtype=np.float64).reshape(-1, 1)
        if late.any():  # the expert follows every row (it keeps its own state per episode)
            a = np.where(late[:, None], self.expert.predict(obs)[0], a)
        return a

    def describe(self) -> dict:
        return {**super().describe(), "name": self.name, "agent": self.agent.describe(), "m": self.m}


@dataclass(frozen=True)
class HandoverPoint:
    """The evaluator's figures with the last ``m`` steps handed to the re-solving expert."""

    m: int
    success: float
    success_3x: float
    median_scaled_error: float
    """Median final error in tolerances (the worst component)."""
    median_J_ratio: float | None
    """Median J/J*_tol over the successes (None if there are none)."""
    median_J_ratio_exact: float | None = None
    """Median J/J* (the exact target's optimum) over the successes."""

    def to_dict(self) -> dict:
        return asdict(self)


def handover_curve(
    agent: Agent,
    env_id: str,
    tasks: Sequence[Task],
    references: Sequence[OptimalReference],
    ms: Sequence[int] = DEFAULT_HANDOVER,
) -> list[HandoverPoint]:
    """One :class:`HandoverPoint` per ``m`` of ``ms`` on ``tasks`` (with their optimal references: J* and the
    expert's warm starts)."""
    if not ms:
        raise ValueError("ms: give at least one number of final steps to hand over")
    out = []
    for m in ms:
        agg = evaluate(HandoverAgent(agent, m), env_id, list(tasks), list(references)).aggregate
        out.append(
            HandoverPoint(
                int(m),
                agg["success_rate"],
                agg["success_rate_3x"],
                (agg["scaled_error"] or {}).get("median", math.nan),
                agg["J_ratio"]["median"] if agg["J_ratio"] else None,
                agg["J_ratio_exact"]["median"] if agg["J_ratio_exact"] else None,
            )
        )
    return out
