"""Fixed, seeded held-out task suites with their optimal energies J*, and the J* cache for other task lists.

Every benchmark number is measured on a *suite*: a list of tasks drawn from the env's default
:class:`rr_env.TaskSampler` with a seed reserved for evaluation, each with two optima on exactly the env's
discretisation: J* and u* of reaching the target exactly (a cold default :func:`expert.solve`), and J*_tol and
u*_tol, the least energy of any motion the env counts as a success (its tolerance box,
:mod:`expert.variants.tolerance`; :mod:`training.common.references` says why they differ).  Agents are scored
against J*_tol.

| suite | env | seed | tasks | version |
|-------|-----|------|-------|---------|
| ``elbow-heldout`` | ``RRPassiveElbow-v0`` | 7_000_001 | 200 | 4 |
| ``shoulder-heldout`` | ``RRPassiveShoulder-v0`` | 7_000_002 | 200 | 4 |

Version 4 (:data:`SUITE_VERSION`): the tasks, J* and u* of version 3, and J*_tol with u*_tol for the env's
tolerances (``meta["tolerances"]``): the lowest of the cold box solve and of a descent into the box from the
stored exact optimum (:func:`training.common.references.tolerance_optimum`), its replay through
``gym.make(env_id)`` a success within ``max_torque``; a refinement lowers J*_tol too.  Version 3: J* is the lowest
energy of the cold solve and of a *refinement* by continuation
from plan libraries of the training seeds (:func:`refine_suite`, ``python -m training.suite_refine``), which
finds lower optima of the same task that the cold multistart misses (6 of the 200 elbow tasks of version 2, up
to 29 % lower); each row keeps its cold ``J_cold`` and says where J* comes from (``source``).  Version 2: the
tasks count their target angles modulo 2 pi, as the env scores them, and J* is the cold solve's lowest energy
over the target's windings (:mod:`expert.variants.windings`); version 1 solved the written angles literally.  A suite's
identity is ``(name, version, sha256)`` (:attr:`Suite.identity`, the hash of its stored tasks and J*); evaluations
record it, and the benchmark reuses an evaluation only for the same identity.

Seeds in ``[7_000_000, 8_000_000)`` are reserved for evaluation: :func:`check_training_seed` rejects them, and
every trainer in :mod:`training` calls it, so no training task stream can be a suite's stream.  A suite keeps
the first ``n`` draws whose cold solve succeeds with a peak torque within the env's ``max_torque`` and whose
replay through ``gym.make(env_id)`` succeeds (the task is then solvable inside the env); the draws left out are
counted by reason in the suite file.  The suites are stored in ``training/suite_data/<name>-v<version>.json``
(tasks, J*, peak torques, windings, provenance) and ``<name>-v<version>.npz`` (u*), and rebuilt by::

    python -m training.suites build --suite elbow-heldout          # J* and J*_tol of fresh draws
    python -m training.suite_refine --suite elbow-heldout --library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library ...
    python -m training.suites tolerance --suite elbow-heldout --from-version 3   # J*_tol of a stored suite

Task lists that are not suites get J* and J*_tol from :func:`training.common.references.optimal_references`,
which solves each task cold once and caches the result by a hash of the task.
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import rr_env  # noqa: F401 - registers the environments
from expert import Problem
from expert.targets import nearest
from rr_env import ENV_IDS, Task, TaskSampler
from rr_env.cli import fail, interruptible, parse_subcommands
from training.common.io import atomic_write_bytes
from training.common.parallel import run_tasks
from training.common.references import OptimalReference, solve_cold, tolerance_optimum
from training.common.spec import env_config, env_spec, passive_of

__all__ = [
    "SuiteSpec",
    "Suite",
    "SUITES",
    "RESERVED_SEEDS",
    "check_training_seed",
    "load_suite",
    "default_suite",
    "build_suite",
    "tasks_from_json",
    "SUITE_VERSION",
    "refine_suite",
    "Refinement",
    "write_suite",
    "tolerance_row",
    "add_tolerance_optima",
]

SUITE_VERSION = 4
"""Version of the stored suites: 4 = J*_tol, the optimum over the env's tolerance box, beside J*; 3 = J* the lowest
of the cold solve and a refinement by continuation; 2 = target angles modulo 2 pi, J* over the windings of the
cold solve (1: literal angles)."""

RESERVED_SEEDS = range(7_000_000, 8_000_000)
"""Seeds reserved for held-out evaluation suites; training code rejects them (:func:`check_training_seed`)."""

SUITE_DIR = Path(__file__).resolve().parent / "suite_data"


@dataclass(frozen=True)
class SuiteSpec:
    """A held-out suite: ``n`` tasks of ``env_id``'s default sampler drawn with ``np.random.default_rng(seed)``."""

    name: str
    env_id: str
    seed: int
    n: int = 200
    version: int = SUITE_VERSION

    @property
    def stem(self) -> str:
        """File name stem of the stored suite, ``<name>-v<version>``."""
        return f"{self.name}-v{self.version}"


