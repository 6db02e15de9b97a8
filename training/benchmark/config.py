"""The benchmark's configuration (``training/configs/benchmark_<name>.yml``) and the layout of its output directory.

| key | meaning |
|-----|---------|
| the fields of :class:`BenchmarkConfig` | one YAML key each; unknown keys are refused |
| ``--set key=value`` | sets one entry, the value parsed as YAML: ``seeds=[0,1]`` replaces a list or a number; a mapping *merges* into the block it names (``bc={epochs: 5}`` changes ``bc.epochs`` only) |
| ``--set a.b.c=value`` | a dotted key reaches into the blocks: ``bc.epochs=5``, ``ppo.timesteps.RRPassiveElbow-v0=100000``, ``per_env.RRPassiveElbow-v0.dagger.rounds=1``, ``external.sac.RRPassiveShoulder-v0=runs/sac/model.zip`` |

Every override is checked with the rest of the configuration before any work starts (:func:`load_config`): every
key of every block is a setting of its learner (the keys the benchmark sets per job -- env id, seed, DAgger's
BC start -- refused), every learner's settings are built for every env and seed (so a value its config refuses
is refused here), PPO's hyperparameter files read, and the numbers of the top level (seeds, suite tasks,
episodes, workers) in range.

Output layout (``OUT``): ``OUT/datasets/`` (the demonstrations), ``OUT/atlas/<env id>.npz`` (the branch atlas, when a
learner needs it), ``OUT/agents/<env id>/<agent>[-seed<s>]/`` (a trained agent: the first seed's without the suffix), ``OUT/eval/<env id>/<agent>[-seed<s>].json`` (its
evaluation), ``OUT/results.json``, ``OUT/table.md`` and ``OUT/plots/``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from training.atlas.build import AtlasConfig
from training.benchmark.learners import DART_DEFAULTS, LEARNERS, DatasetRef, LearnerInputs, atlas_config
from training.common.registry import agent_names
from training.common.spec import passive_of
from training.common.yaml_config import CONFIG_DIR, config_path, parse_override, read_config
from training.datasets.generate import default_dataset_id
from training.handover import DEFAULT_HANDOVER
from training.learners.bc import BCConfig
from training.learners.dagger import DAggerConfig
from training.learners.neural_plan.train import NeuralPlanConfig
from training.learners.plan_library import KIND as PLAN_LIBRARY
from training.learners.plan_library import PlanLibraryConfig
from training.learners.plan_network import PlanNetworkConfig
from training.suites import check_training_seed, default_suite, load_suite

__all__ = [
    "BenchmarkConfig",
    "load_config",
    "LEARNED",
    "BASELINES",
    "agent_dir",
    "eval_path",
    "atlas_path",
    "merge",
    "external_agents",
    "learner_inputs",
    "BLOCKS",
    "PPO_KEYS",
]

REPO = CONFIG_DIR.parents[1]
"""The repository (config paths such as ``training/configs/ppo.yml`` are relative to it)."""
LEARNED = tuple(LEARNERS)
"""The learned agents the benchmark trains (:data:`training.benchmark.learners.LEARNERS`)."""
BASELINES = ("zero", "random", "open-loop-expert", "closed-loop-expert", "resolving-expert")
"""Built-in agents the benchmark may evaluate."""


@dataclass
class BenchmarkConfig:
    """A benchmark configuration (``training/configs/benchmark_*.yml``)."""

    name: str = "quick"
    """Name recorded in the results."""
    envs: list = field(default_factory=lambda: ["RRPassiveShoulder-v0", "RRPassiveElbow-v0"])
    """Env ids."""
    seeds: list = field(default_factory=lambda: [0])
    """Training seeds of every learned agent (>= 3 in the full configuration)."""
    agents: list = field(default_factory=lambda: list(LEARNED))
    """Learned agents to train."""
    baselines: list = field(default_factory=lambda: list(BASELINES))
    """Built-in agents to evaluate."""
    suite_tasks: int | None = None
    """Held-out tasks per env (None: the whole suite, 200)."""
    workers: int = 2
    """Parallel jobs (processes, or Ray tasks in flight)."""
    dataset_seed: int = 0
    """Seed of the demonstration task stream."""
    dataset_episodes: dict = field(default_factory=lambda: {"RRPassiveShoulder-v0": 300, "RRPassiveElbow-v0": 150})
    """Demonstration episodes per env."""
    bc: dict = field(default_factory=dict)
    """training.learners.bc.BCConfig fields (env_id and seed are set per job)."""
    dagger: dict = field(default_factory=dict)
    """training.learners.dagger.DAggerConfig fields except bc (the bc block above is used)."""
    dart: dict = field(default_factory=dict)
    """DART (noise-injected expert rollouts labelled by the re-solving expert, from the BC agent of the same seed):
    training.learners.dagger.DAggerConfig fields over training.benchmark.learners.DART_DEFAULTS."""
    ppo: dict = field(default_factory=dict)
    """``timesteps`` (per env id), ``hyperparams`` (YAML path), ``overrides``, ``eval_freq``, ``eval_tasks``,
    ``checkpoint_freq``, ``critic_warmup``."""
    plan_library: dict = field(default_factory=dict)
    """training.learners.plan_library.PlanLibraryConfig fields (env_id and seed are set per job)."""
    plan_network: dict = field(default_factory=dict)
    """training.learners.plan_network.PlanNetworkConfig fields (env_id and seed are set per job); it learns the entries of
    the plan-library agent of the same env and seed."""
    ppo_residual: dict = field(default_factory=dict)
    """Residual PPO on the plan-library agent of the same env and seed: the keys of ``ppo`` (``hyperparams``
    default training/configs/ppo_residual.yml) and ``critic_warmup`` (env steps with the policy frozen)."""
    atlas: dict = field(default_factory=dict)
    """training.atlas.build.AtlasConfig fields of each env's branch atlas (passive set per env), built before the
    jobs into ``OUT/atlas/<env id>.npz`` when a learner needs it (the neural plan)."""
    neural_plan: dict = field(default_factory=dict)
    """training.learners.neural_plan.train.NeuralPlanConfig fields (env_id and seed are set per job); it learns the
    env's atlas."""
    per_env: dict = field(default_factory=dict)
    """Per env id: overrides of ``bc`` / ``dagger`` / ``dart`` / ``ppo`` / ``plan_library`` / ``plan_network`` / ``ppo_residual`` / ``atlas`` / ``neural_plan`` blocks, e.g. {RRPassiveElbow-v0: {dagger: {rounds: 2}}}, and ``agents``: the env's own list of learned agents (default ``agents``)."""
    external: dict = field(default_factory=dict)
    """Your own agents, evaluated and tabled like the baselines: name -> {env id: what training.load_agent takes
    (an SB3 .zip, an rl-zoo3 run, a saved agent, module:function), or a list of them, one per training seed}."""
    handover: list = field(default_factory=lambda: list(DEFAULT_HANDOVER))
    """Final steps handed to the re-solving expert in every learned (and external) agent's handover curve
    (:mod:`training.handover`; ``OUT/plots/handover.png``); [] for none."""
    example_tasks: int = 1
    """Suite tasks drawn as example trajectories per env."""
    stroboscopes: bool = True
    """Also draw each agent's example in the paper's stroboscope style (one PNG per agent and task)."""

    def agents_of(self, env: str) -> list:
        """The learned agents trained for ``env``: its ``per_env.<env>.agents`` if given, else ``agents``."""
        return list(self.per_env.get(env, {}).get("agents", self.agents))

    @property
    def first_seed(self) -> int | None:
        """The seed whose agents and evaluations have no ``-seed<s>`` suffix."""
        return self.seeds[0] if self.seeds else None

    def episodes(self, env: str) -> int:
        """Demonstration episodes of ``env``."""
        d = self.dataset_episodes
        return int(d.get(env, 200)) if isinstance(d, dict) else int(d)


