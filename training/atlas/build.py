"""Building a branch atlas: seeds, rounds of branch growth on a process pool or Ray, merging, pruning.

:func:`build_atlas` runs rounds until every checked solved task is explained (or ``rounds`` is reached):

1. **Seeds.**  The expert's library of solved tasks of the family (:func:`expert.library.default_library`, the
   optima of training seeds' tasks, none of a held-out suite's) gives, at ~10^4 keys, the winding and controls
   of the lowest optimum the expert found there.  Round 1 seeds one branch per winding the library holds (its
   entry nearest the mean key of that winding); later rounds seed the tasks no branch explains.
2. **Growth.**  Every seed is grown into a branch (:func:`training.atlas.grow.grow_branch`), one job each, on the
   process pool (:func:`training.common.parallel.run_tasks`) or a Ray cluster (``ray_address``), against the
   *envelope*: the lowest energy known per node (the library's entries near the node, the branches grown so far).
3. **Merging.**  A branch that coincides with an earlier one at every node they share (controls within 1e-6
   relative) is the same local optimum grown from another seed: its new nodes join the earlier branch.
4. **Checking.**  ``check_entries`` library entries (a fixed sample) are continued from the nearest node of every
   branch of their winding to their key; an entry is *explained* when a branch reaches its energy (or lower).
   The unexplained ones, farthest apart first, seed the next round.

Then every node keeps the branches within ``keep`` of the lowest energy there (dilated by ``dilate`` nodes along
each branch), the kept nodes get their TVLQR gains, and ``heldout`` tasks of the sampler (a training seed's
stream) are solved on every kept branch near them: the points a fitted network's plan error is measured on.

The result is deterministic: the same configuration gives the same atlas on the pool, inline or on Ray (each
job is deterministic and the parent merges in a fixed order).
"""

from __future__ import annotations

import math
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from expert.library import Library, default_library
from expert.solution import guess_from_controls
from rr_env import TaskSampler
from rr_env.integrators import IntegrationFailed
from rr_env.params import ArmParams
from training.atlas.family import Grid, TaskFamily, family_of
from training.atlas.grow import (
    REFUSALS,
    SAME,
    BranchGrowth,
    BranchSeed,
    GrowSettings,
    NodeData,
    continue_to,
    grow_branch,
    solve_node,
    tail_gains,
)
from training.atlas.store import Atlas, BranchInfo, PointSet
from training.common.io import atomic_write_bytes
from training.common.parallel import run_tasks
from training.common.provenance import settings_hash
from training.suites import check_training_seed

MERGE_SHARE = 0.9
"""A grown branch is an earlier one grown again (from another seed) when it has the earlier one's optimum at this
share of the nodes they share (the rest: the two floods crossed a fold to different sheets); its other nodes join
the earlier branch."""

DEFAULT_INTERVALS = {"elbow": (16, 16, 16), "shoulder": (8, 12, 12, 16)}
"""Grid intervals of each family's half box: 0.2 rad steps of the elbow's angles; the shoulder's theta2(0),
T dtheta1(0), T dtheta2(0) (+-6 rad) and target angle."""

__all__ = [
    "AtlasConfig",
    "DEFAULT_INTERVALS",
    "atlas_hash",
    "atlas_for",
    "build_atlas",
    "library_seeds",
    "solve_points",
    "restart_node",
    "Runner",
]


