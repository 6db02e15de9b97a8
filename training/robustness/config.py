"""The robustness sweep's configuration (``training/configs/robustness_<name>.yml``) and its checks.

| key | meaning |
|-----|---------|
| the fields of :class:`RobustnessConfig` | one YAML key each; unknown keys are refused |
| ``--set key=value`` | one entry, the value parsed as YAML (``suite_tasks=20``, ``families={push: [0.3, 1]}``: a mapping replaces the block); a dotted key reaches into a block: ``families.push=[0.3, 1]``, ``per_env.RRPassiveElbow-v0.families.lag=[0.003]`` |

Every entry is checked (families and sizes, envs, agents, baselines, counts) before any work starts.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from rr_env.perturbations import FAMILIES
from training.common.spec import passive_of
from training.common.yaml_config import config_path, parse_override, read_config
from training.suites import default_suite, load_suite

__all__ = ["RobustnessConfig", "load_config", "REFERENCE_AGENTS"]

REFERENCE_AGENTS = ("open-loop-expert", "closed-loop-expert", "resolving-expert")
"""The built-in experts a sweep may evaluate beside the benchmark's agents (reference rows)."""


@dataclass
class RobustnessConfig:
    """A robustness sweep (``training/configs/robustness_*.yml``)."""

    name: str = "quick"
    """Name recorded in the results."""
    envs: list = field(default_factory=lambda: ["RRPassiveShoulder-v0", "RRPassiveElbow-v0"])
    """Env ids (each with its held-out suite)."""
    suite_tasks: int = 8
    """The first n tasks of each env's held-out suite."""
    families: dict = field(default_factory=lambda: {"mismatch": [0.003, 0.03], "obs-noise": [0.001, 0.01]})
    """Perturbation family -> sizes (rr_env.perturbations.FAMILIES; size 0, the nominal evaluation, is always run)."""
    per_env: dict = field(default_factory=dict)
    """Per env id: {families: {family: sizes}} replacing those families' sizes for that env, and/or
    {cold_references: true|false} replacing cold_references for that env."""
    agents: list | None = None
    """Names of the benchmark run's agents to evaluate (directories of BENCHMARK/agents/<env>/); None: every one."""
    all_seeds: bool = False
    """Also the agents of the other training seeds (<agent>-seed<s>); by default the first seed's only."""
    external: dict = field(default_factory=dict)
    """Your own agents beside the run's: name -> {env id: what training.load_agent takes (an SB3 .zip, an rl-zoo3
    run, a saved agent's directory, module:function)}."""
    baselines: list = field(default_factory=lambda: ["closed-loop-expert", "resolving-expert"])
    """Built-in experts evaluated as reference rows (open-loop-expert, closed-loop-expert, resolving-expert)."""
    seed: int = 0
    """Base seed of the perturbations' draws (episode i of every family, size and agent: one seed)."""
    cold_references: bool = False
    """Also solve every perturbed task's optimum cold (multistart), beside the continuation from the nominal
    optimum (10-30 s per elbow task)."""
    workers: int = 2
    """Parallel jobs (processes)."""

    def sizes(self, env: str) -> dict[str, list[float]]:
        """The families and their sizes for ``env`` (``per_env`` applied), in :data:`FAMILIES` order."""
        fams = dict(self.families)
        fams.update((self.per_env.get(env) or {}).get("families") or {})
        return {f: [float(s) for s in fams[f]] for f in FAMILIES if f in fams and fams[f]}

    def cold(self, env: str) -> bool:
        """Whether ``env``'s perturbed optima are also solved cold (``per_env`` applied)."""
        return bool((self.per_env.get(env) or {}).get("cold_references", self.cold_references))

    def to_dict(self) -> dict:
        return asdict(self)


def _set(doc: dict, key: str, value: Any) -> None:
    parts = key.strip().split(".")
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
    node[parts[-1]] = value


def _check_sizes(family: str, sizes: Any, where: str) -> None:
    if family not in FAMILIES:
        raise ValueError(f"{where}: unknown perturbation family {family!r}; known: {', '.join(FAMILIES)}")
    if not isinstance(sizes, list):
        raise ValueError(f"{where}.{family}: a list of sizes, got {sizes!r}")
    f = FAMILIES[family]
    for s in sizes:
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
            raise ValueError(
                f"{where}.{family}: sizes are positive numbers ({f.size} [{f.unit}]; 0, the nominal "
                f"evaluation, is always run), got {s!r}"
            )
        if f.integer and s != int(s):
            raise ValueError(f"{where}.{family}: sizes are whole {f.unit}, got {s!r}")
    if len(set(sizes)) != len(sizes):
        raise ValueError(f"{where}.{family}: repeated sizes {sizes}")


