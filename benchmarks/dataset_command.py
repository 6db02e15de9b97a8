"""The dataset command end to end: ``python -m training.datasets generate`` as a user runs it, beside the solve
and replay alone.

    python -m benchmarks.dataset_command                                   # both arms, 2 workers
    python -m benchmarks.dataset_command --markdown results/dataset_command.md

**The command.**  For each arm, the command runs as a child process (``--workers W --no-progress``, a new
temporary ``--out``, dataset seed 5: none of its tasks is in the expert's library of solved tasks) with a small
and then a large number of episodes, ``--repeats`` times (each pair back to back: a shared machine's speed
drifts).  Its wall time and its CPU time (its own and its
worker processes', ``getrusage(RUSAGE_CHILDREN)``) include everything a user waits for: start-up and imports,
the numba cache load, the pool, the record files, the Minari dataset and the ``.npz``.  The **marginal** rate is
``(n_large - n_small) / (t_large - t_small)`` of a pair (the start-up cancels), per core = divided by the
workers: the fastest pair (the least interference from other tenants of a shared machine), the range over the
pairs beside it.  CPU seconds per episode, marginal, the same way (the lowest, and the range): they depend less
on the machine's load than the wall time (not entirely: a loaded machine's caches are colder), and
``1 / (CPU s per episode)`` is the per-core rate of a machine whose cores the command keeps busy.

**Solve and replay alone.**  The same arm's first tasks of the stream solved and replayed in this process
(``training.datasets.episodes.make_episode``: the cold default solve, the replay through the env's core and the
random-policy reference return; no records, no pool, no dataset), CPU seconds per episode (the lowest of
``--repeats``): the rate the command
would reach if everything else were free.  ``ratio`` = that rate over the command's (the issue's target: at most
1.5).

**Content digest.**  The sha256 (first 16 hex digits) of the large run's dataset content: the HDF5 file's every
group, dataset (dtype, shape, chunks, compression, values) and attribute, the Minari metadata and the ``.npz``
arrays, less what differs between two runs of the same command (the per-episode ``solve_seconds`` and the git
commit in ``code_permalink`` / ``git_commit``): two runs of the same settings, on any code version that writes the
same datasets, give the same digest.

Targets (issue 33): >= 200 passive-shoulder and >= 30 passive-elbow episodes per second per core with 2 workers.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import ROOT, markdown
from rr_env.tasks import TaskSampler
from training.common.spec import env_spec
from training.datasets import GenerateConfig, default_dataset_id, npz_path
from training.datasets.episodes import EpisodeJob, job_solver_dict, make_episode
from training.datasets.generate import warm_kernels

ENVS = {"shoulder": "RRPassiveShoulder-v0", "elbow": "RRPassiveElbow-v0"}
TARGETS = {"shoulder": 200.0, "elbow": 30.0}
VOLATILE_ATTRS = frozenset({"solve_seconds"})
"""Episode attributes and ``.npz`` arrays that differ between two runs of the same command (timings)."""
VOLATILE_METADATA = frozenset({"code_permalink", "git_commit"})
"""Dataset metadata that differs between code versions (the git commit)."""


def _update(h, value) -> None:
    if isinstance(value, (str, bytes)):
        h.update(value.encode() if isinstance(value, str) else value)
    else:
        a = np.asarray(value)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes() if a.dtype.kind != "O" else repr(a.tolist()).encode())


def content_digest(out: Path, dataset_id: str) -> str:
    """sha256 (16 hex digits) of the dataset ``dataset_id`` in ``out`` less its volatile parts (module docstring)."""
    h = hashlib.sha256()
    data = Path(out) / dataset_id / "data"
    with h5py.File(data / "main_data.hdf5", "r") as f:

        def visit(name: str, obj) -> None:
            h.update(name.encode())
            for k in sorted(obj.attrs):
                if k not in VOLATILE_ATTRS:
                    h.update(k.encode())
                    _update(h, obj.attrs[k])
            if isinstance(obj, h5py.Dataset):
                h.update(f"{obj.dtype.str}{obj.shape}{obj.chunks}{obj.compression}{obj.maxshape}".encode())
                _update(h, obj[()])

        f.visititems(visit)
    meta = json.loads((data / "metadata.json").read_text())
    h.update(json.dumps({k: v for k, v in meta.items() if k not in VOLATILE_METADATA}, sort_keys=True).encode())
    with np.load(npz_path(out, dataset_id), allow_pickle=False) as z:
        for k in sorted(z.files):
            if k in VOLATILE_ATTRS:
                continue
            h.update(k.encode())
            if k == "metadata":
                m = json.loads(str(z[k]))
                _update(h, json.dumps({a: b for a, b in m.items() if a not in VOLATILE_METADATA}, sort_keys=True))
            else:
                _update(h, z[k])
    return h.hexdigest()[:16]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def command_run(env_id: str, episodes: int, seed: int, workers: int, digest: bool) -> dict:
    """One ``python -m training.datasets generate`` into a new temporary directory: wall and CPU seconds (the
    command's and its workers'), the summary and (``digest``) the dataset's content digest."""
    with tempfile.TemporaryDirectory(prefix="dataset-command-") as out:
        argv = [sys.executable, "-m", "training.datasets", "generate", "--env", env_id, "--episodes", str(episodes)]
        argv += ["--seed", str(seed), "--out", out, "--workers", str(workers), "--no-progress"]
        c0, t0 = _children_cpu(), time.perf_counter()
        p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(argv[1:])} exited with {p.returncode}: {p.stderr.strip()[-500:]}")
        summary = json.loads(p.stdout.strip().splitlines()[-1])
        did = default_dataset_id(env_id)
        return {
            "wall": wall,
            "cpu": cpu,
            "kept": summary["kept"],
            "digest": content_digest(Path(out), did) if digest else "",
        }


