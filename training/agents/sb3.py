"""Stable-Baselines3 models of any algorithm as agents: a ``.zip``, an rl-zoo3 run, a model in memory.

```python
agent = training.load_agent("sac.zip", env_id="RRPassiveShoulder-v0", plain_env=True)  # a bare zip: your word
agent = training.load_agent("logs/sac/RRPassiveShoulder-v0_1")                     # an rl-zoo3 run directory
agent = training.load_agent(model)                                                # a model in memory (its env read)
training.save_sb3_agent(model, "runs/sac")       # model.zip + obs_norm.npz + agent.json: nothing copied by hand
```

An SB3 model acts on what its training env gave it, so its agent replays the same pipeline on the env's raw
observation: the features of :class:`training.wrappers.FeatureObservation`, the frozen ``VecNormalize``
observation statistics, the policy (``deterministic`` by default), and the torque range of
:class:`training.wrappers.ActionScale` (:class:`SB3Agent`).  Where the pipeline comes from:

| source | algorithm | wrappers (features, action scale) | ``VecNormalize`` statistics |
|--------|-----------|-----------------------------------|-----------------------------|
| :func:`save_sb3_agent` directory (``agent.json`` kind ``"sb3"``) | recorded | recorded from the model's env | ``obs_norm.npz`` |
| a model in memory (:func:`agent_from_model`) | its class | read from ``model.get_env()`` | read from it |
| an rl-zoo3 run (``logs/<algo>/<env>_<n>/``) | ``args.yml`` | ``<env>/config.yml`` (``env_wrapper``) | ``<env>/vecnormalize.pkl`` |
| a bare ``.zip`` | the policy class stored in the zip | the user's word: ``hyperparams=`` (an rl-zoo3 YAML), ``action_scale=`` (an ``ActionScale`` on the raw observations) or ``plain_env=True`` (none) | ``vecnormalize=``, else ``<stem>_vecnormalize.pkl``, ``<stem>_vec_normalize.pkl``, ``<stem>/vecnormalize.pkl``, ``vec_normalize.pkl`` (SB3's usual name) or ``vecnormalize.pkl`` beside it |
| a model in memory without an env | its class | the user's word, as a bare ``.zip`` | ``vecnormalize=`` |

**A bare ``.zip`` records no pipeline**: an action scale leaves nothing in the zip (its action space is still
[-1, 1]), so a policy trained behind ``ActionScale(0.05)`` and run without it applies 20 times the torque.  Such
a zip is therefore refused unless the user says how it was trained: ``plain_env=True`` (``--plain-env``: on
``gym.make(env_id)`` itself, no wrappers), ``action_scale=S`` (``--action-scale``) or ``hyperparams=`` (the
rl-zoo3 YAML).  Its VecNormalize is read from the zip itself: a model trained behind ``VecNormalize`` stores its
last un-normalised observations, so such a zip without statistics is refused, and statistics beside a zip that
was not trained behind ``VecNormalize`` (they belong to another model) are refused too.  The zip's own record of
its training (``seed``, ``num_timesteps``, and the wall time: the ``Monitor`` time of its last finished episode,
else its save time less the start of its last ``learn``) is the agent's ``seed``, ``timesteps``, ``wall_s``.
The ``model.zip`` of a saved agent's directory is refused on its own: the directory records its pipeline.

Every agent records the env it is made for (:class:`training.common.spec.EnvSpec`, with the tasks of its training
env: :func:`training.common.spec.training_spec`) and checks its model's observation size against its feature set
and its action space (one action).  Only the wrappers of :mod:`training.wrappers` and Gymnasium's bookkeeping
wrappers can be replayed; any other wrapper that changes observations or actions is refused by name.
"""

from __future__ import annotations

from training.common.extras import require

require("stable_baselines3", by="training.agents.sb3")

import importlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import pickle  # noqa: E402
import time  # noqa: E402
import zipfile  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402
from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize  # noqa: E402

import rr_env  # noqa: E402,F401 - registers the environments
from rr_env.core import EnvConfig  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.io import atomic_write_text, read_json, staged_directory  # noqa: E402
from training.common.provenance import files_digest  # noqa: E402
from training.common.spec import EnvSpec, bare_env_id, env_spec, saved_spec, training_spec  # noqa: E402
from training.features import FEATURE_SETS, feature_size, features  # noqa: E402
from training.wrappers import (  # noqa: E402
    ActionScale,
    FeatureObservation,
    ShapedReward,
    VecActionScale,
    VecFeatureObservation,
    VecShapedReward,
    wrapper_settings,
)

