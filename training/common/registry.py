"""Agents by name and saved agents by kind: the table behind :func:`load_agent`, which agents register into.

As Gymnasium registers environments, an agent is registered with an *entry point*: the object itself or the
string ``"module:attribute"``, imported only when the agent is first made (so that a learner's optional
dependencies, e.g. torch, are imported only when one of its agents is loaded).

| table | key | entry point called as | registered with |
|-------|-----|-----------------------|-----------------|
| built-in agents | a name, e.g. ``"zero"`` | ``factory(env, **kwargs)`` -> :class:`training.common.agent.Agent` | :func:`register_agent` |
| saved agents | the ``kind`` of a directory's ``agent.json`` | ``loader(directory)`` -> Agent | :func:`register_agent_kind` |

The project's own agents are registered by :mod:`training.agents` (imported with :mod:`training`).
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any, Callable

from training.common.agent import Agent
from training.common.spec import EnvSpec, bare_env_id

__all__ = ["register_agent", "register_agent_kind", "agent_names", "agent_kinds", "make_agent", "load_agent",
           "resolve_entry_point"]

EntryPoint = Callable[..., Agent] | str

_AGENTS: dict[str, EntryPoint] = {}
_KINDS: dict[str, EntryPoint] = {}


def resolve_entry_point(entry_point: EntryPoint) -> Callable[..., Any]:
    """The callable of an entry point (``"module:attribute.path"`` imported, a callable returned as is)."""
    if callable(entry_point):
        return entry_point
    module, _, attr = str(entry_point).partition(":")
    if not module or not attr:
        raise ValueError(f"an entry point is a callable or 'module:attribute', got {entry_point!r}")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def _check_key(what: str, key: str) -> None:
    if not isinstance(key, str) or not key or "/" in key:
        raise ValueError(f"an agent {what} is a non-empty string without '/', got {key!r}")


def register_agent(name: str, entry_point: EntryPoint) -> None:
    """Register the built-in agent ``name``: ``entry_point(env, **kwargs)`` makes it (``env`` an id or EnvSpec)."""
    _check_key("name", name)
    _AGENTS[name] = entry_point


def register_agent_kind(kind: str, loader: EntryPoint) -> None:
    """Register the saved-agent ``kind``: ``loader(directory)`` loads a directory whose ``agent.json`` has it."""
    _check_key("kind", kind)
    _KINDS[kind] = loader


def agent_names() -> tuple[str, ...]:
    """The registered built-in agents."""
    return tuple(_AGENTS)


def agent_kinds() -> tuple[str, ...]:
    """The registered kinds of saved agents."""
    return tuple(_KINDS)


def make_agent(name: str, env: str | EnvSpec, **kwargs: Any) -> Agent:
    """The built-in agent ``name`` for ``env`` (an env id or an :class:`EnvSpec`); ``kwargs`` go to its factory."""
    if name not in _AGENTS:
        raise ValueError(f"unknown agent {name!r}; built-in agents: {', '.join(_AGENTS)}")
    return resolve_entry_point(_AGENTS[name])(env, **kwargs)


def load_agent(path_or_name: str | Path, env_id: str | EnvSpec | None = None, **kwargs: Any) -> Agent:
    """A built-in agent by name (:func:`agent_names`; needs ``env_id``) or a saved agent from its directory.

    A saved agent's directory holds ``agent.json`` (``{"kind": ..., "env_id": ..., ...}``) and the files of its
    kind (:func:`agent_kinds`); ``env_id``, if given, must be the saved one.  ``kwargs`` go to a built-in's
    factory (e.g. ``max_torque``, ``seed``).
    """
    if isinstance(path_or_name, str) and path_or_name in _AGENTS:
        if env_id is None:
            raise ValueError(f"the built-in agent {path_or_name!r} needs env_id")
        return make_agent(path_or_name, env_id, **kwargs)
    path = Path(path_or_name)
    meta_path = path / "agent.json"
    if not meta_path.is_file():
        raise ValueError(f"{str(path_or_name)!r} is neither a built-in agent ({', '.join(_AGENTS)}) "
                         f"nor a directory with agent.json")
    meta = json.loads(meta_path.read_text())
    if env_id is not None:
        want = env_id.env_id if isinstance(env_id, EnvSpec) else bare_env_id(env_id)
        if meta.get("env_id") != want:
            raise ValueError(f"agent {path} was trained on {meta.get('env_id')!r}, not {want!r}")
    kind = meta.get("kind")
    if kind not in _KINDS:
        raise ValueError(f"{meta_path}: unknown agent kind {kind!r} (known: {', '.join(_KINDS)})")
    agent = resolve_entry_point(_KINDS[kind])(path)
    if isinstance(env_id, EnvSpec):
        agent.spec.require_compatible(env_id, what=f"agent {path}", other_what="the env asked for")
    return agent