SUITES: dict[str, SuiteSpec] = {
    "elbow-heldout": SuiteSpec("elbow-heldout", ENV_IDS["elbow"], 7_000_001),
    "shoulder-heldout": SuiteSpec("shoulder-heldout", ENV_IDS["shoulder"], 7_000_002),
}


def default_suite(env_id: str) -> str:
    """The name of the held-out suite of ``env_id``."""
    return f"{passive_of(env_id)}-heldout"


def check_training_seed(seed: int) -> int:
    """``seed`` as an int, or ``ValueError`` if it is not an integer or lies in :data:`RESERVED_SEEDS`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    if int(seed) in RESERVED_SEEDS:
        raise ValueError(
            f"seed {seed} is reserved for the held-out evaluation suites ({RESERVED_SEEDS.start}..{RESERVED_SEEDS.stop - 1}); "
            "train with another seed"
        )
    return int(seed)


@dataclass(frozen=True, eq=False)
class Suite:
    """A loaded suite: tasks with their optimal references, and the provenance of the file."""

    name: str
    env_id: str
    seed: int
    tasks: tuple[Task, ...]
    references: tuple[OptimalReference, ...]
    meta: dict
    J_cold: tuple[float, ...] = ()
    """Each task's energy [J] from the cold solve that built the suite (J* when no refinement lowered it)."""

    def __len__(self) -> int:
        return len(self.tasks)

    @property
    def identity(self) -> dict:
        """``{"name", "version", "sha256", "n"}``: what an evaluation on this suite records."""
        return {
            "name": self.name,
            "version": int(self.meta.get("version", 1)),
            "sha256": self.meta.get("sha256"),
            "n": len(self),
        }

    def subset(self, n: int | None) -> Suite:
        """The first ``n`` tasks (all for None)."""
        if n is None or n >= len(self.tasks):
            return self
        return Suite(self.name, self.env_id, self.seed, self.tasks[:n], self.references[:n], self.meta, self.J_cold[:n])


class _Replay(NamedTuple):
    success: bool
    energy: float
    """The env's energy of the replay, sum u^2 dt [J]."""
    x_final: np.ndarray


def _replay(env_id: str, task: Task, u: np.ndarray) -> _Replay:
    """``u`` [N m] replayed through ``gym.make(env_id)`` from ``task``."""
    env = gym.make(env_id)
    env.reset(options={"task": task})
    mt = env.unwrapped.max_torque
    info = {}
    for uk in u:
        _, _, term, _, info = env.step(np.array([uk / mt]))
        if term:
            break
    return _Replay(bool(info.get("success", False)), float(env.unwrapped.energy), np.array(env.unwrapped.state))