def solve_and_replay_cpu(env_id: str, n: int, seed: int) -> float:
    """CPU seconds per episode of :func:`make_episode` (solve, replay, reference return) on the stream's first
    ``n`` tasks, in this process, after the kernels are loaded."""
    warm_kernels()
    cfg = GenerateConfig(env_id=env_id, episodes=n, seed=seed).checked()
    tasks = TaskSampler(env_spec(env_id).passive, N=cfg.N).sample_many(n, seed)
    solver = job_solver_dict()
    jobs = [EpisodeJob(i, t.to_dict(), env_id, cfg.max_torque, seed, solver) for i, t in enumerate(tasks)]
    make_episode(jobs[0])  # the first call's one-off costs (the env, the library)
    t0 = time.process_time()
    for job in jobs:
        make_episode(job)
    return (time.process_time() - t0) / n


def _range(values: list[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if len(values) == 1 or format(lo, fmt) == format(hi, fmt) else f"{lo:{fmt}}-{hi:{fmt}}"


@dataclass(frozen=True)
class DatasetCommand(Command):
    """The dataset command end to end, beside the solve and replay alone."""

    envs: tuple[str, ...] = field(default=tuple(ENVS), metadata={"cli": {"choices": list(ENVS)}})
    """Arms by passive joint."""
    workers: int = 2
    """The command's --workers."""
    seed: int = 5
    """Dataset seed (5: none of its tasks is in the package's library of solved tasks)."""
    shoulder: tuple[int, ...] = field(default=(8, 600), metadata={"cli": {"nargs": 2, "metavar": ("SMALL", "LARGE")}})
    """Passive shoulder: episodes of the small and of the large run."""
    elbow: tuple[int, ...] = field(default=(4, 160), metadata={"cli": {"nargs": 2, "metavar": ("SMALL", "LARGE")}})
    """Passive elbow: episodes of the small and of the large run."""
    repeats: int = 3
    """Runs of each size (the fastest is used)."""
    solve_episodes: int = 0
    """Episodes of the in-process solve-and-replay measurement (0: the large run's)."""

    def __post_init__(self) -> None:
        at_least("--workers", self.workers, 1)
        at_least("--repeats", self.repeats, 1)
        at_least("--seed", self.seed, 0)
        at_least("--solve-episodes", self.solve_episodes, 0)
        for flag, (small, large) in (("--shoulder", self.shoulder), ("--elbow", self.elbow)):
            at_least(flag, small, 1)
            if large <= small:
                raise ValueError(
                    f"{flag}: the large run must have more episodes than the small one, got {small} {large}"
                )


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(DatasetCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        w = a.workers
        print(
            f"`python -m training.datasets generate --env ENV --episodes n --seed {a.seed} --out TMP --workers {w} "
            f"--no-progress`, {a.repeats} pairs of runs (small, large); {os.cpu_count()} cores on this machine (shared: its "
            f"load was {os.getloadavg()[0]:.1f} at the start).\n"
        )
        print(
            "| env | episodes small / large | wall s small / large | marginal episodes/s | per core (wall) "
            "| per core, all pairs | CPU ms / episode (marginal; all pairs) | episodes / CPU s | solve+replay CPU ms / episode "
            "| solve+replay episodes / CPU s | ratio | target per core | content digest (large) |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for passive in a.envs:
            env_id = ENVS[passive]
            small, large = a.shoulder if passive == "shoulder" else a.elbow
            pairs = []  # each repeat runs the small and then the large command, back to back (the machine drifts)
            for r in range(a.repeats):
                pairs.append(
                    tuple(command_run(env_id, n, a.seed, w, digest=n == large and r == 0) for n in (small, large))
                )
            for rs, rl in pairs:
                if (rs["kept"], rl["kept"]) != (small, large):
                    raise RuntimeError(
                        f"{env_id}: runs of {small} and {large} episodes kept {rs['kept']}, {rl['kept']}"
                    )
            digests = {rl["digest"] for _, rl in pairs if rl["digest"]}
            dn = large - small
            rates = [dn / (rl["wall"] - rs["wall"]) / w for rs, rl in pairs]
            cpus = [(rl["cpu"] - rs["cpu"]) / dn for rs, rl in pairs]
            best = max(range(len(pairs)), key=lambda i: rates[i])
            ws, wl = pairs[best][0]["wall"], pairs[best][1]["wall"]
            rate = rates[best] * w
            cpu_ep = min(cpus)
            n_solve = a.solve_episodes or large
            solve_ep = min(solve_and_replay_cpu(env_id, n_solve, a.seed) for _ in range(a.repeats))
            print(
                f"| {env_id} | {small} / {large} | {ws:.2f} / {wl:.2f} | {rate:.1f} | {rate / w:.1f} | "
                f"{_range(rates, '.0f')} | {1e3 * cpu_ep:.2f} ({_range([1e3 * c for c in cpus], '.2f')}) | {1 / cpu_ep:.0f} | {1e3 * solve_ep:.2f} "
                f"({n_solve} episodes) | {1 / solve_ep:.0f} | {cpu_ep / solve_ep:.2f} | {TARGETS[passive]:g} | "
                f"{', '.join(sorted(digests))} |",
                flush=True,
            )
        print(
            "\n`per core (wall)`: the marginal rate of the fastest pair of runs (small, large) over the workers; "
            "`per core, all pairs`: the range over the pairs.  `episodes / CPU s`: the marginal rate per "
            "second of CPU (the command's and its workers'), what the command gives per core when nothing else "
            "runs on the machine and its cores are kept busy.  `ratio`: the command's CPU per episode over the "
            "solve and replay's."
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
