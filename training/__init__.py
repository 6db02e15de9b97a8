"""training: expert datasets, BC / DAgger / PPO agents, and the benchmark against the optimal energy J*.

    import training
    agent = training.load_agent("out/benchmark/agents/RRPassiveElbow-v0/dagger")    # or "closed-loop-expert", env_id=...
    res = training.evaluate_suite(agent, "elbow-heldout")                             # per task J, J*, success, ...
    row = training.score.score(res.to_dict(), name="dagger").row                      # the benchmark table's row

``load_agent`` also takes an SB3 model or ``.zip`` of any algorithm, an rl-zoo3 run directory, ``module:function``
or any function ``obs -> action`` (docs/agents.md); ``save_sb3_agent(model, DIR)`` saves an SB3 model with its
wrappers and ``VecNormalize`` statistics.  ``python -m training`` lists the command lines.

The layers, each importing only the ones below it (as SB3's algorithms import only its ``common``):

| layer | modules |
|-------|---------|
| the benchmark | :mod:`training.benchmark` (configuration, jobs, report, ``python -m training.benchmark``) |
| learners | :mod:`training.bc`, :mod:`training.dagger` (on BC's fit), :mod:`training.ppo` (from scratch, or residual on a saved agent), :mod:`training.plan_library` (the expert's optima and their sensitivities), :mod:`training.plan_network` (a network of plans and gains on a plan library's entries), :mod:`training.suite_refine` (the suites' J* by continuation from plan libraries) |
| agents and evaluation | :mod:`training.agents` (the built-in agents, registered for :func:`load_agent`), :mod:`training.experts` (the expert agents), :mod:`training.evaluate` (the evaluator), :mod:`training.handover` (the handover curve), :mod:`training.wrappers` (reward, observation, action and residual wrappers) |
| data | :mod:`training.datasets` (writing and reading expert datasets), :mod:`training.suites` (held-out suites), :mod:`training.features` (observation features), :mod:`training.plots` |
| :mod:`training.common` | the env spec, the observation table, the agent interface and registry, optimal references, rollouts, demonstrations, command lines, atomic writes, the process pool / Ray runner |
"""

import importlib

from training.common.agent import Agent, AgentOutputError
from training.common.registry import load_agent, register_agent, register_agent_kind
from training.common.spec import EnvSpec, env_spec, training_spec
from rr_env import __version__
from training import agents as _agents  # noqa: F401 - registers the built-in agents and the saved kinds

__all__ = ["Agent", "AgentOutputError", "load_agent", "evaluate_suite", "score", "save_sb3_agent", "register_agent",
           "register_agent_kind", "EnvSpec", "env_spec", "training_spec", "__version__"]

_LAZY = {"evaluate_suite": "training.evaluate", "score": "training.score", "save_sb3_agent": "training.sb3"}
"""Names looked up on first use, in the module that defines them."""


def __getattr__(name: str):
    """``training.evaluate_suite`` (:func:`training.evaluate.evaluate_suite`), the module ``training.score``
    (its :func:`training.score.score`) and ``training.save_sb3_agent`` (:func:`training.sb3.save_sb3_agent`, which
    needs stable-baselines3), looked up on first use: importing the package must not import the modules that run
    as ``python -m training.evaluate`` / ``training.score`` (runpy would then execute them twice)."""
    if name == "score":  # the module (its function is training.score.score)
        return importlib.import_module("training.score")
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'training' has no attribute {name!r}")
