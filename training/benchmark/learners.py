"""The learners the benchmark trains, one :class:`Learner` per agent kind in :data:`LEARNERS` (the jobs dispatch on it).

A learner turns the configuration's blocks into its typed settings in the parent process (so a bad block fails
before any work), trains an agent from them in a worker, and reports the training budget of an agent that is
already on disk.  Every agent records the ``config_hash`` of what it was made from (its settings and its data);
a rerun reuses an agent on disk only when that hash is the job's (:attr:`Learner.config_hash`), and otherwise
removes it and trains again, so a changed configuration never reports an agent it did not make.

| kind | settings | trains with | needs |
|------|----------|-------------|-------|
| ``"bc"`` | :class:`BCSettings` (a :class:`training.learners.bc.BCConfig`) | :func:`training.learners.bc.train_bc` | the env's dataset |
| ``"dagger"`` | :class:`DAggerSettings` (a :class:`training.learners.dagger.DAggerConfig`) | :func:`training.learners.dagger.train_dagger`, from the BC agent of the same seed | the env's dataset |
| ``"dart"`` | :class:`DAggerSettings` (a :class:`training.learners.dagger.DAggerConfig` with the expert always acting and ``action_noise``) | :func:`training.learners.dagger.train_dagger`, from the BC agent of the same seed | the env's dataset |
| ``"ppo"`` | :class:`PPOSettings` (a :class:`training.learners.ppo.PPOConfig`) | :func:`training.learners.ppo.train_ppo` (resumed from its checkpoints) | - |
| ``"plan-library"`` | :class:`PlanLibrarySettings` (a :class:`training.learners.plan_library.PlanLibraryConfig`) | :func:`training.learners.plan_library.train_plan_library` (resumed from its partial library) | the env's dataset |
| ``"ppo-residual"`` | :class:`ResidualPPOSettings` (a :class:`training.learners.ppo.PPOConfig` with a base agent) | :func:`training.learners.ppo.train_ppo` on the plan-library agent of the same seed (built here if its job has not finished) | the env's dataset |
| ``"plan-network"`` | :class:`PlanNetworkSettings` (a :class:`training.learners.plan_network.PlanNetworkConfig`) | :func:`training.learners.plan_network.train_plan_network` on the plan-library agent's entries of the same seed (built here if its job has not finished) | the env's dataset |
| ``"neural-plan"`` | :class:`NeuralPlanSettings` (a :class:`training.learners.neural_plan.train.NeuralPlanConfig` and the env's :class:`training.atlas.build.AtlasConfig`) | :func:`training.learners.neural_plan.train.train_neural_plan` on the env's branch atlas (built by the benchmark's atlas stage, or here if it has not been) | the env's atlas |

A new learner adds its settings type, a :class:`Learner` (with its ``config_hash`` and ``finished`` test) and one
entry here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from training.atlas.build import AtlasConfig, atlas_for, atlas_hash
from training.common.agent import Agent
from training.common.checkpoint import StateFile
from training.common.provenance import settings_hash
from training.common.registry import load_agent, read_agent_json
from training.common.spec import passive_of
from training.datasets.reader import dataset_identity, load_demonstrations, load_references
from training.learners.bc import BCConfig, bc_settings, checkpoint_path, train_bc
from training.learners.bc import settings_of as bc_settings_of
from training.learners.dagger import DAggerConfig, fit_checkpoint_path, round_checkpoint_path, train_dagger
from training.learners.dagger import settings_of as dagger_settings_of
from training.learners.neural_plan.agent import KIND as NEURAL_PLAN
from training.learners.neural_plan.train import NeuralPlanConfig, neural_plan_settings, train_neural_plan
from training.learners.plan_library import KIND as PLAN_LIBRARY
from training.learners.plan_library import PlanLibraryConfig, train_plan_library
from training.learners.plan_network import KIND as PLAN_NETWORK
from training.learners.plan_network import PlanNetworkConfig, network_hash, train_plan_network
from training.learners.ppo import RESIDUAL_KIND, PPOAgent, PPOConfig, ResidualPPOAgent, check_run_dir, train_ppo

__all__ = [
    "DART_DEFAULTS",
    "DatasetRef",
    "LearnerInputs",
    "BCSettings",
    "DAggerSettings",
    "PPOSettings",
    "PlanLibrarySettings",
    "ResidualPPOSettings",
    "PlanNetworkSettings",
    "NeuralPlanSettings",
    "Trained",
    "Learner",
    "LEARNERS",
    "atlas_config",
]


@dataclass(frozen=True)
class DatasetRef:
    """A generated dataset: its Minari id and the directory it is in."""

    dataset_id: str
    path: str


@dataclass(frozen=True)
class LearnerInputs:
    """What the configuration gives one learned agent (env, seed, where it goes, the merged YAML blocks)."""

    env: str
    seed: int
    agent_dir: Path
    bc_agent_dir: Path
    """Where the BC agent of the same env and seed goes (DAgger starts from it)."""
    bc: dict
    dagger: dict
    ppo: dict
    """The ppo block with ``timesteps`` resolved for the env."""
    dataset: DatasetRef | None
    plan_library: dict = dataclasses.field(default_factory=dict)
    """The plan_library block (per-env overrides merged)."""
    ppo_residual: dict = dataclasses.field(default_factory=dict)
    """The ppo_residual block with ``timesteps`` resolved for the env."""
    plan_library_dir: Path | None = None
    """Where the plan-library agent of the same env and seed goes (residual PPO corrects it, the plan network
    learns its entries)."""
    plan_network: dict = dataclasses.field(default_factory=dict)
    """The plan_network block (per-env overrides merged)."""
    dart: dict = dataclasses.field(default_factory=dict)
    """The dart block (per-env overrides merged): DAgger fields over :data:`DART_DEFAULTS`."""
    atlas: dict = dataclasses.field(default_factory=dict)
    """The atlas block (per-env overrides merged): :class:`training.atlas.build.AtlasConfig` fields."""
    atlas_path: Path | None = None
    """Where the env's branch atlas is (the benchmark's atlas stage builds it)."""
    neural_plan: dict = dataclasses.field(default_factory=dict)
    """The neural_plan block (per-env overrides merged): :class:`training.learners.neural_plan.train.NeuralPlanConfig`
    fields."""


@dataclass(frozen=True)
class BCSettings:
    config: BCConfig
    dataset: DatasetRef


@dataclass(frozen=True)
class DAggerSettings:
    config: DAggerConfig
    """``initial`` is set when the job runs (the BC agent of the same seed)."""
    dataset: DatasetRef
    bc_agent_dir: str


@dataclass(frozen=True)
class PPOSettings:
    config: PPOConfig
    """The run's settings (it continues from the checkpoints on disk)."""


