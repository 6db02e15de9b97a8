"""The robustness sweep: every agent of a benchmark run and the reference experts, under every family and size.

Work, all of it resumable (a finished piece on disk with the same settings is reused; rerun the same command
after an interruption):

1. **agents**: ``BENCHMARK/agents/<env>/<agent>/`` (the first seed's, or every seed's with ``all_seeds``) and the
   config's ``external`` agents (an SB3 .zip, an rl-zoo3 run, module:function), each loaded and checked against
   the nominal env and the suite's tasks before any work (an agent made for another arm, torque limit or tasks is
   refused), and the built-in experts of ``baselines``.
2. **cells**: one job per env, agent, family and size (and the nominal evaluation, size 0, once per agent):
   :func:`training.robustness.episodes.run_episodes` on the first ``suite_tasks`` tasks of the env's held-out
   suite, written to ``OUT/cells/<env>/<agent>/<family>@<size>.json``.
3. **references**: for the families that change the optimum (``mismatch``, ``start``), J* and J*_tol of every
   perturbed episode on its true arm from its true start (:mod:`training.robustness.references`), one job per
   task, appended to ``OUT/references.jsonl`` as they finish.
4. **report**: each episode scored against its reference (:func:`training.evaluate.optimum_fields`, aggregated by
   :func:`training.evaluate.aggregate`): ``OUT/results.json`` (the configuration, the agents, every cell's
   aggregate, the figures, errors, versions, commit), ``OUT/episodes.jsonl`` (every scored episode, one per line),
   ``OUT/table.md`` and ``OUT/plots/`` (:mod:`training.robustness.report`).

Jobs run on :func:`training.common.parallel.run_tasks` (``workers`` processes).  Every file records the hash of
what made it (agent files, family, size, seed, suite, tasks): a piece of other settings is made again.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rr_env.perturbations import FAMILIES
from training.common.agent import Agent
from training.common.io import OutputLock, atomic_write_text
from training.common.parallel import run_tasks
from training.common.provenance import files_digest, git_state, settings_hash, versions
from training.common.registry import load_agent, read_agent_json
from training.common.spec import env_config, env_spec, passive_of
from training.evaluate import check_agent
from training.robustness.config import RobustnessConfig
from training.robustness.episodes import NOMINAL, draw_setups, episode_seed, run_episodes
from training.robustness.references import REFERENCE_VERSION, perturbed_reference, reference_key
from training.robustness.report import collate, write_report
from training.suites import default_suite, load_suite

__all__ = ["run_robustness", "AgentRef", "find_agents", "NOMINAL", "CELL_FORMAT"]

CELL_FORMAT = 1
"""Version of a cell file (part of its hash)."""


@dataclass(frozen=True)
class AgentRef:
    """An agent of the sweep: its row name, what :func:`training.load_agent` loads and the digest of its files."""

    env: str
    name: str
    """Its row: the directory's name (``bc``, ``bc-seed1``) or the expert's."""
    source: str
    """A saved agent's directory, or a built-in expert's name."""
    digest: str
    """sha256 of the agent's files (a built-in's name)."""
    kind: str
    """``agent.json``'s kind, or the expert's name."""


def find_agents(cfg: RobustnessConfig, benchmark: Path) -> list[AgentRef]:
    """The agents of the sweep (module docstring, step 1), loaded and checked; ``ValueError`` naming what is
    missing or refused."""
    out: list[AgentRef] = []
    for env in cfg.envs:
        root = Path(benchmark) / "agents" / env
        found = []
        if root.is_dir():
            for d in sorted(root.iterdir()):
                if d.name.startswith(".") or not d.is_dir() or not (d / "agent.json").exists():
                    continue  # staging copies (.bc.dagger-<pid>) and anything that is not a saved agent
                if not cfg.all_seeds and "-seed" in d.name:
                    continue
                found.append(d)
        if cfg.agents is not None:
            names = {d.name for d in found}
            missing = [a for a in cfg.agents if a not in names]
            if missing:
                raise ValueError(f"agents {missing}: not in {root} (found: {', '.join(sorted(names)) or 'none'})")
            found = [d for d in found if d.name in cfg.agents]
        if not found and cfg.agents is None and not root.is_dir():
            raise ValueError(
                f"{root} is missing: no agents of {env} in the benchmark run {benchmark} (run "
                f"`python -m training.benchmark --out {benchmark}` first, or give its --out)"
            )
        suite = load_suite(default_suite(env), cfg.suite_tasks)
        nominal = env_spec(env)
        for d in found:
            try:
                agent = load_agent(str(d), env_id=env)
                check_agent(agent, nominal, list(suite.tasks))  # made for the nominal env and these tasks, or refused
            except ValueError as exc:
                raise ValueError(f"{d}: {exc}") from None
            out.append(AgentRef(env, d.name, str(d), files_digest(d)["sha256"], str(read_agent_json(d)["kind"])))
        for name, per in cfg.external.items():
            if env not in per:
                continue
            if name in {d.name for d in found}:
                raise ValueError(f"external.{name}: the benchmark run has an agent of that name for {env}")
            src = per[env]
            try:
                agent = load_agent(src, env_id=env)
                check_agent(agent, nominal, list(suite.tasks))
            except ValueError as exc:
                raise ValueError(f"external.{name}.{env} ({src}): {exc}") from None
            digest = files_digest(src)["sha256"] if Path(src).exists() else settings_hash({"external": src})
            out.append(AgentRef(env, name, src, digest, "external"))
        for b in cfg.baselines:
            out.append(AgentRef(env, b, b, b, b))
    return out


def _cell_path(out: Path, env: str, agent: str, family: str, size: float) -> Path:
    return out / "cells" / env / agent / f"{family}@{size:g}.json"


@dataclass(frozen=True)
class CellJob:
    """One agent under one family at one size on the first ``n`` tasks of the env's suite."""

    agent: AgentRef
    family: str
    size: float
    n: int
    seed: int
    path: str
    key: str
    """The settings hash the cell file records."""


