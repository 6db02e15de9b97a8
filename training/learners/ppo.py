"""PPO (stable-baselines3) on the natively batched vector env, and the saved :class:`PPOAgent`.

```bash
python -m training.learners.ppo --env RRPassiveShoulder-v0 --timesteps 1000000 --seed 0 --out out/ppo/shoulder
python -m training.learners.ppo --env RRPassiveShoulder-v0 --timesteps 2000000 --seed 0 --out out/ppo/shoulder   # continues
tensorboard --logdir out/ppo/shoulder/tb
```

The hyperparameters are an rl-zoo3 YAML (default ``training/configs/ppo.yml``) that rl-zoo3 also accepts::

    python -m rl_zoo3.train --algo ppo --env RRPassiveShoulder-v0 --gym-packages rr_env \
        --conf-file training/configs/ppo.yml

There, ``env_wrapper`` names Gymnasium wrappers of :mod:`training.wrappers` on single envs; here the same
entries become their VecEnv forms on :class:`rr_env.vector.RRArmVectorEnv` through
:class:`rr_env.sb3.SB3VecEnvAdapter` (``n_envs`` sub-envs advanced by one batched call).  The stack is
``adapter -> VecMonitor (the env's own returns) -> reward -> action scale -> features -> VecNormalize``;
``VecNormalize``'s gamma is PPO's, and evaluation uses its statistics frozen (``training=False``,
``norm_reward=False``).  Episodes end at the task's horizon as ``terminated`` (the adapter reports
``TimeLimit.truncated = False``), so PPO does not bootstrap past T.

Outputs in ``--out``: ``agent.json`` + ``model.zip`` + ``obs_norm.npz`` (the :class:`PPOAgent` that
:func:`training.load_agent` reads), ``vecnormalize.pkl``, ``config.json`` (everything needed to rerun),
``checkpoints/step_<n>/`` (the newest full-state checkpoint: model, env stack, RNGs, learning curve, every
``checkpoint_freq`` steps and at the end; the same command continues from it, bit for bit), ``tb/``
(TensorBoard: SB3's ``train/``, ``rollout/`` -- with ``rollout/success_rate`` from ``info["is_success"]`` -- and
the ``heldout/`` keys of :class:`training.callbacks.HeldOutEvalCallback` on the env's held-out suite, at the steps
of ``eval_curve.jsonl``: a learning curve for the report, nothing is selected on it) and
``eval_curve.jsonl`` (success and J/J* on held-out tasks against env steps).  ``agent.json`` holds the run's
``config_hash`` (:func:`run_settings`): the same ``--out`` with other settings is refused.

**Residual PPO** (``--base-agent DIR``, e.g. a plan-library agent; hyperparameters
``training/configs/ppo_residual.yml``): the policy's action is added to a fixed base agent's,
``clip(base(obs) + a, -1, 1)`` (:class:`training.wrappers.VecResidualAction` at the bottom of the stack), and
its action head starts at zero, so training starts from the base agent and PPO only learns corrections
(residual RL, Silver et al. 2018; Johannink et al. 2019).  The base agent is copied into ``OUT/base/``; the
saved agent (kind ``"ppo-residual"``, :class:`ResidualPPOAgent`) is that copy plus the residual policy.
"""

from __future__ import annotations

from training.common.extras import require
from training.common.yaml_config import CONFIG_DIR

require("torch", "stable_baselines3", "yaml", by="training.learners.ppo")

import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterable  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import yaml  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

import rr_env  # noqa: E402,F401 - registers the environments
from rr_env.cli import check_output_dir, fail, interruptible, parse  # noqa: E402
from rr_env.sb3 import SB3VecEnvAdapter  # noqa: E402
from training.agents.sb3 import ObsNorm, SB3Agent, load_sb3_dir  # noqa: E402
from training.callbacks import HeldOutEvalCallback  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.checkpoint import (  # noqa: E402
    CHECKPOINT_DIR,
    env_state,
    latest_checkpoint_dir,
    read_checkpoint_state,
    require_key,
    restore_env_state,
    restore_rng_state,
    rng_state,
    save_checkpoint_dir,
)
from training.common.io import OutputLock, atomic_write_text, staged_directory  # noqa: E402
from training.common.provenance import settings_hash  # noqa: E402
from training.common.registry import load_agent, read_agent_json  # noqa: E402
from training.common.spec import EnvSpec, bare_env_id, training_spec  # noqa: E402
from training.suites import check_training_seed, default_suite  # noqa: E402
from training.wrappers import VecResidualAction, wrap_vec_env, wrapper_settings  # noqa: E402