__all__ = [
    "ObsNorm",
    "Pipeline",
    "SB3Agent",
    "ALGOS",
    "algo_of_zip",
    "algorithm_class",
    "pipeline_of_env",
    "agent_from_model",
    "save_sb3_agent",
    "load_sb3_zip",
    "load_zoo_run",
    "load_sb3_dir",
]

ALGOS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "a2c": "stable_baselines3:A2C",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "ddpg": "stable_baselines3:DDPG",
    "dqn": "stable_baselines3:DQN",
    "tqc": "sb3_contrib:TQC",
    "trpo": "sb3_contrib:TRPO",
    "ars": "sb3_contrib:ARS",
    "crossq": "sb3_contrib:CrossQ",
}
"""Algorithm name (rl-zoo3's) -> ``"module:Class"``; sb3-contrib's need that package."""

_BOOKKEEPING = ("Monitor", "TimeLimit", "OrderEnforcing", "PassiveEnvChecker", "RecordEpisodeStatistics")
"""Gymnasium / SB3 wrappers that leave observations and actions alone."""


@dataclass(frozen=True)
class ObsNorm:
    """Frozen ``VecNormalize`` observation statistics: ``clip((f - mean) / sqrt(var + epsilon), -clip, clip)``."""

    mean: np.ndarray
    var: np.ndarray
    clip_obs: float = 10.0
    epsilon: float = 1e-8
    norm_reward: bool = False
    """Whether training normalised the returns too (it changes nothing the agent does: recorded only)."""

    @classmethod
    def of(cls, vecnormalize: Any) -> ObsNorm | None:
        """The statistics of a ``VecNormalize`` (None if it does not normalise observations)."""
        if not getattr(vecnormalize, "norm_obs", False):
            return None
        rms = vecnormalize.obs_rms
        return cls(
            np.array(rms.mean, dtype=np.float64),
            np.array(rms.var, dtype=np.float64),
            float(vecnormalize.clip_obs),
            float(vecnormalize.epsilon),
            bool(getattr(vecnormalize, "norm_reward", False)),
        )

    @classmethod
    def from_pickle(cls, path: str | Path) -> ObsNorm | None:
        """The statistics of a ``VecNormalize.save`` file (``vecnormalize.pkl``)."""
        try:
            with open(path, "rb") as fh:
                return cls.of(pickle.load(fh))
        except Exception as exc:  # noqa: BLE001 - truncated, not a pickle, another class
            raise ValueError(f"{path}: not a readable VecNormalize file ({type(exc).__name__}: {exc})") from None

    def __call__(self, f: np.ndarray) -> np.ndarray:
        return np.clip((f - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs)


@dataclass(frozen=True)
class Pipeline:
    """What stands between the env and an SB3 policy: features, observation statistics, action scale."""

    feature_kind: str = "raw"
    action_scale: float = 1.0
    obs_norm: ObsNorm | None = None
    spec: EnvSpec | None = None
    """The env it was trained on, when known."""
    wrappers: dict = field(default_factory=dict)
    """The recorded wrapper settings (``{class path: kwargs}``), the reward's included."""


def _import(entry: str) -> Any:
    module, _, attr = entry.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ImportError:
        raise ValueError(
            f"the algorithm {attr} needs the package {module!r}: pip install {module.replace('_', '-')}"
        ) from None


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of an algorithm name of :data:`ALGOS` (``"sac"``, ``"td3"``, ...)."""
    key = str(algo).lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {', '.join(ALGOS)}")
    return _import(ALGOS[key])


def algo_of_zip(path: str | Path) -> str:
    """The algorithm of a saved SB3 model, read from the policy class recorded in its ``data``."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:
        raise ValueError(f"{path}: not a Stable-Baselines3 model ({type(exc).__name__}: {exc})") from None
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    parts = module.split(".")
    if len(parts) >= 3 and parts[-1] == "policies" and parts[-2].lower() in ALGOS:
        return parts[-2].lower()
    if module.endswith("common.policies"):  # ActorCriticPolicy: PPO or A2C (TRPO in sb3-contrib)
        if "clip_range" in data:
            return "ppo"
        return "trpo" if "cg_max_steps" in data else "a2c"
    raise ValueError(f"{path}: cannot tell the algorithm from its policy class {module!r}; give algo= (--algo)")


def _model_obs_size(model: Any) -> int | None:
    space = getattr(model, "observation_space", None)
    shape = getattr(space, "shape", None)
    return int(shape[0]) if shape and len(shape) == 1 else None


def _check_obs(model: Any, kind: str, where: str) -> None:
    n = _model_obs_size(model)
    if n is not None and n != feature_size(kind):
        sizes = {k: feature_size(k) for k in FEATURE_SETS}
        raise ValueError(
            f"{where}: the model takes {n} observation entries but its feature set {kind!r} has "
            f"{feature_size(kind)} (sizes: {sizes}): the recorded wrappers are not the ones it was "
            f"trained with"
        )


class SB3Agent(Agent):
    """An SB3 policy behind its training pipeline (module docstring): features -> frozen observation statistics ->
    ``model.predict`` -> action scale.  ``model`` is any SB3 algorithm (or anything with SB3's ``predict``)."""

    name = "sb3"
    kind = "sb3"

    def __init__(
        self,
        env: str | EnvSpec,
        model: Any,
        *,
        algo: str,
        feature_kind: str = "raw",
        action_scale: float = 1.0,
        obs_norm: ObsNorm | None = None,
        meta: dict | None = None,
    ) -> None:
        super().__init__(env)
        if feature_kind not in FEATURE_SETS:
            raise ValueError(f"feature set must be one of {FEATURE_SETS}, got {feature_kind!r}")
        if not (isinstance(action_scale, (int, float)) and 0.0 < action_scale <= 1.0):
            raise ValueError(f"action scale must be in (0, 1], got {action_scale!r}")
        shape = getattr(getattr(model, "action_space", None), "shape", None)
        if shape is not None and tuple(shape) != (1,):
            raise ValueError(
                f"the {type(model).__name__} model's action space has shape {tuple(shape)}: the env takes "
                f"one action (the actuated joint's torque), shape (1,)"
            )
        self.model, self.algo, self.feature_kind = model, str(algo), feature_kind
        self.action_scale = float(action_scale)
        self.obs_norm = obs_norm
        self.meta = dict(meta or {})
        self.name = self.meta.get("name", self.kind if self.kind != "sb3" else self.algo)

    @property
    def clip_obs(self) -> float:
        return math.inf if self.obs_norm is None else self.obs_norm.clip_obs

    @property
    def epsilon(self) -> float:
        return 1e-8 if self.obs_norm is None else self.obs_norm.epsilon

    def act(self, obs, deterministic):
        f = features(obs, self.feature_kind).astype(np.float64)
        if self.obs_norm is not None:
            f = self.obs_norm(f)
        a, _ = self.model.predict(f.astype(np.float32), deterministic=deterministic)
        a = np.asarray(a)
        return a.reshape(len(obs), -1) if a.size == len(obs) else a  # a wrong shape is the evaluator's error

    @property
    def pipeline(self) -> dict:
        """What stands between the env and the policy, as ``agent.json`` records it: features, action scale,
        observation (and return) normalisation, the wrappers' settings."""
        n = self.obs_norm
        return {
            "feature_kind": self.feature_kind,
            "action_scale": self.action_scale,
            "obs_norm": n is not None,
            "norm_reward": bool(self.meta.get("norm_reward", n.norm_reward if n is not None else False)),
            "wrappers": dict(self.meta.get("wrappers") or {}),
        }

    def describe(self) -> dict:
        keep = {k: self.meta[k] for k in ("seed", "timesteps", "wall_s", "source") if k in self.meta}
        return {
            **super().describe(),
            "kind": self.kind,
            "algo": self.algo,
            "feature_kind": self.feature_kind,
            "action_scale": self.action_scale,
            "obs_norm": self.obs_norm is not None,
            "pipeline": self.pipeline,
            **keep,
        }

    def save(self, path: str | Path) -> Path:
        """``model.zip``, ``obs_norm.npz`` (if normalised) and ``agent.json`` (the spec it is made for and its
        pipeline) in the directory ``path``, which appears complete or not at all (written aside and renamed
        into place)."""
        d = Path(path)
        meta = {k: v for k, v in self.meta.items() if k not in ("wrappers", "norm_reward", "spec", "pipeline")}
        with staged_directory(d) as tmp:
            self.model.save(tmp / "model.zip")
            if self.obs_norm is not None:
                n = self.obs_norm
                np.savez(tmp / "obs_norm.npz", mean=n.mean, var=n.var, clip_obs=n.clip_obs, epsilon=n.epsilon)
            atomic_write_text(
                tmp / "agent.json",
                json.dumps(
                    {
                        "kind": self.kind,
                        "algo": self.algo,
                        "env_id": self.env_id,
                        "max_torque": self.spec.max_torque,
                        "spec": self.spec.to_dict(),
                        "pipeline": self.pipeline,
                        "feature_kind": self.feature_kind,
                        "action_scale": self.action_scale,
                        "obs_norm": self.obs_norm is not None,
                        **meta,
                    },
                    indent=1,
                )
                + "\n",
            )
        return d

    @classmethod
    def load(cls, path: str | Path) -> SB3Agent:
        """The agent saved by :meth:`save` (or by :func:`save_sb3_agent`, or a PPO agent of :mod:`training.learners.ppo`)."""
        return load_sb3_dir(path, cls=cls)


def load_sb3_dir(path: str | Path, cls: type[SB3Agent] = SB3Agent) -> SB3Agent:
    """An :class:`SB3Agent` (or ``cls``) from a directory written by :meth:`SB3Agent.save`; ``ValueError``
    naming the file that is missing or damaged."""
    d = Path(path)
    meta_path = d / "agent.json"
    meta = _read_json(meta_path)
    for key in ("env_id", "feature_kind", "action_scale"):
        if key not in meta:
            raise ValueError(f"{meta_path}: no {key!r} entry (not an SB3 agent's agent.json)")
    algo = meta.get("algo", "ppo")
    model = _load_model(d / "model.zip", algo)
    obs_norm = None
    if meta.get("obs_norm"):
        z_path = d / "obs_norm.npz"
        try:
            with np.load(z_path) as z:
                obs_norm = ObsNorm(z["mean"], z["var"], float(z["clip_obs"]), float(z["epsilon"]))
        except Exception as exc:  # noqa: BLE001 - missing, truncated, keys missing
            raise ValueError(f"{z_path}: missing or damaged ({type(exc).__name__}: {exc})") from None
    spec, assumed = saved_spec(meta, str(meta_path))
    pipeline = meta.get("pipeline") or {}
    extra = {
        k: v
        for k, v in meta.items()
        if k
        not in ("kind", "algo", "env_id", "max_torque", "feature_kind", "action_scale", "obs_norm", "spec", "pipeline")
    }
    if pipeline:
        extra.update(wrappers=pipeline.get("wrappers") or {}, norm_reward=bool(pipeline.get("norm_reward")))
    _check_obs(model, meta["feature_kind"], str(d / "model.zip"))
    agent = cls(
        spec,
        model,
        algo=algo,
        feature_kind=meta["feature_kind"],
        action_scale=float(meta["action_scale"]),
        obs_norm=obs_norm,
        meta=extra,
    )
    agent.spec_assumed = assumed
    return agent


def _read_json(path: Path) -> dict:
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(doc).__name__}")
    return doc


