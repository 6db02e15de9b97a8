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
| ``"open-loop-expert"`` | :class:`training.agents.experts.OpenLoopExpertAgent` | replays the optimal controls u* of a cold expert solve, step by step |
| ``"closed-loop-expert"`` | :class:`training.agents.experts.ClosedLoopExpertAgent` | TVLQR around u*, re-solving outside a trusted region |
| ``"resolving-expert"`` | :class:`training.agents.experts.ResolvingExpertAgent` | re-solves the rest of the task from every state: the optimal feedback u*(x, t) (DAgger's oracle) |

| saved kind (``agent.json``) | loaded by |
|------------------------------|-----------|
| ``"bc"``, ``"dagger"`` | :meth:`training.learners.bc.MLPAgent.load` |
| ``"ppo"`` | :meth:`training.learners.ppo.PPOAgent.load` |
| ``"sb3"`` | :func:`training.agents.sb3.load_sb3_dir` (written by :func:`training.agents.sb3.save_sb3_agent`: any SB3 algorithm) |
| ``"neural-plan"`` | :meth:`training.learners.neural_plan.agent.NeuralPlanAgent.load` |

| format | recognised by | loaded by |
|--------|---------------|-----------|
| ``"sb3-zip"`` | a ``.zip`` file | :func:`training.agents.sb3.load_sb3_zip` (one of ``plain_env=``, ``action_scale=``, ``hyperparams=``; ``algo=``, ``vecnormalize=``) |
| ``"rl-zoo3"`` | a directory with ``<env>.zip`` beside ``<env>/config.yml`` | :func:`training.agents.sb3.load_zoo_run` (``best=``) |
| ``"sb3-model"`` | an SB3 model object | :func:`training.agents.sb3.agent_from_model` |

A learner of its own registers its kind with :func:`training.common.registry.register_agent_kind` (an entry
point ``"module:attribute"`` is imported only when such an agent is loaded).  Expert agents take the optimal
references of the evaluator (:meth:`Agent.provide_references`) so that a suite's stored solutions are replayed
instead of solved again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from training.agents.experts import ClosedLoopExpertAgent, OpenLoopExpertAgent, ResolvingExpertAgent
from training.common.agent import Agent
from training.common.registry import register_agent, register_agent_format, register_agent_kind
from training.common.spec import EnvSpec

__all__ = ["ZeroAgent", "RandomAgent", "BUILTIN_AGENTS", "SAVED_AGENT_KINDS", "AGENT_FORMATS"]


class ZeroAgent(Agent):
    """Zero torque every step."""

    name = "zero"

    def act(self, obs, deterministic):
        return np.zeros((len(obs), 1))


class RandomAgent(Agent):
    """Uniform actions in [-1, 1] from ``np.random.default_rng(seed)`` (re-seeded at construction only)."""

    name = "random"

    def __init__(self, env: str | EnvSpec, seed: int = 0, *, max_torque: float | None = None) -> None:
        super().__init__(env, max_torque=max_torque)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs, deterministic):
        return self.rng.uniform(-1.0, 1.0, (len(obs), 1))

    def describe(self):
        return {**super().describe(), "seed": self.seed}


BUILTIN_AGENTS: dict[str, type[Agent]] = {
    "zero": ZeroAgent,
    "random": RandomAgent,
    "open-loop-expert": OpenLoopExpertAgent,
    "closed-loop-expert": ClosedLoopExpertAgent,
    "resolving-expert": ResolvingExpertAgent,
}
"""The built-in agents by name."""

SAVED_AGENT_KINDS: dict[str, str] = {
    "bc": "training.learners.bc:MLPAgent.load",
    "dagger": "training.learners.bc:MLPAgent.load",
    "dart": "training.learners.bc:MLPAgent.load",
    "ppo": "training.learners.ppo:PPOAgent.load",
    "plan-library": "training.learners.plan_library:PlanLibraryAgent.load",
    "plan-network": "training.learners.plan_network:PlanNetworkAgent.load",
    "neural-plan": "training.learners.neural_plan.agent:NeuralPlanAgent.load",
    "ppo-residual": "training.learners.ppo:ResidualPPOAgent.load",
    "sb3": "training.agents.sb3:load_sb3_dir",
}
"""Loaders (entry points) of the project's saved-agent kinds."""


def is_sb3_zip(path: Path) -> bool:
    """A ``.zip`` file (a Stable-Baselines3 model)."""
    return path.suffix == ".zip" and path.is_file()


def is_zoo_run(path: Path) -> bool:
    """An rl-zoo3 run directory: ``<env>.zip`` beside ``<env>/config.yml``."""
    return path.is_dir() and any((path / z.stem / "config.yml").is_file() for z in path.glob("*.zip"))


AGENT_FORMATS: dict[str, tuple] = {
    "sb3-zip": (is_sb3_zip, "training.agents.sb3:load_sb3_zip"),
    "rl-zoo3": (is_zoo_run, "training.agents.sb3:load_zoo_run"),
    "sb3-model": (lambda path: False, "training.agents.sb3:agent_from_model"),
}
"""File formats :func:`load_agent` recognises: a test of the path and the loader's entry point."""

for _name, _cls in BUILTIN_AGENTS.items():
    register_agent(_name, _cls)
for _kind, _loader in SAVED_AGENT_KINDS.items():
    register_agent_kind(_kind, _loader)
for _fmt, (_detect, _loader) in AGENT_FORMATS.items():
    register_agent_format(_fmt, _detect, _loader)