@dataclass(frozen=True)
class PlanLibrarySettings:
    config: PlanLibraryConfig
    dataset: DatasetRef


@dataclass(frozen=True)
class ResidualPPOSettings:
    config: PPOConfig
    """``base_agent`` is the plan-library agent's directory, ``base_agent_hash`` its settings' hash."""
    base: PlanLibrarySettings
    """How to build the base if its job has not finished."""


@dataclass(frozen=True)
class PlanNetworkSettings:
    config: PlanNetworkConfig
    library_dir: str
    """The plan-library agent's directory whose entries are the labels."""
    library_hash: str
    """The ``config_hash`` of that agent."""
    base: PlanLibrarySettings
    """How to build the library if its job has not finished."""


@dataclass(frozen=True)
class NeuralPlanSettings:
    config: NeuralPlanConfig
    atlas: AtlasConfig
    atlas_path: str
    """The env's atlas file (built here if the atlas stage has not: inline)."""


@dataclass(frozen=True)
class Trained:
    """An agent made by a learner and its training budget (samples, wall time, ...)."""

    agent: Agent
    budget: dict


@dataclass(frozen=True)
class Learner:
    """How the benchmark makes agents of one kind."""

    kind: str
    cost: int
    """Scheduling weight: heavier jobs start first."""
    needs_dataset: bool
    settings: Callable[[LearnerInputs], Any]
    """The typed settings from the configuration's blocks (in the parent process)."""
    train: Callable[[Any, Path], Trained]
    """Train (or resume) into the agent directory."""
    reuse: Callable[[Path], Trained | None]
    """The finished agent in the directory and its budget, or None."""
    config_hash: Callable[[LearnerInputs], str] = lambda inputs: ""
    """The ``config_hash`` an agent of these inputs records (its settings and its data)."""
    finished: Callable[[Path, str, Any], bool] = lambda d, h, s: False
    """Whether the directory holds the finished agent of this hash and settings (else the job trains)."""
    continues: Callable[[Path, str, Any], bool] = lambda d, h, s: False
    """Whether an unfinished directory holds work of this hash that training continues (else it is removed)."""
    needs_atlas: bool = False
    """Whether it learns from the env's branch atlas (the benchmark builds the atlas before the jobs)."""


