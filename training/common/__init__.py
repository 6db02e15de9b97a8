"""training.common: what every agent, learner and evaluation of :mod:`training` builds on (as SB3's ``common``).

It imports only :mod:`rr_env`, :mod:`expert` and third-party packages, never a module of :mod:`training` above it.

| module | holds |
|--------|-------|
| :mod:`~training.common.spec` | :class:`EnvSpec`: the env settings and tasks an agent or a dataset is made for (passive joint, ``max_torque``, arm, other settings, N and T range), from the env's own config |
| :mod:`~training.common.validation` | validation tasks: training-seed tasks of the sampler to select on |
| :mod:`~training.common.observation` | the observation's columns by name (:data:`rr_env.core.OBS_NAMES`), the step index, the state |
| :mod:`~training.common.agent` | :class:`Agent`: the one batched agent interface |
| :mod:`~training.common.registry` | built-in agents by name, saved agents by kind: :func:`load_agent` |
| :mod:`~training.common.references` | the optimum of a task (J*, u*, the full solution), cold solves cached |
| :mod:`~training.common.rollout` | episodes on the batched vector env (:func:`rollout`), labelled rollouts (:func:`collect`) |
| :mod:`~training.common.demonstrations` | :class:`Demonstrations`: labelled states for imitation |
| :mod:`~training.common.homotopy` | the homotopy class ``(k, s)`` of a passive-elbow motion |
| :mod:`~training.common.io`, :mod:`~training.common.provenance` | atomic writes; git commit and versions |
| :mod:`~training.common.parallel` | a process pool / Ray runner of independent jobs |
| :mod:`~training.common.extras` | the optional dependencies' extras (an ``ImportError`` that names the extra) |
"""

from training.common.agent import Agent, as_task_list
from training.common.demonstrations import Demonstrations
from training.common.references import OptimalReference, optimal_references, solution_from_reference
from training.common.registry import load_agent, make_agent, register_agent, register_agent_kind
from training.common.rollout import EpisodeEnd, Rollout, collect  # (rollout(): training.common.rollout.rollout)
from training.common.spec import EnvSpec, env_spec, passive_of, spec_of

__all__ = [
    "Agent",
    "as_task_list",
    "Demonstrations",
    "OptimalReference",
    "optimal_references",
    "solution_from_reference",
    "load_agent",
    "make_agent",
    "register_agent",
    "register_agent_kind",
    "EpisodeEnd",
    "Rollout",
    "collect",
    "EnvSpec",
    "env_spec",
    "passive_of",
    "spec_of",
]
