"""Checkpoints of unfinished training runs: what a run needs to continue exactly where it was, written so that a kill
at any point leaves the previous checkpoint, and keyed by the settings they belong to.

| name | what |
|------|------|
| :class:`StateFile` | one file holding a run's resumable state and its key (BC's and DAgger's fits) |
| :func:`save_checkpoint_dir`, :func:`latest_checkpoint_dir`, :func:`read_checkpoint_state` | a directory per checkpoint, ``step_<n>/`` with its files and ``state.pkl``, the newest kept (PPO's runs) |
| :func:`require_key` | a checkpoint of other settings is refused, not silently thrown away |
| :func:`env_state`, :func:`rng_state` (and their ``restore_``) | the state of a VecEnv stack and of the global generators |

The key is the run's ``config_hash`` (:func:`training.common.provenance.settings_hash` of what its result depends
on): a checkpoint is resumed only by a run of the same settings.

A checkpoint of a model alone does not make a resumed run equal an uninterrupted one: the envs are mid-episode
(states, tasks, their task streams' generators), the wrappers carry running sums (``VecNormalize``'s returns and
statistics, a shaped reward's last potential, a monitor's episode returns), and SB3 draws from the global
``random``, NumPy and torch generators.  :func:`env_state` / :func:`restore_env_state` save and restore the
instance attributes of every layer of a VecEnv stack (``layer.venv`` down to the base env); :func:`rng_state` /
:func:`restore_rng_state` the global generators.  Restored into a stack built by the same code, the run
continues bit for bit (tests/training/test_ppo.py kills a run with SIGKILL and compares).
"""

from __future__ import annotations

import copy
import pickle
import random
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from training.common.io import atomic_write_bytes, staged_directory

__all__ = [
    "env_state",
    "restore_env_state",
    "rng_state",
    "restore_rng_state",
    "StateFile",
    "require_key",
    "save_checkpoint_dir",
    "latest_checkpoint_dir",
    "read_checkpoint_state",
    "CHECKPOINT_DIR",
]

CHECKPOINT_DIR = "checkpoints"
"""The folder of a run directory that holds its checkpoints (removed when the run finishes)."""


def require_key(saved: str | None, key: str, where: Path, what: str) -> None:
    """``ValueError`` if the checkpoint at ``where`` (of the unfinished ``what``) records another key than ``key``:
    a command line does not silently throw away another run's work (the benchmark replaces it)."""
    if saved is not None and saved != key:
        raise ValueError(
            f"{where} is a checkpoint of an unfinished {what} of other settings (config hash {saved}, "
            f"this one {key}); use another --out or remove it"
        )


@dataclass(frozen=True)
class StateFile:
    """One file holding the resumable state of a run (a dict) and the ``key`` that state must record (the run's
    ``config_hash``): written aside and renamed, read back only if it is the run's."""

    path: Path
    key: str

    def saved_key(self) -> str | None:
        """The key the file records (None: no file, or a damaged one)."""
        state = self._load()
        return state.get("key") if state is not None else None

    def read(self) -> dict | None:
        """The saved state if it is this run's (None if there is none, or one of other settings or damaged)."""
        state = self._load()
        return state if state is not None and state.get("key") == self.key else None

    def write(self, state: dict) -> None:
        atomic_write_bytes(self.path, pickle.dumps({**state, "key": self.key}), durable=False)

    def require_resumable(self, what: str) -> None:
        """``ValueError`` if the file holds the state of unfinished work of other settings (:func:`require_key`)."""
        require_key(self.saved_key(), self.key, self.path, what)

    def _load(self) -> dict | None:
        if not self.path.is_file():
            return None
        try:
            state = pickle.loads(self.path.read_bytes())
        except Exception:  # noqa: BLE001 - truncated or foreign: start again
            return None
        return state if isinstance(state, dict) else None


def save_checkpoint_dir(
    directory: Path, step: int, state: dict, write_files: Callable[[Path], None], version: int
) -> Path:
    """One checkpoint as ``directory/step_<step>/``: the files ``write_files(tmp)`` writes and ``state`` (with its
    ``version``) in ``state.pkl``, staged and renamed (a kill leaves the previous one); older ones removed."""
    target = Path(directory) / f"step_{int(step):012d}"
    with staged_directory(target) as tmp:
        write_files(tmp)
        (tmp / "state.pkl").write_bytes(pickle.dumps({**state, "version": version}))
    for old in Path(directory).glob("step_*"):
        if old != target and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
    return target


def latest_checkpoint_dir(directory: Path, required: tuple[str, ...] = ()) -> Path | None:
    """The newest complete checkpoint of :func:`save_checkpoint_dir` in ``directory`` (its ``state.pkl`` and the
    ``required`` files present), None if there is none."""
    found = sorted(
        p
        for p in Path(directory).glob("step_*")
        if (p / "state.pkl").is_file() and all((p / f).is_file() for f in required)
    )
    return found[-1] if found else None


def read_checkpoint_state(path: Path, version: int) -> dict:
    """The ``state.pkl`` of the checkpoint ``path``; ``ValueError`` (naming it) if damaged or of another version."""
    try:
        state = pickle.loads((Path(path) / "state.pkl").read_bytes())
    except Exception as exc:  # noqa: BLE001 - truncated or foreign
        raise ValueError(f"{path / 'state.pkl'}: damaged checkpoint ({type(exc).__name__}); remove {path}") from None
    if not isinstance(state, dict) or state.get("version") != version:
        raise ValueError(f"{path / 'state.pkl'}: not a checkpoint of this version; remove {path}")
    return state


_SKIP = frozenset({"venv", "class_attributes", "results_writer", "_renderer", "env", "envs", "base_agent"})
"""Attributes that are the stack itself, class data, open files, or an agent acting inside the stack (rebuilt by
its wrapper from the saved tasks: :class:`training.wrappers.VecResidualAction`)."""


def _layers(venv: Any) -> list[Any]:
    out = []
    v = venv
    while v is not None:
        out.append(v)
        v = getattr(v, "venv", None) if "venv" in vars(v) else None
    return out


def env_state(venv: Any) -> list[tuple[str, dict]]:
    """``[(class name, attributes)]`` of every layer of the VecEnv stack ``venv`` (outermost first), copied."""
    return [
        (type(layer).__name__, copy.deepcopy({k: v for k, v in vars(layer).items() if k not in _SKIP}))
        for layer in _layers(venv)
    ]


def restore_env_state(venv: Any, state: list[tuple[str, dict]]) -> None:
    """Put :func:`env_state`'s attributes back into a stack of the same layers (``ValueError`` if they differ)."""
    layers = _layers(venv)
    names = [type(layer).__name__ for layer in layers]
    if names != [n for n, _ in state]:
        raise ValueError(f"the checkpoint's env stack {[n for n, _ in state]} is not this run's {names}")
    for layer, (_, attrs) in zip(layers, state):
        vars(layer).update(copy.deepcopy(attrs))


def rng_state() -> dict:
    """The states of Python's ``random``, NumPy's global generator and torch's (when torch is imported)."""
    out: dict[str, Any] = {"random": random.getstate(), "numpy": np.random.get_state()}
    try:
        import torch  # optional extra (train)
    except ImportError:  # pragma: no cover - depends on the install
        return out
    out["torch"] = torch.get_rng_state()
    return out


def restore_rng_state(state: dict) -> None:
    """Restore :func:`rng_state`'s generators."""
    random.setstate(state["random"])
    np.random.set_state(state["numpy"])
    if "torch" in state:
        import torch  # optional extra (train)

        torch.set_rng_state(state["torch"])
