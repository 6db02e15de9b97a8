"""Agents by name and saved agents by kind: the table behind :func:`load_agent`, which agents register into.

As Gymnasium registers environments, an agent is registered with an *entry point*: the object itself or the
string ``"module:attribute"``, imported only when the agent is first made (so that a learner's optional
dependencies, e.g. torch, are imported only when one of its agents is loaded).

| table | key | entry point called as | registered with |
|-------|-----|-----------------------|-----------------|
| built-in agents | a name, e.g. ``"zero"`` | ``factory(env, **kwargs)`` -> :class:`training.common.agent.Agent` | :func:`register_agent` |
| saved agents | the ``kind`` of a directory's ``agent.json`` | ``loader(directory)`` -> Agent | :func:`register_agent_kind` |
| file formats | a name, with a test ``detect(path) -> bool`` | ``loader(path, env_id, **kwargs)`` -> Agent | :func:`register_agent_format` |

The project's own agents are registered by :mod:`training.agents` (imported with :mod:`training`): the built-ins,
the kinds ``bc``, ``dagger``, ``ppo`` and ``sb3``, and the formats ``sb3-zip`` (a Stable-Baselines3 ``.zip`` of
any algorithm) and ``rl-zoo3`` (an rl-zoo3 run directory).

:func:`load_agent` takes, in this order: an :class:`Agent` (returned as it is); an object with SB3's ``predict``
or any callable ``obs -> action`` (:class:`training.common.agent.CallableAgent`; an SB3 model through the
``"sb3-model"`` loader, its wrappers read from its env); a built-in's name; ``"module:attribute"`` naming one of
these (an :class:`Agent` subclass is built with the env); a directory with ``agent.json``; a path a registered
format detects.  Anything else, a missing or damaged file included, is a ``ValueError`` naming it.  An agent
loaded from files (a saved agent's directory, a ``.zip``, an rl-zoo3 run) carries their digest (:attr:`Agent.files`, :func:`training.common.provenance.files_digest`), which its evaluation records.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from training.common.agent import Agent, CallableAgent
from training.common.io import read_json
from training.common.provenance import files_digest
from training.common.spec import EnvSpec, bare_env_id

__all__ = [
    "register_agent",
    "register_agent_kind",
    "register_agent_format",
    "agent_names",
    "agent_kinds",
    "agent_formats",
    "make_agent",
    "load_agent",
    "resolve_entry_point",
    "read_agent_json",
    "entry_point_like",
]

EntryPoint = Callable[..., Agent] | str

_AGENTS: dict[str, EntryPoint] = {}
_KINDS: dict[str, EntryPoint] = {}
_FORMATS: dict[str, tuple[Callable[[Path], bool], EntryPoint]] = {}
_MODEL_LOADER = "sb3-model"
"""The format whose loader takes an SB3 model object (registered by training.agents)."""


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


def register_agent_format(name: str, detect: Callable[[Path], bool], loader: EntryPoint) -> None:
    """Register a file format: ``detect(path)`` says whether a path is one (cheap, imports nothing heavy);
    ``loader(path, env_id, **kwargs)`` loads it (an entry point, imported when first used)."""
    _check_key("format", name)
    _FORMATS[name] = (detect, loader)


def agent_formats() -> tuple[str, ...]:
    """The registered file formats."""
    return tuple(_FORMATS)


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


def read_agent_json(path: Path) -> dict:
    """The ``agent.json`` of a saved agent's directory; ``ValueError`` naming the file if it is damaged."""
    meta_path = Path(path) / "agent.json"
    meta = read_json(meta_path, "; the directory is damaged or partial")
    if not isinstance(meta, dict) or "kind" not in meta:
        raise ValueError(f"{meta_path}: not an agent description (a JSON object with a 'kind')")
    return meta


def _want(env_id: str | EnvSpec | None) -> str | None:
    if env_id is None:
        return None
    return env_id.env_id if isinstance(env_id, EnvSpec) else bare_env_id(env_id)


def _from_object(obj: Any, env_id: str | EnvSpec | None, kwargs: dict, what: str) -> Agent:
    if isinstance(obj, Agent):
        agent = obj
    elif isinstance(obj, type) and issubclass(obj, Agent):
        if env_id is None:
            raise ValueError(f"{what} is an Agent class: give env_id (--env) to build it")
        agent = obj(env_id, **kwargs)
    elif hasattr(obj, "predict") and hasattr(obj, "get_env") and _MODEL_LOADER in _FORMATS:
        agent = resolve_entry_point(_FORMATS[_MODEL_LOADER][1])(obj, env_id, **kwargs)
    elif callable(obj) or hasattr(obj, "predict"):
        if env_id is None:
            raise ValueError(f"{what} is a function obs -> action: give env_id (--env), the env it acts in")
        fn = obj if callable(obj) and not hasattr(obj, "predict") else obj.predict
        agent = CallableAgent(env_id, fn, **kwargs)
    else:
        raise ValueError(f"{what} is neither an Agent, an SB3 model nor a callable obs -> action")
    return agent