@dataclass
class AtlasConfig:
    """Settings of a branch atlas (module docstring)."""

    passive: Literal["elbow", "shoulder"] = "elbow"
    """The family: ``elbow`` or ``shoulder`` (:mod:`training.atlas.family`)."""
    intervals: list[int] | None = None
    """Grid intervals along each key component over the box (None: the family's :data:`DEFAULT_INTERVALS`)."""
    pad: int = 1
    """Grid nodes beyond the box on every side."""
    box: list[tuple[float, float]] | None = None
    """A sub-box of the family's half box, ``(lo, hi)`` per key component (``--box LO HI LO HI ...``; None: the
    sampler's whole half box); only the library's solved tasks inside it seed and check the atlas, and a neural plan
    of the atlas acts only on tasks inside it."""
    N: int = 64
    """Control steps (the env's)."""
    feedback_from: float = 0.75
    """Fraction of the horizon from which states and gains are stored (the feedback's first step)."""
    fd_step: float = 1e-3
    """Step of the sensitivities' central differences."""
    substeps: int = 8
    """Continuation re-solves per grid edge."""
    jump_ratio: float = 1.0
    """A continuation step that misses its prediction by more than this times the predicted change is a jump."""
    seam_ratio: list[float] = field(default_factory=lambda: [0.1, 3.0])
    """Trapezoidal errors of an edge inside a branch below the first are smooth, above the second a seam, in between
    checked by continuation (:class:`training.atlas.grow.GrowSettings`)."""
    prune: float = 2.0
    """Growth stops where a branch's energy exceeds ``1 + prune`` times the envelope."""
    keep: float = 0.1
    """A node keeps the branches within ``1 + keep`` of its lowest energy ..."""
    dilate: int = 1
    """... and those within this many nodes (along the branch) of where they are kept."""
    rounds: int = 12
    """Rounds of growth (module docstring)."""
    seeds_per_round: int = 16
    """Most new seeds per round after the first."""
    check_entries: int = 1500
    """Library entries checked against the atlas per round."""
    heldout: int = 500
    """Tasks of the sampler solved on the atlas's branches (plan error of a fitted network)."""
    seed: int = 0
    """Seed of the checked entries' sample and of the held-out tasks' stream (a training seed)."""

    def __post_init__(self) -> None:
        fam = family_of(self.passive)
        if self.intervals is None:
            self.intervals = list(DEFAULT_INTERVALS[self.passive])
        if len(self.intervals) != fam.dim or any(
            isinstance(v, bool) or not isinstance(v, int) or v < 2 for v in self.intervals
        ):
            raise ValueError(
                f"AtlasConfig.intervals must be {fam.dim} integers >= 2 for the {self.passive} family, "
                f"got {self.intervals!r}"
            )
        for name in ("pad", "dilate", "rounds", "seeds_per_round", "check_entries", "heldout", "substeps", "N"):
            v, least = getattr(self, name), (1 if name in ("rounds", "substeps", "N") else 0)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ValueError(f"AtlasConfig.{name} must be an integer >= {least}, got {v!r}")
        if not 0.0 <= float(self.feedback_from) <= 1.0:
            raise ValueError(f"AtlasConfig.feedback_from must lie in [0, 1], got {self.feedback_from!r}")
        if not float(self.keep) >= 0.0:
            raise ValueError(f"AtlasConfig.keep must be >= 0, got {self.keep!r}")
        check_training_seed(self.seed)
        if self.box is not None:
            try:
                box = [(float(lo), float(hi)) for lo, hi in self.box]
            except (TypeError, ValueError):
                box = []
            if len(box) != fam.dim or not all(math.isfinite(lo) and math.isfinite(hi) and lo < hi for lo, hi in box):
                raise ValueError(
                    f"AtlasConfig.box must be {fam.dim} pairs (lo, hi) with lo < hi for the {self.passive} family, "
                    f"got {self.box!r}"
                )
            self.box = box
        self.grow_settings()  # its own checks

    @property
    def k0(self) -> int:
        return int(round(float(self.feedback_from) * self.N))

    def grow_settings(self, params: ArmParams | None = None) -> GrowSettings:
        return GrowSettings(
            N=self.N,
            k0=self.k0,
            fd_step=self.fd_step,
            substeps=self.substeps,
            jump_ratio=self.jump_ratio,
            seam_ratio=tuple(self.seam_ratio),
            prune=self.prune,
            params=ArmParams() if params is None else params,
        )

    def grid(self) -> Grid:
        return family_of(self.passive).grid(self.intervals, self.pad, self.box)

    def box_bounds(self) -> tuple[tuple[float, float], ...]:
        fam = family_of(self.passive)
        return fam.box if self.box is None else tuple((float(lo), float(hi)) for lo, hi in self.box)