__all__ = [
    "PPOConfig",
    "PPOAgent",
    "ResidualPPOAgent",
    "RESIDUAL_YAML",
    "RESIDUAL_KIND",
    "load_hyperparams",
    "make_train_env",
    "train_ppo",
    "PPOResult",
    "HeldOutEvalCallback",
    "PPOCommand",
    "check_run_dir",
    "latest_checkpoint",
    "save_checkpoint",
    "run_settings",
    "check_base_agent",
]

DEFAULT_YAML = CONFIG_DIR / "ppo.yml"
RESIDUAL_YAML = CONFIG_DIR / "ppo_residual.yml"
"""The hyperparameters of residual PPO (a smaller action range and exploration than PPO from scratch)."""
_ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "env_kwargs", "policy_kwargs")


@dataclass
class PPOConfig:
    """Settings of one PPO run (the YAML holds the algorithm's hyperparameters)."""

    env_id: str = "RRPassiveShoulder-v0"
    """Environment id."""
    out: str = field(kw_only=True)
    """Output directory (required, as every learner's)."""
    seed: int = 0
    """Seed of PPO and of the training task streams (sub-env i draws with seed + i)."""
    total_timesteps: int | None = None
    """Env steps; None: the YAML's n_timesteps."""
    hyperparams: str = str(DEFAULT_YAML)
    """rl-zoo3 style YAML with one entry per env id."""
    overrides: dict = field(default_factory=dict)
    """Hyperparameters that replace the YAML's (e.g. {"n_envs": 8})."""
    eval_freq: int = 100_000
    """Evaluate on held-out tasks every this many env steps (0: never)."""
    eval_tasks: int = 64
    """Number of held-out suite tasks in those evaluations."""
    checkpoint_freq: int = 200_000
    """Full-state checkpoint (model, envs, RNGs) every this many env steps (0: only at the end)."""
    progress_bar: bool = True
    """Show SB3's progress bar."""
    device: str = "cpu"
    """Torch device."""
    base_agent: str | None = None
    """A saved agent directory whose actions the policy corrects: residual PPO (module docstring; give it the
    hyperparameters of training/configs/ppo_residual.yml).  None: PPO from scratch."""
    critic_warmup: int = 0
    """Env steps during which only the value function learns, the policy frozen (residual PPO: a critic of the
    base agent before the policy moves; 0: none)."""
    base_agent_hash: str | None = None
    """The config_hash the base agent must record (None: the one it records; the benchmark sets the hash of the
    agent it builds there, so a rebuilt base is never corrected by a policy trained on another)."""

    def __post_init__(self) -> None:
        if not isinstance(self.out, str) or not self.out:
            raise ValueError(f"PPOConfig.out must be a directory, got {self.out!r}")
        check_training_seed(self.seed)
        if self.seed < 0:
            raise ValueError(f"PPOConfig.seed must be an integer >= 0, got {self.seed!r}")
        for k, least in (
            ("total_timesteps", 1),
            ("eval_freq", 0),
            ("eval_tasks", 1),
            ("checkpoint_freq", 0),
            ("critic_warmup", 0),
        ):
            v = getattr(self, k)
            if v is None and k == "total_timesteps":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
                flag = "--timesteps" if k == "total_timesteps" else f"--{k.replace('_', '-')}"
                raise ValueError(f"PPOConfig.{k} ({flag}) must be an integer >= {least}, got {v!r}")
        if not isinstance(self.overrides, dict):
            raise ValueError(f"PPOConfig.overrides must be a mapping of hyperparameters, got {self.overrides!r}")


def _lin(v: Any) -> Any:
    if isinstance(v, str) and v.startswith("lin_"):
        start = float(v[4:])
        return lambda p: p * start
    return v


