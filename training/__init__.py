"""training: expert datasets, BC / DAgger / PPO agents, and the benchmark against the optimal energy J*.

    import training
    agent = training.load_agent("out/benchmark/agents/RRPassiveElbow-v0/dagger")    # or "closed-loop-expert", env_id=...
    res = training.evaluate_suite(agent, "elbow-heldout")                             # per task J, J*, success, ...
    row = training.score.benchmark_row(res.to_dict(), name="dagger").row               # the benchmark table's row

``load_agent`` also takes an SB3 model or ``.zip`` of any algorithm, an rl-zoo3 run directory, ``module:function``
or any function ``obs -> action`` (docs/agents.md); ``save_sb3_agent(model, DIR)`` saves an SB3 model with its
wrappers and ``VecNormalize`` statistics.  ``python -m training`` lists the command lines.

The layers, each importing only the ones below it (as SB3's algorithms import only its ``common``; the rule is the
import-linter contract of ``pyproject.toml``, checked by ``lint-imports`` in ``make test``): the benchmark
(:mod:`training.benchmark`); the learners (:mod:`training.learners`, DAgger and the plan network above the others);
the agents and their evaluation (:mod:`training.agents`: the built-in and expert agents and SB3 models;
:mod:`training.evaluate`, :mod:`training.score`, :mod:`training.handover`, :mod:`training.wrappers`,
:mod:`training.callbacks`); the data (:mod:`training.datasets`, :mod:`training.suites`, :mod:`training.features`,
:mod:`training.plots`); and :mod:`training.common` (the env spec, the agent interface and registry, optimal
references, rollouts, demonstrations, TVLQR, checkpoints, atomic writes, the process pool / Ray runner).
"""

import importlib

from rr_env import __version__
from training import agents as _agents  # noqa: F401 - registers the built-in agents and the saved kinds
from training.common.agent import Agent, AgentOutputError
from training.common.registry import load_agent, register_agent, register_agent_kind
from training.common.spec import EnvSpec, env_spec, training_spec

__all__ = [
    "Agent",
    "AgentOutputError",
    "load_agent",
    "evaluate_suite",
    "score",
    "save_sb3_agent",
    "register_agent",
    "register_agent_kind",
    "EnvSpec",
    "env_spec",
    "training_spec",
    "__version__",
]

_LAZY = {"evaluate_suite": "training.evaluate", "score": "training.score", "save_sb3_agent": "training.agents.sb3"}
"""Names looked up on first use, in the module that defines them."""


def __getattr__(name: str):
    """``training.evaluate_suite`` (:func:`training.evaluate.evaluate_suite`), the module ``training.score``
    (its :func:`training.score.benchmark_row`) and ``training.save_sb3_agent`` (:func:`training.agents.sb3.save_sb3_agent`, which
    needs stable-baselines3), looked up on first use: importing the package must not import the modules that run
    as ``python -m training.evaluate`` / ``training.score`` (runpy would then execute them twice)."""
    if name == "score":  # the module (its function is training.score.benchmark_row)
        return importlib.import_module("training.score")
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'training' has no attribute {name!r}")
