"""The benchmark's jobs: for every env, learned agent and seed, and every baseline, make the agent and evaluate it.

A :class:`Job` is typed and picklable (it runs in a worker process or on Ray).  :func:`run_job` makes its agent --
a learner of :data:`training.benchmark.learners.LEARNERS` trains it, a baseline is built by name, an external
agent (the config's ``external`` block) is loaded with :func:`training.load_agent` -- evaluates it on the env's
held-out suite and writes ``OUT/eval/<env>/<name>.json`` (the evaluator's result with a ``job`` summary).

Resuming: every job has a ``config_hash`` (a learner's: its settings and its data; an external agent's: what it
is loaded from, and the file's size and time).  A finished agent on disk is reused only when it records the
job's hash (else it is removed and trained again; a PPO run of the same settings continues from its checkpoint),
and a finished evaluation only when it records the same hash and was made on the same suite (name, version,
sha256, tasks).  A rerun with another configuration therefore never reports a piece it did not make.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from training.benchmark.config import BenchmarkConfig, eval_path, external_agents, learner_inputs
from training.benchmark.learners import LEARNERS, DatasetRef, Trained
from training.common.io import atomic_write_text
from training.common.provenance import files_digest, settings_hash
from training.common.registry import load_agent, make_agent
from training.evaluate import evaluate_suite
from training.handover import handover_curve
from training.suites import default_suite, load_suite

__all__ = ["Job", "make_jobs", "run_job"]


@dataclass(frozen=True)
class Job:
    """One piece of the benchmark: make the agent ``kind`` for ``env`` and evaluate it on the env's suite."""

    env: str
    kind: str
    seed: int | None
    """Training seed (None for a baseline)."""
    eval_path: str
    suite_tasks: int | None
    """The suite's first tasks (None: all)."""
    agent_dir: str | None = None
    """Where a learned agent goes (None for a baseline)."""
    settings: Any = None
    """The learner's typed settings (:mod:`training.benchmark.learners`; None for a baseline)."""
    config_hash: str = ""
    """What the agent is made from (module docstring); a piece on disk with another hash is made again."""
    source: str | None = None
    """An external agent: what :func:`training.load_agent` loads (None otherwise)."""
    handover: tuple[int, ...] = ()
    """Final steps handed to the re-solving expert in the agent's handover curve (empty: none; baselines: none)."""

    @property
    def learned(self) -> bool:
        return self.settings is not None


def source_hash(source: str) -> str:
    """The ``config_hash`` of an external agent: its path (or ``module:function``) and, for a file or a directory,
    the size and modification time of its files (a retrained model is evaluated again)."""
    p = Path(source)
    stamp: list = []
    if p.is_file():
        stamp = [p.stat().st_size, p.stat().st_mtime_ns]
    elif p.is_dir():
        stamp = sorted(
            [str(f.relative_to(p)), f.stat().st_size, f.stat().st_mtime_ns] for f in p.rglob("*") if f.is_file()
        )
    return settings_hash({"external": source, "files": stamp})


def make_jobs(cfg: BenchmarkConfig, out: Path, datasets: dict[str, str]) -> list[Job]:
    """Every job of ``cfg`` (heaviest first); ``datasets`` maps an env id to its dataset id in ``OUT/datasets``."""
    first = cfg.first_seed
    jobs = []
    for env in cfg.envs:
        dataset = DatasetRef(datasets[env], str(out / "datasets")) if env in datasets else None
        for kind in cfg.agents_of(env):
            for seed in cfg.seeds:
                inputs = learner_inputs(cfg, out, env, kind, seed, dataset)
                learner = LEARNERS[kind]
                jobs.append(
                    Job(
                        env,
                        kind,
                        int(seed),
                        str(eval_path(out, env, kind, seed, first)),
                        cfg.suite_tasks,
                        str(inputs.agent_dir),
                        learner.settings(inputs),
                        learner.config_hash(inputs),
                        handover=tuple(cfg.handover),
                    )
                )
        for kind in cfg.baselines:
            jobs.append(
                Job(
                    env,
                    kind,
                    None,
                    str(eval_path(out, env, kind, None, None)),
                    cfg.suite_tasks,
                    config_hash=settings_hash({"baseline": kind}),
                )
            )
        for name, sources in external_agents(cfg, env).items():
            for i, src in enumerate(sources):
                seed = None if len(sources) == 1 else i
                jobs.append(
                    Job(
                        env,
                        name,
                        seed,
                        str(eval_path(out, env, name, seed, 0)),
                        cfg.suite_tasks,
                        config_hash=source_hash(src),
                        source=src,
                        handover=tuple(cfg.handover),
                    )
                )
    jobs.sort(key=lambda j: -(LEARNERS[j.kind].cost if j.learned else 0) - (1 if "Elbow" in j.env else 0))
    return jobs


def _reusable(job: Job) -> dict | None:
    """The summary of a finished evaluation of ``job`` made on the same suite with the same ``config_hash``, else
    None (a damaged file is evaluated again)."""
    path = Path(job.eval_path)
    if not path.exists():
        return None
    try:
        prev = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = {**load_suite(default_suite(job.env), job.suite_tasks).identity, "seed": prev.get("suite", {}).get("seed")}
    summary = prev.get("job") or {}
    if (
        prev.get("suite") != same
        or summary.get("config_hash") != job.config_hash
        or summary.get("handover_m", []) != list(job.handover)
    ):
        return None  # made on another suite, of another agent or without this handover curve: evaluate again
    return summary


def _make_agent(job: Job) -> Trained:
    if job.source is not None:
        return Trained(load_agent(job.source, env_id=job.env), {})
    if not job.learned:
        return Trained(make_agent(job.kind, job.env), {})
    learner = LEARNERS[job.kind]
    d = Path(job.agent_dir)
    if learner.finished(d, job.config_hash, job.settings):
        reused = learner.reuse(d)
        if reused is not None:
            return reused
    if d.exists() and not learner.continues(d, job.config_hash, job.settings):
        shutil.rmtree(d)  # made with another configuration (or damaged): train again
    return learner.train(job.settings, d)


def run_job(job: Job) -> dict:
    """Make (train or build) the job's agent, evaluate it on the suite, write its eval JSON; the job summary."""
    torch.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    prev = _reusable(job)
    if prev is not None:
        return prev
    t0 = time.perf_counter()
    made = _make_agent(job)
    train_s = time.perf_counter() - t0
    if job.learned and made.agent.files is None and job.agent_dir and Path(job.agent_dir).is_dir():
        made.agent.files = files_digest(job.agent_dir)  # the evaluation records the sha256 of the agent's files
    res = evaluate_suite(made.agent, default_suite(job.env), job.suite_tasks)
    extra = {}
    if job.handover:
        suite = load_suite(default_suite(job.env), job.suite_tasks)
        extra["handover"] = [
            p.to_dict() for p in handover_curve(made.agent, job.env, suite.tasks, suite.references, job.handover)
        ]
    summary = {
        "env": job.env,
        "kind": job.kind,
        "seed": job.seed,
        "budget": made.budget,
        "job_wall_s": round(time.perf_counter() - t0, 1),
        "train_or_setup_s": round(train_s, 1),
        "eval_s": round(res.seconds, 1),
        "agent_dir": job.agent_dir,
        "config_hash": job.config_hash,
        "source": job.source,
        "handover_m": list(job.handover),
        "aggregate": res.aggregate,
    }
    atomic_write_text(Path(job.eval_path), json.dumps({**res.to_dict(), **extra, "job": summary}) + "\n", durable=False)
    return summary