# --------------------------------------------------------------------------------------------------------
# Seeds and the library's envelope
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Entries:
    """The library's entries in the family's terms: half keys, windings, canonical controls and energies."""

    key: np.ndarray
    winding: np.ndarray
    u: np.ndarray
    J: np.ndarray
    index: np.ndarray
    """The entries' indices in the library."""


def _entries(fam: TaskFamily, lib: Library) -> _Entries:
    x0, xf, T = lib.x0, lib.xf, lib.T
    if fam.passive == "elbow":
        p = np.stack([x0[:, 1], xf[:, 0] - x0[:, 0], xf[:, 1] - x0[:, 1]], axis=1)
    else:
        p = np.stack([x0[:, 1], x0[:, 2] * T, x0[:, 3] * T, xf[:, 1] - x0[:, 1]], axis=1)
    key = lib.keys.astype(np.float64)
    wind = np.rint((p - key) / (2 * math.pi)).astype(np.int64)
    winding = wind[:, [1, 2]] if fam.passive == "elbow" else np.stack([np.zeros(len(key), np.int64), wind[:, 3]], 1)
    u = lib.u.astype(np.float64) * (T**2)[:, None]  # canonical controls (T = 1)
    J = np.sum(u * u, axis=1) / lib.N
    return _Entries(key, winding, u, J, np.arange(len(J)))


def _inside(entries: _Entries, box: Sequence[tuple[float, float]]) -> _Entries:
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    keep = np.all((entries.key >= lo) & (entries.key <= hi), axis=1)
    return _Entries(entries.key[keep], entries.winding[keep], entries.u[keep], entries.J[keep], entries.index[keep])


def library_seeds(passive: str) -> tuple[_Entries, str]:
    """The entries of the expert's shipped library of ``passive`` and its identity (sha256)."""
    lib = default_library(passive)
    if lib is None or len(lib) == 0:
        raise ValueError(f"the expert ships no library of solved {passive} tasks to seed the atlas from")
    return _entries(family_of(passive), lib), lib.identity()["sha256"]


def _library_envelope(grid: Grid, entries: _Entries, box: Sequence[tuple[float, float]]) -> np.ndarray:
    """Per node: the lowest canonical energy of the library's entries within half a grid step (max norm; within one
    step where there is none; inf where there is none either); a node beyond the sampler's box takes the value of
    the nearest node inside it (the library has no tasks there)."""
    scale = grid.spacing
    tree = cKDTree(entries.key / scale)
    keys = grid.keys()
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    inside = np.clip(keys, lo, hi) / scale
    env = np.full(grid.size, np.inf)
    for r in (0.5, 1.0):
        todo = np.flatnonzero(~np.isfinite(env))
        for i, near in zip(todo, tree.query_ball_point(inside[todo], r=r, p=np.inf)):
            if near:
                env[i] = float(np.min(entries.J[near]))
    return env


def _first_seeds(fam: TaskFamily, entries: _Entries) -> list[BranchSeed]:
    seeds = []
    for w in sorted({tuple(int(v) for v in row) for row in entries.winding}):
        rows = np.flatnonzero(np.all(entries.winding == np.array(w), axis=1))
        centre = entries.key[rows].mean(0)
        j = int(rows[np.argmin(np.linalg.norm(entries.key[rows] - centre, axis=1))])
        seeds.append(BranchSeed(fam.passive, w, entries.key[j], entries.u[j], f"library entry {entries.index[j]}"))
    return seeds


# --------------------------------------------------------------------------------------------------------
# Jobs (module-level: pickled to the pool's processes or to Ray)
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _GrowJob:
    seed: BranchSeed
    intervals: tuple[int, ...]
    pad: int
    box: tuple | None
    settings: GrowSettings
    envelope: np.ndarray