def build_suite(spec: SuiteSpec | str, out_dir: Path | str | None = None, progress: bool = True) -> Path:
    """Draw, solve and store the suite ``spec`` (a :class:`SuiteSpec` or the name of one of :data:`SUITES`).

    Writes ``<out_dir>/<name>.json`` and ``<name>.npz`` atomically (default ``training/suite_data/``); returns the JSON path.
    """
    if isinstance(spec, str):
        if spec not in SUITES:
            raise ValueError(f"unknown suite {spec!r}; known suites: {sorted(SUITES)}")
        spec = SUITES[spec]
    passive = passive_of(spec.env_id)
    max_torque = env_spec(spec.env_id).max_torque
    tolerances = tuple(float(v) for v in env_config(spec.env_id).tolerances)
    sampler = TaskSampler(passive)
    rng = np.random.default_rng(spec.seed)
    kept: list[tuple[int, OptimalReference]] = []
    left_out: dict[str, list[int]] = {
        "solve_failed": [],
        "peak_torque_above_max_torque": [],
        "replay_missed": [],
        "tolerance_optimum_failed": [],
    }
    t0 = time.perf_counter()
    draw = 0
    bar = tqdm(total=spec.n, desc=f"suite {spec.name}", disable=not progress)
    while len(kept) < spec.n:
        task = sampler.sample(rng)
        ref = solve_cold(task, passive)
        if not ref.success:
            left_out["solve_failed"].append(draw)
        elif ref.peak_torque > max_torque:
            left_out["peak_torque_above_max_torque"].append(draw)
        elif not _replay(spec.env_id, task, ref.u_star).success:
            left_out["replay_missed"].append(draw)
        else:
            try:
                tol = tolerance_row((spec.env_id, task.to_dict(), ref.u_star, tolerances, max_torque))
            except ValueError:
                left_out["tolerance_optimum_failed"].append(draw)
            else:
                kept.append((draw, ref, tol))
                bar.update(1)
        draw += 1
    bar.close()
    meta = {
        "name": spec.name,
        "env_id": spec.env_id,
        "seed": spec.seed,
        "n": spec.n,
        "draws": draw,
        "sampler": f"TaskSampler({passive!r}) defaults, np.random.default_rng({spec.seed}), tasks in draw order",
        "max_torque": max_torque,
        "tolerances": list(tolerances),
        "left_out": left_out,
        "version": spec.version,
        "solver": "expert.solve(Problem.from_task(task, passive)) cold defaults; target angles modulo 2 pi, J* the "
        "lowest energy over the windings (expert.variants.windings)",
        "tolerance_solver": _TOLERANCE_SOLVER,
        "build_seconds": round(time.perf_counter() - t0, 1),
        "refinement": None,
    }
    rows = [
        {
            "draw": i,
            "task": r.task.to_dict(),
            "J_star": r.J_star,
            "peak_torque": r.peak_torque,
            "winding": list(r.winding),
            "J_cold": r.J_star,
            "source": "cold",
            **_tol_fields(tol),
        }
        for i, r, tol in kept
    ]
    return write_suite(
        Path(out_dir) if out_dir is not None else SUITE_DIR,
        spec.stem,
        meta,
        rows,
        np.stack([r.u_star for _, r, _ in kept]),
        np.stack([tol["u_star_tol"] for _, _, tol in kept]),
    )


_TOLERANCE_SOLVER = (
    "training.common.references.tolerance_optimum: the lowest of expert.solve(Problem.from_task(task, "
    "passive, tolerance=tolerances)) cold and a warm descent into the box from the stored u*; "
    "replayed through gym.make(env_id) (float64 actions), a success within max_torque"
)


