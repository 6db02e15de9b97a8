"""The optimum of a task: its energy J*, controls u* and full :class:`expert.Solution`, solved cold once and cached.

| name | what |
|------|------|
| :class:`OptimalReference` | one task's cold expert solve: ``J_star`` [J], ``u_star`` ``(N,)`` [N m], outcome, winding |
| :func:`solve_cold` | the cold default ``expert.solve`` of a task as an :class:`OptimalReference` |
| :func:`optimal_references` | :func:`solve_cold` of many tasks, cached by :func:`task_key` in ``cache_dir`` |
| :func:`solution_from_reference` | the full ``expert.Solution`` (states, multipliers) of a reference known by its u* |

The held-out suites (:mod:`training.suites`) store their references; the datasets record J* per episode;
every other task list gets J* here.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from expert import Problem, Solution, SolverOptions, solve
from rr_env import ArmParams, Task, integrators
from training.common.io import atomic_write_bytes
from training.common.spec import passive_of

__all__ = ["OptimalReference", "solve_cold", "optimal_references", "solution_from_reference", "task_key",
           "JSTAR_VERSION", "DEFAULT_CACHE"]

JSTAR_VERSION = 3
"""Version of the J* computation, part of :func:`task_key` (so cached references of another one are not reused)."""

DEFAULT_CACHE = Path(os.environ.get("RR_JSTAR_CACHE", Path.home() / ".cache" / "rr-underactuated" / "jstar"))
"""Where :func:`optimal_references` caches cold solves (override with ``RR_JSTAR_CACHE``)."""


@dataclass(frozen=True, eq=False)
class OptimalReference:
    """The cold expert solve of one task: ``J_star`` [J], controls ``u_star`` ``(N,)`` [N m], and its outcome."""

    task: Task
    J_star: float
    u_star: np.ndarray
    success: bool
    peak_torque: float
    message: str = ""
    winding: tuple[int, int] = (0, 0)
    """Whole turns added to the task's target angles by the optimum (:mod:`expert.windings`)."""


def task_key(task: Task, passive: str) -> str:
    """A stable hash of (passive, task, :data:`JSTAR_VERSION`) used as cache key."""
    blob = json.dumps({"passive": passive, "jstar": JSTAR_VERSION, **task.to_dict()}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:20]


def solve_cold(task: Task, passive: str) -> OptimalReference:
    """The cold default :func:`expert.solve` of ``task`` for the ``passive`` joint."""
    sol = solve(Problem.from_task(task, passive))
    u = np.asarray(sol.u, dtype=np.float64)
    peak = float(np.max(np.abs(u))) if u.size else 0.0
    return OptimalReference(task, float(sol.cost), u, bool(sol.success), peak, sol.message, tuple(sol.winding))


def optimal_references(
    tasks: Sequence[Task], env_id: str, cache_dir: Path | str | None = DEFAULT_CACHE, progress: bool = False,
) -> list[OptimalReference]:
    """Cold expert solves of ``tasks`` for ``env_id``, cached as ``<cache_dir>/<task_key>.npz`` (None: no cache)."""
    passive = passive_of(env_id)
    cache = None if cache_dir is None else Path(cache_dir)
    out = []
    for task in tqdm(tasks, desc="J* (cold solves)", disable=not progress):
        path = None if cache is None else cache / f"{task_key(task, passive)}.npz"
        if path is not None and path.exists():
            z = np.load(path)
            out.append(OptimalReference(task, float(z["J_star"]), z["u_star"], bool(z["success"]), float(z["peak"]),
                                        winding=tuple(int(k) for k in z["winding"])))
            continue
        ref = solve_cold(task, passive)
        if path is not None:
            buf = io.BytesIO()
            np.savez(buf, J_star=ref.J_star, u_star=ref.u_star, success=ref.success, peak=ref.peak_torque,
                     winding=np.array(ref.winding))
            atomic_write_bytes(path, buf.getvalue(), durable=False)
        out.append(ref)
    return out


def solution_from_reference(ref: OptimalReference, passive: str) -> Solution:
    """The full :class:`expert.Solution` (states, multipliers) of a reference known only by its controls u*.

    The states are the env's rollout of u*; the multipliers are found by a warm solve started there (the
    primal is already optimal, so Newton only fills in the multipliers: about 10 ms for a shoulder task).  The
    result is accepted only if it reproduces J* to 1e-6 relative; otherwise the task is solved cold.  This is
    how the closed-loop expert gets the suites' and datasets' optima without a second multistart.
    """
    task = ref.task
    p = Problem.from_task(task, passive)
    u = np.asarray(ref.u_star, dtype=np.float64)
    if u.shape == (task.N,) and np.all(np.isfinite(u)):
        x = integrators.rollout(ArmParams(), passive, np.array(task.x0), u, task.dt)
        lam = np.zeros((task.N, 4))
        lam[:, 0 if passive == "elbow" else 1] = 2.0 * u  # the actuated row's multiplier is 2 u
        lit = Problem.from_task(task.literal(ref.winding), passive) if task.angles == "modulo" else p
        guess = Solution(problem=lit, t=p.t, x=x, u=u, cost=float(p.h * np.sum(u * u)), success=True, status=0,
                         message="", iterations=0, residual_norm=0.0, residual_history=(),
                         multipliers=np.zeros((task.N + 1, 4)), lam=lam, implied=lit.implied, implied_error=(),
                         how="from stored controls", winding=tuple(ref.winding))
        sol = solve(p, guess=guess, options=SolverOptions(fallback=False))
        if sol.success and abs(sol.cost - ref.J_star) <= 1e-6 * max(1.0, abs(ref.J_star)):
            return sol
    return solve(p)