def check_config(cfg: RobustnessConfig) -> RobustnessConfig:
    """``cfg`` if every entry is valid, else ``ValueError`` naming it."""
    if not isinstance(cfg.envs, list) or not cfg.envs:
        raise ValueError(f"envs: a non-empty list of env ids, got {cfg.envs!r}")
    for e in cfg.envs:
        passive_of(e)
    n = cfg.suite_tasks
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"suite_tasks must be a positive integer, got {n!r}")
    for e in cfg.envs:
        total = len(load_suite(default_suite(e)))
        if n > total:
            raise ValueError(f"suite_tasks {n}: the held-out suite of {e} has {total} tasks")
    if not isinstance(cfg.families, dict) or not cfg.families:
        raise ValueError(f"families: a mapping family -> sizes, got {cfg.families!r}")
    for fam, sizes in cfg.families.items():
        _check_sizes(fam, sizes, "families")
    if not isinstance(cfg.per_env, dict):
        raise ValueError(f"per_env: a mapping env id -> {{families: ...}}, got {cfg.per_env!r}")
    for env, per in cfg.per_env.items():
        if env not in cfg.envs:
            raise ValueError(f"per_env.{env}: not one of the config's envs {cfg.envs}")
        if (
            not isinstance(per, dict)
            or set(per) - {"families", "cold_references"}
            or not isinstance(per.get("families", {}), dict)
        ):
            raise ValueError(f"per_env.{env}: a mapping with the keys 'families' and 'cold_references', got {per!r}")
        if not isinstance(per.get("cold_references", False), bool):
            raise ValueError(f"per_env.{env}.cold_references must be true or false, got {per['cold_references']!r}")
        for fam, sizes in per.get("families", {}).items():
            _check_sizes(fam, sizes, f"per_env.{env}.families")
    if cfg.agents is not None and (
        not isinstance(cfg.agents, list) or not all(isinstance(a, str) and a and "/" not in a for a in cfg.agents)
    ):
        raise ValueError(
            f"agents: a list of agent names (directories of BENCHMARK/agents/<env>/) or null, got {cfg.agents!r}"
        )
    if not isinstance(cfg.external, dict):
        raise ValueError(f"external: a mapping name -> {{env id: agent}}, got {cfg.external!r}")
    for name, per in cfg.external.items():
        if not isinstance(name, str) or not name or "/" in name or name in REFERENCE_AGENTS:
            raise ValueError(f"external: {name!r} is not a name for an agent of your own (no '/', not an expert's)")
        if not isinstance(per, dict) or not all(isinstance(w, str) and w for w in per.values()):
            raise ValueError(f"external.{name} must map env ids to an agent (a path or module:function), got {per!r}")
        for env in per:
            if env not in cfg.envs:
                raise ValueError(f"external.{name}.{env}: not one of the config's envs {cfg.envs}")
    if not isinstance(cfg.baselines, list) or any(b not in REFERENCE_AGENTS for b in cfg.baselines):
        raise ValueError(f"baselines: a list of {', '.join(REFERENCE_AGENTS)}, got {cfg.baselines!r}")
    for name, value in (("all_seeds", cfg.all_seeds), ("cold_references", cfg.cold_references)):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {cfg.seed!r}")
    if isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int) or cfg.workers < 0:
        raise ValueError(f"workers must be a non-negative integer (0: in this process), got {cfg.workers!r}")
    return cfg


def load_config(name_or_path: str, overrides: Iterable[str] = ()) -> RobustnessConfig:
    """``quick`` / ``full`` or a YAML path, with ``key=value`` overrides (module docstring), checked."""
    path = config_path("robustness", name_or_path)
    doc = read_config("robustness", name_or_path)
    for ov in overrides:
        _set(doc, *parse_override(ov))
    known = set(RobustnessConfig.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; known: {sorted(known)}")
    return check_config(RobustnessConfig(**doc))
