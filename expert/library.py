"""A library of solved tasks ("memory of motion", Lembono et al.): warm starts for the cold solve of the sampler's tasks.

The optimum of a task of the environments' sampler lies near the optima of its neighbours in task space, in the
same winding relative to the nearest target and mostly in the same mode.  A :class:`Library` holds solved
tasks (task, winding reached, optimal controls); for a new task it returns its ``k`` nearest entries as warm
starts, which :func:`expert.variants.windings.search` solves before (and, when one converges, instead of) its
multistarts.

## Task keys (the invariances)

Neither arm's dynamics depends on theta1, so a task is keyed without it; the mirror ``(theta, dtheta, u) ->
(-theta, -dtheta, -u)`` maps optimal motions onto optimal motions, so every entry and query is stored with
``theta2(0) >= 0`` (mirrored otherwise); and without gravity the dynamics are invariant under a change of time
scale (``theta(t) -> theta(t / c)``: velocities / c, torques / c^2, J / c^3), so the horizon enters only
through the initial velocities times ``T`` and an entry of any horizon is a warm start for a query of any other
(:func:`expert.core.initial.warm_start` applies the scaling).  The target enters at its *base* winding
(:func:`expert.targets.base_winding`: for a start at rest the literal target wrapped) and an entry's winding is
stored relative to that base, so it carries over to a neighbour whose base differs.

| passive | covered tasks | key (after the mirror) |
|---------|---------------|------------------------|
| elbow | rest to rest, both target angles fixed, target velocities 0 | ``theta2(0)``, ``Delta theta1``, ``Delta theta2`` (to the base target) |
| shoulder | ``xf = (free, theta2, free, 0)`` from any initial velocities | ``theta2(0)``, ``T dtheta1(0)``, ``T dtheta2(0)``, ``Delta theta2`` (to the base target) |

An entry covers only problems of the same passive joint, arm (:class:`rr_env.ArmParams`), N and kind of task,
with angles modulo 2 pi, no torque limit and a fixed horizon.  The package ships one library per passive joint
(``expert/data/library-<passive>.npz``, :func:`default_library`), built by :meth:`Library.from_controls` from
the optima of training seeds (expert datasets and plan libraries: ``python -m training.start_library``, which
documents the command that built the shipped files); none of the held-out suites' tasks is in it.
"""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from expert.problem import Problem
from expert.solution import Solution, guess_from_controls
from expert.targets import Winding, base_winding, literal, nearest
from rr_env import integrators
from rr_env.params import ArmParams
from rr_env.tasks import Task