def _dataset(inputs: LearnerInputs) -> DatasetRef:
    if inputs.dataset is None:
        raise ValueError(f"the learner of {inputs.agent_dir} needs a dataset of {inputs.env}")
    return inputs.dataset


def _bc_config(inputs: LearnerInputs) -> BCConfig:
    return BCConfig(**{**inputs.bc, "env_id": inputs.env, "seed": inputs.seed})


def _data(inputs: LearnerInputs) -> dict:
    d = _dataset(inputs)
    return dataset_identity(d.dataset_id, d.path)


def _bc_hash(inputs: LearnerInputs) -> str:
    return settings_hash(bc_settings_of(_bc_config(inputs), _data(inputs)))


def _dagger_config(inputs: LearnerInputs) -> DAggerConfig:
    return DAggerConfig(bc=_bc_config(inputs), **inputs.dagger)


def _dagger_hash(inputs: LearnerInputs) -> str:
    return settings_hash(dagger_settings_of(_dagger_config(inputs), _bc_hash(inputs), _data(inputs)))


DART_DEFAULTS = {
    "beta0": 1.0,
    "beta_decay": 1.0,
    "action_noise": 0.0025,
    "rounds": 3,
    "episodes_per_round": 150,
    "oracle": "resolving-expert",
    "task_source": "dataset",
}
"""DART's settings where the configuration's ``dart`` block is silent: the expert acts on every step of the
rollouts (``beta = 1``), its actions perturbed by noise of 0.25 % of ``max_torque`` (the smallest of the noise
levels measured on the quick shoulder, and the best: docs/experiments/learning-targets.md), the re-solving expert
labels."""


def _dart_config(inputs: LearnerInputs) -> DAggerConfig:
    return DAggerConfig(bc=_bc_config(inputs), **{**DART_DEFAULTS, **inputs.dart})


def _dart_hash(inputs: LearnerInputs) -> str:
    return settings_hash(dagger_settings_of(_dart_config(inputs), _bc_hash(inputs), _data(inputs)))


def _finished_saved(agent_dir: Path, config_hash: str, settings: Any) -> bool:
    if not (agent_dir / "agent.json").exists():
        return False
    try:
        return read_agent_json(agent_dir).get("config_hash") == config_hash
    except ValueError:
        return False


def _continues_bc(agent_dir: Path, config_hash: str, settings: Any) -> bool:
    """Whether the directory holds the saved state of an unfinished BC fit of this hash (training continues it)."""
    return StateFile(checkpoint_path(agent_dir), config_hash).saved_key() == config_hash


def _continues_dagger(agent_dir: Path, config_hash: str, settings: Any) -> bool:
    """Whether the directory holds the saved state of an unfinished DAgger run of this hash (its rounds or its
    round-0 fit)."""
    return any(
        StateFile(p, config_hash).saved_key() == config_hash
        for p in (round_checkpoint_path(agent_dir), fit_checkpoint_path(agent_dir))
    )


def _reuse_saved(agent_dir: Path) -> Trained | None:
    if not (agent_dir / "agent.json").exists():
        return None
    agent = load_agent(agent_dir)
    return Trained(agent, {k: agent.meta.get(k) for k in ("samples", "wall_s")})


def _train_bc(s: BCSettings, agent_dir: Path) -> Trained:
    demos = load_demonstrations(s.dataset.dataset_id, s.dataset.path)
    agent, hist = train_bc(demos, s.config, agent_dir)
    return Trained(
        agent,
        {
            "samples": len(demos),
            "episodes": demos.n_episodes,
            "wall_s": round(hist["wall_s"], 1),
            "epochs_run": hist["epochs_run"],
        },
    )


