"""Files of a dataset: per-task record files, the Minari dataset and the ``.npz`` export (atomic writes:
:mod:`training.common.io`; reading: :mod:`training.datasets.reader`).

## Per-episode metadata (Minari episode attributes, ``MinariDataset.storage.get_episode_metadata``)

| key | meaning |
|-----|---------|
| ``task_index`` | position of the task in the seeded stream |
| ``task`` | ``Task.to_dict()`` as JSON (free components ``null``) |
| ``J_star`` | the expert's optimal energy J* [J] (cold default solve) |
| ``solver_status``, ``solver_success``, ``how``, ``iterations``, ``solve_seconds`` | the expert's report |
| ``max_abs_u`` | peak optimal torque [N m] |
| ``final_error`` | ``(4,)`` replay's final errors (NaN for free components) |
| ``replay_max_error``, ``success`` | largest fixed-component error; env's success flag |
| ``replay_energy``, ``return`` | env's energy and undiscounted return of the stored episode |
| ``random_return`` | return of uniform random actions on the same task, for tasks ``index < 100`` (NaN after) |
| ``winding`` | the whole turns (k1, k2) J*'s motion adds to the target angles |
| ``seed`` | the seed of the task stream: the task is task ``task_index`` of ``TaskSampler(passive, N).sample_many(., seed)``, i.e. what ``gym.make(env_id, sampler=TaskSampler(passive, N))`` (for N = 64 the env's own sampler) starts after ``reset(seed=seed)`` and then ``task_index`` resets without a seed; ``reset(options={"task": task})`` starts it directly |

## Reference scores (``minari.get_normalized_score``): :data:`SCORE_CONVENTION`

``ref_max_score`` is the mean return of the stored (expert) episodes and ``ref_min_score`` twice it, so the
normalised score of a mean return R over the dataset's tasks is ``2 - R / ref_max_score``: 1 for the expert,
0 for twice the expert's cost (reaching every target with twice the optimal energy), ``1 - k`` for ``1 + k``
times it; a miss pays the env's terminal penalty (10 J per tolerance squared and component), so failing agents
score low (doing nothing far below 0; docs/datasets.md says what the score does not tell: it is linear in the
return, and a narrow miss can cost less than extra energy).  ``num_episodes_average_score``
is the number of episodes averaged: all of them.  Metadata version 1 (``rr_metadata_version`` absent) had the
zero-torque policy's mean return as ``ref_min_score``: the terminal penalty dominated it, and an agent spending
100 times the optimal energy that reached the targets scored 0.9988; its ``num_episodes_average_score`` said
100 whatever the episodes, its infos had no ``is_success`` and its episodes no ``seed``.  The zero-torque
policy's mean return is kept for comparison as ``zero_torque_return_mean`` (first 100 tasks), as is that of
uniform random actions (``random_return_mean``, ``.npz`` only).

The same metadata, and every episode array, is in the ``.npz`` export (:func:`write_npz`, :func:`load_npz`).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import minari
import numpy as np
from minari.data_collector import EpisodeBuffer

import rr_env  # noqa: F401 - registers the environments
from training.common.io import atomic_write_bytes, npz_bytes
from training.common.provenance import git_state, package_version
from training.datasets.episodes import INFO_KEYS, meta_json, replay_actions
from training.datasets.hdf5 import HDF5_FILE, write_episode_attrs, write_episodes

__all__ = [
    "write_record",
    "read_record",
    "build_outputs",
    "write_npz",
    "load_npz",
    "episode_metadata",
    "npz_path",
    "record_path",
    "kept_record",
    "EPISODE_META_KEYS",
    "METADATA_VERSION",
    "SCORE_CONVENTION",
    "REF_MIN_FACTOR",
    "metadata_version",
]

EPISODE_META_KEYS = (
    "task_index",
    "task",
    "J_star",
    "solver_status",
    "solver_success",
    "how",
    "iterations",
    "solve_seconds",
    "max_abs_u",
    "final_error",
    "replay_max_error",
    "success",
    "replay_energy",
    "return",
    "random_return",
    "winding",
    "seed",
)

METADATA_VERSION = 2
"""Version of a dataset's metadata (``rr_metadata_version`` in the Minari metadata and the ``.npz``'s; absent:
1).  2: ``ref_min_score`` twice the expert's mean return (:data:`SCORE_CONVENTION`), ``num_episodes_average_score``
the episodes averaged, ``is_success`` in the infos, ``seed`` per episode.  The episodes' observations, actions
and rewards are those of version 1."""

REF_MIN_FACTOR = 2.0
"""``ref_min_score = REF_MIN_FACTOR * ref_max_score`` (module docstring)."""

SCORE_CONVENTION = (
    "minari.get_normalized_score(dataset, R) = (R - ref_min_score) / (ref_max_score - ref_min_score) with "
    "ref_max_score the mean return of the dataset's expert episodes and ref_min_score twice it, i.e. "
    "2 - R / ref_max_score for R an agent's mean return over the dataset's tasks (reset(options={'task': ...})): "
    "1 is the expert's, 0 twice the expert's cost (every target reached with twice the optimal energy), 1 - k "
    "(1 + k) times it; the return charges a miss the env's terminal penalty (10 J per tolerance squared and "
    "component), so a failing agent scores low (doing nothing scores far below 0)."
)
"""The normalised-score convention, as the datasets' metadata states it (``score_convention``)."""
_ARRAY_KEYS = ("observations", "actions", "rewards", "terminations", "truncations")