def tolerance_row(item: tuple) -> dict:
    """J*_tol of one suite task: ``item = (env_id, task dict, u* (N,), tolerances, max_torque)`` ->
    ``{"J_star_tol", "u_star_tol", "peak_torque_tol", "x_final_tol", "faces", "seconds"}``; ``ValueError`` when
    the box solve fails or its replay through ``gym.make(env_id)`` does not succeed at its energy (module-level:
    run by :func:`training.common.parallel.run_tasks`)."""
    env_id, task_d, u_star, tolerances, max_torque = item
    t0 = time.perf_counter()
    task = Task.from_dict(task_d)
    passive = passive_of(env_id)
    sol = tolerance_optimum(
        task, passive, tolerances, starts=[np.asarray(u_star, dtype=np.float64)], max_torque=max_torque
    )
    if not sol.success:
        raise ValueError(f"the tolerance box solve failed: {sol.message}")
    u = np.asarray(sol.u, dtype=np.float64)
    replay = _replay(env_id, task, u)
    peak = float(np.max(np.abs(u))) if u.size else 0.0
    if not replay.success or peak > max_torque or abs(replay.energy - sol.cost) > 1e-9 * max(1.0, sol.cost):
        raise ValueError(
            f"the box optimum (J = {sol.cost:.6g}) does not replay as a success of {env_id} "
            f"(success {replay.success}, energy {replay.energy:.6g}, peak torque {peak:.4g})"
        )
    faces = (sol.info.get("tolerance") or {}).get("faces")
    return {
        "J_star_tol": float(replay.energy),
        "u_star_tol": u,
        "peak_torque_tol": peak,
        "x_final_tol": [float(v) for v in replay.x_final],
        "faces": faces,
        "seconds": round(time.perf_counter() - t0, 3),
    }


def _tol_fields(tol: dict) -> dict:
    """The row fields of a :func:`tolerance_row` result (u*_tol goes to the npz)."""
    return {
        "J_star_tol": tol["J_star_tol"],
        "peak_torque_tol": tol["peak_torque_tol"],
        "x_final_tol": tol["x_final_tol"],
        "faces_tol": tol["faces"],
        "source_tol": tol.get("source", "cold"),
    }


def write_suite(out: Path, stem: str, meta: dict, rows: list[dict], u_star: np.ndarray, u_star_tol: np.ndarray) -> Path:
    """Store a suite as ``<out>/<stem>.json`` (meta, rows, their sha256) and ``<stem>.npz`` (u*, u*_tol); the JSON
    path."""
    meta = {**meta, "sha256": _content_hash(rows)}
    buf = io.BytesIO()
    np.savez_compressed(buf, u_star=u_star, u_star_tol=u_star_tol)
    atomic_write_bytes(out / f"{stem}.npz", buf.getvalue(), durable=False)
    path = out / f"{stem}.json"
    atomic_write_bytes(path, (json.dumps({**meta, "tasks": rows}, indent=1) + "\n").encode(), durable=False)
    return path


class Refinement(NamedTuple):
    """What :func:`refine_suite` changed."""

    path: Path
    """The rewritten suite file."""
    improved: tuple[int, ...]
    """Indices (in the suite) of the tasks whose J* fell."""
    ratios: tuple[float, ...]
    """New J* / old J* of those tasks."""
    tried: int
    """Tasks for which ``solve`` returned controls."""
    rejected: int
    """Lower-energy controls rejected: peak torque above the env's limit, or the env's replay missed the target."""