def load_hyperparams(path: str | Path, env_id: str, overrides: dict | None = None) -> dict:
    """The YAML entry of ``env_id`` (rl-zoo3 format: strings for ``normalize``/``policy_kwargs`` evaluated);
    ``ValueError`` naming the file if it is unreadable, has no such entry or a bad ``n_envs``."""
    doc = _read_yaml(path)
    if env_id not in doc:
        raise ValueError(f"{path} has no entry for {env_id!r} (entries: {sorted(doc)})")
    hp = dict(doc[env_id])
    hp.update(overrides or {})
    n = hp.get("n_envs", 64)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n_envs must be a positive integer (sub-envs), got {n!r} ({path} with the overrides)")
    for k in ("normalize", "policy_kwargs"):
        if isinstance(hp.get(k), str):
            hp[k] = eval(hp[k], {"__builtins__": {}}, {"dict": dict, "nn": nn, "True": True, "False": False})
    return hp


def _check_seeds(seed: int, n_envs: int) -> None:
    check_training_seed(seed)
    check_training_seed(seed + n_envs - 1)


def make_train_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict | None = None):
    """The SB3 VecEnv over the native vector env (SAME_STEP autoreset), seeded, under a ``VecMonitor``."""
    _check_seeds(seed, n_envs)
    venv = gym.make_vec(
        env_id,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **(env_kwargs or {}),
    )
    adapter = SB3VecEnvAdapter(venv)
    adapter.seed(seed)
    return VecMonitor(adapter, info_keywords=("success", "energy"))


def _wrap(venv, hp: dict):
    gamma = float(hp.get("gamma", 0.99))
    for entry in hp.get("env_wrapper") or []:
        if isinstance(entry, dict) and "training.wrappers.ShapedReward" in entry:
            g = (entry["training.wrappers.ShapedReward"] or {}).get("gamma")
            if g is not None and abs(float(g) - gamma) > 1e-12:
                raise ValueError(
                    f"ShapedReward gamma {g} must equal PPO's gamma {gamma} (shaping keeps the optimum only then)"
                )
    return wrap_vec_env(venv, hp.get("env_wrapper"), gamma=gamma)


def _agent_settings(hp: dict) -> tuple[str, float]:
    ws = wrapper_settings(hp.get("env_wrapper"))
    kind = ws.get("training.wrappers.FeatureObservation", None)
    kind = "raw" if kind is None else kind.get("kind", "errors")
    scale = float(ws.get("training.wrappers.ActionScale", {}).get("scale", 1.0))
    return kind, scale


def _train_env_spec(env_id: str, hp: dict) -> EnvSpec:
    """The env PPO trains on and its tasks: ``env_id`` with the YAML's ``env_kwargs``, its default sampler's tasks."""
    return training_spec(env_id, **dict(hp.get("env_kwargs") or {}))


class PPOAgent(SB3Agent):
    """A trained PPO policy: features -> frozen VecNormalize statistics -> SB3 policy -> action scale
    (:class:`training.agents.sb3.SB3Agent` with the algorithm PPO; saved as kind ``"ppo"``).

    ``env`` is the env it was trained on (its ``max_torque`` is saved in ``agent.json``).
    """

    name = "ppo"
    kind = "ppo"

    def __init__(
        self,
        env: str | EnvSpec,
        model,
        *,
        algo: str = "ppo",
        feature_kind: str = "raw",
        action_scale: float = 1.0,
        obs_norm: ObsNorm | None = None,
        meta: dict | None = None,
    ) -> None:
        super().__init__(
            env, model, algo=algo, feature_kind=feature_kind, action_scale=action_scale, obs_norm=obs_norm, meta=meta
        )
        self.name = "ppo"

    @classmethod
    def from_training(cls, env_id: str, model, vecnorm, hp: dict, meta: dict | None = None) -> PPOAgent:
        """The agent of a model being trained here, with its hyperparameters' wrappers and its VecNormalize."""
        kind, scale = _agent_settings(hp)
        obs_norm = ObsNorm.of(vecnorm) if isinstance(vecnorm, VecNormalize) else None
        pipeline = {
            "wrappers": wrapper_settings(hp.get("env_wrapper")),  # the pipeline agent.json records
            "norm_reward": bool(isinstance(vecnorm, VecNormalize) and vecnorm.norm_reward),
        }
        return cls(
            _train_env_spec(env_id, hp),
            model,
            feature_kind=kind,
            action_scale=scale,
            obs_norm=obs_norm,
            meta={**pipeline, **(meta or {})},
        )

    @classmethod
    def load(cls, path: str | Path) -> PPOAgent:
        return load_sb3_dir(path, cls=cls)


