"""Generate an expert-demonstration dataset: cold expert solves replayed through the env, resumably.

## What is stored where (``DIR`` = ``--out``)

| path | content |
|------|---------|
| ``DIR/<dataset_id>/`` | the Minari dataset (``data/main_data.hdf5``, ``data/metadata.json``); open it with ``MINARI_DATASETS_PATH=DIR`` and ``minari.load_dataset(dataset_id)`` |
| ``DIR/<dataset_id>/generation.json`` | the settings and the summary of the run that built it |
| ``DIR/<name>.npz`` | the same episodes as flat arrays (:func:`training.datasets.storage.write_npz`), ``name`` = the id with ``/`` -> ``-`` |
| ``DIR/.work/<name>/`` | while generating: the settings, one record file per task, a lock; removed at the end |

Dataset ids: ``rr/passive-elbow/expert-v1`` and ``rr/passive-shoulder/expert-v1`` (namespace ``rr``, Minari's
``namespace/env_name/dataset_name-vN`` convention); ``dataset_id=`` overrides it.

## Procedure

1. Tasks are the seeded stream ``TaskSampler(passive).sample_many(n, seed)`` (task ``i`` does not depend on
   ``n``).  Tasks ``0 .. episodes - 1`` are processed first; while fewer than ``episodes`` are kept, further
   tasks of the stream are drawn (at most ``2 episodes + 100`` in all) to replace the tasks left out for a
   reason of the task itself (solver failure, torque, replay); a task that timed out, crashed or raised is not
   replaced: the run ends short (no dataset, ``complete: false``) and the same command retries it.  The dataset holds the first
   ``episodes`` kept tasks in stream order, and ``left_out`` counts the tasks before the last of them that were
   left out, by reason (:mod:`training.datasets.episodes`).
2. Each task is solved by a **cold default** ``expert.solve`` (16 starts, no warm start), so every stored J*
   is by construction what a cold default solve gives ("optimal means optimal"; warm-start
   chains drift to worse local optima on the passive elbow).  Its torques, as float32 actions
   ``u / max_torque``, are replayed through ``gym.make(env_id, max_torque=...)``'s core (:func:`rr_env.core.replay`,
   bit for bit the env's ``reset`` and ``step``); the episode's arrays are the env's, never the solver's.
3. Every finished task is saved at once as one record file (written in place, checked when read back: by the
   local worker that made it, or by the parent for Ray's).  A killed run
   (even SIGKILL) rerun with the same arguments reuses the records (a corrupt or partial one is redone) and
   continues; records of tasks that timed out or crashed are retried.  Each episode's arrays depend only on
   its task, so they are identical whatever the number of workers or the backend.
4. At the end the Minari dataset and the ``.npz`` are built in the work directory and renamed into place.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from minari.dataset.minari_dataset import parse_dataset_id
from tqdm.auto import tqdm

import expert
import rr_env
from expert.library import default_library
from rr_env.tasks import TaskSampler
from training.common.io import atomic_write_text
from training.common.parallel import connect_ray, default_workers, run_tasks
from training.common.spec import env_spec
from training.datasets.episodes import LEFT_OUT_REASONS, EpisodeJob, job_solver_dict, make_episode
from training.datasets.storage import METADATA_VERSION, build_outputs, read_record, write_record

__all__ = ["GenerateConfig", "GenerateSummary", "generate", "default_dataset_id", "FORMAT_VERSION"]

FORMAT_VERSION = 1
DEFAULT_TIMEOUT = 600.0
_DATASET_NAMES = {"elbow": "rr/passive-elbow/expert-v1", "shoulder": "rr/passive-shoulder/expert-v1"}


def default_dataset_id(env_id: str) -> str:
    """``rr/passive-elbow/expert-v1`` or ``rr/passive-shoulder/expert-v1`` for the env id."""
    return _DATASET_NAMES[env_spec(env_id).passive]


@dataclass(frozen=True)
class GenerateConfig:
    """Settings of one dataset (all of them are checked against an existing one in ``out``)."""

    env_id: str = "RRPassiveElbow-v0"
    """Registered rr_env id."""
    episodes: int = 1000
    """Number of episodes to keep."""
    seed: int = 0
    """Seed of the task stream (``TaskSampler.sample_many``)."""
    max_torque: float | None = None
    """Env ``max_torque`` [N m]; None = the env's default (400)."""
    dataset_id: str | None = None
    """Minari dataset id; None = ``rr/passive-<joint>/expert-v1``."""
    N: int = 64
    """Control steps per task (``TaskSampler.N``; 64, the paper's grid, by default)."""

    def checked(self) -> GenerateConfig:
        """Validated copy with defaults filled in; ``ValueError`` with a one-line message otherwise."""
        if not isinstance(self.env_id, str):
            raise ValueError(f"env id must be a string, got {self.env_id!r}")
        mt = env_spec(self.env_id, max_torque=self.max_torque).max_torque
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes <= 0:
            raise ValueError(f"episodes must be a positive integer, got {self.episodes!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if isinstance(self.N, bool) or not isinstance(self.N, int) or self.N < 2:
            raise ValueError(f"N must be an integer >= 2, got {self.N!r}")
        did = self.dataset_id or default_dataset_id(self.env_id)
        try:
            parse_dataset_id(did)
        except Exception as exc:  # noqa: BLE001 - minari raises several types
            raise ValueError(f"invalid dataset id {did!r}: {exc}") from None
        return GenerateConfig(self.env_id, self.episodes, self.seed, mt, did, self.N)

    def settings(self) -> dict[str, Any]:
        """What identifies the dataset: these settings plus the task sampler and the solver options."""
        passive = env_spec(self.env_id).passive
        sampler = TaskSampler(passive, N=self.N)
        library = default_library(passive)
        settings = {
            "format": FORMAT_VERSION,
            **asdict(self),
            "sampler": asdict(sampler),
            "solver": job_solver_dict(),
            "library": None if library is None else library.identity(),
            "solve": "cold default expert.solve per task (no warm starts between the dataset's tasks; warm "
            "starts from the package's library of solved tasks, SolverOptions.library)",
        }
        return json.loads(json.dumps(settings))  # as it reads back from the file (tuples -> lists)


@dataclass
class GenerateSummary:
    """The JSON summary printed last by the CLI."""

    dataset_id: str
    path: str
    npz: str
    kept: int
    left_out: dict[str, int]
    tasks_drawn: int
    wall_s: float
    episodes_per_s: float
    """Episodes kept by this run per second of its wall time."""
    new_in_this_run: int
    reused_records: int
    workers: int
    backend: str
    optimality: str
    J_star: dict[str, float] = field(default_factory=dict)
    complete: bool = True
    """False when fewer than ``episodes`` were kept: the task stream's cap (``2 episodes + 100`` tasks) was
    reached (the dataset is written with what was kept), or tasks timed out / crashed / raised (then no dataset
    is written yet, ``path`` is empty, and the same command retries those tasks)."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=False)


def _name(dataset_id: str) -> str:
    return dataset_id.replace("/", "-")


@contextlib.contextmanager
def _locked(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"another generation is writing {path.parent} (lock held)") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def check_out_dir(cfg: GenerateConfig, out: Path) -> dict | None:
    """Raise ``ValueError`` if ``out`` holds this dataset id made with other settings; the finished summary if same."""
    settings = cfg.settings()
    final = out / cfg.dataset_id
    work = out / ".work" / _name(cfg.dataset_id)
    for path in (final / "generation.json", work / "settings.json"):
        if path.exists():
            try:
                saved = json.loads(path.read_text())
            except (OSError, ValueError):
                raise ValueError(f"{path} is unreadable; remove {path.parent} to start again") from None
            old = saved.get("settings", saved)
            if old != settings:
                diff = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
                if diff == ["episodes"] and path.name == "generation.json":
                    raise ValueError(
                        f"{out} holds the finished dataset {cfg.dataset_id!r} of {old.get('episodes')} episodes; one "
                        f"of {settings.get('episodes')} is another dataset (its tasks begin with the same ones): "
                        f"generate it into another --out, or remove {path.parent} to replace it"
                    )
                raise ValueError(
                    f"{out} holds dataset {cfg.dataset_id!r} made with other settings ({', '.join(diff)} "
                    f"differ); use another --out or remove {path.parent}"
                )
            if path.name == "generation.json":
                return saved
    if final.exists() and not (final / "generation.json").exists():
        raise ValueError(f"{final} exists but was not made by training.datasets; use another --out")
    return None


def generate(
    config: GenerateConfig,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    timeout: float | None = DEFAULT_TIMEOUT,
    progress: bool = False,
    on_record: Callable[[dict], None] | None = None,
) -> GenerateSummary:
    """Generate (or finish, or just report) the dataset of ``config`` in ``out`` (module docstring).

    ``workers``: local processes (default: all cores) or Ray tasks in flight; ``ray_address``: use that Ray
    cluster; ``timeout``: seconds per task; ``progress``: show a tqdm bar (stderr); ``on_record``: called with
    each task's outcome as it is booked, ``{"index", "kept", "reason", "meta"}`` (its arrays are in its record
    file).  Bad settings raise ``ValueError`` before anything is written.
    """
    t0 = time.perf_counter()
    cfg = config.checked()
    out = Path(out).absolute()  # minari resolves relative dataset paths against its own root
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is not a directory")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be a non-negative integer, got {workers!r}")
    if timeout is not None and not (isinstance(timeout, (int, float)) and timeout > 0):
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    finished = check_out_dir(cfg, out)
    n_workers = default_workers() if workers is None else workers
    backend = "ray" if ray_address is not None else ("inline" if n_workers == 0 else "process-pool")
    if finished is not None:
        shutil.rmtree(out / ".work" / _name(cfg.dataset_id), ignore_errors=True)  # left by a kill after the rename
        s = dict(finished["summary"])
        s.update(
            wall_s=time.perf_counter() - t0,
            episodes_per_s=0.0,
            new_in_this_run=0,
            reused_records=s["kept"],
            workers=n_workers,
            backend=backend,
        )
        return GenerateSummary(**s)
    if ray_address is not None:
        ray = connect_ray(ray_address)  # a bad address fails here, before anything is written
        if workers is None:  # Ray tasks in flight: the cluster's CPUs
            n_workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    work = out / ".work" / _name(cfg.dataset_id)
    records = work / "records"
    with _locked(out / ".work" / f"{_name(cfg.dataset_id)}.lock"):
        records.mkdir(parents=True, exist_ok=True)
        settings_path = work / "settings.json"
        if not settings_path.exists():
            atomic_write_text(settings_path, json.dumps(cfg.settings(), indent=1, sort_keys=True))
        return _run(cfg, out, work, n_workers, ray_address, timeout, progress, backend, on_record, t0)


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the env's and the expert's compiled kernels.

    Called in the parent before the pool forks, so that every worker inherits them instead of paying the
    seconds of loading each.
    """
    rr_env.warm_up_kernels()
    expert.warm_up_kernels()


