"""The benchmark run: datasets, BC, DAgger, PPO and the baselines, evaluated on the held-out suites.

```bash
python -m training.benchmark --config quick --out out/benchmark          # make run; under ~20 min on 2 cores
python -m training.benchmark --config full --out out/benchmark-full [--ray-address auto]
```

``--config`` is ``quick``, ``medium``, ``full`` (``training/configs/benchmark_<name>.yml``) or a YAML path;
``--set key=value`` overrides single entries (e.g. ``--set seeds=[0,1]``).  Stages, each resumable (a finished
piece is found on disk and reused; rerun the same command after an interruption):

1. **datasets**: ``training.datasets.generate`` per env into ``OUT/datasets`` (process pool / Ray); the branch
   atlas of every env into ``OUT/atlas`` when a learner needs it (the neural plan; :mod:`training.atlas`).
2. **training and evaluation jobs**: for every env, learned agent (``bc``, ``dagger``, ``ppo``) and seed, one
   job trains the agent into ``OUT/agents/<env id>/<agent>/`` (seed 0, or the first seed) or
   ``OUT/agents/<env id>/<agent>-seed<s>/`` and evaluates it on the env's held-out suite into
   ``OUT/eval/<env id>/<agent>[-seed<s>].json``; the baselines (zero, random, open-loop and closed-loop
   expert) are evaluated the same way (:mod:`training.benchmark.jobs`, one :class:`Learner` per learned kind in
   :mod:`training.benchmark.learners`).  Jobs run in parallel on :func:`training.common.parallel.run_tasks` (the
   local process pool, ``workers`` processes, or the Ray cluster of ``--ray-address``).
3. **report**: ``OUT/results.json`` (per env and agent: success rates with a 95 % bootstrap interval over
   seeds and tasks, the IQM, median and quartiles of J/J*, final errors, the training budget in samples and
   wall time; versions, seeds, config, git commit), ``OUT/table.md`` (printed) and ``OUT/plots/``
   (:mod:`training.benchmark.report`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from training.atlas.build import atlas_for
from training.benchmark.config import BenchmarkConfig, atlas_path, merge
from training.benchmark.jobs import make_jobs, run_job
from training.benchmark.learners import LEARNERS, atlas_config
from training.benchmark.report import collate, render_table, write_figures
from training.common.io import OutputLock
from training.common.parallel import run_tasks
from training.common.provenance import git_state, versions
from training.datasets import GenerateConfig, generate

__all__ = ["run_benchmark"]


def _datasets(
    cfg: BenchmarkConfig, out: Path, ray_address: str | None, progress: bool, log: Callable[[str], None]
) -> tuple[dict[str, str], dict[str, dict]]:
    datasets, summaries = {}, {}
    for env in cfg.envs:
        t = time.perf_counter()
        s = generate(
            GenerateConfig(env_id=env, episodes=cfg.episodes(env), seed=cfg.dataset_seed),
            out / "datasets",
            workers=cfg.workers,
            ray_address=ray_address,
            progress=progress,
        )
        datasets[env] = s.dataset_id
        summaries[env] = {**asdict(s), "stage_s": round(time.perf_counter() - t, 1)}
        log(f"dataset {s.dataset_id}: {s.kept} episodes kept, left out {s.left_out}, {s.wall_s:.0f} s")
    return datasets, summaries


def _atlases(cfg: BenchmarkConfig, out: Path, ray_address: str | None, log: Callable[[str], None]) -> dict[str, float]:
    """The branch atlas of every env whose learners need one into ``OUT/atlas/<env>.npz`` on the pool or Ray
    (reused when of these settings)."""
    stage = {}
    for env in cfg.envs:
        if not any(LEARNERS[a].needs_atlas for a in cfg.agents_of(env)):
            continue
        t = time.perf_counter()
        path = atlas_for(
            atlas_config(env, merge(cfg.atlas, cfg.per_env.get(env, {}).get("atlas"))),
            atlas_path(out, env),
            workers=cfg.workers,
            ray_address=ray_address,
            progress=lambda m: log(f"atlas {env}: {m}"),
        )
        stage[env] = round(time.perf_counter() - t, 1)
        log(f"atlas {env}: {path}, {stage[env]:.0f} s")
    return stage


def run_benchmark(
    cfg: BenchmarkConfig,
    out: str | Path,
    ray_address: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Run the whole benchmark (module docstring); returns the results dict also written to ``OUT/results.json``.

    ``log`` receives one line per dataset and job (the CLI prints them); the library prints nothing.
    ``ValueError`` if another process is running a benchmark into ``out``.
    """
    log = log or (lambda *_: None)
    out = Path(out)
    with OutputLock(out, "benchmark"):  # a second run into the same OUT at once: ValueError before any work
        return _run(cfg, out, ray_address, progress, log)


def _run(cfg: BenchmarkConfig, out: Path, ray_address: str | None, progress: bool, log: Callable[[str], None]) -> dict:
    t0 = time.perf_counter()
    git = git_state()  # at the start: the code that ran
    stage_s: dict[str, float] = {}
    datasets, ds_summaries = {}, {}
    if any(LEARNERS[a].needs_dataset for a in cfg.agents):
        datasets, ds_summaries = _datasets(cfg, out, ray_address, progress, log)
        stage_s["datasets"] = round(time.perf_counter() - t0, 1)
    if any(LEARNERS[a].needs_atlas for env in cfg.envs for a in cfg.agents_of(env)):
        t = time.perf_counter()
        ds_summaries["atlas_s"] = _atlases(cfg, out, ray_address, log)
        stage_s["atlas"] = round(time.perf_counter() - t, 1)
    jobs = make_jobs(cfg, out, datasets)
    t1 = time.perf_counter()
    summaries, errors = [], []
    bar = tqdm(total=len(jobs), desc="train + evaluate jobs", disable=not progress)
    for i, oc in run_tasks(run_job, jobs, workers=cfg.workers, ray_address=ray_address, timeout=None):
        j = jobs[i]
        if oc.ok:
            summaries.append(oc.value)
            ag = oc.value["aggregate"]
            tag = "" if j.seed is None else f" seed {j.seed}"
            log(
                f"{j.env} {j.kind}{tag}: "
                f"success {ag['success_rate']:.3f}, 10x {ag['success_rate_10x']:.3f}, {oc.value['job_wall_s']:.0f} s"
            )
        else:
            errors.append({"job": {"env": j.env, "kind": j.kind, "seed": j.seed}, "error": oc.error, "kind": oc.kind})
            log(f"FAILED {j.env} {j.kind} {j.seed}: {oc.error}")
        bar.update(1)
    bar.close()
    stage_s["jobs"] = round(time.perf_counter() - t1, 1)
    collated = collate(cfg, out)
    rows = collated.rows
    (out / "table.md").write_text(render_table(rows))
    t2 = time.perf_counter()
    plots = write_figures(cfg, out, collated)
    stage_s["report"] = round(time.perf_counter() - t2, 1)
    results = {
        "config": asdict(cfg),
        "rows": rows,
        "datasets": ds_summaries,
        "jobs": summaries,
        "errors": errors,
        "versions": versions(),
        "git": git,
        "seeds": list(cfg.seeds),
        "dataset_seed": cfg.dataset_seed,
        "suites": {env: {"name": f"{env}", "tasks": rows[0]["n_tasks"] if rows else None} for env in cfg.envs},
        "wall_s": round(time.perf_counter() - t0, 1),
        "stage_s": stage_s,
        "plots": plots,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    return results