@dataclass
class PPOResult:
    """What :func:`train_ppo` returns."""

    agent: Agent
    """A :class:`PPOAgent`, or a :class:`ResidualPPOAgent` for a run with a base agent."""
    out: Path
    timesteps: int
    wall_s: float
    curve: list[dict]
    resumed_from: int | None = None
    """The env step of the checkpoint the run continued from (None: started afresh)."""


CHECKPOINT_VERSION = 1
"""Version of the full-state checkpoints of ``out/checkpoints/step_<n>/``."""


def run_settings(cfg: PPOConfig, hp: dict) -> dict:
    """What a run's results depend on (the agent's ``config_hash``): env, seed, the YAML entry as read (with the
    overrides), the held-out evaluations; not the output directory, the checkpoints, the progress bar or the
    total steps (a longer run continues a shorter one)."""
    out = {
        "env_id": bare_env_id(cfg.env_id),
        "seed": cfg.seed,
        "device": cfg.device,
        "eval_freq": cfg.eval_freq,
        "eval_tasks": cfg.eval_tasks,
        "hyperparams": {k: v for k, v in hp.items() if k != "n_timesteps"},
    }
    if cfg.base_agent is not None:
        out["base_agent"] = _base_identity(cfg)
    if cfg.critic_warmup:
        out["critic_warmup"] = cfg.critic_warmup
    return out


def _base_identity(cfg: PPOConfig) -> dict:
    """The base agent of a residual run as its settings know it: its config_hash (``cfg.base_agent_hash``, else
    the one its ``agent.json`` records; :func:`_base_agent` refuses a base that records another)."""
    if cfg.base_agent_hash is not None:
        return {"config_hash": cfg.base_agent_hash}
    meta = read_agent_json(Path(cfg.base_agent))
    return {"config_hash": meta.get("config_hash")}


RESIDUAL_KIND = "ppo-residual"
"""The ``kind`` of a saved residual PPO agent."""


class ResidualPPOAgent(Agent):
    """Residual PPO (module docstring): ``clip(base(obs) + residual(obs), -1, 1)``, the base a saved agent and the
    residual a :class:`PPOAgent`; saved as the residual's files with ``agent.json`` of kind ``"ppo-residual"`` and
    the base agent in ``base/``."""

    name = RESIDUAL_KIND
    kind = RESIDUAL_KIND

    def __init__(self, base: Agent, residual: PPOAgent, meta: dict | None = None) -> None:
        super().__init__(residual.spec)
        if base.env_id != residual.env_id:
            raise ValueError(f"the base agent acts in {base.env_id}, the residual policy in {residual.env_id}")
        self.base, self.residual = base, residual
        self.meta = dict(meta if meta is not None else residual.meta)

    def reset(self, task) -> None:
        super().reset(task)
        self.base.reset(self.tasks)
        self.residual.reset(self.tasks)

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        b, _ = self.base.predict(obs)
        r, _ = self.residual.predict(obs, deterministic=deterministic)
        return np.clip(b + r, -1.0, 1.0)

    def describe(self) -> dict:
        return {
            **super().describe(),
            "kind": RESIDUAL_KIND,
            "base": self.base.describe(),
            "residual": self.residual.describe(),
            **{k: self.meta[k] for k in ("seed", "timesteps") if k in self.meta},
        }

    @classmethod
    def load(cls, path: str | Path) -> ResidualPPOAgent:
        """The agent saved in the run directory ``path`` (its base agent in ``path/base``)."""
        path = Path(path)
        residual = PPOAgent.load(path)
        return cls(load_agent(path / "base"), residual, residual.meta)


