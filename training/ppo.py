"""PPO (stable-baselines3) on the natively batched vector env, and the saved :class:`PPOAgent`.

```bash
python -m training.ppo --env RRPassiveShoulder-v0 --timesteps 1000000 --seed 0 --out out/ppo/shoulder
python -m training.ppo --env RRPassiveShoulder-v0 --timesteps 2000000 --seed 0 --out out/ppo/shoulder --resume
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
``checkpoints/`` (model and VecNormalize every ``checkpoint_freq`` steps; ``--resume`` continues from the
latest), ``tb/`` (TensorBoard: SB3's ``train/``, ``rollout/`` and this module's ``eval/`` keys) and
``eval_curve.jsonl`` (success and J/J* on held-out tasks against env steps).
"""

from __future__ import annotations

from training.common.extras import require

require("torch", "stable_baselines3", "yaml", by="training.ppo")

import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Iterable  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import yaml  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

import rr_env  # noqa: E402,F401 - registers the environments
from rr_env.sb3 import SB3VecEnvAdapter  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.cli import check_output_dir, fail, parse  # noqa: E402
from training.common.spec import EnvSpec, bare_env_id, env_spec  # noqa: E402
from training.evaluate import evaluate_suite  # noqa: E402
from training.features import features  # noqa: E402
from training.suites import check_training_seed, default_suite  # noqa: E402
from training.wrappers import wrap_vec_env, wrapper_settings  # noqa: E402

__all__ = ["PPOConfig", "PPOAgent", "load_hyperparams", "make_train_env", "train_ppo", "PPOResult",
           "HeldOutEvalCallback", "PPOCommand"]

DEFAULT_YAML = Path(__file__).resolve().parent / "configs" / "ppo.yml"
_ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "env_kwargs", "policy_kwargs")


@dataclass
class PPOConfig:
    """Settings of one PPO run (the YAML holds the algorithm's hyperparameters)."""

    env_id: str = "RRPassiveShoulder-v0"
    """Environment id."""
    out: str = "out/ppo"
    """Output directory."""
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
    """Checkpoint every this many env steps (0: never)."""
    resume: bool = False
    """Continue from the latest checkpoint in out/checkpoints."""
    progress_bar: bool = True
    """Show SB3's progress bar."""
    device: str = "cpu"
    """Torch device."""


def _lin(v: Any) -> Any:
    if isinstance(v, str) and v.startswith("lin_"):
        start = float(v[4:])
        return lambda p: p * start
    return v


def load_hyperparams(path: str | Path, env_id: str, overrides: dict | None = None) -> dict:
    """The YAML entry of ``env_id`` (rl-zoo3 format: strings for ``normalize``/``policy_kwargs`` evaluated)."""
    doc = yaml.safe_load(Path(path).read_text())
    if env_id not in doc:
        raise ValueError(f"{path} has no entry for {env_id!r} (entries: {sorted(doc)})")
    hp = dict(doc[env_id])
    hp.update(overrides or {})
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
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, **(env_kwargs or {}))
    adapter = SB3VecEnvAdapter(venv)
    adapter.seed(seed)
    return VecMonitor(adapter, info_keywords=("success", "energy"))


def _wrap(venv, hp: dict):
    gamma = float(hp.get("gamma", 0.99))
    for entry in hp.get("env_wrapper") or []:
        if isinstance(entry, dict) and "training.wrappers.ShapedReward" in entry:
            g = (entry["training.wrappers.ShapedReward"] or {}).get("gamma")
            if g is not None and abs(float(g) - gamma) > 1e-12:
                raise ValueError(f"ShapedReward gamma {g} must equal PPO's gamma {gamma} (shaping keeps the optimum only then)")
    return wrap_vec_env(venv, hp.get("env_wrapper"), gamma=gamma)


def _agent_settings(hp: dict) -> tuple[str, float]:
    ws = wrapper_settings(hp.get("env_wrapper"))
    kind = ws.get("training.wrappers.FeatureObservation", None)
    kind = "raw" if kind is None else kind.get("kind", "errors")
    scale = float(ws.get("training.wrappers.ActionScale", {}).get("scale", 1.0))
    return kind, scale


