"""How much of a task list the atlas covers: each task solved on the atlas's branches near it, against its J*.

A task is *covered* when its lowest branch is in the atlas: continued from the atlas's nodes around the task's
key (:func:`training.atlas.build.solve_points`), the lowest branch reaches the task's J* (the exact target's
optimum of a held-out suite: the expert's cold solve over the windings, refined by continuation) to
``REACH`` relative, or goes below it.  A task the atlas reaches only above J* has its lowest branch missing
from the atlas (or one the continuation from the nodes around it could not follow); its ratio J_atlas / J* says
by how much.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rr_env import Task
from training.atlas.build import Runner, solve_points
from training.atlas.family import family_of
from training.atlas.store import Atlas

__all__ = ["Coverage", "coverage", "REACH"]

REACH = 1e-6
"""A branch *reaches* J* within this relative energy (two solves of one optimum agree to ~1e-9)."""


@dataclass(frozen=True)
class Coverage:
    """Per task: the atlas's lowest canonical energy, the task's canonical J*, the branch (-1: none reached)."""

    J_atlas: np.ndarray
    J_star: np.ndarray
    branch: np.ndarray
    windings: list

    @property
    def ratio(self) -> np.ndarray:
        return self.J_atlas / self.J_star

    def summary(self) -> dict:
        r = self.ratio
        n = len(r)
        reached = self.branch >= 0
        return {
            "tasks": n,
            "reached": int(reached.sum()),
            "covered": float(np.mean(r <= 1.0 + REACH)),
            "within_0.1%": float(np.mean(r <= 1.001)),
            "within_1%": float(np.mean(r <= 1.01)),
            "below_J*": int(np.sum(r < 1.0 - REACH)),
            "ratio_quantiles": {
                q: float(np.quantile(r[reached], q)) if reached.any() else None for q in (0.5, 0.9, 0.99)
            },
        }


def coverage(
    atlas: Atlas,
    tasks: Sequence[Task],
    J_star: Sequence[float],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
) -> Coverage:
    """The atlas's coverage of ``tasks`` with optima ``J_star`` [J] (module docstring): the tasks must be of the
    atlas's family and N, ``J_star`` of the atlas's arm (:attr:`training.atlas.store.Atlas.params`)."""
    fam = family_of(atlas.passive)
    keys, Js = [], []
    for t, J in zip(tasks, J_star):
        why = fam.covers(t)
        if why is not None:
            raise ValueError(f"task {t.to_dict()} is not of the atlas's family: {why}")
        if t.N != atlas.N:
            raise ValueError(f"task {t.to_dict()} has N = {t.N}, the atlas's optima N = {atlas.N}")
        keys.append(fam.half(fam.key(t))[0])
        Js.append(float(J) * float(t.T) ** 3)  # canonical (T = 1)
    settings = atlas.settings()
    points = solve_points(atlas, np.array(keys), settings, Runner(workers, ray_address))
    low = points.lowest()
    J_atlas = np.array([points.rows["J"][r] if r >= 0 else np.inf for r in low])
    branch = np.array([points.rows["branch"][r] if r >= 0 else -1 for r in low])
    return Coverage(J_atlas, np.array(Js), branch, [atlas.branches[b].winding if b >= 0 else None for b in branch])
