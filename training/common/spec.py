"""What an agent, a dataset and an evaluation take from the env they run on, worked out in one place.

An agent's actions are torques divided by the env's ``max_torque`` for the env's actuated joint, on tasks of the
control steps it was made for; a dataset's actions are the same.  :class:`EnvSpec` holds exactly these
settings, read from the env's own config (:class:`rr_env.core.EnvConfig`, built from the registered and the
given ``gym.make`` keyword arguments, as the env builds it), and :meth:`EnvSpec.require_compatible` refuses to
run one thing on another that differs in any of them.

| field | meaning | unit | source |
|-------|---------|------|--------|
| ``env_id`` | registered id (a ``"rr_env:"`` prefix dropped) | - | the caller |
| ``passive`` | ``"elbow"`` or ``"shoulder"`` | - | the id's registered ``kwargs`` |
| ``max_torque`` | torque at action 1 | N m | the env's ``EnvConfig`` (registered kwargs, then the given ones) |
| ``N`` | control steps per task it is made for; None: any (each task has its own) | - | a dataset's tasks |

```python
spec = env_spec("RRPassiveElbow-v0", max_torque=200.0)       # what gym.make("RRPassiveElbow-v0", max_torque=200) runs
spec_of(gym.make("RRPassiveElbow-v0"))                         # of an env (or vector env) that exists
agent_spec.require_compatible(spec, what="the agent", other="the env")   # ValueError naming the setting
```
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

import rr_env
from rr_env.core import EnvConfig

__all__ = ["EnvSpec", "env_spec", "env_config", "spec_of", "passive_of", "bare_env_id"]

_CONFIG_FIELDS = frozenset(f.name for f in dataclasses.fields(EnvConfig))
_NOT_SETTINGS = frozenset({"task", "sampler", "render_mode", "autoreset_mode"})
"""``gym.make`` keyword arguments that choose tasks or rendering, not how the env acts."""


def bare_env_id(env_id: str) -> str:
    """``env_id`` without a ``"module:"`` prefix (``"rr_env:RRPassiveElbow-v0"`` -> ``"RRPassiveElbow-v0"``)."""
    if not isinstance(env_id, str):
        raise ValueError(f"env id must be a string, got {env_id!r}")
    return env_id.split(":", 1)[-1]


def _registered_kwargs(env_id: str) -> dict[str, Any]:
    ids = sorted(rr_env.ENV_IDS.values())
    try:
        spec = gym.spec(env_id)
    except Exception as exc:  # noqa: BLE001 - gymnasium raises several error types for unknown ids
        raise ValueError(f"unknown env id {env_id!r}; registered rr_env ids: {ids}") from exc
    kwargs = dict(spec.kwargs or {})
    if kwargs.get("passive") not in ("elbow", "shoulder"):
        raise ValueError(f"unknown env id {env_id!r}: not an rr_env environment (rr_env ids: {ids})")
    return kwargs


def passive_of(env_id: str) -> str:
    """``"elbow"`` or ``"shoulder"`` for a registered rr_env id (with or without the ``rr_env:`` prefix)."""
    return _registered_kwargs(bare_env_id(env_id))["passive"]


@dataclass(frozen=True)
class EnvSpec:
    """The env settings an agent's or a dataset's actions depend on (module docstring)."""

    env_id: str
    """Registered rr_env id."""
    passive: str
    """The passive joint, ``"elbow"`` or ``"shoulder"``."""
    max_torque: float
    """Torque at action 1 [N m]."""
    N: int | None = None
    """Control steps per task it is made for (None: any)."""

    def __post_init__(self) -> None:
        if self.passive not in ("elbow", "shoulder"):
            raise ValueError(f"EnvSpec.passive must be 'elbow' or 'shoulder', got {self.passive!r}")
        mt = self.max_torque
        if isinstance(mt, bool) or not isinstance(mt, (int, float)) or not math.isfinite(mt) or mt <= 0:
            raise ValueError(f"max_torque must be a positive number [N m], got {mt!r}")
        object.__setattr__(self, "max_torque", float(mt))
        if self.N is not None:
            if isinstance(self.N, bool) or int(self.N) != self.N or self.N < 1:
                raise ValueError(f"EnvSpec.N must be a positive integer or None, got {self.N!r}")
            object.__setattr__(self, "N", int(self.N))

    @classmethod
    def from_config(cls, env_id: str, config: EnvConfig, N: int | None = None) -> "EnvSpec":
        """The spec of an env with the settings ``config`` (an :class:`rr_env.core.EnvConfig`)."""
        return cls(bare_env_id(env_id), config.passive, config.max_torque, N)

    def with_N(self, N: int | None) -> "EnvSpec":
        """This spec for tasks of ``N`` control steps (None: any)."""
        return dataclasses.replace(self, N=N)

    def env_kwargs(self) -> dict[str, float]:
        """The ``gym.make`` keyword arguments that give an env of this spec (beyond its registered ones)."""
        return {"max_torque": self.max_torque}

    def describe(self) -> str:
        """One line: ``RRPassiveElbow-v0 (passive elbow, max_torque 400 N m, N = 64)``."""
        n = "any N" if self.N is None else f"N = {self.N}"
        return f"{self.env_id} (passive {self.passive}, max_torque {self.max_torque:g} N m, {n})"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def mismatch(self, other: "EnvSpec") -> list[str]:
        """The settings in which ``other`` differs from this spec (``N`` only when both give one)."""
        out = []
        if self.passive != other.passive:
            out.append(f"passive joint {self.passive} vs {other.passive}")
        if self.max_torque != other.max_torque:
            out.append(f"max_torque {self.max_torque:g} vs {other.max_torque:g} N m")
        if self.N is not None and other.N is not None and self.N != other.N:
            out.append(f"N {self.N} vs {other.N}")
        return out

    def require_compatible(self, other: "EnvSpec", *, what: str, other_what: str) -> None:
        """``ValueError`` if ``other`` differs from this spec in the passive joint, ``max_torque`` or ``N``."""
        diff = self.mismatch(other)
        if diff:
            raise ValueError(f"{what} is for {self.describe()} but {other_what} is {other.describe()}: "
                             f"{'; '.join(diff)} differ")

    def require_tasks(self, Ns: Any, *, what: str) -> None:
        """``ValueError`` if this spec has an ``N`` and a task of ``Ns`` (control steps) has another."""
        if self.N is None:
            return
        other = sorted({int(n) for n in Ns} - {self.N})
        if other:
            raise ValueError(f"{what} is for tasks of N = {self.N} control steps, got tasks with N = "
                             f"{', '.join(map(str, other))}")


def env_config(env_id: str, **env_kwargs: Any) -> EnvConfig:
    """The :class:`rr_env.core.EnvConfig` of ``gym.make(env_id, **env_kwargs)``, without making the env: the
    registered keyword arguments updated with ``env_kwargs`` (so invalid values raise the env's ``ValueError``;
    ``max_torque=None`` means the env's default)."""
    bare = bare_env_id(env_id)
    kwargs = _registered_kwargs(bare)
    unknown = sorted(set(env_kwargs) - _CONFIG_FIELDS - _NOT_SETTINGS)
    if unknown:
        raise ValueError(f"unknown env settings {unknown} for {bare}; known: {sorted(_CONFIG_FIELDS - {'passive'})}")
    kwargs.update({k: v for k, v in env_kwargs.items() if not (k == "max_torque" and v is None)})  # None: default
    return EnvConfig(**{k: v for k, v in kwargs.items() if k in _CONFIG_FIELDS})


def env_spec(env_id: str, N: int | None = None, **env_kwargs: Any) -> EnvSpec:
    """The :class:`EnvSpec` of ``gym.make(env_id, **env_kwargs)``, without making the env (its settings those of
    :func:`env_config`); ``N`` is the tasks' control steps if fixed."""
    return EnvSpec.from_config(bare_env_id(env_id), env_config(env_id, **env_kwargs), N)


def spec_of(env: Any, env_id: str | None = None, N: int | None = None) -> EnvSpec:
    """The :class:`EnvSpec` of an env or vector env that exists (its ``unwrapped.config``)."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    config = getattr(base, "config", None)
    if not isinstance(config, EnvConfig):
        raise ValueError(f"{type(base).__name__} is not an rr_env environment (no EnvConfig)")
    if env_id is None:
        spec = getattr(env, "spec", None) or getattr(base, "spec", None)
        env_id = rr_env.ENV_IDS[config.passive] if spec is None else spec.id
    return EnvSpec.from_config(env_id, config, N)