def _read_yaml(path: str | Path) -> dict:
    """The hyperparameter file as a mapping; ``ValueError`` naming it if it is missing or not a YAML mapping."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"hyperparameter file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"hyperparameter file {path}: not readable YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"hyperparameter file {path}: not a mapping of env ids to hyperparameters")
    return doc


def _raw_entry(path: str | Path, env_id: str, overrides: dict | None) -> dict:
    doc = _read_yaml(path)
    return {**dict(doc[env_id]), **dict(overrides or {})}


class _FullCheckpoint(BaseCallback):
    """At the start of a rollout every ``freq`` env steps: the model, the whole env stack, the RNGs and the
    learning curve into ``out/checkpoints/step_<n>/`` (written aside and renamed: a kill leaves the previous one);
    only the newest is kept.  With ``restore``, the RNGs are set at the start of training (the resumed run)."""

    def __init__(self, out: Path, freq: int, config_hash: str, curve: list[dict], restore: dict | None) -> None:
        super().__init__()
        self.dir, self.freq, self.config_hash, self.curve = out / CHECKPOINT_DIR, freq, config_hash, curve
        self.restore = restore
        self.next_at: float = 0
        self.skip_once = restore is not None

    def _on_training_start(self) -> None:
        self.next_at = (self.num_timesteps // self.freq + 1) * self.freq if self.freq > 0 else math.inf
        if self.restore is not None:
            restore_rng_state(self.restore)

    def _on_rollout_start(self) -> None:
        if self.skip_once:  # the state just restored
            self.skip_once = False
            return
        if self.num_timesteps >= self.next_at:
            save_checkpoint(self.dir, self.model, self.curve, self.config_hash)
            while self.next_at <= self.num_timesteps:
                self.next_at += self.freq

    def _on_step(self) -> bool:
        return True


class _CriticWarmup(BaseCallback):
    """Freeze the policy (its MLP branch, action head and log std) for the updates of the first ``steps`` env
    steps, so that only the value function learns (Adam skips parameters without a gradient)."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = int(steps)

    def _actor(self) -> list:
        pol = self.model.policy
        params = list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters())
        return params + ([pol.log_std] if hasattr(pol, "log_std") else [])

    def _on_rollout_end(self) -> None:
        frozen = self.num_timesteps <= self.steps
        for prm in self._actor():
            prm.requires_grad_(not frozen)

    def _on_step(self) -> bool:
        return True


def save_checkpoint(directory: Path, model, curve: list[dict], config_hash: str) -> Path:
    """One full-state checkpoint (model, env stack, RNGs, curve) as ``directory/step_<n>``; older ones removed."""
    n = int(model.num_timesteps)
    state = {
        "num_timesteps": n,
        "config_hash": config_hash,
        "env": env_state(model.get_env()),
        "rng": rng_state(),
        "curve": list(curve),
    }
    return save_checkpoint_dir(directory, n, state, lambda tmp: model.save(tmp / "model.zip"), CHECKPOINT_VERSION)


def latest_checkpoint(out: str | Path) -> Path | None:
    """The newest complete full-state checkpoint of a run directory (None if there is none)."""
    return latest_checkpoint_dir(Path(out) / CHECKPOINT_DIR, required=("model.zip",))


def finished_run(out: str | Path) -> dict | None:
    """``agent.json`` of a finished run in ``out`` (None if there is none)."""
    p = Path(out) / "agent.json"
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text())
    except ValueError:
        raise ValueError(f"{p}: not valid JSON (a damaged run); remove {out}") from None
    return doc if isinstance(doc, dict) else None