def _grow_job(job: _GrowJob) -> dict:
    grid = family_of(job.seed.passive).grid(job.intervals, job.pad, job.box)
    b = grow_branch(job.seed, grid, job.settings, envelope=job.envelope)
    return _growth_arrays(b)


def _growth_arrays(b: BranchGrowth) -> dict:
    out = {
        "seed": b.seed,
        "failed": b.failed,
        "nodes": np.array(b.nodes, dtype=np.int64),
        "boundary": np.array([(i, j, REFUSALS.index(r)) for i, j, r in b.boundary], dtype=np.int64).reshape(-1, 3),
    }
    for f in ("p", "J", "U", "gU", "X", "gX", "swing"):
        out[f] = np.array([d[f] for d in b.data]) if b.data else None
    return out


def restart_node(fam: TaskFamily, s: GrowSettings, p: np.ndarray, U: np.ndarray) -> NodeData | None:
    """A stored node's optimum again, with its multipliers and sensitivities, from its controls ``U`` alone."""
    try:
        guess = guess_from_controls(fam.problem(p, s.N, s.params), U)
    except (ValueError, ArithmeticError, IntegrationFailed):
        return None
    return solve_node(fam, s, p, guess)


@dataclass(frozen=True)
class _PointJob:
    """Continue stored nodes to points: per item ``(point key, branch, node p, node U)``."""

    passive: str
    settings: GrowSettings
    items: tuple


def _point_job(job: _PointJob) -> list[dict | None]:
    fam = family_of(job.passive)
    out = []
    for key, branch, p_node, U_node, offset in job.items:
        start = restart_node(fam, job.settings, p_node, U_node)
        if start is None:
            out.append(None)
            continue
        dist = float(np.max(np.abs(np.asarray(key) + offset - p_node)))
        n = max(1, int(math.ceil(dist / 0.025)))
        node, _ = continue_to(fam, job.settings, start, np.asarray(key) + offset, n)
        out.append(
            None
            if node is None
            else {
                "branch": branch,
                "J": node.J,
                "U": node.solution.u,
                "X": node.solution.x[job.settings.k0 :],
                "gU": node.gU,
                "gX": node.gX[job.settings.k0 :],
            }
        )
    return out


@dataclass(frozen=True)
class _GainsJob:
    passive: str
    settings: GrowSettings
    items: tuple


def _gains_job(job: _GainsJob) -> list[np.ndarray]:
    fam = family_of(job.passive)
    return [tail_gains(fam, job.settings, p, X, U) for p, X, U in job.items]


def _chunks(items: list, size: int) -> list[list]:
    return [items[i : i + size] for i in range(0, len(items), size)]


_JOB_NAMES = {_GrowJob: "branch growth", _PointJob: "point solves", _GainsJob: "gains"}
"""What each kind of job is called in the progress messages."""


class Runner:
    """Runs the atlas's jobs on ``workers`` local processes (0: inline) or the Ray cluster at ``ray_address``:
    ``run(_GrowJob, jobs)`` one job per branch, ``run(_PointJob | _GainsJob, items, settings)`` items in chunks;
    results in the items' order.  A failed job is a ``RuntimeError`` naming it.  ``progress(message)`` is called
    after every finished job (a round's growth can take an hour)."""

    def __init__(
        self, workers: int | None, ray_address: str | None, progress: Callable[[str], None] | None = None
    ) -> None:
        self.workers, self.ray_address = workers, ray_address
        self.progress = progress or (lambda m: None)

    def __call__(self, kind, items: list, settings: GrowSettings | None = None, passive: str | None = None) -> list:
        if not items:
            return []
        if kind is _GrowJob:
            jobs, fn = items, _grow_job
        else:
            size = max(1, math.ceil(len(items) / (4 * max(1, self.workers or 2))))
            jobs = [kind(passive, settings, tuple(c)) for c in _chunks(items, size)]
            fn = _point_job if kind is _PointJob else _gains_job
        results: list = [None] * len(jobs)
        what = _JOB_NAMES[kind]
        for done, (i, out) in enumerate(run_tasks(fn, jobs, workers=self.workers, ray_address=self.ray_address), 1):
            if not out.ok:
                raise RuntimeError(f"an atlas job failed: {out.error}")
            results[i] = out.value
            self.progress(f"  {what}: {done}/{len(jobs)} jobs done")
        return results if kind is _GrowJob else [r for chunk in results for r in chunk]