def _set(doc: dict, key: str, value) -> None:
    """``doc[key] = value`` with dotted keys reaching into nested mappings and mappings merged (module docstring)."""
    parts = [p for p in key.strip().split(".")]
    if not all(parts):
        raise ValueError(f"--set: bad key {key!r}")
    node = doc
    for i, p in enumerate(parts[:-1]):
        nxt = node.get(p)
        if nxt is None:
            nxt = node[p] = {}
        elif not isinstance(nxt, dict):
            raise ValueError(f"--set {key}: {'.'.join(parts[: i + 1])} is {nxt!r}, not a mapping")
        node = nxt
    last = parts[-1]
    if isinstance(value, dict) and isinstance(node.get(last), dict):
        node[last] = merge(node[last], value)
    else:
        node[last] = value


def load_config(name_or_path: str, overrides: Iterable[str] = ()) -> BenchmarkConfig:
    """``quick`` / ``medium`` / ``full`` or a YAML path, with ``key=value`` overrides (module docstring)."""
    path = config_path("benchmark", name_or_path)
    doc = read_config("benchmark", name_or_path)
    for ov in overrides:
        _set(doc, *parse_override(ov))
    known = set(BenchmarkConfig.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; known: {sorted(known)}")
    cfg = BenchmarkConfig(**doc)
    _check_top_level(cfg)
    if not isinstance(cfg.handover, list) or any(
        isinstance(m, bool) or not isinstance(m, int) or m < 0 for m in cfg.handover
    ):
        raise ValueError(f"handover must be a list of integers >= 0 (final steps handed over), got {cfg.handover!r}")
    for a in cfg.agents:
        if a not in LEARNERS:
            raise ValueError(
                f"unknown learned agent {a!r}; the learners are {', '.join(LEARNED)}; to table your own "
                f"agent, evaluate it with --set external.{a}.<env id>=PATH (docs/agents.md)"
            )
    for a in cfg.baselines:
        if a not in BASELINES or a not in agent_names():
            raise ValueError(f"unknown baseline {a!r}; known: {BASELINES}")
    for name, per in cfg.external.items():
        if name in LEARNERS or name in BASELINES:
            raise ValueError(f"external.{name}: the name of a learner or baseline; name your agent otherwise")
        if not isinstance(per, dict):
            raise ValueError(f"external.{name} must map env ids to agents, got {per!r}")
        for env, what in per.items():
            if env not in cfg.envs:
                raise ValueError(f"external.{name}.{env}: not one of the config's envs {cfg.envs}")
            for w in what if isinstance(what, list) else [what]:
                if not isinstance(w, str) or not w:
                    raise ValueError(f"external.{name}.{env}: an agent is a path or module:function, got {w!r}")
    _check_blocks(cfg)
    _check_learners(cfg)
    return cfg


PPO_KEYS = ("timesteps", "hyperparams", "overrides", "eval_freq", "eval_tasks", "checkpoint_freq", "critic_warmup")
"""The keys of the ``ppo`` and ``ppo_residual`` blocks (:class:`BenchmarkConfig`)."""

BLOCKS: dict[str, tuple[type | None, tuple[str, ...], str]] = {
    "bc": (BCConfig, ("env_id", "seed"), "the env and the seed are the job's: envs=..., seeds=..."),
    "dagger": (DAggerConfig, ("bc", "initial"), "its fits take the bc block; it starts from the BC agent of its seed"),
    "dart": (DAggerConfig, ("bc", "initial"), "its fits take the bc block; it starts from the BC agent of its seed"),
    "ppo": (None, (), ""),
    "plan_library": (PlanLibraryConfig, ("env_id", "seed"), "the env and the seed are the job's: envs=..., seeds=..."),
    "plan_network": (PlanNetworkConfig, ("env_id", "seed"), "the env and the seed are the job's: envs=..., seeds=..."),
    "ppo_residual": (None, (), ""),
    "atlas": (AtlasConfig, ("passive",), "the family is the env's: envs=..."),
    "neural_plan": (NeuralPlanConfig, ("env_id", "seed"), "the env and the seed are the job's: envs=..., seeds=..."),
}
"""The learners' blocks: ``(the config dataclass whose fields they set, the fields each job sets, why)``; the
ppo blocks take :data:`PPO_KEYS`."""


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_top_level(cfg: BenchmarkConfig) -> None:
    """The top-level numbers and lists (``ValueError`` naming the key)."""
    if not isinstance(cfg.envs, list) or not cfg.envs:
        raise ValueError(f"envs must be a non-empty list of env ids, got {cfg.envs!r}")
    for e in cfg.envs:
        if not isinstance(e, str):
            raise ValueError(f"envs: an env id is a string, got {e!r}")
        passive_of(e)
    if len(set(cfg.envs)) != len(cfg.envs):
        raise ValueError(f"envs: an env is listed twice in {cfg.envs}")
    if not isinstance(cfg.seeds, list) or not cfg.seeds:
        raise ValueError(f"seeds must be a non-empty list of training seeds (integers >= 0), got {cfg.seeds!r}")
    for s in cfg.seeds:
        if not _is_int(s) or s < 0:
            raise ValueError(f"seeds: a training seed is an integer >= 0, got {s!r}")
        check_training_seed(s)
        if cfg.seeds.count(s) > 1:
            raise ValueError(f"seeds: {s} twice in {cfg.seeds} (one agent per seed)")
    if not _is_int(cfg.dataset_seed) or cfg.dataset_seed < 0:
        raise ValueError(f"dataset_seed must be an integer >= 0, got {cfg.dataset_seed!r}")
    check_training_seed(cfg.dataset_seed)
    for key in ("agents", "baselines"):
        v = getattr(cfg, key)
        if not isinstance(v, list) or any(not isinstance(a, str) for a in v) or len(set(v)) != len(v):
            raise ValueError(f"{key} must be a list of distinct names, got {v!r}")
    if not _is_int(cfg.workers) or cfg.workers < 0:
        raise ValueError(f"workers must be an integer >= 0 (0: in this process), got {cfg.workers!r}")
    if not _is_int(cfg.example_tasks) or cfg.example_tasks < 0:
        raise ValueError(f"example_tasks must be an integer >= 0, got {cfg.example_tasks!r}")
    if not isinstance(cfg.stroboscopes, bool):
        raise ValueError(f"stroboscopes must be true or false, got {cfg.stroboscopes!r}")
    if not isinstance(cfg.name, str):
        raise ValueError(f"name must be a string, got {cfg.name!r}")
    if cfg.suite_tasks is not None:
        sizes = {e: len(load_suite(default_suite(e)).tasks) for e in cfg.envs}
        if not _is_int(cfg.suite_tasks) or not 1 <= cfg.suite_tasks <= min(sizes.values()):
            raise ValueError(
                f"suite_tasks must be an integer from 1 to the suites' size ({min(sizes.values())}), or "
                f"null for all of them; got {cfg.suite_tasks!r}"
            )
    d = cfg.dataset_episodes
    per = d if isinstance(d, dict) else {e: d for e in cfg.envs}
    least = 2 if any(LEARNERS[a].needs_dataset for a in cfg.agents if a in LEARNERS) else 1
    for e, n in per.items():
        where = "dataset_episodes" + (f".{e}" if isinstance(d, dict) else "")
        if isinstance(d, dict):
            passive_of(e)
        if not _is_int(n) or n < least:
            raise ValueError(
                f"{where} must be an integer >= {least} (behaviour cloning validates on at least one "
                f"episode), got {n!r}"
            )


def _check_block(where: str, name: str, block) -> None:
    """``ValueError`` unless ``block`` is a mapping of settings of the block ``name``."""
    if not isinstance(block, dict):
        raise ValueError(f"{where} must be a mapping of settings, got {block!r}")
    cls, per_job, why = BLOCKS[name]
    known = PPO_KEYS if cls is None else tuple(f for f in cls.__dataclass_fields__ if f not in per_job)
    for k in block:
        if k in per_job:
            raise ValueError(f"{where}.{k}: set by the benchmark per job ({why})")
        if k not in known:
            raise ValueError(f"{where}.{k}: not a setting of the {name} block; its settings: {', '.join(known)}")
    if cls is None:
        _check_timesteps(f"{where}.timesteps", block.get("timesteps"))


def _check_timesteps(where: str, ts) -> None:
    """A ppo block's ``timesteps``: a positive whole number, or one per env id."""
    if ts is None:
        return
    for env, v in ts.items() if isinstance(ts, dict) else [(None, ts)]:
        at = where if env is None else f"{where}.{env}"
        if env is not None:
            passive_of(env)
        try:
            n = float(v)
        except (TypeError, ValueError):
            n = math.nan
        if isinstance(v, bool) or not (math.isfinite(n) and n == int(n) and n >= 1):
            raise ValueError(f"{at} must be a positive whole number of env steps, got {v!r}")


def _check_blocks(cfg: BenchmarkConfig) -> None:
    """The learners' blocks and their per-env overrides: known keys, and values their configs accept."""
    for name in BLOCKS:
        _check_block(name, name, getattr(cfg, name))
    if not isinstance(cfg.per_env, dict):
        raise ValueError(f"per_env must map env ids to blocks, got {cfg.per_env!r}")
    for env, blocks in cfg.per_env.items():
        try:  # an env of the shipped configs left out by --set envs=[...] keeps its (unused) block
            passive_of(env)
        except ValueError as exc:
            raise ValueError(f"per_env.{env}: {exc}") from None
        if not isinstance(blocks, dict):
            raise ValueError(f"per_env.{env} must map block names to settings, got {blocks!r}")
        for name, block in blocks.items():
            if name == "agents":
                if not isinstance(block, list) or any(a not in LEARNERS for a in block):
                    raise ValueError(
                        f"per_env.{env}.agents must be a list of learned agents ({', '.join(LEARNED)}), got {block!r}"
                    )
                continue
            if name not in BLOCKS:
                raise ValueError(f"per_env.{env}.{name}: not a learner's block; the blocks: {', '.join(BLOCKS)}")
            _check_block(f"per_env.{env}.{name}", name, block)
    for env in [None, *cfg.envs]:
        per = {} if env is None else cfg.per_env.get(env, {})
        for name, (cls, _, _) in BLOCKS.items():
            if cls is AtlasConfig:  # checked for every env: its family (so its intervals' count) is the env's
                if env is None:
                    continue
            elif cls is None or (env is not None and name not in per):
                continue
            where = name if env is None else f"per_env.{env}.{name}" if name in per else f"{name} (of {env})"
            block = merge(getattr(cfg, name), per.get(name))
            try:
                if cls is AtlasConfig:
                    atlas_config(env, block)
                elif cls is DAggerConfig:
                    cls(**{**(DART_DEFAULTS if name == "dart" else {}), **block})
                else:
                    cls(**block)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{where}: {exc}") from None


def _check_learners(cfg: BenchmarkConfig) -> None:
    """Every learner's settings and config hash, built as the jobs build them (a dataset id in place of the
    datasets, which do not exist yet): whatever a learner refuses is refused before any work."""
    for env in cfg.envs:
        dataset = DatasetRef(default_dataset_id(env), str(Path("OUT") / "datasets"))
        for kind in cfg.agents_of(env):
            learner = LEARNERS[kind]
            for seed in cfg.seeds:
                inputs = learner_inputs(cfg, Path("OUT"), env, kind, seed, dataset if learner.needs_dataset else None)
                try:
                    learner.settings(inputs)
                    learner.config_hash(inputs)
                except Exception as exc:  # noqa: BLE001 - a learner's config, a YAML file, ...: one line, named
                    what = str(exc).splitlines()[0] if str(exc) else ""
                    raise ValueError(
                        f"{kind} of {env} (seed {seed}): "
                        f"{what if isinstance(exc, ValueError) else f'{type(exc).__name__}: {what}'}"
                    ) from None


def ppo_block(block: dict, yaml_name: str) -> dict:
    """A ppo-like block with its defaults (``hyperparams`` ``training/configs/<yaml_name>``; a relative path is
    looked up from the repository too)."""
    ppo = {"hyperparams": str(CONFIG_DIR / yaml_name), "eval_freq": 50_000, "eval_tasks": 64, **block}
    hp = Path(ppo["hyperparams"])
    if not hp.is_absolute() and not hp.exists() and (REPO / hp).exists():
        ppo["hyperparams"] = str(REPO / hp)  # relative to the repository
    return ppo


def ppo_for_env(block: dict, per: dict | None, env: str) -> dict:
    """A ppo-like block with the per-env overrides merged and ``timesteps`` resolved for ``env``."""
    out = merge({k: v for k, v in block.items() if k != "timesteps"}, per)
    ts = (per or {}).get("timesteps", block.get("timesteps", 200_000))
    out["timesteps"] = int(float(ts.get(env, 200_000) if isinstance(ts, dict) else ts))
    return out


def learner_inputs(
    cfg: BenchmarkConfig, out: Path, env: str, kind: str, seed: int, dataset: DatasetRef | None
) -> LearnerInputs:
    """What the configuration gives the learner ``kind`` of ``env`` and ``seed`` (its blocks with the env's
    overrides merged, where its agent and the agents it builds on go)."""
    first = cfg.first_seed
    per = cfg.per_env.get(env, {})
    ppo_env = ppo_for_env(ppo_block(cfg.ppo, "ppo.yml"), per.get("ppo"), env)
    residual_env = ppo_for_env(ppo_block(cfg.ppo_residual, "ppo_residual.yml"), per.get("ppo_residual"), env)
    return LearnerInputs(
        env=env,
        seed=int(seed),
        agent_dir=agent_dir(out, env, kind, seed, first),
        bc_agent_dir=agent_dir(out, env, "bc", seed, first),
        bc=merge(cfg.bc, per.get("bc")),
        dagger=merge(cfg.dagger, per.get("dagger")),
        ppo=ppo_env,
        dataset=dataset,
        plan_library=merge(cfg.plan_library, per.get("plan_library")),
        ppo_residual=residual_env,
        plan_network=merge(cfg.plan_network, per.get("plan_network")),
        dart=merge(cfg.dart, per.get("dart")),
        plan_library_dir=agent_dir(out, env, PLAN_LIBRARY, seed, first),
        atlas=merge(cfg.atlas, per.get("atlas")),
        atlas_path=atlas_path(out, env),
        neural_plan=merge(cfg.neural_plan, per.get("neural_plan")),
    )


def external_agents(cfg: BenchmarkConfig, env: str) -> dict[str, list[str]]:
    """The external agents of ``env``: name -> one agent (path / entry point) per seed."""
    out = {}
    for name, per in cfg.external.items():
        if env in per:
            out[name] = per[env] if isinstance(per[env], list) else [per[env]]
    return out


def merge(base: dict, over: dict | None) -> dict:
    """``base`` with ``over``'s entries, dicts merged recursively."""
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _name(kind: str, seed: int | None, first_seed: int | None) -> str:
    return kind if seed is None or seed == first_seed else f"{kind}-seed{seed}"


def agent_dir(out: Path, env: str, kind: str, seed: int | None, first_seed: int | None) -> Path:
    """``OUT/agents/<env>/<kind>[-seed<s>]``."""
    return Path(out) / "agents" / env / _name(kind, seed, first_seed)


def atlas_path(out: Path, env: str) -> Path:
    """``OUT/atlas/<env>.npz``: the env's branch atlas."""
    return Path(out) / "atlas" / f"{env}.npz"


def eval_path(out: Path, env: str, kind: str, seed: int | None, first_seed: int | None) -> Path:
    """``OUT/eval/<env>/<kind>[-seed<s>].json``."""
    return Path(out) / "eval" / env / f"{_name(kind, seed, first_seed)}.json"