__all__ = [
    "Library",
    "LibraryStart",
    "Neighbour",
    "Converged",
    "default_library",
    "task_key",
    "DATA_DIR",
    "REACH_TOL",
    "DUPLICATE_TOL",
    "OPTIMUM_TOL",
    "redundant",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Where the package's libraries are stored."""
REACH_TOL = 1e-3
"""An entry's controls must replay onto its task's fixed target components to this tolerance [rad, rad/s] (the
entries are warm starts, stored in float32: the solve they start makes them exact)."""
DUPLICATE_TOL = 0.15
"""A library start is *redundant* (:func:`redundant`) when it aims at the winding of a start that has converged and
its time-scaled controls ``u T^2`` (the time scaling's invariant) differ from that start's by less than this,
relative, in the 2-norm, or from the optimum that start converged to by less than :data:`OPTIMUM_TOL`: it would
start the same mode, and :func:`expert.variants.windings.search` skips it.  What these defaults and larger
tolerances skip, and what that does to the cold solve's J: ``results/library_duplicates.md``
(``benchmarks/library_duplicates.py``)."""
OPTIMUM_TOL = 0.3
"""See :data:`DUPLICATE_TOL`: the tolerance against the optimum a converged start reached."""


class Neighbour(NamedTuple):
    """One of a query's nearest library entries (:meth:`Library.neighbours`); its warm start is built on demand
    (:meth:`Library.guess`)."""

    winding: Winding
    """The winding of the query's target this entry's optimum aims at."""
    distance: float
    """Distance of the entry's key from the query's."""
    entry: int
    """The entry's index in the library."""
    sign: float
    """-1 when the entry is mirrored into the query's orientation, else 1."""


class LibraryStart(NamedTuple):
    """One warm start from the library."""

    winding: Winding
    """The winding of the query's target this start aims at."""
    guess: Solution
    """The neighbour's optimum (mirrored into the query's orientation), a warm start for ``solve(..., guess=)``."""
    distance: float
    """Distance of the neighbour's key from the query's."""


Converged = tuple[Winding, np.ndarray, np.ndarray]
"""A converged start for :func:`redundant`: ``(winding, its guess's u T^2, its optimum's u T^2)``."""


def _close(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    return bool(np.linalg.norm(a - b) < tol * max(np.linalg.norm(a), np.linalg.norm(b)))


def redundant(
    winding: Winding,
    scaled_controls: np.ndarray,
    converged: Iterable[Converged],
    duplicate_tol: float = DUPLICATE_TOL,
    optimum_tol: float = OPTIMUM_TOL,
) -> bool:
    """True when a start aiming at ``winding`` with time-scaled controls ``u T^2`` = ``scaled_controls`` would
    repeat one of the ``converged`` starts: one of the same winding whose guess's ``u T^2`` lies within
    ``duplicate_tol`` (relative, 2-norm) of it, or whose optimum's within ``optimum_tol``
    (:data:`DUPLICATE_TOL`, :data:`OPTIMUM_TOL`)."""
    for w, guess, optimum in converged:
        if w == winding and (
            _close(scaled_controls, guess, duplicate_tol) or _close(scaled_controls, optimum, optimum_tol)
        ):
            return True
    return False


def _kind(problem: Problem) -> str | None:
    """``"elbow"`` / ``"shoulder"`` when the library can cover ``problem`` (module docstring), else None."""
    if problem.angles != "modulo" or problem.T is None or problem.max_torque is not None or problem.final_value:
        return None
    x0, xf = problem.x0, problem.xf
    if problem.passive == "elbow":
        if x0[2] == 0.0 and x0[3] == 0.0 and xf[0] is not None and xf[1] is not None and xf[2] == 0.0 and xf[3] == 0.0:
            return "elbow"
        return None
    if xf[0] is None and xf[1] is not None and xf[2] is None and xf[3] == 0.0:
        return "shoulder"
    return None


def task_key(problem: Problem, winding: Winding) -> np.ndarray:
    """The key of a covered ``problem`` (module docstring table, before the mirror) with its target turned by
    ``winding``: ``theta2(0)`` wrapped, the angles' moves to that target and, for the passive shoulder, the initial
    velocities times ``T``.  The one definition of the task key of the project's libraries: this library keys a
    task at its base winding, the plan library (:mod:`training.learners.plan_library`) at the winding nearest the start."""
    xb = literal(problem, winding).xf
    x0 = problem.x0
    th2 = math.remainder(x0[1], 2.0 * math.pi)
    if problem.passive == "elbow":
        return np.array([th2, xb[0] - x0[0], xb[1] - x0[1]])
    return np.array([th2, x0[2] * problem.T, x0[3] * problem.T, xb[1] - x0[1]])


def _key(problem: Problem) -> tuple[np.ndarray, bool, Winding]:
    """``(key, mirrored, base winding)`` of a covered problem (module docstring)."""
    base = base_winding(problem)
    k = task_key(problem, base)
    mirrored = k[0] < 0.0
    if mirrored:
        k = -k
    return k, mirrored, base


@dataclass(frozen=True, eq=False)
class Library:
    """Solved tasks of one passive joint, arm and N (module docstring); arrays over entries.

    | field | shape | meaning |
    |-------|-------|---------|
    | ``passive``, ``N``, ``params`` | - | what the entries are tasks of |
    | ``x0``, ``xf`` | ``(n, 4)`` | each entry's task with its literal target (the winding reached), mirrored so that ``theta2(0) >= 0``; NaN marks a free component |
    | ``T`` | ``(n,)`` | horizons [s] |
    | ``winding`` | ``(n, 2)`` int | the winding reached, relative to the entry's base winding |
    | ``u`` | ``(n, N)`` float32 | the optimal controls [N m] |
    | ``keys`` | ``(n, d)`` | the task keys (module docstring) |
    """

    passive: str
    N: int
    params: ArmParams
    x0: np.ndarray
    xf: np.ndarray
    T: np.ndarray
    winding: np.ndarray
    u: np.ndarray
    keys: np.ndarray

    def __len__(self) -> int:
        return int(self.T.shape[0])

    @functools.cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.keys)

    def covers(self, problem: Problem) -> bool:
        """True when ``problem`` is a task this library has neighbours for."""
        return (
            len(self) > 0
            and _kind(problem) == self.passive
            and problem.passive == self.passive
            and problem.N == self.N
            and problem.params == self.params
        )

    def neighbours(self, problem: Problem, k: int = 6) -> list[Neighbour]:
        """The ``k`` nearest entries, nearest first (empty when the library does not cover ``problem``)."""
        if not self.covers(problem):
            return []
        key, mirrored, base = _key(problem)
        dist, idx = self._tree.query(key, min(k, len(self)))
        s = -1 if mirrored else 1
        out = []
        for d, j in zip(np.atleast_1d(dist).tolist(), np.atleast_1d(idx).tolist()):
            winding = (base[0] + s * int(self.winding[j, 0]), base[1] + s * int(self.winding[j, 1]))
            out.append(Neighbour(winding, float(d), int(j), float(s)))
        return out

    def scaled_controls(self, n: Neighbour) -> np.ndarray:
        """The neighbour's controls times its horizon squared, ``u T^2`` [N m s^2], in the query's orientation:
        invariant under the time scale (what :func:`redundant` compares)."""
        return n.sign * self.T[n.entry] ** 2 * self.u[n.entry].astype(np.float64)

    def guess(self, n: Neighbour) -> Solution:
        """The neighbour's optimum as a warm start for ``solve(..., guess=)``, mirrored into the query's orientation."""
        return self._guess(n.entry, n.sign)

    def starts(self, problem: Problem, k: int = 6) -> list[LibraryStart]:
        """Warm starts from the ``k`` nearest entries (empty when the library does not cover ``problem``)."""
        return [LibraryStart(n.winding, self.guess(n), n.distance) for n in self.neighbours(problem, k)]

    def _guess(self, j: int, s: float) -> Solution:
        """Entry ``j`` as a warm start (:func:`expert.solution.guess_from_controls`: states by the env's midpoint
        rollout of its controls), mirrored by ``s``."""
        xf = tuple(None if math.isnan(v) else float(s * v) for v in self.xf[j])
        x0 = tuple(float(v) for v in s * self.x0[j])
        p = Problem(self.passive, x0, xf, float(self.T[j]), self.N, self.params, angles="literal")
        return guess_from_controls(p, s * self.u[j].astype(np.float64))

    # -- building and storing ----------------------------------------------------------------------------------
    @classmethod
    def from_controls(
        cls,
        pairs: Iterable[tuple[Task, np.ndarray]],
        passive: str,
        params: ArmParams = ArmParams(),
        tol: float = REACH_TOL,
    ) -> Library:
        """A library from ``(task, u)`` pairs: a task (angles modulo 2 pi) and its optimal controls [N m] (of a
        dataset episode, a plan-library entry, an :func:`expert.solve` Solution's ``u``).  The winding an entry
        reaches is read off the env's midpoint replay of ``u``; pairs whose task the library would not cover, of
        another N, or whose replay misses the task's fixed target components by more than ``tol`` are skipped."""
        rows = []
        N = None
        for task, u in pairs:
            problem = Problem.from_task(task, passive, params)
            u = np.asarray(u, dtype=np.float64).reshape(-1)
            if _kind(problem) != passive or u.shape[0] != problem.N or (N is not None and problem.N != N):
                continue
            x = integrators.rollout(params, passive, np.asarray(problem.x0, dtype=np.float64), u, problem.h)
            if not np.all(np.isfinite(x[-1])):
                continue
            winding = nearest(problem, x[-1])
            lit = literal(problem, winding)
            if max(abs(float(x[-1, i]) - lit.xf[i]) for i in range(4) if lit.xf[i] is not None) > tol:
                continue
            N = problem.N
            key, mirrored, base = _key(problem)
            s = -1.0 if mirrored else 1.0
            xf = [math.nan if v is None else float(v) for v in lit.xf]
            rel = (int(s) * (winding[0] - base[0]), int(s) * (winding[1] - base[1]))
            rows.append((s * np.array(lit.x0, dtype=float), s * np.array(xf), lit.T, rel, s * u, key))
        N = 64 if N is None else N
        if not rows:
            z = np.zeros((0, 4))
            return cls(
                passive,
                N,
                params,
                z,
                z,
                np.zeros(0),
                np.zeros((0, 2), np.int64),
                np.zeros((0, N), np.float32),
                np.zeros((0, 3 if passive == "elbow" else 4)),
            )
        x0, xf, T, w, u, k = zip(*rows)
        return cls(
            passive,
            N,
            params,
            np.array(x0),
            np.array(xf),
            np.array(T),
            np.array(w, dtype=np.int64),
            np.array(u, dtype=np.float32),
            np.array(k),
        )

    def identity(self) -> dict:
        """``{"passive", "N", "entries", "sha256"}``: what a dataset solved with this library records."""
        h = hashlib.sha256()  # of the arrays as :meth:`save` stores them
        for a in (self.keys, self.u, self.x0, self.xf, self.T):
            h.update(np.ascontiguousarray(a, dtype=np.float32).tobytes())
        h.update(np.ascontiguousarray(self.winding, dtype=np.int64).tobytes())
        return {"passive": self.passive, "N": self.N, "entries": len(self), "sha256": h.hexdigest()}

    def save(self, path: str | Path) -> Path:
        """Store as a compressed ``.npz`` (the arrays in float32, the windings as int64)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            passive=self.passive,
            N=self.N,
            params=np.array(list(self.params.to_dict().values())),
            params_names=np.array(list(self.params.to_dict())),
            x0=self.x0.astype(np.float32),
            xf=self.xf.astype(np.float32),
            T=self.T.astype(np.float32),
            winding=self.winding,
            u=self.u,
            keys=self.keys.astype(np.float32),
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> Library:
        """Read a library written by :meth:`save` (``ValueError`` naming the file if it is not one)."""
        try:
            with np.load(path, allow_pickle=False) as z:
                params = ArmParams(**{str(n): float(v) for n, v in zip(z["params_names"], z["params"])})
                return cls(
                    str(z["passive"]),
                    int(z["N"]),
                    params,
                    z["x0"].astype(np.float64),
                    z["xf"].astype(np.float64),
                    z["T"].astype(np.float64),
                    z["winding"].astype(np.int64),
                    z["u"],
                    z["keys"].astype(np.float64),
                )
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"{path}: not an expert library ({exc})") from None


@functools.cache
def default_library(passive: str) -> Library | None:
    """The package's library of ``passive`` (``expert/data/library-<passive>.npz``), None if it is not shipped."""
    path = DATA_DIR / f"library-{passive}.npz"
    return Library.load(path) if path.exists() else None