# --------------------------------------------------------------------------------------------------------
# The build
# --------------------------------------------------------------------------------------------------------
class _Branches:
    """The branches grown so far: per branch its nodes and their data (dicts of stacked arrays)."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        self.info: list[dict] = []
        self.data: list[dict] = []

    def add(self, g: dict) -> tuple[int, bool]:
        """Add a grown branch (merged into an earlier one it coincides with): ``(branch, merged)``."""
        seed: BranchSeed = g["seed"]
        nodes = g["nodes"]
        for b, (info, d) in enumerate(zip(self.info, self.data)):
            if tuple(info["winding"]) != tuple(seed.winding):
                continue
            shared, ia, ib = np.intersect1d(d["nodes"], nodes, return_indices=True)
            if not len(shared):
                continue
            Ua, Ub = d["U"][ia], g["U"][ib]
            rel = np.linalg.norm(Ua - Ub, axis=1) / np.maximum(np.linalg.norm(Ua, axis=1), 1e-12)
            if np.mean(rel < SAME) >= MERGE_SHARE:
                new = np.setdiff1d(np.arange(len(nodes)), ib)
                for f in d:
                    if f != "nodes" and g[f] is not None:
                        d[f] = np.concatenate([d[f], g[f][new]])
                d["nodes"] = np.concatenate([d["nodes"], nodes[new]])
                info["seeds"].append(seed.label)
                info["boundary"] = np.concatenate([info["boundary"], g["boundary"]])
                return b, True
        self.info.append(
            {"winding": tuple(int(v) for v in seed.winding), "seeds": [seed.label], "boundary": g["boundary"]}
        )
        self.data.append({f: g[f] for f in ("nodes", "p", "J", "U", "gU", "X", "gX", "swing")})
        return len(self.info) - 1, False

    def envelope(self, base: np.ndarray) -> np.ndarray:
        env = base.copy()
        for d in self.data:
            np.minimum.at(env, d["nodes"], d["J"])
        return env


def _explained(
    fam: TaskFamily,
    grid: Grid,
    branches: _Branches,
    entries: _Entries,
    rows: np.ndarray,
    settings: GrowSettings,
    run: Callable,
) -> np.ndarray:
    """Per entry of ``rows``: whether some branch of its winding reaches its energy (or lower) at its key."""
    items, owner = [], []
    for r in rows:
        node = grid.flat(grid.nearest(entries.key[r]))
        w = tuple(int(v) for v in entries.winding[r])
        for b, (info, d) in enumerate(zip(branches.info, branches.data)):
            if tuple(info["winding"]) != w:
                continue
            hit = np.flatnonzero(d["nodes"] == node)
            if len(hit):
                i = int(hit[0])
                items.append((entries.key[r], b, d["p"][i], d["U"][i], fam.offset(w)))
                owner.append(r)
    best = {int(r): math.inf for r in rows}
    for r, res in zip(owner, run(_PointJob, items, settings, fam.passive)):
        if res is not None:
            best[int(r)] = min(best[int(r)], res["J"])
    return np.array([best[int(r)] <= entries.J[r] * (1.0 + 1e-4) for r in rows])


def _farthest(keys: np.ndarray, k: int, scale: np.ndarray) -> list[int]:
    """Up to ``k`` rows of ``keys`` chosen farthest apart (the first is row 0: the caller orders by priority)."""
    if not len(keys):
        return []
    chosen = [0]
    d = np.linalg.norm((keys - keys[0]) / scale, axis=1)
    while len(chosen) < min(k, len(keys)):
        j = int(np.argmax(d))
        if d[j] <= 0.0:
            break
        chosen.append(j)
        d = np.minimum(d, np.linalg.norm((keys - keys[j]) / scale, axis=1))
    return chosen


def build_atlas(
    config: AtlasConfig,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    params: ArmParams | None = None,
    progress: Callable[[str], None] | None = None,
    partial: str | Path | None = None,
) -> Atlas:
    """The atlas of ``config`` (module docstring), its jobs on ``workers`` local processes (0: inline) or on the
    Ray cluster at ``ray_address``.  ``progress(message)`` is called after every stage.  ``partial``: a file the
    finished rounds are saved to and resumed from: a build stopped midway loses at most its current round, and a
    build of more ``rounds`` (every other setting the same) continues the rounds a build of fewer saved there."""
    t0 = time.perf_counter()
    say = progress or (lambda m: None)
    fam = family_of(config.passive)
    grid = config.grid()
    settings = config.grow_settings(params)
    entries, lib_sha = library_seeds(config.passive)
    box = config.box_bounds()
    entries = _inside(entries, box)
    if not len(entries.J):
        raise ValueError(f"the expert's library has no solved task inside the atlas's box {box}")
    base = _library_envelope(grid, entries, box)
    branches = _Branches(grid)

    run = Runner(workers, ray_address, say)

    rng = np.random.default_rng([check_training_seed(config.seed), 0x4154])
    check_rows = np.sort(rng.choice(len(entries.J), min(config.check_entries, len(entries.J)), replace=False))
    seeds = _first_seeds(fam, entries)
    rounds: list[dict] = []
    # every setting but the number of rounds: a build of more rounds continues one of fewer
    stamp = {
        "config": {k: v for k, v in asdict(config).items() if k != "rounds"},
        "library": lib_sha,
        "params": (params or ArmParams()).to_dict(),
    }
    if partial is not None and Path(partial).exists():
        state = _load_partial(Path(partial), stamp)
        if state is not None and len(state[2]) <= config.rounds:
            branches.info, branches.data, rounds, seeds = state
            t0 -= rounds[-1]["seconds"] if rounds else 0.0  # the wall times count the resumed rounds' too
            say(f"resumed after round {len(rounds)} from {partial}")
    for r in range(len(rounds), config.rounds):
        if not seeds:
            break
        env = branches.envelope(base)
        grown = run(_GrowJob, [_GrowJob(s, tuple(config.intervals), config.pad, box, settings, env) for s in seeds])
        added, merged, failed = 0, 0, 0
        for g in grown:
            if g["failed"] or g["nodes"] is None or not len(g["nodes"]):
                failed += 1
                continue
            _, was = branches.add(g)
            merged += int(was)
            added += int(not was)
        ok = _explained(fam, grid, branches, entries, check_rows, settings, run)
        left = check_rows[~ok]
        rounds.append(
            {
                "round": r + 1,
                "seeds": len(seeds),
                "new_branches": added,
                "merged": merged,
                "failed_seeds": failed,
                "checked": int(len(check_rows)),
                "unexplained": int(len(left)),
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
        say(
            f"round {r + 1}: {len(seeds)} seeds, {added} new branches ({merged} merged, {failed} failed), "
            f"{len(branches.info)} in all; {len(left)} of {len(check_rows)} checked tasks unexplained"
        )
        # the unexplained entries, the largest energy gap to the atlas first, farthest apart
        env = branches.envelope(base)
        gap = entries.J[left] / np.maximum(env[[grid.flat(grid.nearest(entries.key[i])) for i in left]], 1e-300)
        left = left[np.argsort(gap, kind="stable")]
        pick = _farthest(entries.key[left], config.seeds_per_round, grid.spacing)
        seeds = [
            BranchSeed(
                fam.passive,
                tuple(int(v) for v in entries.winding[left[j]]),
                entries.key[left[j]],
                entries.u[left[j]],
                f"library entry {int(entries.index[left[j]])}",
            )
            for j in pick
        ]
        if partial is not None:
            _save_partial(Path(partial), stamp, (branches.info, branches.data, rounds, seeds))
    atlas = _finish(config, fam, grid, settings, branches, base, run, say)
    atlas.meta.update(
        {
            "rounds": rounds,
            "library_sha256": lib_sha,
            "build_s": round(time.perf_counter() - t0, 1),
            "config": asdict(config),
        }
    )
    return atlas


def atlas_hash(config: AtlasConfig, params: ArmParams | None = None) -> str:
    """What an atlas of ``config`` is made from (its settings, the arm, the expert's library that seeds it): the
    ``config_hash`` its file records."""
    _, lib_sha = library_seeds(config.passive)
    return settings_hash({"atlas": asdict(config), "params": (params or ArmParams()).to_dict(), "library": lib_sha})


def atlas_for(
    config: AtlasConfig,
    path: str | Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    params: ArmParams | None = None,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """``path`` holding the atlas of ``config``: reused when its file records this ``config_hash``
    (:func:`atlas_hash`), else built (resumed from ``path.partial``, the rounds' state, which
    stays: a build of more rounds continues from it) and saved there."""
    path = Path(path)
    want = atlas_hash(config, params)
    if path.exists():
        try:
            if Atlas.load(path).meta.get("config_hash") == want:
                return path
        except ValueError:
            pass  # damaged: built again
    partial = path.with_name(path.name + ".partial")
    atlas = build_atlas(
        config, workers=workers, ray_address=ray_address, params=params, progress=progress, partial=partial
    )
    atlas.meta["config_hash"] = want
    atlas.save(path)  # the partial file stays: a build of more rounds continues from it
    return path


def _save_partial(path: Path, stamp: dict, state: tuple) -> None:
    atomic_write_bytes(path, pickle.dumps({"stamp": stamp, "state": state}))


def _load_partial(path: Path, stamp: dict) -> tuple | None:
    """The state saved in ``path`` by a build of the same settings (None: of others, or unreadable)."""
    try:
        doc = pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
        return None
    return doc["state"] if isinstance(doc, dict) and doc.get("stamp") == stamp else None


def _finish(
    config: AtlasConfig,
    fam: TaskFamily,
    grid: Grid,
    settings: GrowSettings,
    branches: _Branches,
    base: np.ndarray,
    run: Callable,
    say: Callable[[str], None],
) -> Atlas:
    env = branches.envelope(np.full(grid.size, np.inf))
    lowest = np.full(grid.size, -1, dtype=np.int64)
    best = np.full(grid.size, np.inf)
    for b, d in enumerate(branches.data):
        better = d["J"] < best[d["nodes"]]
        best[d["nodes"][better]] = d["J"][better]
        lowest[d["nodes"][better]] = b
    kept_rows = []
    for d in branches.data:
        keep = d["J"] <= (1.0 + config.keep) * env[d["nodes"]]
        pos = {int(n): i for i, n in enumerate(d["nodes"])}
        for _ in range(config.dilate):
            grown = keep.copy()
            for i in np.flatnonzero(keep):
                for j in grid.neighbours(grid.unflat(int(d["nodes"][i]))):
                    k = pos.get(grid.flat(j))
                    if k is not None:
                        grown[k] = True
            keep = grown
        kept_rows.append(np.flatnonzero(keep))
    items = [
        (branches.data[b]["p"][i], branches.data[b]["X"][i], branches.data[b]["U"][i])
        for b, rows in enumerate(kept_rows)
        for i in rows
    ]
    gains = run(_GainsJob, items, settings, fam.passive)
    say(f"{len(items)} nodes kept of {sum(len(d['nodes']) for d in branches.data)} grown; gains computed")
    arrays = {f: [] for f in ("branch", "node", "p", "J", "U", "gU", "X", "gX", "swing")}
    for b, rows in enumerate(kept_rows):
        d = branches.data[b]
        arrays["branch"].append(np.full(len(rows), b, dtype=np.int64))
        arrays["node"].append(d["nodes"][rows])
        for f in ("p", "J", "U", "gU", "X", "gX", "swing"):
            arrays[f].append(d[f][rows])
    nodes = {f: np.concatenate(v) for f, v in arrays.items()}
    nodes["K"] = np.array(gains)
    nodes["key"] = grid.keys()[nodes["node"]]
    infos = []
    for b, (info, d) in enumerate(zip(branches.info, branches.data)):
        counts = {r: int(np.sum(info["boundary"][:, 2] == i)) for i, r in enumerate(REFUSALS)}
        sw = d["swing"]
        infos.append(
            BranchInfo(
                b,
                tuple(info["winding"]),
                int(np.sign(np.sum(sw))) or 1,
                tuple(info["seeds"]),
                int(len(d["nodes"])),
                int(len(kept_rows[b])),
                int(np.sum(lowest == b)),
                float(np.min(d["J"])),
                float(np.max(d["J"])),
                counts,
            )
        )
    grown_all = {
        "branch": np.concatenate([np.full(len(d["nodes"]), b, dtype=np.int64) for b, d in enumerate(branches.data)]),
        "node": np.concatenate([d["nodes"] for d in branches.data]),
        "J": np.concatenate([d["J"] for d in branches.data]),
    }
    boundary = np.concatenate(
        [
            np.column_stack([np.full(len(i["boundary"]), b, dtype=np.int64), i["boundary"]])
            for b, i in enumerate(branches.info)
        ]
    ).reshape(-1, 4)
    atlas = Atlas(
        passive=fam.passive,
        params=settings.params,
        box=config.box_bounds(),
        grid=grid,
        N=settings.N,
        k0=settings.k0,
        branches=infos,
        nodes=nodes,
        grown=grown_all,
        boundary=boundary,
        lowest=lowest,
        best=best,
        heldout=PointSet.empty(fam.dim, settings.N, settings.k0),
        meta={},
    )
    if config.heldout:
        atlas.heldout = solve_points(atlas, _heldout_keys(fam, config, config.box_bounds()), settings, run)
        say(f"{config.heldout} held-out tasks solved on the atlas")
    return atlas


def _heldout_keys(fam: TaskFamily, config: AtlasConfig, box: Sequence[tuple[float, float]]) -> np.ndarray:
    """``config.heldout`` half keys of the sampler's tasks (a training seed's stream) inside ``box``."""
    sampler = TaskSampler(fam.passive, N=config.N)
    rng = np.random.default_rng([check_training_seed(config.seed), 0x4855])
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    out: list[np.ndarray] = []
    for _ in range(1000 * config.heldout):
        if len(out) == config.heldout:
            break
        k = fam.half(fam.key(sampler.sample(rng)))[0]
        if np.all((k >= lo) & (k <= hi)):
            out.append(k)
    return np.array(out).reshape(-1, fam.dim)


def solve_points(atlas: Atlas, keys: np.ndarray, settings: GrowSettings, run: Runner) -> PointSet:
    """Every half key of ``keys`` solved on each kept branch with a node at the corners of its grid cell
    (continued from the nearest such node): the branches' optima at the points, the lowest marked."""
    fam = family_of(atlas.passive)
    items, owner = [], []
    for i, key in enumerate(np.asarray(keys, dtype=np.float64)):
        for b, row in atlas.cell_candidates(key):
            w = atlas.branches[b].winding
            items.append((key, b, atlas.nodes["p"][row], atlas.nodes["U"][row], fam.offset(w)))
            owner.append(i)
    res = run(_PointJob, items, settings, fam.passive)
    return PointSet.from_results(np.asarray(keys, dtype=np.float64), owner, res, fam.dim, settings.N, settings.k0)