def _train_env_spec(env_id: str, hp: dict) -> EnvSpec:
    """The env PPO trains on: ``env_id`` with the YAML's ``env_kwargs``."""
    return env_spec(env_id, **dict(hp.get("env_kwargs") or {}))


class PPOAgent(Agent):
    """A trained PPO policy: features -> frozen VecNormalize statistics -> SB3 policy -> action scale.

    ``env`` is the env it was trained on (its ``max_torque`` is saved in ``agent.json``).
    """

    name = "ppo"

    def __init__(self, env: str | EnvSpec, model, obs_mean: np.ndarray | None, obs_var: np.ndarray | None,
                 clip_obs: float, epsilon: float, feature_kind: str, action_scale: float, meta: dict | None = None):
        super().__init__(env)
        self.model, self.feature_kind, self.action_scale = model, feature_kind, float(action_scale)
        self.obs_mean, self.obs_var, self.clip_obs, self.epsilon = obs_mean, obs_var, float(clip_obs), float(epsilon)
        self.meta = meta or {}

    def _act(self, obs, deterministic):
        f = features(obs, self.feature_kind).astype(np.float64)
        if self.obs_mean is not None:
            f = np.clip((f - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)
        a, _ = self.model.predict(f.astype(np.float32), deterministic=deterministic)
        return a

    def describe(self):
        return {**super().describe(), "kind": "ppo", **{k: self.meta[k] for k in ("seed", "timesteps") if k in self.meta}}

    @classmethod
    def from_training(cls, env_id: str, model, vecnorm, hp: dict, meta: dict | None = None) -> "PPOAgent":
        kind, scale = _agent_settings(hp)
        if vecnorm is not None and vecnorm.norm_obs:
            mean, var = vecnorm.obs_rms.mean.copy(), vecnorm.obs_rms.var.copy()
            clip, eps = vecnorm.clip_obs, vecnorm.epsilon
        else:
            mean = var = None
            clip, eps = math.inf, 1e-8
        return cls(_train_env_spec(env_id, hp), model, mean, var, clip, eps, kind, scale, meta)

    def save(self, path: str | Path) -> Path:
        d = Path(path)
        d.mkdir(parents=True, exist_ok=True)
        self.model.save(d / "model.zip")
        if self.obs_mean is not None:
            np.savez(d / "obs_norm.npz", mean=self.obs_mean, var=self.obs_var, clip_obs=self.clip_obs, epsilon=self.epsilon)
        (d / "agent.json").write_text(json.dumps({
            "kind": "ppo", "env_id": self.env_id, "max_torque": self.spec.max_torque, "feature_kind": self.feature_kind,
            "action_scale": self.action_scale, "obs_norm": self.obs_mean is not None, **self.meta}, indent=1) + "\n")
        return d

    @classmethod
    def load(cls, path: str | Path) -> "PPOAgent":
        d = Path(path)
        meta = json.loads((d / "agent.json").read_text())
        model = PPO.load(d / "model.zip", device="cpu")
        mean = var = None
        clip, eps = math.inf, 1e-8
        if meta.get("obs_norm"):
            z = np.load(d / "obs_norm.npz")
            mean, var, clip, eps = z["mean"], z["var"], float(z["clip_obs"]), float(z["epsilon"])
        spec = env_spec(meta["env_id"], max_torque=meta.get("max_torque"))
        extra = {k: v for k, v in meta.items()
                 if k not in ("kind", "env_id", "max_torque", "feature_kind", "action_scale", "obs_norm")}
        return cls(spec, model, mean, var, clip, eps, meta["feature_kind"], meta["action_scale"], extra)


@dataclass
class PPOResult:
    """What :func:`train_ppo` returns."""

    agent: PPOAgent
    out: Path
    timesteps: int
    wall_s: float
    curve: list[dict]


class HeldOutEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps (and at the start and the end): the current policy on the first
    ``eval_tasks`` tasks of the env's held-out suite; a row per evaluation in ``curve``, ``out/eval_curve.jsonl``
    and TensorBoard's ``eval/`` keys."""

    def __init__(self, cfg: "PPOConfig", hp: dict, out: Path, curve: list[dict], t0: float) -> None:
        super().__init__()
        self.cfg, self.hp, self.out, self.curve, self.t0 = cfg, hp, out, curve, t0
        self.next_at = 0

    def _on_training_start(self) -> None:
        freq = self.cfg.eval_freq
        self.next_at = (self.num_timesteps // freq + 1) * freq if self.num_timesteps else 0
        if self.num_timesteps == 0:
            self._evaluate()
            self.next_at = freq

    def _evaluate(self) -> None:
        cfg = self.cfg
        agent = PPOAgent.from_training(cfg.env_id, self.model, self.model.get_env(), self.hp)
        res = evaluate_suite(agent, default_suite(cfg.env_id), cfg.eval_tasks)
        ag = res.aggregate
        jr = ag["J_ratio"]["median"] if ag["J_ratio"] else None
        jr10 = ag["J_ratio_10x"]["median"] if ag["J_ratio_10x"] else None
        row = {"timesteps": int(self.num_timesteps), "wall_s": round(time.perf_counter() - self.t0, 1),
               "success_rate": ag["success_rate"], "success_rate_3x": ag["success_rate_3x"],
               "success_rate_10x": ag["success_rate_10x"], "J_ratio_median": jr, "J_ratio_10x_median": jr10,
               "scaled_error_median": (ag["scaled_error"] or {}).get("median")}
        self.curve.append(row)
        with open(self.out / "eval_curve.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
        for k in ("success_rate", "success_rate_3x", "success_rate_10x"):
            self.logger.record(f"eval/{k}", row[k])
        if jr is not None:
            self.logger.record("eval/J_ratio_median", jr)
        if jr10 is not None:
            self.logger.record("eval/J_ratio_10x_median", jr10)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_at:
            self._evaluate()
            self.next_at += self.cfg.eval_freq
        return True

    def _on_training_end(self) -> None:
        if not self.curve or self.curve[-1]["timesteps"] != self.num_timesteps:
            self._evaluate()


def _callbacks(cfg: PPOConfig, hp: dict, out: Path, n_envs: int, curve: list[dict], t0: float) -> list[BaseCallback]:
    cbs: list[BaseCallback] = []
    if cfg.checkpoint_freq > 0:
        cbs.append(CheckpointCallback(save_freq=max(1, cfg.checkpoint_freq // n_envs), save_path=str(out / "checkpoints"),
                                      name_prefix="ppo", save_vecnormalize=True))
    if cfg.eval_freq > 0:
        cbs.append(HeldOutEvalCallback(cfg, hp, out, curve, t0))
    return cbs


def _latest_checkpoint(out: Path) -> tuple[Path, Path] | None:
    ck = out / "checkpoints"
    best = None
    for p in ck.glob("ppo_*_steps.zip") if ck.is_dir() else []:
        m = re.match(r"ppo_(\d+)_steps\.zip", p.name)
        if m and (best is None or int(m.group(1)) > best[0]):
            best = (int(m.group(1)), p)
    if best is None:
        return None
    vn = ck / f"ppo_vecnormalize_{best[0]}_steps.pkl"
    return best[1], vn


def train_ppo(cfg: PPOConfig) -> PPOResult:
    """Train (or resume) PPO as configured; save the agent in ``cfg.out`` and return it (module docstring)."""
    t0 = time.perf_counter()
    env_id = bare_env_id(cfg.env_id)
    cfg.env_id = env_id
    hp = load_hyperparams(cfg.hyperparams, env_id, cfg.overrides)
    total = int(cfg.total_timesteps if cfg.total_timesteps is not None else float(hp["n_timesteps"]))
    n_envs = int(hp.get("n_envs", 64))
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    venv = _wrap(make_train_env(env_id, n_envs, cfg.seed, hp.get("env_kwargs")), hp)
    gamma = float(hp.get("gamma", 0.99))
    norm = hp.get("normalize", False)
    norm_kwargs = dict(norm) if isinstance(norm, dict) else ({} if norm else None)
    algo_kwargs = {k: _lin(v) for k, v in hp.items() if k not in _ZOO_KEYS}
    latest = _latest_checkpoint(out) if cfg.resume else None
    if cfg.resume and latest is None:
        raise ValueError(f"--resume: no checkpoint in {out / 'checkpoints'}")
    if latest is not None:
        if norm_kwargs is not None:
            venv = VecNormalize.load(str(latest[1]), venv)
            venv.training, venv.norm_reward = True, bool(norm_kwargs.get("norm_reward", True))
        model = PPO.load(latest[0], env=venv, device=cfg.device, tensorboard_log=str(out / "tb"))
    else:
        if norm_kwargs is not None:
            norm_kwargs["gamma"] = gamma
            venv = VecNormalize(venv, **norm_kwargs)
        model = PPO(hp.get("policy", "MlpPolicy"), venv, seed=cfg.seed, verbose=0, device=cfg.device,
                    tensorboard_log=str(out / "tb"), policy_kwargs=hp.get("policy_kwargs"), **algo_kwargs)
    torch.manual_seed(cfg.seed)
    (out / "config.json").write_text(json.dumps({"config": asdict(cfg), "hyperparams": {
        k: (v if not callable(v) else str(v)) for k, v in hp.items()}}, indent=1, default=str) + "\n")
    curve: list[dict] = []
    if cfg.resume and (out / "eval_curve.jsonl").exists():
        curve = [json.loads(line) for line in (out / "eval_curve.jsonl").read_text().splitlines() if line.strip()]
    elif (out / "eval_curve.jsonl").exists():
        (out / "eval_curve.jsonl").unlink()
    remaining = max(0, total - int(model.num_timesteps))
    model.learn(remaining, callback=_callbacks(cfg, hp, out, n_envs, curve, t0), progress_bar=cfg.progress_bar,
                reset_num_timesteps=latest is None, tb_log_name="PPO")
    vecnorm = model.get_env() if isinstance(model.get_env(), VecNormalize) else None
    if vecnorm is not None:
        vecnorm.save(str(out / "vecnormalize.pkl"))
    wall = time.perf_counter() - t0
    meta = {"seed": cfg.seed, "timesteps": int(model.num_timesteps), "wall_s": round(wall, 1), "n_envs": n_envs,
            "hyperparams_file": str(cfg.hyperparams)}
    agent = PPOAgent.from_training(env_id, model, vecnorm, hp, meta)
    agent.save(out)
    venv.close()
    return PPOResult(agent, out, int(model.num_timesteps), wall, curve)


@dataclass
class PPOCommand:
    """``python -m training.ppo``: PPO on the batched rr_env vector env."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The run's settings."""
    n_envs: int | None = None
    """Override the YAML's n_envs."""


PPO_ALIASES = {"env_id": ["--env"], "total_timesteps": ["--timesteps"], "hyperparams": ["--conf-file"],
               "progress_bar": ["--progress"]}
"""Flags kept from earlier releases."""


def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.ppo`` (:class:`PPOCommand`); bad input: one ``error:`` line, exit status 2."""
    cmd = parse(PPOCommand, None if argv is None else list(argv), prog="python -m training.ppo",
                description=__doc__.split("\n\n")[0], aliases=PPO_ALIASES)
    cfg = cmd.ppo
    try:  # checked before any work
        check_output_dir(cfg.out)
        check_training_seed(cfg.seed)
        load_hyperparams(cfg.hyperparams, bare_env_id(cfg.env_id))
    except (ValueError, OSError) as exc:
        return fail(exc)
    torch.set_num_threads(1)
    if cmd.n_envs is not None:
        cfg.overrides = {**cfg.overrides, "n_envs": cmd.n_envs}
    res = train_ppo(cfg)
    last = res.curve[-1] if res.curve else {}
    print(json.dumps({"out": str(res.out), "timesteps": res.timesteps, "wall_s": round(res.wall_s, 1), **last}))
    return 0


_main = main  # the old name, kept for one release

if __name__ == "__main__":
    raise SystemExit(main())
