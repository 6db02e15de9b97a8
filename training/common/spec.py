"""What an agent, a dataset and an evaluation take from the env they run on, worked out in one place.

An agent's actions are torques divided by the env's ``max_torque`` for the env's actuated joint of the env's arm,
on tasks of the durations and control steps it was made for; a dataset's actions are the same.  :class:`EnvSpec`
holds exactly these settings, read from the env's own config (:class:`rr_env.core.EnvConfig`, built from the
registered and the given ``gym.make`` keyword arguments, as the env builds it), and
:meth:`EnvSpec.require_compatible` / :meth:`EnvSpec.tasks_mismatch` refuse to run one thing on another (or on
tasks) that differs in any of them.

| field | meaning | unit | source |
|-------|---------|------|--------|
| ``env_id`` | registered id (a ``"rr_env:"`` prefix dropped) | - | the caller |
| ``passive`` | ``"elbow"`` or ``"shoulder"`` | - | the id's registered ``kwargs`` |
| ``max_torque`` | torque at action 1 | N m | the env's ``EnvConfig`` (registered kwargs, then the given ones) |
| ``N`` | control steps per task it is made for; None: any (each task has its own) | - | the training tasks |
| ``params`` | the arm (:class:`rr_env.ArmParams`: masses, lengths, inertias) | kg, m, kg m^2 | the env's ``EnvConfig`` |
| ``T_range`` | ``(T_min, T_max)``: task durations it is made for; None: any | s | the training tasks |
| ``settings`` | the env's other ``EnvConfig`` settings that differ from their defaults (integrator, substeps, tolerances, penalty, step refinement, speed limit) | - | the env's ``EnvConfig`` |

Env against env (:meth:`EnvSpec.mismatch`) compares every setting, ``N`` and ``T_range`` only when both give
one; an agent against tasks (:meth:`EnvSpec.tasks_mismatch`) checks each task's N and T.  An agent made on an
env with :func:`training_spec` (a learner's, or ``--plain-env``) is made for that env's tasks: its fixed
``task``, else its ``sampler`` (default ``TaskSampler(passive)``: T in [1, 3] s, N = 64).

```python
spec = env_spec("RRPassiveElbow-v0", max_torque=200.0)       # what gym.make("RRPassiveElbow-v0", max_torque=200) runs
spec_of(gym.make("RRPassiveElbow-v0"))                         # of an env (or vector env) that exists
training_spec("RRPassiveElbow-v0")                             # ... and of the tasks its default sampler draws
agent_spec.require_compatible(spec, what="the agent", other_what="the env")   # ValueError naming the setting
EnvSpec.from_dict(spec.to_dict()) == spec                      # what agent.json records ("spec")
```

**Agents saved before the record** (an ``agent.json`` without ``"spec"``, :func:`saved_spec`): every learner
of those releases trained on the registered env with its default arm and settings, on the default sampler's
tasks, so such an agent is loaded as made for exactly that (the ``max_torque`` and ``N`` it records, the default
``ArmParams`` and settings, ``T_range`` of ``TaskSampler``), and its description says so (``spec_assumed``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

import rr_env
from rr_env import ArmParams, Task, TaskSampler
from rr_env.core import EnvConfig

__all__ = [
    "EnvSpec",
    "env_spec",
    "env_config",
    "spec_of",
    "training_spec",
    "passive_of",
    "bare_env_id",
    "saved_spec",
    "SPEC_ASSUMED",
]

_CONFIG_FIELDS = frozenset(f.name for f in dataclasses.fields(EnvConfig))
_NOT_SETTINGS = frozenset({"task", "sampler", "render_mode", "autoreset_mode"})
"""``gym.make`` keyword arguments that choose tasks or rendering, not how the env acts."""
_OWN_FIELDS = frozenset({"passive", "params", "max_torque"})
"""``EnvConfig`` fields with a field of their own in :class:`EnvSpec`; the others are its ``settings``."""
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(EnvConfig) if f.name not in _OWN_FIELDS}
_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(ArmParams))
_DYNAMICS = ("integrator", "substeps", "max_step_angle")
"""Env settings besides the arm that change the motion an action sequence makes (so an optimum)."""
_TOLERANCES = ("angle_tol", "velocity_tol")
_T_REL = 1e-9
"""Relative slack of the T range test (a task's T read back from JSON)."""

SPEC_ASSUMED = (
    "agent.json of an earlier release records no spec: assumed made for the registered env's default "
    "arm and settings and the default TaskSampler's tasks (T in [{lo:g}, {hi:g}] s), with the max_torque "
    "and N it records"
)
"""The note of an agent loaded by the rule of the module docstring (formatted with the sampler's T range)."""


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


def _check_T_range(T_range: Any) -> tuple[float, float] | None:
    if T_range is None:
        return None
    try:
        lo, hi = (float(v) for v in T_range)
    except (TypeError, ValueError):
        raise ValueError(f"EnvSpec.T_range must be a pair (T_min, T_max) [s] or None, got {T_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"EnvSpec.T_range must be finite with 0 < T_min <= T_max [s], got {T_range!r}")
    return (lo, hi)


def _fmt_range(r: tuple[float, float]) -> str:
    return f"[{r[0]:g}, {r[1]:g}] s" if r[0] != r[1] else f"{r[0]:g} s"


@dataclass(frozen=True)
class EnvSpec:
    """The env settings and tasks an agent's or a dataset's actions depend on (module docstring)."""

    env_id: str
    """Registered rr_env id."""
    passive: str
    """The passive joint, ``"elbow"`` or ``"shoulder"``."""
    max_torque: float
    """Torque at action 1 [N m]."""
    N: int | None = None
    """Control steps per task it is made for (None: any)."""
    params: ArmParams = field(default_factory=ArmParams)
    """The arm it is made for."""
    T_range: tuple[float, float] | None = None
    """Task durations ``(T_min, T_max)`` [s] it is made for (None: any)."""
    settings: Mapping[str, Any] = field(default_factory=dict)
    """The env's other ``EnvConfig`` settings that differ from their defaults (name -> value)."""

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
        if not isinstance(self.params, ArmParams):
            raise ValueError(f"EnvSpec.params must be an rr_env.ArmParams, got {type(self.params).__name__}")
        object.__setattr__(self, "T_range", _check_T_range(self.T_range))
        settings = dict(self.settings or {})
        unknown = sorted(set(settings) - set(_DEFAULTS))
        if unknown:
            raise ValueError(f"EnvSpec.settings: unknown env settings {unknown}; known: {sorted(_DEFAULTS)}")
        # only the settings that differ from the env's defaults, in a fixed order (equal specs compare equal)
        object.__setattr__(self, "settings", _Frozen(sorted((k, v) for k, v in settings.items() if v != _DEFAULTS[k])))

    def __hash__(self) -> int:
        return hash(
            (
                self.env_id,
                self.passive,
                self.max_torque,
                self.N,
                self.params,
                self.T_range,
                tuple(self.settings.items()),
            )
        )

    @classmethod
    def from_config(
        cls, env_id: str, config: EnvConfig, N: int | None = None, T_range: tuple[float, float] | None = None
    ) -> EnvSpec:
        """The spec of an env with the settings ``config`` (an :class:`rr_env.core.EnvConfig`)."""
        settings = {k: getattr(config, k) for k in _DEFAULTS}
        return cls(bare_env_id(env_id), config.passive, config.max_torque, N, config.params, T_range, settings)

    @property
    def config(self) -> EnvConfig:
        """The :class:`rr_env.core.EnvConfig` of this spec's env."""
        return EnvConfig(passive=self.passive, params=self.params, max_torque=self.max_torque, **self.settings)

    def with_N(self, N: int | None) -> EnvSpec:
        """This spec for tasks of ``N`` control steps (None: any)."""
        return dataclasses.replace(self, N=N)

    def with_tasks(self, N: int | None, T_range: tuple[float, float] | None) -> EnvSpec:
        """This spec for tasks of ``N`` control steps and durations in ``T_range`` (None: any)."""
        return dataclasses.replace(self, N=N, T_range=T_range)

    def env_only(self) -> EnvSpec:
        """This spec without its tasks (any N, any T): the env alone."""
        return self.with_tasks(None, None)

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` keyword arguments that give an env of this spec (beyond its registered ones)."""
        out: dict[str, Any] = {"max_torque": self.max_torque}
        if self.params != ArmParams():
            out["params"] = self.params
        return {**out, **self.settings}

    def reference_mismatch(self, *, tolerances: bool = False) -> list[str]:
        """How this env differs from the registered env's default arm and discretisation (with ``tolerances``: and
        success tolerances): the settings for which the expert's stored or cached optima (solved for that env) do
        not hold.  ``max_torque`` is not one (an optimum does not depend on it)."""
        drop = _DYNAMICS + (_TOLERANCES if tolerances else ())
        keep = {k: v for k, v in self.settings.items() if k not in drop}
        reference = EnvSpec(self.env_id, self.passive, self.max_torque, params=ArmParams(), settings=keep)
        return reference.mismatch(self.env_only())

    def describe(self) -> str:
        """One line: ``RRPassiveElbow-v0 (passive elbow, max_torque 400 N m, N = 64, T in [1, 3] s)``."""
        parts = [f"passive {self.passive}", f"max_torque {self.max_torque:g} N m"]
        default = ArmParams()
        arm = [
            f"{k} {getattr(self.params, k):g}" for k in _PARAM_FIELDS if getattr(self.params, k) != getattr(default, k)
        ]
        if arm:
            parts.append("ArmParams(" + ", ".join(arm) + ")")
        parts += [f"{k} {v!r}" for k, v in self.settings.items()]
        parts.append("any N" if self.N is None else f"N = {self.N}")
        if self.T_range is not None:
            parts.append(f"T in {_fmt_range(self.T_range)}")
        return f"{self.env_id} ({', '.join(parts)})"

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: what ``agent.json`` records as ``"spec"`` (:meth:`from_dict` reads it)."""
        return {
            "env_id": self.env_id,
            "passive": self.passive,
            "max_torque": self.max_torque,
            "N": self.N,
            "params": dataclasses.asdict(self.params),
            "T_range": None if self.T_range is None else list(self.T_range),
            "settings": dict(self.settings),
        }

    @classmethod
    def from_dict(cls, doc: Any, where: str = "spec") -> EnvSpec:
        """The spec of :meth:`to_dict`'s dict; ``ValueError`` naming ``where`` if it is not one (or names an env
        whose passive joint is another)."""
        if not isinstance(doc, dict) or "env_id" not in doc:
            raise ValueError(f"{where}: not an env spec (a JSON object with 'env_id', 'max_torque', 'params', ...)")
        try:
            params = ArmParams(**dict(doc.get("params") or {}))
            spec = env_spec(
                doc["env_id"],
                N=doc.get("N"),
                T_range=doc.get("T_range"),
                max_torque=doc.get("max_torque"),
                params=params,
                **dict(doc.get("settings") or {}),
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None
        if doc.get("passive", spec.passive) != spec.passive:
            raise ValueError(
                f"{where}: passive {doc.get('passive')!r} but {spec.env_id} has the passive {spec.passive}"
            )
        return spec

    def mismatch(self, other: EnvSpec) -> list[str]:
        """The settings in which ``other`` differs from this spec (``N`` and ``T_range`` only when both give one)."""
        out = []
        if self.passive != other.passive:
            out.append(f"passive joint {self.passive} vs {other.passive}")
        if self.max_torque != other.max_torque:
            out.append(f"max_torque {self.max_torque:g} vs {other.max_torque:g} N m")
        for k in _PARAM_FIELDS:
            a, b = getattr(self.params, k), getattr(other.params, k)
            if a != b:
                out.append(f"ArmParams.{k} {a:g} vs {b:g}")
        for k in sorted(set(self.settings) | set(other.settings)):
            a, b = self.settings.get(k, _DEFAULTS[k]), other.settings.get(k, _DEFAULTS[k])
            if a != b:
                out.append(f"{k} {a!r} vs {b!r}")
        if self.N is not None and other.N is not None and self.N != other.N:
            out.append(f"N {self.N} vs {other.N}")
        if self.T_range is not None and other.T_range is not None and self.T_range != other.T_range:
            out.append(f"T range {_fmt_range(self.T_range)} vs {_fmt_range(other.T_range)}")
        return out

    def require_compatible(self, other: EnvSpec, *, what: str, other_what: str) -> None:
        """``ValueError`` if ``other`` differs from this spec in any setting (:meth:`mismatch`)."""
        diff = self.mismatch(other)
        if diff:
            raise ValueError(
                f"{what} is for {self.describe()} but {other_what} is {other.describe()}: {'; '.join(diff)} differ"
            )

    def tasks_mismatch(self, tasks: Sequence[Task]) -> list[str]:
        """How ``tasks`` fall outside what this spec is made for: another N, a T outside ``T_range``."""
        out = []
        if self.N is not None:
            other = sorted({int(t.N) for t in tasks} - {self.N})
            if other:
                out.append(f"tasks with N = {', '.join(map(str, other))} (it is made for N = {self.N})")
        if self.T_range is not None:
            lo, hi = self.T_range
            outside = sorted({float(t.T) for t in tasks if not lo * (1 - _T_REL) <= float(t.T) <= hi * (1 + _T_REL)})
            if outside:
                more = f" and {len(outside) - 3} more" if len(outside) > 3 else ""
                shown = ", ".join(f"{T:g}" for T in outside[:3]) + more
                out.append(f"tasks with T = {shown} s outside its T range {_fmt_range(self.T_range)}")
        return out

    def require_tasks(self, tasks: Sequence[Task] | Sequence[int], *, what: str) -> None:
        """``ValueError`` if a task of ``tasks`` (Tasks, or their control steps N) is not one this spec is made for."""
        items = list(tasks)
        if items and not isinstance(items[0], Task):  # control steps only (earlier releases)
            if self.N is not None:
                other = sorted({int(n) for n in items} - {self.N})
                if other:
                    raise ValueError(
                        f"{what} is for tasks of N = {self.N} control steps, got tasks with N = "
                        f"{', '.join(map(str, other))}"
                    )
            return
        diff = self.tasks_mismatch(items)
        if diff:
            raise ValueError(f"{what} is made for {self.describe()}, not for {'; '.join(diff)}")


class _Frozen(dict):
    """A read-only dict (``EnvSpec.settings``)."""

    def _ro(self, *_a: Any, **_k: Any) -> None:
        raise TypeError("EnvSpec.settings is read-only")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _ro  # type: ignore[assignment]

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(self.items()))

    def __reduce__(self) -> tuple:  # pickled and copied by its items, not item by item
        return (_Frozen, (list(self.items()),))


def env_config(env_id: str, **env_kwargs: Any) -> EnvConfig:
    """The :class:`rr_env.core.EnvConfig` of ``gym.make(env_id, **env_kwargs)``, without making the env: the
    registered keyword arguments updated with ``env_kwargs`` (so invalid values raise the env's ``ValueError``;
    ``max_torque=None`` and ``params=None`` mean the env's defaults)."""
    bare = bare_env_id(env_id)
    kwargs = _registered_kwargs(bare)
    unknown = sorted(set(env_kwargs) - _CONFIG_FIELDS - _NOT_SETTINGS)
    if unknown:
        raise ValueError(f"unknown env settings {unknown} for {bare}; known: {sorted(_CONFIG_FIELDS - {'passive'})}")
    kwargs.update({k: v for k, v in env_kwargs.items() if not (k in ("max_torque", "params") and v is None)})
    return EnvConfig(**{k: v for k, v in kwargs.items() if k in _CONFIG_FIELDS})


def env_spec(
    env_id: str, N: int | None = None, *, T_range: tuple[float, float] | None = None, **env_kwargs: Any
) -> EnvSpec:
    """The :class:`EnvSpec` of ``gym.make(env_id, **env_kwargs)``, without making the env (its settings those of
    :func:`env_config`); ``N`` and ``T_range`` are the tasks' control steps and durations if fixed."""
    return EnvSpec.from_config(bare_env_id(env_id), env_config(env_id, **env_kwargs), N, T_range)


def _tasks_of(task: Any, sampler: Any, passive: str) -> tuple[int, tuple[float, float]]:
    """``(N, T_range)`` of the tasks an env draws: its fixed ``task``, else its ``sampler``'s (default one's)."""
    if task is not None:
        t = task if isinstance(task, Task) else Task.from_dict(task)
        return t.N, (float(t.T), float(t.T))
    s = sampler if isinstance(sampler, TaskSampler) else TaskSampler(passive)
    return s.N, s.T_range


def training_spec(env_id: str, **env_kwargs: Any) -> EnvSpec:
    """The spec of an agent trained on ``gym.make(env_id, **env_kwargs)``: the env's settings and the tasks it
    draws (its ``task``, else its ``sampler``, default ``TaskSampler(passive)``: N and T range)."""
    spec = env_spec(env_id, **env_kwargs)
    N, T_range = _tasks_of(env_kwargs.get("task"), env_kwargs.get("sampler"), spec.passive)
    return spec.with_tasks(N, T_range)


def spec_of(env: Any, env_id: str | None = None, N: int | None = None, *, tasks: bool = False) -> EnvSpec:
    """The :class:`EnvSpec` of an env or vector env that exists (its ``unwrapped.config``); with ``tasks``, also
    the N and T range of the tasks it draws (its fixed task, else its sampler): what an agent trained on it is
    made for."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    config = getattr(base, "config", None)
    if not isinstance(config, EnvConfig):
        raise ValueError(f"{type(base).__name__} is not an rr_env environment (no EnvConfig)")
    if env_id is None:
        spec = getattr(env, "spec", None) or getattr(base, "spec", None)
        env_id = rr_env.ENV_IDS[config.passive] if spec is None else spec.id
    if not tasks:
        return EnvSpec.from_config(env_id, config, N)
    n, T_range = _tasks_of(getattr(base, "default_task", None), getattr(base, "sampler", None), config.passive)
    return EnvSpec.from_config(env_id, config, n, T_range)


def saved_spec(meta: dict, where: str) -> tuple[EnvSpec, str | None]:
    """The spec an ``agent.json`` records (``meta["spec"]``), and None; for one of an earlier release without it,
    the spec of the rule of the module docstring and the note that says what was assumed."""
    if "spec" in meta:
        spec = EnvSpec.from_dict(meta["spec"], f"{where}: 'spec'")
        if "env_id" in meta and bare_env_id(str(meta["env_id"])) != spec.env_id:
            raise ValueError(f"{where}: env_id {meta['env_id']!r} but its spec is of {spec.env_id!r}")
        return spec, None
    if "env_id" not in meta:
        raise ValueError(f"{where}: no 'env_id' entry")
    try:
        spec = env_spec(meta["env_id"], N=meta.get("N"), max_torque=meta.get("max_torque"))
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    T_range = TaskSampler(spec.passive).T_range
    return spec.with_tasks(spec.N, T_range), SPEC_ASSUMED.format(lo=T_range[0], hi=T_range[1])