def refine_suite(
    name: str,
    solve: Callable[[Task], np.ndarray | None],
    description: dict,
    suite_dir: Path | str | None = None,
    progress: bool = True,
) -> Refinement:
    """Lower the stored suite ``name``'s J* where ``solve(task)`` finds controls of lower energy, and rewrite it.

    ``solve`` returns controls u [N m] of the task (an optimum of another solver: the suite only keeps them if
    the env's replay of them succeeds, their peak torque is within the env's limit and their energy, the env's
    own ``sum u^2 dt``, is below J* by more than 1e-9 relative) or None.  A new u* is also a start of a descent
    into the tolerance box (:func:`tolerance_row`), kept where it lowers J*_tol.  ``description`` (JSON) is
    recorded in the suite's ``refinement`` with the tasks improved; a suite refined again keeps the lowest J*.
    """
    su = load_suite(name, suite_dir=suite_dir)
    d, stem = _location(name, suite_dir)
    doc = json.loads((d / f"{stem}.json").read_text())
    rows = doc.pop("tasks")
    z = np.load(d / f"{stem}.npz")
    u_star, u_star_tol = z["u_star"].copy(), z["u_star_tol"].copy()
    passive, max_torque = passive_of(su.env_id), float(doc["max_torque"])
    tolerances = tuple(doc["tolerances"])
    t0 = time.perf_counter()
    improved, ratios, improved_tol, tried, rejected = [], [], [], 0, 0
    for i, (task, row) in enumerate(tqdm(list(zip(su.tasks, rows)), desc=f"refine {name}", disable=not progress)):
        u = solve(task)
        if u is None:
            continue
        tried += 1
        u = np.asarray(u, dtype=np.float64)
        replay = _replay(su.env_id, task, u)
        if replay.energy >= row["J_star"] * (1.0 - 1e-9):
            continue
        peak = float(np.max(np.abs(u)))
        if peak > max_torque or not replay.success:
            rejected += 1
            continue
        improved.append(i)
        ratios.append(replay.energy / row["J_star"])
        row.update(
            {
                "J_star": replay.energy,
                "peak_torque": peak,
                "source": "continuation",
                "winding": list(nearest(Problem.from_task(task, passive), replay.x_final)),
            }
        )
        u_star[i] = u
        try:
            tol = tolerance_row((su.env_id, row["task"], u, tolerances, max_torque))
        except ValueError:
            continue
        if tol["J_star_tol"] < row["J_star_tol"] * (1.0 - 1e-9):
            improved_tol.append(i)
            row.update(_tol_fields({**tol, "source": "continuation"}))
            u_star_tol[i] = tol["u_star_tol"]
    previous = doc.get("refinement") or {"runs": []}
    doc["refinement"] = {
        "runs": [
            *previous["runs"],
            {
                **description,
                "improved": improved,
                "ratios": [round(r, 6) for r in ratios],
                "improved_tol": improved_tol,
                "tried": tried,
                "rejected": rejected,
                "seconds": round(time.perf_counter() - t0, 1),
            },
        ],
        "improved_total": sum(r.get("source") == "continuation" for r in rows),
    }
    doc.pop("sha256", None)
    path = write_suite(d, stem, doc, rows, u_star, u_star_tol)
    return Refinement(path, tuple(improved), tuple(ratios), tried, rejected)