def check_run_dir(cfg: PPOConfig) -> str:
    """The run's ``config_hash``; ``ValueError`` if ``cfg.out`` holds a run (finished, or a checkpoint) made with
    other settings, or a finished run longer than asked."""
    env_id = bare_env_id(cfg.env_id)
    hp = load_hyperparams(cfg.hyperparams, env_id, cfg.overrides)
    h = settings_hash(run_settings(cfg, _raw_entry(cfg.hyperparams, env_id, cfg.overrides)))
    total = int(cfg.total_timesteps if cfg.total_timesteps is not None else float(hp["n_timesteps"]))
    if cfg.base_agent is None and (Path(cfg.out) / "base").exists():
        raise ValueError(
            f"{cfg.out} holds a base agent (base/) of a residual run; this run has no --base-agent: use "
            f"another --out or remove it"
        )
    done = finished_run(cfg.out)
    if done is not None and done.get("config_hash") != h:
        raise ValueError(
            f"{cfg.out} holds a PPO run made with other settings (config hash {done.get('config_hash')}, "
            f"this one {h}); use another --out or remove it"
        )
    if done is not None and int(done.get("timesteps", 0)) > total:
        raise ValueError(f"{cfg.out} holds a finished run of {done['timesteps']} steps, more than the {total} asked")
    ck = latest_checkpoint(cfg.out)
    if ck is not None:
        require_key(read_checkpoint_state(ck, CHECKPOINT_VERSION).get("config_hash"), h, ck, "PPO run")
    return h


def train_ppo(cfg: PPOConfig) -> PPOResult:
    """Train PPO as configured, continuing the run in ``cfg.out`` if there is one; save the agent there.

    A run killed at any point (SIGKILL included) and started again with the same settings continues from its
    newest full-state checkpoint (model, env stack, RNGs, learning curve) and ends with the same agent and the
    same learning curve as an uninterrupted run; a finished run of as many steps is returned as it is, one of
    fewer steps is continued from its last state.  ``ValueError`` (before any work) if ``cfg.out`` holds a run of
    other settings (:func:`check_run_dir`) or another process is writing it (:class:`training.common.io.OutputLock`).
    """
    t0 = time.perf_counter()
    env_id = bare_env_id(cfg.env_id)
    cfg.env_id = env_id
    config_hash = check_run_dir(cfg)
    hp = load_hyperparams(cfg.hyperparams, env_id, cfg.overrides)
    total = int(cfg.total_timesteps if cfg.total_timesteps is not None else float(hp["n_timesteps"]))
    n_envs = int(hp.get("n_envs", 64))
    _check_seeds(cfg.seed, n_envs)
    out = Path(cfg.out)
    with OutputLock(out, "PPO run"):
        done = finished_run(out)
        if done is not None and int(done.get("timesteps", 0)) == total:
            agent = ResidualPPOAgent.load(out) if cfg.base_agent is not None else PPOAgent.load(out)
            return PPOResult(agent, out, total, float(done.get("wall_s", 0.0)), _read_curve(out), resumed_from=total)
        return _train(cfg, hp, total, n_envs, out, config_hash, t0)


def _read_curve(out: Path) -> list[dict]:
    f = out / "eval_curve.jsonl"
    return [json.loads(line) for line in f.read_text().splitlines() if line.strip()] if f.exists() else []