@contextlib.contextmanager
def _agent_of_another_job(target: Path, config_hash: str, build: Callable[[Path], Any], who: str) -> Iterator[Path]:
    """The agent another job makes in ``target`` (DAgger's BC start, residual PPO's base), for the duration of the
    ``with`` block: ``target`` if it holds the finished agent of ``config_hash``; else built here and put where
    that job finds it (written to a working directory ``.<name>.<who>-<pid>`` beside it and renamed, a stale
    agent of other settings moved aside first, so that a job running at the same time never reads a partial
    agent).  If the rename loses the race to that job, its finished agent (the same settings) is used; only if
    ``target`` then holds something else is the working copy used.  No working copy outlives the block."""
    if _finished_saved(target, config_hash, None):
        yield target
        return
    tmp = target.with_name(f".{target.name}.{who}-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        build(tmp)
        yield _put_in_place(tmp, target, config_hash)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone already once renamed into place


def _put_in_place(tmp: Path, target: Path, config_hash: str) -> Path:
    """Rename the agent built in ``tmp`` to ``target`` (module docstring of :func:`_agent_of_another_job`)."""
    stale = target.with_name(f".{target.name}.stale-{os.getpid()}")
    try:
        if target.exists() and not _finished_saved(target, config_hash, None):
            os.rename(target, stale)
        os.rename(tmp, target)
    except OSError:
        return target if _finished_saved(target, config_hash, None) else tmp
    finally:
        shutil.rmtree(stale, ignore_errors=True)
    return target


def _initial_bc(bc_dir: Path, demos, bc_cfg: BCConfig) -> contextlib.AbstractContextManager[Path]:
    """DAgger's round 0: the BC agent of the same seed and settings (:func:`_agent_of_another_job`)."""
    want = settings_hash(bc_settings(bc_cfg, demos))
    return _agent_of_another_job(bc_dir, want, lambda d: train_bc(demos, bc_cfg, d), "dagger")


def _train_dagger(s: DAggerSettings, agent_dir: Path, kind: str = "dagger") -> Trained:
    demos = load_demonstrations(s.dataset.dataset_id, s.dataset.path)
    refs = load_references(s.dataset.dataset_id, s.dataset.path, env_id=s.config.bc.env_id)
    with _initial_bc(Path(s.bc_agent_dir), demos, s.config.bc) as initial:
        agent, hist = train_dagger(
            demos, dataclasses.replace(s.config, initial=str(initial)), refs, agent_dir, kind=kind
        )
    return Trained(
        agent,
        {
            "samples": hist["samples"],
            "demonstration_samples": len(demos),
            "wall_s": round(hist["wall_s"], 1),
            "rounds": hist["rounds"],
        },
    )


def _run_hash(cfg: PPOConfig) -> str:
    """The ``config_hash`` a PPO run of ``cfg`` records (whatever its directory holds now)."""
    return check_run_dir(dataclasses.replace(cfg, out=str(Path(cfg.out) / ".no-run-here")))


def _ppo_hash(inputs: LearnerInputs) -> str:
    return _run_hash(_ppo_settings(inputs).config)


def _finished_ppo(agent_dir: Path, config_hash: str, settings: Any) -> bool:
    if not (agent_dir / "agent.json").exists():
        return False
    try:
        meta = read_agent_json(agent_dir)
    except ValueError:
        return False
    return meta.get("config_hash") == config_hash and _ran_to(
        int(meta.get("timesteps", -1)), settings.config.total_timesteps, meta.get("n_envs")
    )


def _ran_to(timesteps: int, total: int, n_envs: int | None) -> bool:
    """Whether a run that stopped at ``timesteps`` ran the ``total`` steps asked: SB3 stops at the end of the first
    rollout at or past it (2 M steps of 64 envs x 128 steps: 2 007 040), so at most one rollout more."""
    if timesteps < total:
        return False
    return n_envs is None or timesteps - total < int(n_envs) * _MAX_ROLLOUT_STEPS


_MAX_ROLLOUT_STEPS = 4096
"""A bound on the steps per env of one PPO rollout (``n_steps``): what a run may overshoot its total by, per env."""


def _continues_ppo(agent_dir: Path, config_hash: str, settings: Any) -> bool:
    try:
        return check_run_dir(settings.config) == config_hash  # a checkpoint or a shorter run of these settings
    except ValueError:
        return False


def _ppo_config(inputs: LearnerInputs, block: dict, **base) -> PPOConfig:
    return PPOConfig(
        env_id=inputs.env,
        out=str(inputs.agent_dir),
        seed=inputs.seed,
        total_timesteps=block["timesteps"],
        hyperparams=block["hyperparams"],
        overrides=block.get("overrides", {}),
        eval_freq=block.get("eval_freq", 50_000),
        eval_tasks=block.get("eval_tasks", 64),
        checkpoint_freq=block.get("checkpoint_freq", 100_000),
        critic_warmup=block.get("critic_warmup", 0),
        progress_bar=False,
        **base,
    )


def _ppo_settings(inputs: LearnerInputs) -> PPOSettings:
    return PPOSettings(_ppo_config(inputs, inputs.ppo))


def _train_ppo(s: PPOSettings, agent_dir: Path) -> Trained:
    res = train_ppo(s.config)  # continues from the newest checkpoint of the same settings
    return Trained(res.agent, {"samples": res.timesteps, "wall_s": round(res.wall_s, 1)})


def _reuse_run(agent_dir: Path, load: Callable[[Path], Agent]) -> Trained | None:
    """A finished PPO run's agent (``load``: :class:`PPOAgent` or :class:`ResidualPPOAgent`) and its budget."""
    if not (agent_dir / "agent.json").exists():
        return None
    agent = load(agent_dir)
    return Trained(agent, {"samples": agent.meta.get("timesteps"), "wall_s": agent.meta.get("wall_s")})


def _reuse_ppo(agent_dir: Path) -> Trained | None:
    return _reuse_run(agent_dir, PPOAgent.load)


def _plan_library_settings(inputs: LearnerInputs) -> PlanLibrarySettings:
    cfg = PlanLibraryConfig(**{**inputs.plan_library, "env_id": inputs.env, "seed": inputs.seed})
    return PlanLibrarySettings(cfg, _dataset(inputs))


def _plan_library_hash(inputs: LearnerInputs) -> str:
    return settings_hash(
        {"plan_library": dataclasses.asdict(_plan_library_settings(inputs).config), "data": _data(inputs)}
    )


def _train_plan_library(s: PlanLibrarySettings, agent_dir: Path) -> Trained:
    refs = load_references(s.dataset.dataset_id, s.dataset.path, env_id=s.config.env_id)
    data = dataset_identity(s.dataset.dataset_id, s.dataset.path)
    agent, hist = train_plan_library(refs, s.config, agent_dir, data=data)
    return Trained(
        agent,
        {
            "samples": hist["entries"],
            "demonstrations": hist["demonstrations_kept"],
            "extra_tasks": hist["extra_kept"],
            "resolves": hist["resolves"],
            "wall_s": hist["build_s"],
        },
    )


def _residual_settings(inputs: LearnerInputs) -> ResidualPPOSettings:
    if inputs.plan_library_dir is None:
        raise ValueError(f"the residual PPO of {inputs.agent_dir} needs the plan-library agent's directory")
    cfg = _ppo_config(
        inputs, inputs.ppo_residual, base_agent=str(inputs.plan_library_dir), base_agent_hash=_plan_library_hash(inputs)
    )
    return ResidualPPOSettings(cfg, _plan_library_settings(inputs))


def _residual_hash(inputs: LearnerInputs) -> str:
    return _run_hash(_residual_settings(inputs).config)


def _train_residual(s: ResidualPPOSettings, agent_dir: Path) -> Trained:
    # the plan-library job is scheduled first; if it has not finished, the base is built here (as DAgger its BC)
    with _agent_of_another_job(
        Path(s.config.base_agent), s.config.base_agent_hash, lambda d: _train_plan_library(s.base, d), "residual"
    ) as base_dir:
        res = train_ppo(dataclasses.replace(s.config, base_agent=str(base_dir)))  # copied into the run's base/
    return Trained(res.agent, {"samples": res.timesteps, "wall_s": round(res.wall_s, 1)})


def _reuse_residual(agent_dir: Path) -> Trained | None:
    return _reuse_run(agent_dir, ResidualPPOAgent.load)


def _plan_network_settings(inputs: LearnerInputs) -> PlanNetworkSettings:
    if inputs.plan_library_dir is None:
        raise ValueError(f"the plan network of {inputs.agent_dir} needs the plan-library agent's directory")
    cfg = PlanNetworkConfig(**{**inputs.plan_network, "env_id": inputs.env, "seed": inputs.seed})
    return PlanNetworkSettings(
        cfg, str(inputs.plan_library_dir), _plan_library_hash(inputs), _plan_library_settings(inputs)
    )


def _plan_network_hash(inputs: LearnerInputs) -> str:
    s = _plan_network_settings(inputs)
    return network_hash(s.config, s.library_hash)


def _train_plan_network(s: PlanNetworkSettings, agent_dir: Path) -> Trained:
    with _agent_of_another_job(
        Path(s.library_dir), s.library_hash, lambda d: _train_plan_library(s.base, d), "network"
    ) as base_dir:
        agent, hist = train_plan_network(base_dir, s.config, agent_dir, library_hash=s.library_hash)
    return Trained(
        agent,
        {
            "samples": hist["entries"],
            "classes": hist["classes"],
            "val_plan_error": hist["val_plan_error"]["median"],
            "wall_s": hist["wall_s"],
        },
    )


def atlas_config(env: str, block: dict) -> AtlasConfig:
    """The atlas of ``env`` from the configuration's (merged) atlas block."""
    return AtlasConfig(**{**block, "passive": passive_of(env)})


def _neural_plan_settings(inputs: LearnerInputs) -> NeuralPlanSettings:
    if inputs.atlas_path is None:
        raise ValueError(f"the neural plan of {inputs.agent_dir} needs the env's atlas path")
    cfg = NeuralPlanConfig(**{**inputs.neural_plan, "env_id": inputs.env, "seed": inputs.seed})
    return NeuralPlanSettings(cfg, atlas_config(inputs.env, inputs.atlas), str(inputs.atlas_path))


def _neural_plan_hash(inputs: LearnerInputs) -> str:
    s = _neural_plan_settings(inputs)
    return settings_hash(neural_plan_settings(s.config, atlas_hash(s.atlas)))


def _train_neural_plan(s: NeuralPlanSettings, agent_dir: Path) -> Trained:
    path = atlas_for(s.atlas, s.atlas_path, workers=0)  # the atlas stage's (or built here, inline)
    agent, hist = train_neural_plan(path, s.config, agent_dir, atlas_hash=atlas_hash(s.atlas), workers=0)
    h = hist.get("heldout", {})
    return Trained(
        agent,
        {
            "samples": agent.meta.get("samples"),
            "pieces": len(hist.get("pieces", [])),
            "parameters": hist.get("parameters"),
            "bytes": hist.get("bytes"),
            "val_plan_error": (h.get("branch_plan_error") or {}).get("median"),
            "gate_accuracy": h.get("gate_accuracy"),
            "wall_s": hist.get("wall_s"),
        },
    )


LEARNERS: dict[str, Learner] = {
    "bc": Learner(
        "bc",
        cost=1,
        needs_dataset=True,
        settings=lambda i: BCSettings(_bc_config(i), _dataset(i)),
        train=_train_bc,
        reuse=_reuse_saved,
        config_hash=_bc_hash,
        finished=_finished_saved,
        continues=_continues_bc,
    ),
    "dagger": Learner(
        "dagger",
        cost=2,
        needs_dataset=True,
        settings=lambda i: DAggerSettings(_dagger_config(i), _dataset(i), str(i.bc_agent_dir)),
        train=_train_dagger,
        reuse=_reuse_saved,
        config_hash=_dagger_hash,
        finished=_finished_saved,
        continues=_continues_dagger,
    ),
    "dart": Learner(
        "dart",
        cost=2,
        needs_dataset=True,
        settings=lambda i: DAggerSettings(_dart_config(i), _dataset(i), str(i.bc_agent_dir)),
        train=lambda s, d: _train_dagger(s, d, kind="dart"),
        reuse=_reuse_saved,
        config_hash=_dart_hash,
        finished=_finished_saved,
        continues=_continues_dagger,
    ),
    "ppo": Learner(
        "ppo",
        cost=3,
        needs_dataset=False,
        settings=_ppo_settings,
        train=_train_ppo,
        reuse=_reuse_ppo,
        config_hash=_ppo_hash,
        finished=_finished_ppo,
        continues=_continues_ppo,
    ),
    PLAN_LIBRARY: Learner(
        PLAN_LIBRARY,
        cost=2,
        needs_dataset=True,
        settings=_plan_library_settings,
        train=_train_plan_library,
        reuse=_reuse_saved,
        config_hash=_plan_library_hash,
        finished=_finished_saved,
    ),
    PLAN_NETWORK: Learner(
        PLAN_NETWORK,
        cost=0,
        needs_dataset=True,
        settings=_plan_network_settings,
        train=_train_plan_network,
        reuse=_reuse_saved,
        config_hash=_plan_network_hash,
        finished=_finished_saved,
    ),
    RESIDUAL_KIND: Learner(
        RESIDUAL_KIND,
        cost=0,
        needs_dataset=True,
        settings=_residual_settings,
        train=_train_residual,
        reuse=_reuse_residual,
        config_hash=_residual_hash,
        finished=_finished_ppo,
        continues=_continues_ppo,
    ),
    NEURAL_PLAN: Learner(
        NEURAL_PLAN,
        cost=3,
        needs_dataset=False,
        settings=_neural_plan_settings,
        train=_train_neural_plan,
        reuse=_reuse_saved,
        config_hash=_neural_plan_hash,
        finished=_finished_saved,
        needs_atlas=True,
    ),
}
"""The benchmark's learners by agent kind."""
