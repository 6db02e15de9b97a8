"""The benchmark's configuration (``training/configs/benchmark_<name>.yml``) and the layout of its output directory.

| key | meaning |
|-----|---------|
| the fields of :class:`BenchmarkConfig` | one YAML key each; unknown keys are refused |
| ``--set key=value`` | sets one entry, the value parsed as YAML: ``seeds=[0,1]`` replaces a list or a number; a mapping *merges* into the block it names (``bc={epochs: 5}`` changes ``bc.epochs`` only) |
| ``--set a.b.c=value`` | a dotted key reaches into the blocks: ``bc.epochs=5``, ``ppo.timesteps.RRPassiveElbow-v0=100000``, ``per_env.RRPassiveElbow-v0.dagger.rounds=1``, ``external.sac.RRPassiveShoulder-v0=runs/sac/model.zip`` |

Every override is checked with the rest of the configuration (the learners' settings built, the external agents'
paths looked at) before any work starts.

Output layout (``OUT``): ``OUT/datasets/`` (the demonstrations), ``OUT/agents/<env id>/<agent>[-seed<s>]/`` (a
trained agent: the first seed's without the suffix), ``OUT/eval/<env id>/<agent>[-seed<s>].json`` (its
evaluation), ``OUT/results.json``, ``OUT/table.md`` and ``OUT/plots/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import yaml

from training.benchmark.learners import LEARNERS
from training.common.registry import agent_names
from training.common.spec import passive_of
from training.handover import DEFAULT_HANDOVER
from training.suites import check_training_seed

__all__ = ["BenchmarkConfig", "load_config", "CONFIG_DIR", "LEARNED", "BASELINES", "agent_dir", "eval_path",
           "merge", "config_names", "config_path", "external_agents"]

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
"""``training/configs/``."""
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
    """training.bc.BCConfig fields (env_id and seed are set per job)."""
    dagger: dict = field(default_factory=dict)
    """training.dagger.DAggerConfig fields except bc (the bc block above is used)."""
    dart: dict = field(default_factory=dict)
    """DART (noise-injected expert rollouts labelled by the re-solving expert, from the BC agent of the same seed):
    training.dagger.DAggerConfig fields over training.benchmark.learners.DART_DEFAULTS."""
    ppo: dict = field(default_factory=dict)
    """``timesteps`` (per env id), ``hyperparams`` (YAML path), ``overrides``, ``eval_freq``, ``eval_tasks``,
    ``checkpoint_freq``, ``critic_warmup``."""
    plan_library: dict = field(default_factory=dict)
    """training.plan_library.PlanLibraryConfig fields (env_id and seed are set per job)."""
    plan_network: dict = field(default_factory=dict)
    """training.plan_network.PlanNetworkConfig fields (env_id and seed are set per job); it learns the entries of
    the plan-library agent of the same env and seed."""
    ppo_residual: dict = field(default_factory=dict)
    """Residual PPO on the plan-library agent of the same env and seed: the keys of ``ppo`` (``hyperparams``
    default training/configs/ppo_residual.yml) and ``critic_warmup`` (env steps with the policy frozen)."""
    per_env: dict = field(default_factory=dict)
    """Per env id: overrides of ``bc`` / ``dagger`` / ``dart`` / ``ppo`` / ``plan_library`` / ``plan_network`` / ``ppo_residual`` blocks, e.g. {RRPassiveElbow-v0: {dagger: {rounds: 2}}}."""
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


def config_path(name_or_path: str) -> Path:
    """The YAML file of ``quick`` / ``medium`` / ``full`` (``training/configs/benchmark_<name>.yml``) or a path."""
    path = Path(name_or_path)
    return CONFIG_DIR / f"benchmark_{name_or_path}.yml" if not path.suffix else path


def config_names() -> list[str]:
    """The shipped configurations (``training/configs/benchmark_<name>.yml``)."""
    return sorted(p.stem.removeprefix("benchmark_") for p in CONFIG_DIR.glob("benchmark_*.yml"))


def load_config(name_or_path: str, overrides: Iterable[str] = ()) -> BenchmarkConfig:
    """``quick`` / ``medium`` / ``full`` or a YAML path, with ``key=value`` overrides (module docstring)."""
    path = config_path(name_or_path)
    if not path.is_file():
        raise ValueError(f"no benchmark config {name_or_path!r} (looked for {path}; shipped: {', '.join(config_names())})")
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not readable YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a benchmark config is a mapping of keys")
    for ov in overrides:
        if "=" not in ov:
            raise ValueError(f"--set needs key=value, got {ov!r}")
        k, v = ov.split("=", 1)
        try:
            value = yaml.safe_load(v)
        except yaml.YAMLError as exc:
            raise ValueError(f"--set {k}: the value is not YAML ({str(exc).splitlines()[0]})") from None
        _set(doc, k, value)
    known = set(BenchmarkConfig.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; known: {sorted(known)}")
    cfg = BenchmarkConfig(**doc)
    for s in list(cfg.seeds) + [cfg.dataset_seed]:
        check_training_seed(s)
    if not isinstance(cfg.handover, list) or any(isinstance(m, bool) or not isinstance(m, int) or m < 0
                                                 for m in cfg.handover):
        raise ValueError(f"handover must be a list of integers >= 0 (final steps handed over), got {cfg.handover!r}")
    for e in cfg.envs:
        passive_of(e)
    for a in cfg.agents:
        if a not in LEARNERS:
            raise ValueError(f"unknown learned agent {a!r}; the learners are {', '.join(LEARNED)}; to table your own "
                             f"agent, evaluate it with --set external.{a}.<env id>=PATH (docs/agents.md)")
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
            for w in (what if isinstance(what, list) else [what]):
                if not isinstance(w, str) or not w:
                    raise ValueError(f"external.{name}.{env}: an agent is a path or module:function, got {w!r}")
    return cfg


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


def eval_path(out: Path, env: str, kind: str, seed: int | None, first_seed: int | None) -> Path:
    """``OUT/eval/<env>/<kind>[-seed<s>].json``."""
    return Path(out) / "eval" / env / f"{_name(kind, seed, first_seed)}.json"