def _load_model(path: Path, algo: str | None) -> BaseAlgorithm:
    if not path.is_file():
        raise ValueError(f"{path} is missing")
    cls = algorithm_class(algo if algo is not None else algo_of_zip(path))
    try:
        return cls.load(path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - a damaged zip raises several types
        raise ValueError(
            f"{path}: cannot be loaded as {cls.__name__} ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None


# ------------------------------------------------------------------------------------------------------------
# Reading the pipeline of a training env
# ------------------------------------------------------------------------------------------------------------
def _gym_chain(env: Any) -> list[Any]:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out + [env]


def pipeline_of_env(venv: Any) -> Pipeline:
    """The :class:`Pipeline` of an SB3 ``VecEnv`` (its wrappers, those of :mod:`training.wrappers` in either form,
    ``VecNormalize``) and the env under it; ``ValueError`` for a wrapper that cannot be replayed."""
    kind, scale, obs_norm, wrappers = "raw", 1.0, None, {}
    v = venv
    while isinstance(v, VecEnvWrapper):
        if isinstance(v, VecNormalize):
            obs_norm = ObsNorm.of(v)
        elif isinstance(v, VecFeatureObservation):
            kind = v.kind
            wrappers["training.wrappers.FeatureObservation"] = {"kind": v.kind}
        elif isinstance(v, VecActionScale):
            scale *= v.scale
            wrappers["training.wrappers.ActionScale"] = {"scale": v.scale}
        elif isinstance(v, VecShapedReward):
            wrappers["training.wrappers.ShapedReward"] = dict(v.cfg.__dict__)
        elif type(v).__name__ not in ("VecMonitor", "VecCheckNan"):
            raise ValueError(
                f"the training env has the VecEnv wrapper {type(v).__name__}, which the agent cannot "
                f"replay (known: VecNormalize, VecMonitor and the VecEnv forms of training.wrappers)"
            )
        v = v.venv
    envs = getattr(v, "envs", None)
    if envs:  # DummyVecEnv: the Gymnasium wrappers of the first env
        for w in _gym_chain(envs[0])[:-1]:
            if isinstance(w, FeatureObservation):
                kind = w.kind
                wrappers["training.wrappers.FeatureObservation"] = {"kind": w.kind}
            elif isinstance(w, ActionScale):
                scale *= w.scale
                wrappers["training.wrappers.ActionScale"] = {"scale": w.scale}
            elif isinstance(w, ShapedReward):
                wrappers["training.wrappers.ShapedReward"] = dict(w.cfg.__dict__)
            elif type(w).__name__ not in _BOOKKEEPING and isinstance(w, (gym.ObservationWrapper, gym.ActionWrapper)):
                raise ValueError(
                    f"the training env has the wrapper {type(w).__name__}, which changes observations "
                    f"or actions and which the agent cannot replay (known: those of training.wrappers)"
                )
    elif isinstance(v, VecEnv) and hasattr(v, "env_is_wrapped"):  # SubprocVecEnv & co: ask the workers
        try:
            if v.env_is_wrapped(FeatureObservation, [0])[0]:
                kind = v.get_attr("kind", [0])[0]
                wrappers["training.wrappers.FeatureObservation"] = {"kind": kind}
            if v.env_is_wrapped(ActionScale, [0])[0]:
                scale = float(v.get_attr("scale", [0])[0])
                wrappers["training.wrappers.ActionScale"] = {"scale": scale}
        except (AttributeError, NotImplementedError):
            pass
    spec = _spec_of_vec(v)
    return Pipeline(kind, scale, obs_norm, spec, wrappers)


def _spec_of_vec(v: Any) -> EnvSpec | None:
    try:
        config = v.get_attr("config", [0])[0]
    except Exception:  # noqa: BLE001 - not an rr_env env
        return None
    if not isinstance(config, EnvConfig):
        return None
    try:
        gspec = v.get_attr("spec", [0])[0]
    except Exception:  # noqa: BLE001
        gspec = None
    env_id = getattr(gspec, "id", None) or rr_env.ENV_IDS[config.passive]
    task = sampler = None
    for name in ("default_task", "sampler"):  # the tasks it trains on: what the agent is made for
        try:
            value = v.get_attr(name, [0])[0]
        except Exception:  # noqa: BLE001 - not exposed by this VecEnv
            continue
        task, sampler = (value, sampler) if name == "default_task" else (task, value)
    base = EnvSpec.from_config(env_id, config)
    if task is not None:
        return base.with_tasks(task.N, (float(task.T), float(task.T)))
    if sampler is not None:
        return base.with_tasks(sampler.N, sampler.T_range)
    return training_spec(env_id, **base.env_kwargs())


def _spec(pipeline_spec: EnvSpec | None, env_id: str | EnvSpec | None, where: str) -> EnvSpec:
    if isinstance(env_id, EnvSpec):
        want = env_id
    elif env_id is not None:
        want = env_spec(env_id)
    else:
        want = None
    if pipeline_spec is None:
        if want is None:
            raise ValueError(f"{where}: the env it acts in is not recorded; give env_id (--env)")
        return want
    if want is not None and bare_env_id(want.env_id) != pipeline_spec.env_id:
        raise ValueError(f"{where} was trained on {pipeline_spec.env_id!r}, not {want.env_id!r}")
    return pipeline_spec


def agent_from_model(
    model: Any,
    env_id: str | EnvSpec | None = None,
    *,
    algo: str | None = None,
    meta: dict | None = None,
    plain_env: bool = False,
    action_scale: float | None = None,
    vecnormalize: str | Path | None = None,
) -> SB3Agent:
    """The agent of an SB3 model in memory, its pipeline read from ``model.get_env()`` (:func:`pipeline_of_env`).

    A model without an env (``SAC.load(path)``) records no pipeline: as for a bare ``.zip`` (module docstring),
    ``plain_env=True`` or ``action_scale=`` says how it was trained, and ``vecnormalize=`` gives its statistics."""
    where = f"the {type(model).__name__} model"
    venv = model.get_env() if hasattr(model, "get_env") else None
    if venv is None:
        return _agent_on_word(
            model,
            where,
            env_id,
            algo or type(model).__name__.lower(),
            plain_env=plain_env,
            action_scale=action_scale,
            vecnormalize=vecnormalize,
            beside=None,
            meta=meta,
        )
    if plain_env or action_scale is not None or vecnormalize is not None:
        raise ValueError(
            f"{where} has its env: its pipeline is read from it (plain_env, action_scale and "
            f"vecnormalize are for a model without one)"
        )
    p = pipeline_of_env(venv)
    spec = _spec(p.spec, env_id, where)
    _check_obs(model, p.feature_kind, where)
    norm = {"norm_reward": p.obs_norm.norm_reward} if p.obs_norm is not None else {}
    return SB3Agent(
        spec,
        model,
        algo=algo or type(model).__name__.lower(),
        feature_kind=p.feature_kind,
        action_scale=p.action_scale,
        obs_norm=p.obs_norm,
        meta={"wrappers": p.wrappers, **norm, **_training_record(model, None), **(meta or {})},
    )


def save_sb3_agent(model: Any, path: str | Path, *, env_id: str | None = None, meta: dict | None = None) -> Path:
    """Save an SB3 model of any algorithm with everything its agent needs (the directory of :meth:`SB3Agent.save`:
    the model, its ``VecNormalize`` statistics and its wrappers read from its env): what
    ``training.load_agent(path)`` and ``python -m training.evaluate --agent PATH`` then load."""
    return agent_from_model(model, env_id, meta=meta).save(path)


# ------------------------------------------------------------------------------------------------------------
# Files written by others: a bare .zip, an rl-zoo3 run
# ------------------------------------------------------------------------------------------------------------
def _pipeline_of_hyperparams(hp: dict, where: str) -> tuple[str, float, dict]:
    ws = wrapper_settings(hp.get("env_wrapper"))
    kind = ws.get("training.wrappers.FeatureObservation")
    kind = "raw" if kind is None else kind.get("kind", "errors")
    scale = float(ws.get("training.wrappers.ActionScale", {}).get("scale", 1.0))
    return kind, scale, ws


def _vecnormalize_beside(path: Path) -> Path | None:
    """The ``VecNormalize.save`` file of the model ``path``, by the names SB3, rl-zoo3 and scripts give it."""
    for p in (
        path.with_name(f"{path.stem}_vecnormalize.pkl"),
        path.with_name(f"{path.stem}_vec_normalize.pkl"),
        path.parent / path.stem / "vecnormalize.pkl",
        path.parent / "vec_normalize.pkl",
        path.parent / "vecnormalize.pkl",
    ):
        if p.is_file():
            return p
    return None


_WORDS = (
    "plain_env (--plain-env: trained on gym.make(ENV) itself, no wrappers), action_scale (--action-scale S: "
    "behind training.wrappers.ActionScale(S) on the raw observations) or hyperparams (--hyperparams: its "
    "rl-zoo3 YAML)"
)


def _training_record(model: Any, path: Path | None) -> dict:
    """What a saved model records of its training: ``seed``, ``timesteps`` (``num_timesteps``) and ``wall_s`` (the
    Monitor time of its last finished episode, else the zip's save time less the start of its last ``learn``, at the
    zip's 2-second resolution of file times)."""
    out: dict[str, Any] = {"seed": getattr(model, "seed", None)}
    n = getattr(model, "num_timesteps", None)
    if isinstance(n, (int, np.integer)) and n > 0:
        out["timesteps"] = int(n)
    ts = [float(e["t"]) for e in (getattr(model, "ep_info_buffer", None) or []) if isinstance(e, dict) and "t" in e]
    if ts:
        out["wall_s"], out["wall_s_from"] = round(max(ts), 3), "the Monitor time of its last finished episode"
    elif path is not None and isinstance(getattr(model, "start_time", None), (int, np.integer)):
        try:
            with zipfile.ZipFile(path) as z:
                saved = time.mktime(z.getinfo("data").date_time + (0, 0, -1))
        except (OSError, KeyError, zipfile.BadZipFile, OverflowError, ValueError):
            saved = None
        wall = None if saved is None else saved - model.start_time / 1e9
        if wall is not None and -2.0 <= wall < 1e8:  # a zip's file times are even seconds, rounded down
            out["wall_s"] = round(max(wall, 0.0), 3)
            out["wall_s_from"] = "the zip's save time less the start of its last learn"
    return out


def _agent_on_word(
    model: Any,
    where: str,
    env_id: str | EnvSpec | None,
    algo: str,
    *,
    plain_env: bool,
    action_scale: float | None,
    vecnormalize: str | Path | None,
    beside: Path | None,
    meta: dict | None,
    hyperparams: Any = None,
    path: Path | None = None,
) -> SB3Agent:
    """The agent of a model that records no pipeline, on the user's word for it (module docstring)."""
    words = [
        k
        for k, v in (
            ("plain_env", plain_env),
            ("action_scale", action_scale is not None),
            ("hyperparams", hyperparams is not None),
        )
        if v
    ]
    if len(words) > 1:
        raise ValueError(f"{where}: {' and '.join(words)} contradict each other; give one of {_WORDS}")
    if not words:
        raise ValueError(
            f"{where} records no pipeline (no wrappers, action scale or env settings: an action scale "
            f"leaves nothing in a zip); give {_WORDS}, or save it with training.save_sb3_agent(model, "
            f"DIR) from its training env"
        )
    if action_scale is not None and not (isinstance(action_scale, (int, float)) and 0 < action_scale <= 1):
        raise ValueError(f"action_scale must be in (0, 1], got {action_scale!r}")
    if isinstance(env_id, EnvSpec):
        spec = env_id
    elif env_id is not None:
        spec = training_spec(env_id)
    else:
        spec = None
    if hyperparams is not None:
        if spec is None:
            raise ValueError(f"{where}: give env_id (--env) to read its entry of the hyperparameter file")
        hp = hyperparams if isinstance(hyperparams, dict) else _yaml_entry(Path(hyperparams), spec.env_id)
        kind, scale, ws = _pipeline_of_hyperparams(hp, str(hyperparams))
        if hp.get("env_kwargs") and not isinstance(env_id, EnvSpec):
            spec = training_spec(spec.env_id, **dict(hp["env_kwargs"]))
        word = f"with the wrappers of {hyperparams if not isinstance(hyperparams, dict) else 'a dict'}"
    elif plain_env:
        kind, scale, ws = "raw", 1.0, {}
        word = f"on the user's word: trained on the plain env {spec.env_id if spec else ''}, no wrappers"
    else:
        kind, scale = "raw", float(action_scale)
        ws = {"training.wrappers.ActionScale": {"scale": scale}}
        word = f"on the user's word: trained behind ActionScale({scale:g}) on the raw observations"
    if spec is None:
        raise ValueError(f"{where} does not record its env; give env_id (--env)")
    n = _model_obs_size(model)
    if hyperparams is None and n is not None and n != feature_size("raw"):
        guess = [k for k in FEATURE_SETS if feature_size(k) == n]
        raise ValueError(
            f"{where} takes {n} observation entries, not the env's 18: it was trained behind wrappers (features "
            f"{guess[0] if guess else '?'!r}, perhaps an action scale) that it does not record; save it with "
            f"training.save_sb3_agent(model, DIR), or give its hyperparameter file (--hyperparams)"
        )
    vn = Path(vecnormalize) if vecnormalize is not None else beside
    trained_norm = getattr(model, "_last_original_obs", None) is not None
    known = getattr(model, "_last_obs", None) is not None  # trained at all: the zip tells VecNormalize or not
    if trained_norm and vn is None:
        raise ValueError(
            f"{where} was trained behind VecNormalize (it stores un-normalised last observations) but "
            f"no statistics are given or beside it (vec_normalize.pkl, vecnormalize.pkl, "
            f"<stem>_vecnormalize.pkl): give its VecNormalize.save file (--vecnormalize FILE)"
        )
    if vn is not None and known and not trained_norm:
        raise ValueError(
            f"{where} was not trained behind VecNormalize, so the statistics {vn} belong to another "
            f"model; remove or rename them"
        )
    obs_norm = ObsNorm.from_pickle(vn) if vn is not None else None
    _check_obs(model, kind, where)
    source = f"{path if path is not None else where} ({word}" + (f"; VecNormalize statistics {vn})" if vn else ")")
    extra: dict[str, Any] = {"source": source, "wrappers": ws, **_training_record(model, path)}
    if vn is not None:
        extra.update(
            vecnormalize=str(vn),
            vecnormalize_sha256=files_digest(vn)["sha256"],
            norm_reward=bool(obs_norm.norm_reward) if obs_norm is not None else False,
        )
    return SB3Agent(
        spec, model, algo=algo, feature_kind=kind, action_scale=scale, obs_norm=obs_norm, meta={**extra, **(meta or {})}
    )


def load_sb3_zip(
    path: str | Path,
    env_id: str | EnvSpec | None = None,
    *,
    algo: str | None = None,
    hyperparams: str | Path | dict | None = None,
    vecnormalize: str | Path | None = None,
    plain_env: bool = False,
    action_scale: float | None = None,
) -> SB3Agent:
    """The agent of a bare SB3 ``.zip`` (module docstring), on the user's word for its pipeline.

    ``algo``: the algorithm (default: read from the zip); one of ``plain_env=True`` (trained on
    ``gym.make(env_id)`` itself, no wrappers), ``action_scale=S`` (behind ``ActionScale(S)`` on the raw
    observations) or ``hyperparams``: the rl-zoo3 YAML file (or its entry as a dict) it was trained with, whose
    ``env_wrapper`` and ``env_kwargs`` are replayed; ``vecnormalize``: the ``VecNormalize.save`` file (default:
    one beside the zip by the usual names).  Without one of the three, or with a VecNormalize that the zip and the
    statistics disagree on, ``ValueError``.  The agent is made for ``env_id``'s env and the tasks of its default
    sampler (the YAML's ``env_kwargs`` if given; an :class:`EnvSpec` as given).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path} is missing")
    if path.name == "model.zip" and (path.parent / "agent.json").is_file():
        raise ValueError(
            f"{path} is the model of the saved agent {path.parent}: evaluate the directory, whose "
            f"agent.json records its env and pipeline"
        )
    model = _load_model(path, algo)
    return _agent_on_word(
        model,
        str(path),
        env_id,
        algo or algo_of_zip(path),
        plain_env=plain_env,
        action_scale=action_scale,
        vecnormalize=vecnormalize,
        beside=_vecnormalize_beside(path),
        meta=None,
        hyperparams=hyperparams,
        path=path,
    )


class _ZooLoader(yaml.SafeLoader):
    """YAML with rl-zoo3's ``OrderedDict`` tags read as plain dicts (no arbitrary Python objects)."""


def _ordered_dict(loader: yaml.Loader, node: yaml.Node) -> dict:
    seq = loader.construct_sequence(node.value[0] if isinstance(node, yaml.SequenceNode) else node, deep=True)
    return {k: v for k, v in seq}


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def _zoo_yaml(path: Path) -> dict:
    try:
        doc = yaml.load(path.read_text(), Loader=_ZooLoader)  # noqa: S506 - a SafeLoader subclass
    except FileNotFoundError:
        raise ValueError(f"{path} is missing") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not readable YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a mapping")
    return doc


def _yaml_entry(path: Path, env_id: str) -> dict:
    doc = _zoo_yaml(path)
    if env_id not in doc:
        raise ValueError(f"{path} has no entry for {env_id!r} (entries: {sorted(doc)})")
    return dict(doc[env_id])


def load_zoo_run(path: str | Path, env_id: str | EnvSpec | None = None, *, best: bool = False) -> SB3Agent:
    """The agent of an rl-zoo3 run directory ``logs/<algo>/<env id>_<n>/`` (the final model, or ``best_model.zip``
    with ``best``): algorithm and env kwargs from ``args.yml``, wrappers from ``config.yml``, statistics from
    ``vecnormalize.pkl``."""
    p = Path(path)
    runs = [z for z in sorted(p.glob("*.zip")) if (p / z.stem / "config.yml").is_file()]
    if not runs:
        raise ValueError(f"{p} is not an rl-zoo3 run directory (no <env>.zip beside <env>/config.yml)")
    name = runs[0].stem
    params = p / name
    args = _zoo_yaml(params / "args.yml") if (params / "args.yml").is_file() else {}
    hp = _zoo_yaml(params / "config.yml")
    algo = str(args.get("algo") or p.parent.name)
    zoo_env = bare_env_id(str(args.get("env") or name))
    spec = training_spec(zoo_env, **dict(args.get("env_kwargs") or hp.get("env_kwargs") or {}))
    if env_id is not None:
        want = env_id.env_id if isinstance(env_id, EnvSpec) else bare_env_id(env_id)
        if want != spec.env_id:
            raise ValueError(f"{p} was trained on {spec.env_id!r}, not {want!r}")
    model_path = p / "best_model.zip" if best else runs[0]
    model = _load_model(model_path, algo)
    kind, scale, ws = _pipeline_of_hyperparams(hp, str(params / "config.yml"))
    obs_norm = None
    if hp.get("normalize") and (params / "vecnormalize.pkl").is_file():
        obs_norm = ObsNorm.from_pickle(params / "vecnormalize.pkl")
    elif hp.get("normalize"):
        raise ValueError(f"{params / 'config.yml'} says normalize but {params / 'vecnormalize.pkl'} is missing")
    _check_obs(model, kind, str(model_path))
    return SB3Agent(
        spec,
        model,
        algo=algo,
        feature_kind=kind,
        action_scale=scale,
        obs_norm=obs_norm,
        meta={
            "source": f"rl-zoo3 run {p}",
            "wrappers": ws,
            **_training_record(model, model_path),
            **({"norm_reward": obs_norm.norm_reward} if obs_norm is not None else {}),
        },
    )