@dataclass(frozen=True)
class SavedEpisodeJob:
    """An :class:`EpisodeJob` whose worker saves its record itself, in ``records`` (a local directory)."""

    job: EpisodeJob
    records: str


def make_and_save_episode(item: SavedEpisodeJob) -> dict[str, Any]:
    """:func:`make_episode` in a local worker, which saves the record (``write_record``) before it returns; the
    parent gets the record without its arrays (and ``"saved": True``).  The record is on disk once the worker is
    done with the task, so a parent killed before it booked the result loses nothing."""
    rec = make_episode(item.job)
    write_record(Path(item.records), rec)
    return {k: v for k, v in rec.items() if k != "arrays"} | {"arrays": None, "saved": True}


def _load_records(records: Path) -> dict[int, dict]:
    done: dict[int, dict] = {}
    for path in sorted(records.iterdir()):
        if not path.name.startswith("ep_"):
            continue
        rec = read_record(path)
        if rec is None:  # corrupt or partial: redo
            path.unlink()
            continue
        if not rec["kept"] and rec["reason"] in ("timeout", "crash", "error"):
            path.unlink()  # transient: retry
            continue
        done[rec["index"]] = rec
    return done


def _run(cfg, out, work, n_workers, ray_address, timeout, progress, backend, on_record, t0) -> GenerateSummary:
    sampler = TaskSampler(env_spec(cfg.env_id).passive, N=cfg.N)
    records = work / "records"
    done = _load_records(records)
    reused = len(done)
    solver = job_solver_dict()
    cap = 2 * cfg.episodes + 100
    bar = None
    if progress:
        bar = tqdm(total=cfg.episodes, unit="ep", desc=cfg.dataset_id, dynamic_ncols=True)

    def kept_before(limit: int) -> int:
        return sum(1 for i, r in done.items() if r["kept"] and i < limit)

    counts = {"kept": sum(1 for r in done.values() if r["kept"])}
    counts["left_out"] = len(done) - counts["kept"]

    def refresh() -> None:
        if bar is None:
            return
        bar.n = min(counts["kept"], cfg.episodes)
        bar.set_postfix(kept=bar.n, left_out=counts["left_out"], refresh=False)
        bar.refresh()

    refresh()
    new_kept: set[int] = set()
    drawn = cfg.episodes
    warmed = False
    try:
        while True:
            todo = [i for i in range(drawn) if i not in done]
            if todo:
                if ray_address is None and not warmed:
                    warm_kernels()  # before the fork: workers inherit the compiled kernels
                    warmed = True
                tasks = sampler.sample_many(drawn, cfg.seed)
                jobs = [EpisodeJob(i, tasks[i].to_dict(), cfg.env_id, cfg.max_torque, cfg.seed, solver) for i in todo]
                # local workers save their own records (the parent only books them); Ray's may not share the disk
                fn, items = (
                    (make_episode, jobs)
                    if ray_address is not None
                    else (make_and_save_episode, [SavedEpisodeJob(j, str(records)) for j in jobs])
                )
                for pos, outcome in run_tasks(fn, items, workers=n_workers, ray_address=ray_address, timeout=timeout):
                    i = jobs[pos].index
                    if outcome.ok:
                        rec = outcome.value
                        if not rec.pop("saved", False):
                            write_record(records, rec)
                    else:
                        reason = outcome.kind if outcome.kind in ("timeout", "crash") else "error"
                        rec = {
                            "index": i,
                            "kept": False,
                            "reason": reason,
                            "arrays": None,
                            "meta": {"index": i, "task": jobs[pos].task, "message": outcome.error},
                        }
                        write_record(records, rec)
                    booked = {k: v for k, v in rec.items() if k != "arrays"}
                    done[i] = booked | {"path": None}
                    counts["kept" if rec["kept"] else "left_out"] += 1
                    if rec["kept"]:
                        new_kept.add(i)
                    if on_record is not None:
                        on_record(booked)
                    refresh()
            kept = kept_before(drawn)
            # Tasks that timed out, crashed or raised are not replaced by later ones (that would change which
            # tasks the dataset holds): the run ends short, and the same command retries them.
            transient = sum(
                1
                for i, r in done.items()
                if i < drawn and not r["kept"] and r["reason"] in ("timeout", "crash", "error")
            )
            missing = cfg.episodes - kept - transient
            if kept >= cfg.episodes or drawn >= cap or missing <= 0:
                break
            rate = kept / drawn if kept else 0.5
            drawn = min(cap, drawn + int(math.ceil(missing / max(rate, 0.1) * 1.1)) + 1)
    finally:
        if bar is not None:
            bar.close()

    kept_idx = sorted(i for i, r in done.items() if r["kept"] and i < drawn)[: cfg.episodes]
    new = len(new_kept.intersection(kept_idx))
    complete = len(kept_idx) == cfg.episodes
    limit = kept_idx[-1] + 1 if complete else drawn
    left_out = {reason: 0 for reason in LEFT_OUT_REASONS}
    for i, r in done.items():
        if i < limit and not r["kept"]:
            left_out[r["reason"]] += 1
    left_out = {k: v for k, v in left_out.items() if v}
    optimality = (
        "every task cold-solved by expert.solve with default options (no warm starts between the dataset's "
        "tasks; warm starts from the arm's nearest solved tasks of training seeds in the package's "
        "library, expert.solution.LIBRARY_STARTS, less those that would repeat a converged one, then the "
        "windings' continuation toward the neighbours' windings, the multistart search when none "
        "converges; on the held-out elbow suite and 700 training-seed tasks this finds the J of the "
        "search without those two rules, benchmarks/library_duplicates.py); its target angles "
        "count modulo 2 pi as the env scores them, so J* is the lowest energy over the windings of the "
        "target that expert.variants.windings.search finds (the episode's literal target is in its metadata)"
    )
    transient = sum(left_out.get(k, 0) for k in ("timeout", "crash", "error"))
    if not kept_idx or (not complete and transient):
        # Short of episodes because tasks timed out, crashed or raised: no dataset yet; the records stay, and
        # the same command retries those tasks.
        wall = time.perf_counter() - t0
        return GenerateSummary(
            dataset_id=cfg.dataset_id,
            path="",
            npz="",
            kept=len(kept_idx),
            left_out=left_out,
            tasks_drawn=limit,
            wall_s=wall,
            episodes_per_s=new / wall if wall > 0 else 0.0,
            new_in_this_run=new,
            reused_records=reused,
            workers=n_workers,
            backend=backend,
            optimality=optimality,
            J_star={},
            complete=False,
        )
    summary = build_outputs(cfg, out, work, kept_idx, left_out, limit, complete)
    wall = time.perf_counter() - t0
    result = GenerateSummary(
        dataset_id=cfg.dataset_id,
        path=str(out / cfg.dataset_id),
        npz=summary["npz"],
        kept=len(kept_idx),
        left_out=left_out,
        tasks_drawn=limit,
        wall_s=wall,
        episodes_per_s=new / wall if wall > 0 else 0.0,
        new_in_this_run=new,
        reused_records=reused,
        workers=n_workers,
        backend=backend,
        optimality=optimality,
        J_star=summary["J_star"],
        complete=complete,
    )
    gen = {"settings": cfg.settings(), "summary": asdict(result), "rr_metadata_version": METADATA_VERSION}
    atomic_write_text(summary["staged"] / "generation.json", json.dumps(gen, indent=1))
    os.replace(summary["staged"], summary["final"])  # the dataset appears complete or not at all
    shutil.rmtree(work, ignore_errors=True)
    with contextlib.suppress(OSError):
        (out / ".work" / f"{_name(cfg.dataset_id)}.lock").unlink()
        (out / ".work").rmdir()
    return result