@dataclass(frozen=True)
class ReferenceJob:
    """J* and J*_tol of one perturbed episode (a family that changes the optimum, at one size, one task)."""

    env: str
    family: str
    size: float
    index: int
    n: int
    seed: int
    cold: bool
    key: str


_LOADED: dict[tuple[str, str], Agent] = {}
"""Agents loaded in this (worker) process, by (source, env)."""


def _agent(ref: AgentRef) -> Agent:
    k = (ref.source, ref.env)
    if k not in _LOADED:
        _LOADED[k] = load_agent(ref.source, env_id=ref.env)
    return _LOADED[k]


def run_cell(job: CellJob) -> dict:
    """Run one cell (picklable: a worker's item); returns the cell's document, also written to ``job.path``."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - the learners need torch, the experts do not
        pass
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    env = job.agent.env
    suite = load_suite(default_suite(env), job.n)
    agent = _agent(job.agent)
    seeds = [episode_seed(job.seed, i) for i in range(len(suite.tasks))]
    t0 = time.perf_counter()
    rows, setups = run_episodes(agent, env, list(suite.tasks), list(suite.references), job.family, job.size, seeds)
    nominal_arm = env_config(env).params
    for i, (row, s) in enumerate(zip(rows, setups)):
        row["index"] = i
        row.update(s.record(nominal_arm))
    doc = {
        "format": CELL_FORMAT,
        "key": job.key,
        "env": env,
        "agent": job.agent.name,
        "kind": job.agent.kind,
        "family": job.family,
        "size": job.size,
        "seed": job.seed,
        "suite": suite.identity,
        "describe": agent.describe(),
        "rows": rows,
        "seconds": round(time.perf_counter() - t0, 2),
    }
    atomic_write_text(Path(job.path), json.dumps(doc) + "\n", durable=False)
    return {
        "agent": job.agent.name,
        "env": env,
        "family": job.family,
        "size": job.size,
        "success": float(np.mean([r["success"] for r in rows])),
        "seconds": doc["seconds"],
    }


def run_reference(job: ReferenceJob) -> dict:
    """J*, J*_tol of one perturbed episode (picklable: a worker's item); the journal entry."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    suite = load_suite(default_suite(job.env), job.n)
    told, nominal = suite.tasks[job.index], suite.references[job.index]
    setup = draw_setups(job.env, job.family, job.size, [told], [episode_seed(job.seed, job.index)])[0]
    cfg = env_config(job.env)
    ref = perturbed_reference(
        setup.task,
        passive_of(job.env),
        setup.arm,
        nominal,
        tolerances=cfg.tolerances,
        max_torque=cfg.max_torque,
        cold=job.cold,
    )
    return {
        "key": job.key,
        "id": reference_key(job.env, job.family, job.size, job.index),
        "env": job.env,
        "family": job.family,
        "size": job.size,
        "index": job.index,
        "task": setup.task.to_dict(),
        "arm": setup.arm.to_dict(),
        **ref,
    }


def _read_journal(path: Path) -> dict[str, dict]:
    out: dict[str, dict] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by a kill
            out[r["id"]] = r
    return out


def _reusable(path: Path, key: str) -> bool:
    try:
        return json.loads(path.read_text()).get("key") == key
    except (OSError, ValueError):
        return False


def plan(cfg: RobustnessConfig, agents: list[AgentRef], out: Path) -> tuple[list[CellJob], list[ReferenceJob]]:
    """Every cell and reference job of the sweep (finished or not)."""
    cells, refs = [], []
    for env in cfg.envs:
        suite = load_suite(default_suite(env), cfg.suite_tasks)
        base = {"suite": suite.identity, "n": cfg.suite_tasks, "seed": cfg.seed, "format": CELL_FORMAT}
        grid = [(NOMINAL, 0.0)] + [(f, s) for f, sizes in cfg.sizes(env).items() for s in sizes]
        for a in (a for a in agents if a.env == env):
            for fam, size in grid:
                key = settings_hash({**base, "agent": a.digest, "family": fam, "size": size})
                cells.append(
                    CellJob(a, fam, size, cfg.suite_tasks, cfg.seed, str(_cell_path(out, env, a.name, fam, size)), key)
                )
        for fam, sizes in cfg.sizes(env).items():
            if not FAMILIES[fam].changes_optimum:
                continue
            for size in sizes:
                for i in range(cfg.suite_tasks):
                    key = settings_hash(
                        {**base, "reference": [fam, size, i], "cold": cfg.cold(env), "version": REFERENCE_VERSION}
                    )
                    refs.append(ReferenceJob(env, fam, size, i, cfg.suite_tasks, cfg.seed, cfg.cold(env), key))
    return cells, refs


def run_robustness(
    cfg: RobustnessConfig,
    benchmark: str | Path,
    out: str | Path,
    *,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
    agents: list[AgentRef] | None = None,
) -> dict:
    """Run the sweep ``cfg`` over the agents of the benchmark run ``benchmark`` into ``out`` (module docstring);
    returns the results also written to ``OUT/results.json``.  ``ValueError`` before any work if an agent is
    missing or refused, or another run is writing ``out``.  ``agents``: :func:`find_agents`'s result, if the
    caller has it already."""
    log = log or (lambda *_: None)
    out = Path(out)
    agents = find_agents(cfg, Path(benchmark)) if agents is None else agents
    with OutputLock(out, "robustness sweep"):
        return _run(cfg, Path(benchmark), agents, out, progress, log)


def _run(
    cfg: RobustnessConfig,
    benchmark: Path,
    agents: list[AgentRef],
    out: Path,
    progress: bool,
    log: Callable[[str], None],
) -> dict:
    t0 = time.perf_counter()
    git = git_state()
    cells, refs = plan(cfg, agents, out)
    journal_path = out / "references.jsonl"
    journal = _read_journal(journal_path)
    todo_refs = [
        r for r in refs if journal.get(reference_key(r.env, r.family, r.size, r.index), {}).get("key") != r.key
    ]
    todo_cells = [c for c in cells if not _reusable(Path(c.path), c.key)]
    items: list[Any] = todo_refs + todo_cells  # the references first: the longest jobs
    log(
        f"robustness sweep {cfg.name}: {len(agents)} agents, {len(cells)} cells ({len(todo_cells)} to run), "
        f"{len(refs)} perturbed optima ({len(todo_refs)} to solve)"
    )
    errors: list[dict] = []
    left = {}
    for c in todo_cells:
        left[(c.agent.env, c.agent.name)] = left.get((c.agent.env, c.agent.name), 0) + 1
    bar = tqdm(total=len(items), desc="robustness jobs", disable=not progress)
    out.mkdir(parents=True, exist_ok=True)
    with open(journal_path, "a") as fh:
        for i, oc in run_tasks(_run_item, items, workers=cfg.workers, timeout=None):
            item = items[i]
            bar.update(1)
            if not oc.ok:
                what = (
                    f"{item.agent.env} {item.agent.name} {item.family}@{item.size:g}"
                    if isinstance(item, CellJob)
                    else f"{item.env} {item.family}@{item.size:g} task {item.index} (optimum)"
                )
                errors.append({"job": what, "error": oc.error, "kind": oc.kind})
                log(f"FAILED {what}: {oc.error}")
                continue
            if isinstance(item, ReferenceJob):
                fh.write(json.dumps(oc.value) + "\n")
                fh.flush()
                continue
            k = (item.agent.env, item.agent.name)
            left[k] -= 1
            if not left[k]:
                log(f"{k[0]} {k[1]}: {sum(1 for c in cells if (c.agent.env, c.agent.name) == k)} cells done")
    bar.close()
    wall = time.perf_counter() - t0
    journal = _read_journal(journal_path)
    collated = collate(cfg, out, cells, journal)
    episodes = [
        {"env": c["env"], "agent": c["agent"], "family": c["family"], "size": c["size"], **row}
        for c in collated.cells
        for row in c["rows"]
    ]
    atomic_write_text(out / "episodes.jsonl", "".join(json.dumps(e) + "\n" for e in episodes), durable=False)
    results = {
        "config": cfg.to_dict(),
        "benchmark": str(benchmark),
        "agents": [a.__dict__ for a in agents],
        "cells": [{k: v for k, v in c.items() if k != "rows"} for c in collated.cells],
        "figures": collated.figures,
        "errors": errors + collated.errors,
        "versions": versions(),
        "git": git,
        "wall_s": round(wall, 1),
        "ran": {"cells": len(todo_cells), "of_cells": len(cells), "optima": len(todo_refs), "of_optima": len(refs)},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    results["plots"] = write_report(cfg, out, collated)
    atomic_write_text(out / "results.json", json.dumps(results, indent=1, default=str) + "\n", durable=False)
    return results


def _run_item(item: Any) -> dict:
    return run_reference(item) if isinstance(item, ReferenceJob) else run_cell(item)
