"""The benchmark's configuration (``training/configs/benchmark_<name>.yml``) and the layout of its output directory.

| key | meaning |
|-----|---------|
| the fields of :class:`BenchmarkConfig` | one YAML key each; unknown keys are refused |
| ``--set key=value`` | replaces one top-level key (the value parsed as YAML) |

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
from training.suites import check_training_seed

__all__ = ["BenchmarkConfig", "load_config", "CONFIG_DIR", "LEARNED", "BASELINES", "agent_dir", "eval_path",
           "merge"]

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
    ppo: dict = field(default_factory=dict)
    """``timesteps`` (per env id), ``hyperparams`` (YAML path), ``overrides``, ``eval_freq``, ``eval_tasks``."""
    per_env: dict = field(default_factory=dict)
    """Per env id: overrides of ``bc`` / ``dagger`` blocks, e.g. {RRPassiveElbow-v0: {dagger: {rounds: 2}}}."""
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


def load_config(name_or_path: str, overrides: Iterable[str] = ()) -> BenchmarkConfig:
    """``quick`` / ``medium`` / ``full`` or a YAML path, with ``key=value`` overrides (values parsed as YAML)."""
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"benchmark_{name_or_path}.yml"
    if not path.is_file():
        raise ValueError(f"no benchmark config {name_or_path!r} (looked for {path})")
    doc = yaml.safe_load(path.read_text()) or {}
    for ov in overrides:
        if "=" not in ov:
            raise ValueError(f"--set needs key=value, got {ov!r}")
        k, v = ov.split("=", 1)
        doc[k.strip()] = yaml.safe_load(v)
    known = set(BenchmarkConfig.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; known: {sorted(known)}")
    cfg = BenchmarkConfig(**doc)
    for s in list(cfg.seeds) + [cfg.dataset_seed]:
        check_training_seed(s)
    for e in cfg.envs:
        passive_of(e)
    for a in cfg.agents:
        if a not in LEARNERS:
            raise ValueError(f"unknown learned agent {a!r}; known: {LEARNED}")
    for a in cfg.baselines:
        if a not in BASELINES or a not in agent_names():
            raise ValueError(f"unknown baseline {a!r}; known: {BASELINES}")
    return cfg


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
