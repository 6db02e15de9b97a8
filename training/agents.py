"""The built-in agents and the kinds of saved agents, registered for :func:`training.load_agent`.

```python
agent = training.load_agent("closed-loop-expert", env_id="RRPassiveElbow-v0")   # or a saved agent's directory
agent.reset(tasks)                              # a Task or a list of n Tasks: one episode per task, batched
actions, _ = agent.predict(obs, deterministic=True)   # obs (n, 18) -> actions (n, 1) in [-1, 1]; (18,) -> (1,)
```

Every agent is a :class:`training.common.agent.Agent` (the interface, its observations and actions are
described there).  Built-in agents take the env id (or an :class:`training.common.spec.EnvSpec`) and keyword
settings (``max_torque`` for another torque limit than the env's default).

| name | class | what |
|------|-------|------|
| ``"zero"`` | :class:`ZeroAgent` | zero torque |
| ``"random"`` | :class:`RandomAgent` | uniform actions in [-1, 1] (seeded) |
| ``"open-loop-expert"`` | :class:`training.experts.OpenLoopExpertAgent` | replays the optimal controls u* of a cold expert solve, step by step |
| ``"closed-loop-expert"`` | :class:`training.experts.ClosedLoopExpertAgent` | TVLQR around u*, re-solving outside a trusted region |
| ``"resolving-expert"`` | :class:`training.experts.ResolvingExpertAgent` | re-solves the rest of the task from every state: the optimal feedback u*(x, t) (DAgger's oracle) |

| saved kind (``agent.json``) | loaded by |
|------------------------------|-----------|
| ``"bc"``, ``"dagger"`` | :meth:`training.bc.MLPAgent.load` |
| ``"ppo"`` | :meth:`training.ppo.PPOAgent.load` |

A learner of its own registers its kind with :func:`training.common.registry.register_agent_kind` (an entry
point ``"module:attribute"`` is imported only when such an agent is loaded).  Expert agents take the optimal
references of the evaluator (:meth:`Agent.provide_references`) so that a suite's stored solutions are replayed
instead of solved again.
"""

from __future__ import annotations

import numpy as np

from training.common.agent import Agent, as_task_list
from training.common.observation import step_index
from training.common.registry import load_agent, register_agent, register_agent_kind
from training.common.spec import EnvSpec
from training.experts import ClosedLoopExpertAgent, OpenLoopExpertAgent, ResolvingExpertAgent

__all__ = ["Agent", "ZeroAgent", "RandomAgent", "OpenLoopExpertAgent", "ClosedLoopExpertAgent", "ResolvingExpertAgent",
           "BUILTIN_AGENTS", "SAVED_AGENT_KINDS", "load_agent", "as_task_list", "step_index"]


class ZeroAgent(Agent):
    """Zero torque every step."""

    name = "zero"

    def _act(self, obs, deterministic):
        return np.zeros((len(obs), 1))


class RandomAgent(Agent):
    """Uniform actions in [-1, 1] from ``np.random.default_rng(seed)`` (re-seeded at construction only)."""

    name = "random"

    def __init__(self, env: str | EnvSpec, seed: int = 0, *, max_torque: float | None = None) -> None:
        super().__init__(env, max_torque=max_torque)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def _act(self, obs, deterministic):
        return self.rng.uniform(-1.0, 1.0, (len(obs), 1))

    def describe(self):
        return {**super().describe(), "seed": self.seed}


BUILTIN_AGENTS: dict[str, type[Agent]] = {
    "zero": ZeroAgent, "random": RandomAgent, "open-loop-expert": OpenLoopExpertAgent,
    "closed-loop-expert": ClosedLoopExpertAgent, "resolving-expert": ResolvingExpertAgent,
}
"""The built-in agents by name."""

SAVED_AGENT_KINDS: dict[str, str] = {
    "bc": "training.bc:MLPAgent.load", "dagger": "training.bc:MLPAgent.load", "ppo": "training.ppo:PPOAgent.load",
}
"""Loaders (entry points) of the project's saved-agent kinds."""

for _name, _cls in BUILTIN_AGENTS.items():
    register_agent(_name, _cls)
for _kind, _loader in SAVED_AGENT_KINDS.items():
    register_agent_kind(_kind, _loader)
