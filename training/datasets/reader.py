"""Reading a generated dataset: its episodes as demonstrations, its optima as references, its recorded env spec.

```python
from training.datasets import load_demonstrations, load_references
demos = load_demonstrations("rr/passive-shoulder/expert-v1", "out/datasets")   # the --out of generate
refs = load_references("rr/passive-shoulder/expert-v1", "out/datasets")        # task, J*, u* per episode
demos.spec        # EnvSpec(env_id, passive, max_torque, N) as the dataset recorded it
```

``datasets_path`` is the directory given to ``python -m training.datasets generate --out``; None means Minari's
own (``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``).  Nothing here changes the environment of the process.

The dataset's actions are ``u / max_torque`` of the env it was generated for; :func:`dataset_spec` reads that
env from the dataset itself (Minari's recorded ``env_spec``: its id and ``max_torque``; N from the episodes'
tasks), and ``env_id=`` arguments are checked against it (``ValueError`` for a dataset of the other passive
joint).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from minari.dataset.minari_dataset import MinariDataset
from minari.storage import get_dataset_path

from rr_env import Task
from training.common.demonstrations import Demonstrations
from training.common.provenance import settings_hash
from training.common.references import OptimalReference
from training.common.spec import EnvSpec, env_spec
from training.datasets.storage import episode_metadata

__all__ = ["open_dataset", "dataset_spec", "load_demonstrations", "load_references", "dataset_hash", "dataset_identity"]


def open_dataset(dataset_id: str, datasets_path: str | os.PathLike | None = None) -> MinariDataset:
    """The Minari dataset ``dataset_id`` in ``datasets_path`` (None: Minari's default directory)."""
    root = Path(datasets_path).resolve() / dataset_id if datasets_path is not None else get_dataset_path(dataset_id)
    data = Path(root) / "data"
    if not data.is_dir():
        where = "MINARI_DATASETS_PATH or ~/.minari/datasets" if datasets_path is None else str(datasets_path)
        raise ValueError(
            f"no dataset {dataset_id!r} in {where} (expected {data}); generate it with "
            f"`python -m training.datasets generate --out DIR` and give that directory"
        )
    for name in ("metadata.json", "main_data.hdf5"):
        if not (data / name).is_file():
            raise ValueError(f"{data / name} is missing: the dataset {dataset_id!r} is partial; generate it again")
    try:
        return MinariDataset(str(data))
    except Exception as exc:  # noqa: BLE001 - h5py / json / minari errors of a damaged file
        raise ValueError(
            f"dataset {dataset_id!r} in {data} is damaged ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}); generate it again"
        ) from None


def _generation(dataset_id: str, datasets_path: str | os.PathLike | None) -> dict | None:
    root = (
        Path(datasets_path).resolve() / dataset_id if datasets_path is not None else Path(get_dataset_path(dataset_id))
    )
    try:
        return json.loads((root / "generation.json").read_text())
    except (OSError, ValueError):
        return None


def dataset_hash(dataset_id: str, datasets_path: str | os.PathLike | None = None) -> str | None:
    """The identity of a generated dataset: :func:`training.common.provenance.settings_hash` of its
    ``generation.json`` settings and episode count (None for a dataset not made by training.datasets); the
    definition of the agents' config hashes since they record one (agents on disk stay reusable)."""
    doc = _generation(dataset_id, datasets_path)
    if doc is None:
        return None
    settings = dict(doc.get("settings", {}))
    settings.pop("episodes", None)  # the count kept stands for it
    return settings_hash({"settings": settings, "kept": doc.get("summary", {}).get("kept")})


def dataset_identity(dataset_id: str, datasets_path: str | os.PathLike | None = None) -> dict:
    """``{"minari", "episodes", "dataset_hash"}``: what a learner's ``config_hash`` records of its data (the
    ``source`` of :func:`load_demonstrations`), read without loading the episodes."""
    doc = _generation(dataset_id, datasets_path) or {}
    return {
        "minari": dataset_id,
        "episodes": (doc.get("summary") or {}).get("kept"),
        "dataset_hash": dataset_hash(dataset_id, datasets_path),
    }


def _sampler_T_range(dataset: MinariDataset) -> tuple[float, float] | None:
    """The T range of the task sampler a dataset of :mod:`training.datasets` was drawn from (its
    ``generation.json``), None if it does not record one."""
    try:
        doc = json.loads((Path(dataset.storage.data_path).parent / "generation.json").read_text())
        lo, hi = doc["settings"]["sampler"]["T_range"]
        return float(lo), float(hi)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def dataset_spec(dataset: MinariDataset, metadata: list[dict] | None = None) -> EnvSpec:
    """The env a dataset's actions are for: its recorded env id and ``max_torque``, its tasks' N (if one) and T
    range (the sampler's of its ``generation.json``, else its tasks' own ``[min, max]``)."""
    spec = dataset.spec.env_spec
    if spec is None:
        raise ValueError(f"dataset {dataset.spec.dataset_id!r} records no env spec")
    kwargs = dict(spec.kwargs or {})
    metas = episode_metadata(dataset) if metadata is None else metadata
    Ns = {int(m["task"]["N"]) for m in metas}
    Ts = [float(m["task"]["T"]) for m in metas]
    T_range = _sampler_T_range(dataset) or ((min(Ts), max(Ts)) if Ts else None)
    return env_spec(spec.id, N=Ns.pop() if len(Ns) == 1 else None, T_range=T_range, max_torque=kwargs.get("max_torque"))


def _opened(dataset_id: str, datasets_path: Any, env_id: str | None) -> tuple[MinariDataset, list[dict], EnvSpec]:
    ds = open_dataset(dataset_id, datasets_path)
    try:
        metas = episode_metadata(ds)
    except Exception as exc:  # noqa: BLE001 - a damaged hdf5 file
        raise ValueError(
            f"dataset {dataset_id!r}: its episode metadata is unreadable ({type(exc).__name__}); generate it again"
        ) from None
    spec = dataset_spec(ds, metas)
    if env_id is not None:
        diff = env_spec(env_id).mismatch(spec.with_N(None))
        if diff:
            raise ValueError(
                f"dataset {dataset_id!r} holds demonstrations of {spec.describe()}, not of {env_id} "
                f"({'; '.join(diff)} differ)"
            )
    return ds, metas, spec


def load_demonstrations(
    dataset_id: str, datasets_path: str | os.PathLike | None = None, env_id: str | None = None
) -> Demonstrations:
    """All steps of a dataset (observations without the final one, actions, episode index), with its spec.

    ``env_id``, if given, must be the dataset's env (passive joint and ``max_torque``).
    """
    ds, _, spec = _opened(dataset_id, datasets_path, env_id)
    obs, act, ep = [], [], []
    try:
        for k, e in enumerate(ds.iterate_episodes()):
            o = np.asarray(e.observations, dtype=np.float32)
            a = np.asarray(e.actions, dtype=np.float32).reshape(-1, 1)
            obs.append(o[: len(a)])
            act.append(a)
            ep.append(np.full(len(a), k))
    except Exception as exc:  # noqa: BLE001 - a damaged hdf5 file
        raise ValueError(
            f"dataset {dataset_id!r}: episode {len(obs)} is unreadable ({type(exc).__name__}); generate it again"
        ) from None
    if not obs:
        raise ValueError(f"dataset {dataset_id!r} has no episodes")
    return Demonstrations(
        np.concatenate(obs),
        np.concatenate(act),
        np.concatenate(ep),
        {"minari": dataset_id, "episodes": len(obs), "dataset_hash": dataset_hash(dataset_id, datasets_path)},
        spec,
    )


def load_references(
    dataset_id: str, datasets_path: str | os.PathLike | None = None, env_id: str | None = None
) -> list[OptimalReference]:
    """The optimal references (task, J*, u* = action * the dataset's ``max_torque``) of a dataset's episodes, in
    episode order.  ``env_id``, if given, must be the dataset's env."""
    ds, metas, spec = _opened(dataset_id, datasets_path, env_id)
    refs = []
    for m, e in zip(metas, ds.iterate_episodes()):
        u = np.asarray(e.actions, dtype=np.float64).reshape(-1) * spec.max_torque
        # The episode's recorded winding (metadata "winding") is not passed on: the references carry (0, 0), as the
        # benchmark's numbers were measured (solution_from_reference then solves a winding optimum cold).
        refs.append(OptimalReference(Task.from_dict(m["task"]), float(m["J_star"]), u, True, float(np.max(np.abs(u)))))
    return refs