def _train(cfg: PPOConfig, hp: dict, total: int, n_envs: int, out: Path, config_hash: str, t0: float) -> PPOResult:
    env_id = cfg.env_id
    base = _base_agent(cfg, out) if cfg.base_agent is not None else None
    venv = make_train_env(env_id, n_envs, cfg.seed, hp.get("env_kwargs"))
    if base is not None:
        venv = VecResidualAction(venv, base)
    venv = _wrap(venv, hp)
    gamma = float(hp.get("gamma", 0.99))
    norm = hp.get("normalize", False)
    norm_kwargs = dict(norm) if isinstance(norm, dict) else ({} if norm else None)
    algo_kwargs = {k: _lin(v) for k, v in hp.items() if k not in _ZOO_KEYS}
    if norm_kwargs is not None:
        norm_kwargs["gamma"] = gamma
        venv = VecNormalize(venv, **norm_kwargs)
    ck = latest_checkpoint(out)
    state = read_checkpoint_state(ck, CHECKPOINT_VERSION) if ck is not None else None
    if state is not None:
        restore_env_state(venv, state["env"])
        model = PPO.load(
            ck / "model.zip",
            env=venv,
            device=cfg.device,
            tensorboard_log=str(out / "tb"),
            force_reset=False,
            custom_objects={k: _lin(v) for k, v in algo_kwargs.items() if k in ("learning_rate", "clip_range")},
        )
        curve = list(state["curve"])
        t0 -= float(curve[-1]["wall_s"]) if curve else 0.0
    else:
        model = PPO(
            hp.get("policy", "MlpPolicy"),
            venv,
            seed=cfg.seed,
            verbose=0,
            device=cfg.device,
            tensorboard_log=str(out / "tb"),
            policy_kwargs=hp.get("policy_kwargs"),
            **algo_kwargs,
        )
        if base is not None:  # the residual starts at zero: the first policy is the base agent
            with torch.no_grad():
                model.policy.action_net.weight.zero_()
                model.policy.action_net.bias.zero_()
        curve = []
    atomic_write_text(out / "eval_curve.jsonl", "".join(json.dumps(r) + "\n" for r in curve), durable=False)
    atomic_write_text(
        out / "config.json",
        json.dumps(
            {
                "config": asdict(cfg),
                "config_hash": config_hash,
                "hyperparams": {k: (v if not callable(v) else str(v)) for k, v in hp.items()},
            },
            indent=1,
            default=str,
        )
        + "\n",
        durable=False,
    )
    callbacks: list[BaseCallback] = [
        _FullCheckpoint(out, cfg.checkpoint_freq, config_hash, curve, None if state is None else state["rng"])
    ]
    if cfg.critic_warmup > 0:
        callbacks.append(_CriticWarmup(cfg.critic_warmup))
    if cfg.eval_freq > 0:
        callbacks.append(
            HeldOutEvalCallback(  # the learning curve of the report (nothing selects on it)
                eval_freq=cfg.eval_freq,
                n_tasks=cfg.eval_tasks,
                suite=default_suite(env_id),
                curve_path=out / "eval_curve.jsonl",
                curve=curve,
                t0=t0,
                make_agent=lambda m: _run_agent(PPOAgent.from_training(env_id, m, m.get_env(), hp), base),
            )
        )
    remaining = max(0, total - int(model.num_timesteps))
    model.learn(
        remaining,
        callback=callbacks,
        progress_bar=cfg.progress_bar,
        reset_num_timesteps=state is None,
        tb_log_name="PPO",
    )
    vecnorm = model.get_env() if isinstance(model.get_env(), VecNormalize) else None
    if vecnorm is not None:
        vecnorm.save(str(out / "vecnormalize.pkl"))
    save_checkpoint(out / CHECKPOINT_DIR, model, curve, config_hash)  # a longer run continues from here
    wall = time.perf_counter() - t0
    meta = {
        "seed": cfg.seed,
        "timesteps": int(model.num_timesteps),
        "wall_s": round(wall, 1),
        "n_envs": n_envs,
        "hyperparams_file": str(cfg.hyperparams),
        "config_hash": config_hash,
    }
    residual = PPOAgent.from_training(env_id, model, vecnorm, hp, meta)
    if base is not None:
        residual.kind = RESIDUAL_KIND  # agent.json: the run is a residual agent (its base in out/base)
        residual.meta["base_agent"] = "base"
    _save_in_place(residual, out)
    agent = _run_agent(residual, base)
    venv.close()
    return PPOResult(
        agent,
        out,
        int(model.num_timesteps),
        wall,
        curve,
        resumed_from=None if state is None else int(state["num_timesteps"]),
    )


def _run_agent(residual: PPOAgent, base: Agent | None) -> Agent:
    """The agent of a run: the PPO policy, or the residual agent on ``base``."""
    return residual if base is None else ResidualPPOAgent(base, residual, residual.meta)


def check_base_agent(cfg: PPOConfig, hp: dict) -> Agent:
    """The base agent of a residual run, loaded and checked to act in the env the run trains on; ``ValueError``
    naming it if it is missing, damaged or made for another env (the other arm, another ``max_torque``)."""
    src = Path(cfg.base_agent)
    try:
        base = load_agent(src)
    except Exception as exc:  # noqa: BLE001 - a loader's own errors for a damaged file: one line, named
        what = str(exc).splitlines()[0] if str(exc) else ""
        raise ValueError(
            f"the base agent {src}: {what if isinstance(exc, ValueError) else type(exc).__name__ + ': ' + what}"
        ) from None
    base.spec.require_compatible(
        _train_env_spec(bare_env_id(cfg.env_id), hp),
        what=f"the base agent {src}",
        other_what="the env this run trains on",
    )
    return base