def _checked(agent: Agent, env_id: str | EnvSpec | None, what: str) -> Agent:
    want = _want(env_id)
    if want is not None and agent.env_id != want:
        raise ValueError(f"{what} acts in {agent.env_id!r}, not {want!r}")
    if isinstance(env_id, EnvSpec):
        agent.spec.require_compatible(env_id, what=what, other_what="the env asked for")
    return agent


def entry_point_like(text: str) -> bool:
    """Whether ``text`` reads as ``"module:attribute"`` (and is not an existing path)."""
    module, sep, attr = text.partition(":")
    return (
        bool(sep)
        and bool(module)
        and bool(attr)
        and "/" not in module
        and not Path(text).exists()
        and all(p.isidentifier() for p in module.split(".") + attr.split("."))
    )


_entry_point_like = entry_point_like  # the earlier name


def _with_files(agent: Agent, path: Path | None) -> Agent:
    """``agent`` with :attr:`Agent.files` the digest of ``path`` (its files' sha256), if there is one."""
    if path is not None and path.exists() and agent.files is None:
        agent.files = files_digest(path)
    return agent


def load_agent(path_or_name: Any, env_id: str | EnvSpec | None = None, **kwargs: Any) -> Agent:
    """An agent from whatever describes one (module docstring): a built-in's name (needs ``env_id``), a saved
    agent's directory, an SB3 ``.zip`` of any algorithm, an rl-zoo3 run directory, ``"module:attribute"``, an
    SB3 model, or any callable ``obs -> action`` (needs ``env_id``).

    ``env_id``, if given, must be the env the agent was made for.  ``kwargs`` go to a built-in's factory (e.g.
    ``max_torque``, ``seed``), a format's loader (e.g. ``algo=`` for a ``.zip``) or :class:`CallableAgent`
    (``batched=False``).
    """
    if not isinstance(path_or_name, (str, Path)):
        what = f"the {type(path_or_name).__name__} given"
        return _checked(_from_object(path_or_name, env_id, kwargs, what), env_id, what)
    text = str(path_or_name)
    if isinstance(path_or_name, str) and text in _AGENTS:
        if env_id is None:
            raise ValueError(f"the built-in agent {text!r} needs env_id (--env)")
        return make_agent(text, env_id, **kwargs)
    if isinstance(path_or_name, str) and _entry_point_like(text):
        try:
            obj = resolve_entry_point(text)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"cannot import the agent {text!r}: {type(exc).__name__}: {exc}") from None
        return _checked(_from_object(obj, env_id, kwargs, repr(text)), env_id, repr(text))
    path = Path(path_or_name)
    if path.is_dir() and (path / "agent.json").exists():
        if kwargs:
            raise ValueError(
                f"agent {path} is a saved agent's directory: its agent.json records everything it "
                f"needs, {sorted(kwargs)} are not taken"
            )
        meta = read_agent_json(path)
        want = _want(env_id)
        if want is not None and meta.get("env_id") != want:
            raise ValueError(f"agent {path} was trained on {meta.get('env_id')!r}, not {want!r}")
        kind = meta.get("kind")
        if kind not in _KINDS:
            raise ValueError(f"{path / 'agent.json'}: unknown agent kind {kind!r} (known: {', '.join(_KINDS)})")
        agent = resolve_entry_point(_KINDS[kind])(path)
        return _with_files(_checked(agent, env_id, f"agent {path}"), path)
    for name, (detect, loader) in _FORMATS.items():
        if name != _MODEL_LOADER and detect(path):
            return _with_files(_checked(resolve_entry_point(loader)(path, env_id, **kwargs), env_id, str(path)), path)
    if not path.exists():
        known = ", ".join(_AGENTS)
        raise ValueError(
            f"{text!r} is neither a built-in agent ({known}), 'module:function', nor an existing "
            f"path (a saved agent's directory, an SB3 .zip, an rl-zoo3 run)"
        )
    if path.is_dir():
        raise ValueError(
            f"{path} holds no agent: no agent.json (a saved agent), no SB3 .zip, no rl-zoo3 run "
            f"(<env>.zip beside <env>/config.yml)"
        )
    raise ValueError(f"{path} is not an agent file (an SB3 model is a .zip)")
