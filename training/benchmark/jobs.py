"""The benchmark's jobs: for every env, learned agent and seed, and every baseline, make the agent and evaluate it.

A :class:`Job` is typed and picklable (it runs in a worker process or on Ray).  :func:`run_job` makes its agent --
a learner of :data:`training.benchmark.learners.LEARNERS` trains it (or its finished agent on disk is reused), a
baseline is built by name -- evaluates it on the env's held-out suite and writes ``OUT/eval/<env>/<name>.json``
(the evaluator's result with a ``job`` summary).  A finished evaluation is reused when it was made on the same
suite (name, version, sha256, tasks).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from training.benchmark.config import CONFIG_DIR, REPO, BenchmarkConfig, agent_dir, eval_path, merge
from training.benchmark.learners import LEARNERS, DatasetRef, LearnerInputs, Trained
from training.common.io import atomic_write_text
from training.common.registry import make_agent
from training.evaluate import evaluate_suite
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

    @property
    def learned(self) -> bool:
        return self.settings is not None


def _ppo_block(cfg: BenchmarkConfig) -> dict:
    ppo = {"hyperparams": str(CONFIG_DIR / "ppo.yml"), "eval_freq": 50_000, "eval_tasks": 64, **cfg.ppo}
    hp = Path(ppo["hyperparams"])
    if not hp.is_absolute() and not hp.exists() and (REPO / hp).exists():
        ppo["hyperparams"] = str(REPO / hp)  # relative to the repository
    return ppo


def make_jobs(cfg: BenchmarkConfig, out: Path, datasets: dict[str, str]) -> list[Job]:
    """Every job of ``cfg`` (heaviest first); ``datasets`` maps an env id to its dataset id in ``OUT/datasets``."""
    first = cfg.first_seed
    jobs = []
    ppo = _ppo_block(cfg)
    for env in cfg.envs:
        per = cfg.per_env.get(env, {})
        ppo_env = merge({k: v for k, v in ppo.items() if k != "timesteps"}, per.get("ppo"))
        ts = ppo.get("timesteps", 200_000)
        ppo_env["timesteps"] = int(float(ts.get(env, 200_000) if isinstance(ts, dict) else ts))
        dataset = DatasetRef(datasets[env], str(out / "datasets")) if env in datasets else None
        for kind in cfg.agents:
            for seed in cfg.seeds:
                inputs = LearnerInputs(env=env, seed=int(seed), agent_dir=agent_dir(out, env, kind, seed, first),
                                       bc_agent_dir=agent_dir(out, env, "bc", seed, first),
                                       bc=merge(cfg.bc, per.get("bc")), dagger=merge(cfg.dagger, per.get("dagger")),
                                       ppo=ppo_env, dataset=dataset)
                jobs.append(Job(env, kind, int(seed), str(eval_path(out, env, kind, seed, first)), cfg.suite_tasks,
                                str(inputs.agent_dir), LEARNERS[kind].settings(inputs)))
        for kind in cfg.baselines:
            jobs.append(Job(env, kind, None, str(eval_path(out, env, kind, None, None)), cfg.suite_tasks))
    jobs.sort(key=lambda j: -(LEARNERS[j.kind].cost if j.learned else 0) - (1 if "Elbow" in j.env else 0))
    return jobs


def _reusable(job: Job) -> dict | None:
    """The summary of a finished evaluation of ``job`` made on the same suite, else None."""
    path = Path(job.eval_path)
    if not path.exists():
        return None
    prev = json.loads(path.read_text())
    same = {**load_suite(default_suite(job.env), job.suite_tasks).identity, "seed": prev.get("suite", {}).get("seed")}
    return prev["job"] if prev.get("suite") == same else None  # else made on another suite: evaluate again


def _make_agent(job: Job) -> Trained:
    if not job.learned:
        return Trained(make_agent(job.kind, job.env), {})
    learner = LEARNERS[job.kind]
    d = Path(job.agent_dir)
    return learner.reuse(d) or learner.train(job.settings, d)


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
    res = evaluate_suite(made.agent, default_suite(job.env), job.suite_tasks)
    summary = {"env": job.env, "kind": job.kind, "seed": job.seed, "budget": made.budget,
               "job_wall_s": round(time.perf_counter() - t0, 1), "train_or_setup_s": round(train_s, 1),
               "eval_s": round(res.seconds, 1), "agent_dir": job.agent_dir, "aggregate": res.aggregate}
    atomic_write_text(Path(job.eval_path), json.dumps({**res.to_dict(), "job": summary}) + "\n", durable=False)
    return summary