def _base_agent(cfg: PPOConfig, out: Path) -> Agent:
    """The base agent of a residual run, copied into ``out/base`` (kept if it is already the same agent), after
    :func:`check_base_agent` (a damaged or foreign base is never copied)."""
    src, dst = Path(cfg.base_agent), out / "base"
    check_base_agent(cfg, load_hyperparams(cfg.hyperparams, bare_env_id(cfg.env_id), cfg.overrides))
    want, has = _base_identity(cfg)["config_hash"], read_agent_json(src).get("config_hash")
    if has != want:
        raise ValueError(f"{src} records config_hash {has!r}, this run needs {want!r}")
    if not (dst / "agent.json").exists() or read_agent_json(dst).get("config_hash") != want:
        with staged_directory(dst) as tmp:
            shutil.copytree(
                src, tmp, dirs_exist_ok=True, ignore=shutil.ignore_patterns(CHECKPOINT_DIR, "tb", "*.partial.*")
            )
    return load_agent(dst)


def _save_in_place(agent: PPOAgent, out: Path) -> None:
    """The agent's files into the run directory: model.zip and obs_norm.npz first, agent.json (what makes the run
    finished) last, each renamed into place."""
    tmp = out / ".agent"
    shutil.rmtree(tmp, ignore_errors=True)
    agent.save(tmp)
    for name in ("model.zip", "obs_norm.npz"):
        if (tmp / name).exists():
            os.replace(tmp / name, out / name)
    os.replace(tmp / "agent.json", out / "agent.json")
    shutil.rmtree(tmp, ignore_errors=True)


@dataclass
class PPOCommand:
    """``python -m training.learners.ppo``: PPO on the batched rr_env vector env."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The run's settings (``--base-agent DIR --hyperparams training/configs/ppo_residual.yml``: residual PPO)."""
    n_envs: int | None = None
    """Override the YAML's n_envs."""


PPO_ALIASES = {
    "env_id": ["--env"],
    "total_timesteps": ["--timesteps"],
    "hyperparams": ["--conf-file"],
    "progress_bar": ["--progress"],
}
"""Short flags (``--env``, ``--timesteps``, rl-zoo3's ``--conf-file``, ``--progress``)."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.ppo`` (:class:`PPOCommand`); bad input, an ``--out`` of another run's settings or one
    another process is writing: one ``error:`` line, exit status 2, before any work.  Rerun the same command
    after an interruption (Ctrl-C, a kill) to continue from the newest checkpoint."""
    cmd = parse(
        PPOCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.ppo",
        description=__doc__.split("\n\n")[0],
        aliases=PPO_ALIASES,
        epilog=CLI_EPILOG,
    )
    cfg = cmd.ppo
    if cmd.n_envs is not None:
        cfg.overrides = {**cfg.overrides, "n_envs": cmd.n_envs}
    try:  # checked before any work (the numbers by PPOConfig itself)
        check_output_dir(cfg.out)
        hp = load_hyperparams(cfg.hyperparams, bare_env_id(cfg.env_id), cfg.overrides)
        _check_seeds(cfg.seed, int(hp.get("n_envs", 64)))
        if cfg.base_agent is not None:
            check_base_agent(cfg, hp)
        check_run_dir(cfg)
        lock = OutputLock(cfg.out, "PPO run").acquire()
    except (ValueError, OSError, yaml.YAMLError) as exc:
        return fail(exc)
    torch.set_num_threads(1)
    try:
        res = train_ppo(cfg)
    finally:
        lock.release()
    last = res.curve[-1] if res.curve else {}
    print(
        json.dumps(
            {
                "out": str(res.out),
                "timesteps": res.timesteps,
                "wall_s": round(res.wall_s, 1),
                "resumed_from": res.resumed_from,
                **last,
            }
        )
    )
    return 0


CLI_EPILOG = """Resuming: a run killed at any point (Ctrl-C, SIGKILL) continues from its newest full-state checkpoint when
the same command is run again, and ends with the same agent as an uninterrupted run; a finished run is reported
as it is, and asked for more --timesteps it continues.  An --out that
holds a run of other settings is refused."""


if __name__ == "__main__":
    raise SystemExit(main())