_REC_MAGIC = b"RRREC1\n"


def _record_bytes(head: dict, arrays: dict[str, np.ndarray]) -> bytes:
    """A kept record as bytes: magic, an 8-byte little-endian header length, a JSON header (the record's head,
    and each array's name, dtype and shape) and the arrays' raw C-ordered bytes, in order (about 20x faster to
    write than an ``.npz``, and checkable without reading the arrays)."""
    arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    layout = [[k, v.dtype.str, list(v.shape)] for k, v in arrays.items()]
    payload = b"".join(v.tobytes() for v in arrays.values())
    header = f'{{"head": {meta_json(head)}, "arrays": {json.dumps(layout)}, "nbytes": {len(payload)}}}'.encode()
    return _REC_MAGIC + len(header).to_bytes(8, "little") + header + payload


def _parse_record(data: bytes, arrays: bool) -> tuple[dict, dict[str, np.ndarray] | None, dict[str, tuple]]:
    """``(head, arrays or None, shapes)`` of :func:`_record_bytes` output; ``ValueError`` if it is damaged."""
    m = len(_REC_MAGIC)
    if data[:m] != _REC_MAGIC or len(data) < m + 8:
        raise ValueError("not a record")
    hl = int.from_bytes(data[m : m + 8], "little")
    header = json.loads(data[m + 8 : m + 8 + hl])
    start = m + 8 + hl
    if len(data) - start != header["nbytes"]:
        raise ValueError("truncated record")
    shapes = {k: tuple(shape) for k, _, shape in header["arrays"]}
    out = None
    if arrays:
        out, off = {}, start
        for k, dt, shape in header["arrays"]:
            dtype = np.dtype(dt)
            n = dtype.itemsize * int(np.prod(shape, dtype=np.int64))
            out[k] = np.frombuffer(data, dtype=dtype, count=n // dtype.itemsize, offset=off).reshape(shape)
            off += n
    return header["head"], out, shapes


def record_path(records: Path, index: int, kept: bool) -> Path:
    """Where :func:`write_record` saves the record of task ``index``: ``ep_<index>.rec`` (kept) or ``.json``."""
    return records / f"ep_{index:08d}.{'rec' if kept else 'json'}"


def _write_in_place(path: Path, data: bytes) -> None:
    """``path`` (created or truncated, the mode ``open(path, "w")`` gives) holding ``data``."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    try:
        fd = os.open(path, flags, 0o666)
    except FileNotFoundError:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, flags, 0o666)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
    finally:
        os.close(fd)


def write_record(records: Path, rec: dict[str, Any]) -> Path:
    """Save one task's outcome: ``ep_<index>.rec`` (kept: metadata + arrays, :func:`_record_bytes`) or
    ``ep_<index>.json`` (left out).

    Written in place, neither renamed nor fsynced: a record cut short (its process killed while writing, even by
    SIGKILL) fails :func:`read_record`'s checks (the header's length of the arrays, or the JSON) and is redone,
    and so is one damaged by an OS crash (a temp file and a rename cost about 0.1 ms a record, an fsync about
    20 ms: a passive-shoulder solve takes about 1.5 ms).
    """
    i = int(rec["index"])
    head = {"index": i, "kept": bool(rec["kept"]), "reason": rec["reason"], "meta": rec["meta"]}
    path = record_path(records, i, bool(rec["kept"]))
    if not rec["kept"]:
        _write_in_place(path, meta_json(head).encode("utf-8"))
        return path
    a = rec["arrays"]
    arrays = {k: a[k] for k in _ARRAY_KEYS}
    arrays.update({f"info_{k}": a["infos"][k] for k in INFO_KEYS})
    _write_in_place(path, _record_bytes(head, arrays))
    return path


def read_record(path: Path, arrays: bool = False) -> dict[str, Any] | None:
    """A record saved by :func:`write_record` (or an ``.npz`` record of earlier versions), or None if it is
    unreadable or inconsistent (then it is redone)."""
    try:
        if path.suffix == ".json":
            head = json.loads(path.read_text())
            return head | {"arrays": None, "path": path}
        if path.suffix == ".rec":
            head, z, shapes = _parse_record(path.read_bytes(), arrays)
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as f:
                head = json.loads(str(f["head"]))
                z = {k: f[k] for k in f.files if k != "head"}
            shapes = {k: v.shape for k, v in z.items()}
        else:
            return None
        n = shapes["actions"][0]
        old = "info_is_success" not in shapes  # a record of metadata version 1: derived from info_success
        if shapes["observations"][0] != n + 1 or any(
            shapes[f"info_{k}"][0] != n + 1 for k in INFO_KEYS if not (old and k == "is_success")
        ):
            return None
        if not arrays:
            return head | {"arrays": None, "path": path}
        a = {k: z[k] for k in _ARRAY_KEYS}
        a["infos"] = {k: z[f"info_{k}"] for k in INFO_KEYS if not (old and k == "is_success")}
        if old:
            a["infos"]["is_success"] = z["info_success"].copy()
        a["infos"] = {k: a["infos"][k] for k in INFO_KEYS}  # in INFO_KEYS' order
        return head | {"arrays": a, "path": path}
    except Exception:  # noqa: BLE001 - any damage (truncated file, bad JSON, missing key) means: redo this task
        return None


def kept_record(records: Path, index: int) -> dict[str, Any] | None:
    """The kept record of task ``index`` with its arrays (``.rec``, else an earlier version's ``.npz``)."""
    path = record_path(records, index, True)
    return read_record(path if path.exists() else path.with_suffix(".npz"), arrays=True)


def npz_path(out: Path, dataset_id: str) -> Path:
    """``out/<dataset id with / -> ->.npz``."""
    return Path(out) / (dataset_id.replace("/", "-") + ".npz")


def _episode_attrs(meta: dict, seed: int) -> dict[str, Any]:
    """The Minari episode attributes of a kept record's ``meta`` (module docstring); ``seed`` the task stream's."""
    fe = [math.nan if v is None else float(v) for v in meta["final_error"]]
    return {
        "task_index": int(meta["index"]),
        "task": json.dumps(meta["task"]),
        "J_star": float(meta["J_star"]),
        "solver_status": int(meta["solver_status"]),
        "solver_success": bool(meta["solver_success"]),
        "how": str(meta["how"]),
        "iterations": int(meta["iterations"]),
        "solve_seconds": float(meta["solve_seconds"]),
        "max_abs_u": float(meta["max_abs_u"]),
        "final_error": np.array(fe),
        "replay_max_error": float(meta["replay_max_error"]),
        "success": bool(meta["success"]),
        "replay_energy": float(meta["replay_energy"]),
        "return": float(meta["return"]),
        "random_return": math.nan if meta["random_return"] is None else float(meta["random_return"]),
        "winding": np.array(meta.get("winding", (0, 0)), dtype=np.int64),
        "seed": int(seed),
    }


def write_npz(path: Path, episodes: list[dict], attrs: list[dict], dataset_meta: dict) -> None:
    """Flat export: concatenated arrays with offsets, plus the per-episode metadata as arrays.

    | key | shape | meaning |
    |-----|-------|---------|
    | ``observations`` | ``(sum (N_e + 1), 18)`` float32 | episode e is ``obs_offsets[e]:obs_offsets[e+1]`` |
    | ``actions`` | ``(sum N_e, 1)`` float32 | episode e is ``step_offsets[e]:step_offsets[e+1]``, as are the next three |
    | ``rewards``, ``terminations``, ``truncations`` | ``(sum N_e,)`` | |
    | ``info_<key>`` | ``(sum (N_e + 1), ...)`` | per-step infos (:data:`training.datasets.episodes.INFO_KEYS`), indexed like observations |
    | ``obs_offsets``, ``step_offsets`` | ``(E + 1,)`` int64 | |
    | ``x0``, ``xf`` (NaN = free), ``T``, ``N`` | ``(E, 4)``, ``(E, 4)``, ``(E,)``, ``(E,)`` | the tasks |
    | ``J_star``, ``task_index``, ``success``, ``final_error``, ``winding``, ... | ``(E, ...)`` | the episode metadata (:data:`EPISODE_META_KEYS`; ``winding`` the whole turns (k1, k2) J*'s motion adds to the target angles) |
    | ``metadata`` | ``()`` str | JSON of the dataset's metadata |
    """
    n_obs = np.cumsum([0] + [e["observations"].shape[0] for e in episodes])
    n_act = np.cumsum([0] + [e["actions"].shape[0] for e in episodes])
    arrays: dict[str, np.ndarray] = {
        "observations": np.concatenate([e["observations"] for e in episodes]),
        "actions": np.concatenate([e["actions"] for e in episodes]),
        "rewards": np.concatenate([e["rewards"] for e in episodes]),
        "terminations": np.concatenate([e["terminations"] for e in episodes]),
        "truncations": np.concatenate([e["truncations"] for e in episodes]),
        "obs_offsets": n_obs.astype(np.int64),
        "step_offsets": n_act.astype(np.int64),
    }
    for k in INFO_KEYS:
        arrays[f"info_{k}"] = np.concatenate([e["infos"][k] for e in episodes])
    tasks = [json.loads(a["task"]) for a in attrs]
    arrays["x0"] = np.array([t["x0"] for t in tasks], dtype=np.float64)
    arrays["xf"] = np.array([[math.nan if v is None else v for v in t["xf"]] for t in tasks], dtype=np.float64)
    arrays["T"] = np.array([t["T"] for t in tasks], dtype=np.float64)
    arrays["N"] = np.array([t["N"] for t in tasks], dtype=np.int64)
    for k in EPISODE_META_KEYS:
        if k == "task":
            continue
        vals = [a[k] for a in attrs]
        arrays[k] = np.array(vals) if k != "how" else np.array(vals, dtype=str)
    arrays["metadata"] = np.array(json.dumps(dataset_meta, sort_keys=True))
    atomic_write_bytes(path, npz_bytes(**arrays))


def load_npz(path: str | os.PathLike) -> dict[str, Any]:
    """The ``.npz`` export as a dict of arrays (``metadata`` decoded from JSON)."""
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    out["metadata"] = json.loads(str(out["metadata"]))
    return out


def episode_metadata(dataset: Any) -> list[dict[str, Any]]:
    """Per-episode metadata of a Minari dataset without loading the episodes (``task`` decoded to a dict)."""
    metas = list(dataset.storage.get_episode_metadata(range(dataset.storage.total_episodes)))
    for m in metas:
        if isinstance(m.get("task"), (str, bytes)):
            m["task"] = json.loads(m["task"])
    return metas


def _requirements() -> list[str]:
    reqs = []
    for name in ("rr-underactuated", "gymnasium", "numpy"):
        v = package_version(name)
        if v is not None:
            reqs.append(f"{name}=={v}" if name == "rr-underactuated" else f"{name}>={v}")
    return reqs


ZERO_REFERENCE_TASKS = 100
"""``ref_min_score`` is the zero-torque policy's mean return over the first (at most) this many stored tasks."""


def zero_torque_returns(env_id: str, max_torque: float, tasks: list[dict]) -> np.ndarray:
    """The return of the zero-torque policy on each task (the env's reward, one episode each)."""
    return np.array(
        [
            float(np.sum(replay_actions(env_id, t, np.zeros((int(t["N"]), 1), np.float32), max_torque)["rewards"]))
            for t in tasks
        ]
    )


def _create(minari, cfg, buffers, n, spec, commit, ref_max, ref_min, description):
    return minari.create_dataset_from_buffers(
        dataset_id=cfg.dataset_id,
        buffer=buffers,
        env=spec,
        eval_env=spec,
        algorithm_name="expert.solve (cold default multistart, paper's variational method) + open-loop replay",
        author="rr-underactuated",
        code_permalink=f"rr-underactuated training/datasets (git {commit or 'unknown'})",
        ref_max_score=ref_max,
        ref_min_score=ref_min,
        num_episodes_average_score=n,
        description=description,
        data_format="hdf5",
        requirements=_requirements(),
    )


def _minari_dataset(cfg, episodes, attrs, spec, commit, ref_max, ref_min, description, extra_meta, reference):
    """The Minari dataset of ``episodes`` (arrays) and their attributes in ``MINARI_DATASETS_PATH``.

    Minari's ``create_dataset_from_buffers`` writes the dataset's metadata and its HDF5 file with no episodes;
    the file is then written again, empty, with the episodes (:func:`training.datasets.hdf5.write_episodes`)
    and their attributes (:func:`training.datasets.hdf5.write_episode_attrs`), and the metadata gets the
    totals Minari's own writer records: the same files, byte for byte, as Minari's ``EpisodeBuffer`` path
    (``reference=True``, about 10x slower; tests/training/test_datasets.py compares them).
    """
    if reference:
        buffers = [
            EpisodeBuffer(
                id=j,
                observations=a["observations"],
                actions=a["actions"],
                rewards=a["rewards"],
                terminations=a["terminations"],
                truncations=a["truncations"],
                infos=dict(a["infos"]),
            )
            for j, a in enumerate(episodes)
        ]
        ds = _create(minari, cfg, buffers, len(buffers), spec, commit, ref_max, ref_min, description)
        ds.storage.update_metadata(extra_meta)
        ds.storage.update_episode_metadata(attrs)
        return
    ds = _create(minari, cfg, [], len(episodes), spec, commit, ref_max, ref_min, description)
    storage = ds.storage
    h5 = Path(storage.data_path) / HDF5_FILE
    h5.unlink()  # as Minari leaves it before its first write: empty
    h5.touch()
    total_episodes, total_steps = write_episodes(h5, episodes)
    storage.update_metadata(
        {"total_steps": total_steps, "total_episodes": total_episodes, "dataset_size": storage.get_size()}
    )
    storage.update_metadata(extra_meta)
    write_episode_attrs(h5, attrs)
    storage.update_metadata({"dataset_size": storage.get_size()})


def metadata_version(metadata: dict) -> int:
    """The metadata version of a dataset from its Minari or ``.npz`` metadata (1 when it records none)."""
    return int(metadata.get("rr_metadata_version", 1))


def build_outputs(
    cfg: Any,
    out: Path,
    work: Path,
    kept_idx: list[int],
    left_out: dict[str, int],
    tasks_drawn: int,
    complete: bool,
    *,
    reference_writer: bool = False,
) -> dict[str, Any]:
    """Build the Minari dataset and the ``.npz`` in ``work/staging`` and rename them into ``out``.

    ``reference_writer``: write the episodes through Minari's ``EpisodeBuffer`` path instead of
    :mod:`training.datasets.hdf5` (the same bytes, about 10x slower; for the tests that compare them).

    Returns ``{"npz": path, "J_star": {"mean", "min", "max"}}``.
    """
    records = work / "records"
    staging = work / "staging"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    episodes, attrs = [], []
    for i in kept_idx:
        rec = kept_record(records, i)
        if rec is None:
            raise RuntimeError(f"record of task {i} vanished or is corrupt while building the dataset; rerun")
        episodes.append(rec["arrays"])
        attrs.append(_episode_attrs(rec["meta"], cfg.seed))
    spec = gym.make(cfg.env_id, max_torque=cfg.max_torque).spec
    J = np.array([a["J_star"] for a in attrs])
    returns = np.array([a["return"] for a in attrs])
    randoms = np.array([a["random_return"] for a in attrs])
    commit = git_state()["commit"]
    ref_max = float(returns.mean())
    ref_min = REF_MIN_FACTOR * ref_max
    zero = float(
        zero_torque_returns(
            cfg.env_id, cfg.max_torque, [json.loads(a["task"]) for a in attrs[:ZERO_REFERENCE_TASKS]]
        ).mean()
    )
    description = (
        f"Energy-optimal demonstrations for {cfg.env_id} (max_torque {cfg.max_torque:g} N m): the tasks of "
        f"rr_env.TaskSampler's seeded stream (seed {cfg.seed}), each solved by a cold default expert.solve and "
        f"replayed through gym.make ({len(kept_idx)} kept of {tasks_drawn} tasks; left out: {json.dumps(left_out)}). "
        f"Per-episode metadata (J_star, task, task_index and seed in the task stream, solver report, replay error) "
        f"is in the episode attributes. Normalised score: {SCORE_CONVENTION}"
    )
    extra_meta = {
        "rr_metadata_version": METADATA_VERSION,
        "score_convention": SCORE_CONVENTION,
        "zero_torque_return_mean": zero,
    }
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(staging)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*author_email.*")
            _minari_dataset(
                cfg, episodes, attrs, spec, commit, ref_max, ref_min, description, extra_meta, reference_writer
            )
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    dataset_meta = {
        "dataset_id": cfg.dataset_id,
        "env_id": cfg.env_id,
        "max_torque": cfg.max_torque,
        "seed": cfg.seed,
        "episodes": len(kept_idx),
        "tasks_drawn": tasks_drawn,
        "left_out": left_out,
        "complete": complete,
        "git_commit": commit,
        "ref_max_score": ref_max,
        "ref_min_score": ref_min,
        "num_episodes_average_score": len(kept_idx),
        **extra_meta,
        "random_return_mean": float(np.nanmean(randoms)) if np.isfinite(randoms).any() else None,
    }
    staged_npz = staging / npz_path(Path("."), cfg.dataset_id).name
    write_npz(staged_npz, episodes, attrs, dataset_meta)
    # Move into place: the .npz first, then the dataset directory (a kill in between leaves the records, and a
    # rerun rebuilds both).
    final_npz = npz_path(out, cfg.dataset_id)
    os.replace(staged_npz, final_npz)
    final = out / cfg.dataset_id
    final.parent.mkdir(parents=True, exist_ok=True)
    ns = cfg.dataset_id.split("/")[0]
    ns_meta = staging / ns / "namespace_metadata.json"
    if "/" in cfg.dataset_id and ns_meta.exists() and not (out / ns / "namespace_metadata.json").exists():
        atomic_write_bytes(out / ns / "namespace_metadata.json", ns_meta.read_bytes())
    return {
        "npz": str(final_npz),
        "J_star": {"mean": float(J.mean()), "min": float(J.min()), "max": float(J.max())},
        "staged": staging / cfg.dataset_id,
        "final": final,
    }