def add_tolerance_optima(
    name: str,
    *,
    from_version: int = SUITE_VERSION,
    suite_dir: Path | str | None = None,
    out_dir: Path | str | None = None,
    workers: int = 1,
    progress: bool = True,
    on_result: Callable[[int, dict], None] | None = None,
) -> Path:
    """J*_tol of every task of the stored suite ``name`` of version ``from_version`` (its tasks, J* and u* kept),
    written as the current version (:data:`SUITE_VERSION`) in ``out_dir`` (default: where it was read).

    The tasks are solved on ``workers`` processes (:func:`tolerance_row`); each result is appended to
    ``<out_dir>/<stem>.tolerance-partial.jsonl`` as it arrives, so an interrupted run resumes where it stopped;
    the suite files are written (and the journal removed) when every task has its J*_tol.  ``ValueError`` when a
    task's box optimum fails (the journal keeps the others).  ``on_result(index, row)`` is called per task (progress).
    """
    if name not in SUITES and suite_dir is None:
        raise ValueError(f"unknown suite {name!r}; known suites: {sorted(SUITES)}")
    src = Path(suite_dir) if suite_dir is not None else SUITE_DIR
    src_stem = f"{name}-v{from_version}"
    path = src / f"{src_stem}.json"
    if not path.exists():
        raise ValueError(f"suite file {path} is missing")
    doc = json.loads(path.read_text())
    rows = doc.pop("tasks")
    u_star = np.load(src / f"{src_stem}.npz")["u_star"]
    env_id = doc["env_id"]
    max_torque = float(doc["max_torque"])
    tolerances = tuple(float(v) for v in env_config(env_id).tolerances)
    out = Path(out_dir) if out_dir is not None else src
    stem = f"{name}-v{SUITE_VERSION}"
    journal = out / f"{stem}.tolerance-partial.jsonl"
    done: dict[int, dict] = {}
    if journal.exists():
        for line in journal.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by a kill
            done[int(r["index"])] = r
    items = [(env_id, row["task"], u_star[i], tolerances, max_torque) for i, row in enumerate(rows)]
    todo = [i for i in range(len(rows)) if i not in done]
    failed = []
    out.mkdir(parents=True, exist_ok=True)
    with open(journal, "a") as fh:
        for j, outcome in run_tasks(tolerance_row, [items[i] for i in todo], workers=workers):
            i = todo[j]
            if not outcome.ok:
                failed.append(f"task {i}: {outcome.error}")
                continue
            r = {**outcome.value, "index": i, "u_star_tol": outcome.value["u_star_tol"].tolist()}
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            done[i] = r
            if on_result is not None:
                on_result(i, r)
    if failed:
        raise ValueError(
            f"{len(failed)} task(s) of {name} have no verified tolerance optimum ({'; '.join(failed[:3])}); "
            f"the others are kept in {journal}"
        )
    for i, row in enumerate(rows):
        row.update(_tol_fields(done[i]))
    u_tol = np.stack([np.asarray(done[i]["u_star_tol"], dtype=np.float64) for i in range(len(rows))])
    doc.pop("sha256", None)
    doc.update(
        {
            "version": SUITE_VERSION,
            "tolerances": list(tolerances),
            "tolerance_solver": _TOLERANCE_SOLVER,
            "tolerance_seconds": round(sum(done[i]["seconds"] for i in done), 1),
            "upgraded_from": {"version": from_version, "sha256": json.loads(path.read_text()).get("sha256")},
        }
    )
    written = write_suite(out, stem, doc, rows, u_star, u_tol)
    journal.unlink()
    return written


def load_suite(name: str, n: int | None = None, suite_dir: Path | str | None = None) -> Suite:
    """Load the stored suite ``name`` (its first ``n`` tasks if given)."""
    if name not in SUITES and suite_dir is None:
        raise ValueError(f"unknown suite {name!r}; known suites: {sorted(SUITES)}")
    d, stem = _location(name, suite_dir)
    path = d / f"{stem}.json"
    if not path.exists():
        raise ValueError(
            f"suite file {path} is missing; build it with `python -m training.suites build --suite {name}`"
        )
    doc = json.loads(path.read_text())
    if int(doc.get("version", 1)) != SUITE_VERSION:
        raise ValueError(
            f"{path} is suite version {doc.get('version', 1)}, this code needs version {SUITE_VERSION}; "
            f"rebuild it with `python -m training.suites build --suite {name}`"
        )
    if _content_hash(doc["tasks"]) != doc.get("sha256"):
        raise ValueError(f"{path}: its tasks do not match its sha256 (edited or corrupt); rebuild the suite")
    z = np.load(d / f"{stem}.npz")
    u, u_tol = z["u_star"], z["u_star_tol"]
    tolerances = tuple(float(v) for v in doc["tolerances"])
    tasks, refs = [], []
    for k, row in enumerate(doc["tasks"]):
        t = Task.from_dict(row["task"])
        tasks.append(t)
        refs.append(
            OptimalReference(
                t,
                float(row["J_star"]),
                u[k],
                True,
                float(row["peak_torque"]),
                winding=tuple(row.get("winding", (0, 0))),
                J_star_tol=float(row["J_star_tol"]),
                u_star_tol=u_tol[k],
                tolerances=tolerances,
            )
        )
    meta = {k: v for k, v in doc.items() if k != "tasks"}
    J_cold = tuple(float(row.get("J_cold", row["J_star"])) for row in doc["tasks"])
    return Suite(name, doc["env_id"], int(doc["seed"]), tuple(tasks), tuple(refs), meta, J_cold).subset(n)


