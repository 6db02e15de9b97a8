"""What a training run needs to continue exactly where it was: the state of a VecEnv stack and of the RNGs.

A checkpoint of a model alone does not make a resumed run equal an uninterrupted one: the envs are mid-episode
(states, tasks, their task streams' generators), the wrappers carry running sums (``VecNormalize``'s returns and
statistics, a shaped reward's last potential, a monitor's episode returns), and SB3 draws from the global
``random``, NumPy and torch generators.  :func:`env_state` / :func:`restore_env_state` save and restore the
instance attributes of every layer of a VecEnv stack (``layer.venv`` down to the base env); :func:`rng_state` /
:func:`restore_rng_state` the global generators.  Restored into a stack built by the same code, the run
continues bit for bit (tests/training/test_ppo.py kills a run with SIGKILL and compares).
"""

from __future__ import annotations

import copy
import random
from typing import Any

import numpy as np

__all__ = ["env_state", "restore_env_state", "rng_state", "restore_rng_state"]

_SKIP = frozenset({"venv", "class_attributes", "results_writer", "_renderer", "env", "envs", "base_agent"})
"""Attributes that are the stack itself, class data, open files, or an agent acting inside the stack (rebuilt by
its wrapper from the saved tasks: :class:`training.wrappers.VecResidualAction`)."""


def _layers(venv: Any) -> list[Any]:
    out = []
    v = venv
    while v is not None:
        out.append(v)
        v = getattr(v, "venv", None) if "venv" in vars(v) else None
    return out


def env_state(venv: Any) -> list[tuple[str, dict]]:
    """``[(class name, attributes)]`` of every layer of the VecEnv stack ``venv`` (outermost first), copied."""
    return [(type(layer).__name__, copy.deepcopy({k: v for k, v in vars(layer).items() if k not in _SKIP}))
            for layer in _layers(venv)]


def restore_env_state(venv: Any, state: list[tuple[str, dict]]) -> None:
    """Put :func:`env_state`'s attributes back into a stack of the same layers (``ValueError`` if they differ)."""
    layers = _layers(venv)
    names = [type(layer).__name__ for layer in layers]
    if names != [n for n, _ in state]:
        raise ValueError(f"the checkpoint's env stack {[n for n, _ in state]} is not this run's {names}")
    for layer, (_, attrs) in zip(layers, state):
        vars(layer).update(copy.deepcopy(attrs))


def rng_state() -> dict:
    """The states of Python's ``random``, NumPy's global generator and torch's (when torch is imported)."""
    out: dict[str, Any] = {"random": random.getstate(), "numpy": np.random.get_state()}
    try:
        import torch  # optional extra (train)
    except ImportError:  # pragma: no cover - depends on the install
        return out
    out["torch"] = torch.get_rng_state()
    return out


def restore_rng_state(state: dict) -> None:
    """Restore :func:`rng_state`'s generators."""
    random.setstate(state["random"])
    np.random.set_state(state["numpy"])
    if "torch" in state:
        import torch  # optional extra (train)

        torch.set_rng_state(state["torch"])