def _location(name: str, suite_dir: Path | str | None) -> tuple[Path, str]:
    """The directory and file stem of the stored suite ``name``."""
    d = Path(suite_dir) if suite_dir is not None else SUITE_DIR
    return d, SUITES[name].stem if name in SUITES else f"{name}-v{SUITE_VERSION}"


def _content_hash(rows: list[dict]) -> str:
    """sha256 of a suite's task rows (tasks, J*, peak torques, windings) in canonical JSON."""
    return hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()


def tasks_from_json(path: Path | str) -> list[Task]:
    """A task list from a JSON file holding a list of ``{"x0", "xf", "T", "N"}`` dicts."""
    doc = json.loads(Path(path).read_text())
    if not isinstance(doc, list):
        raise ValueError(f"{path}: a task file holds a JSON list of task dicts, got {type(doc).__name__}")
    return [Task.from_dict(d) for d in doc]


SuiteName = Literal["elbow-heldout", "shoulder-heldout"]


@dataclass(frozen=True)
class BuildCommand:
    """``python -m training.suites build``: draw, solve and store a suite."""

    suite: SuiteName
    """The suite to build."""
    out: str | None = None
    """Directory (None: training/suite_data/)."""


@dataclass(frozen=True)
class ShowCommand:
    """``python -m training.suites show``: print a suite's provenance."""

    suite: SuiteName
    """The suite to show."""


@dataclass(frozen=True)
class ToleranceCommand:
    """``python -m training.suites tolerance``: J*_tol of every task of a stored suite, written as the current version."""

    suite: SuiteName
    """The suite."""
    from_version: int = SUITE_VERSION
    """The stored version to read (its tasks, J* and u* are kept)."""
    workers: int = 1
    """Processes (about 2-10 s per elbow task, 1 s per shoulder task)."""
    out: str | None = None
    """Directory (None: where the suite is read from, training/suite_data/)."""


@interruptible(
    message="interrupted; `build` stores a suite only when it is complete, `tolerance` keeps each finished "
    "task in its journal: rerun the same command to resume"
)
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.suites build|show|tolerance --suite NAME``; Ctrl-C: one line "interrupted; ...", status
    130; bad input: one ``error:`` line, status 2."""
    name, cmd = parse_subcommands(
        {
            "build": (BuildCommand, "draw, solve and store a suite"),
            "show": (ShowCommand, "print a suite's provenance"),
            "tolerance": (ToleranceCommand, "J*_tol of a stored suite's tasks"),
        },
        None if argv is None else list(argv),
        prog="python -m training.suites",
        description="Held-out evaluation suites.",
    )
    if name == "build":
        print(build_suite(cmd.suite, cmd.out))
    elif name == "tolerance":
        if cmd.workers < 1:
            return fail("--workers must be at least 1")
        src = SUITE_DIR / f"{cmd.suite}-v{cmd.from_version}.json"
        if not src.exists():
            return fail(f"{src} is missing: no stored version {cmd.from_version} of {cmd.suite}")
        n = len(json.loads(src.read_text())["tasks"])
        bar = tqdm(total=n, desc=f"J*_tol {cmd.suite}")
        try:
            path = add_tolerance_optima(
                cmd.suite,
                from_version=cmd.from_version,
                out_dir=cmd.out,
                workers=cmd.workers,
                on_result=lambda i, r: bar.update(1),
            )
        except ValueError as exc:  # a task without a verified box optimum: after the work, not bad input
            bar.close()
            print(f"error: {exc}", file=sys.stderr)
            return 1
        bar.close()
        print(path)
    else:
        su = load_suite(cmd.suite)
        J = np.array([r.J_star for r in su.references])
        Jt = np.array([r.J_star_tol for r in su.references])
        print(
            json.dumps(
                {
                    **su.meta,
                    "J_star_median": float(np.median(J)),
                    "J_star_max": float(J.max()),
                    "J_star_tol_over_J_star_median": float(np.median(Jt / J)),
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
