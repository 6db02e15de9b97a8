"""The optimum of a task: its energy J*, controls u* and full :class:`expert.Solution`, solved cold once and cached;
and the optimum of the task the env scores, J*_tol, the least energy over the env's tolerance box.

| name | what |
|------|------|
| :class:`OptimalReference` | one task's cold expert solve: ``J_star`` [J], ``u_star`` ``(N,)`` [N m], outcome, winding; ``J_star_tol``, ``u_star_tol`` and the ``tolerances`` of the box |
| :func:`solve_cold` | the cold default ``expert.solve`` of a task (and of its tolerance box) as an :class:`OptimalReference` |
| :func:`tolerance_optimum` | J*_tol of a task: the cold box solve and descents from given exact optima, the lowest |
| :func:`optimal_references` | :func:`solve_cold` of many tasks, cached by :func:`task_key` in ``cache_dir`` |
| :func:`solution_from_reference` | the full ``expert.Solution`` (states, multipliers) of a reference known by its u* |

**Two optima.**  ``J_star`` is the optimum of reaching the target exactly (its angles modulo 2 pi); the env counts
any final state within its tolerances as a success, and landing short of the target is cheaper than landing on it
(the passive elbow's second-order nonholonomy: an exact final state is dear, a near one cheap).  ``J_star_tol``
is the least energy of any motion the env counts as a success (:mod:`expert.variants.tolerance`, a hair inside
the box so that the env's own test accepts its replay).  An agent's J / J_star_tol is at least 1 up to that
margin (1e-8 relative); J / J_star can be far below 1.

The held-out suites (:mod:`training.suites`) store their references; the datasets record J* per episode;
every other task list gets J* here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from expert import Problem, Solution, SolverOptions, resolve, solve
from expert.solution import guess_from_controls
from rr_env import ArmParams, Task, integrators
from training.common.io import atomic_write_bytes
from training.common.spec import env_config, passive_of

__all__ = [
    "OptimalReference",
    "BELOW_OPTIMUM",
    "solve_cold",
    "tolerance_optimum",
    "optimal_references",
    "solution_from_reference",
    "task_key",
    "JSTAR_VERSION",
    "DEFAULT_CACHE",
]

JSTAR_VERSION = 4
"""Version of the J* computation, part of :func:`task_key` (so cached references of another one are not reused):
4 adds J*_tol."""

BELOW_OPTIMUM = 1e-6
"""A successful episode with J / J*_tol below ``1 - BELOW_OPTIMUM`` beats the optimum of the task the env scores: a
wrong J*_tol, never expected (the evaluators count them; the box's own margin costs 1e-8 relative)."""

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
    """Whole turns added to the task's target angles by the optimum (:mod:`expert.variants.windings`)."""
    J_star_tol: float | None = None
    """The least energy over the env's tolerance box [J] (module docstring; None: not computed)."""
    u_star_tol: np.ndarray | None = None
    """Its controls ``(N,)`` [N m]."""
    tolerances: tuple[float, float, float, float] | None = None
    """The box's half-widths (the env's ``EnvConfig.tolerances``) that ``J_star_tol`` is the optimum of."""


def task_key(task: Task, passive: str, tolerances: Sequence[float] | None = None) -> str:
    """A stable hash of (passive, task, tolerances, :data:`JSTAR_VERSION`) used as cache key."""
    blob = json.dumps(
        {
            "passive": passive,
            "jstar": JSTAR_VERSION,
            **task.to_dict(),
            "tolerances": None if tolerances is None else [float(v) for v in tolerances],
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:20]


def tolerance_optimum(
    task: Task,
    passive: str,
    tolerances: Sequence[float],
    starts: Sequence[np.ndarray] = (),
    max_torque: float | None = None,
    params: ArmParams | None = None,
    cold: bool = True,
) -> Solution:
    """J*_tol of ``task`` (for the arm ``params``, default the paper's): the lowest of the cold :func:`expert.solve`
    of its tolerance box and of warm descents into the box from each of ``starts`` (controls [N m] of the task,
    e.g. a stored exact optimum lower than the cold solve's, or an agent's successful episode).  With
    ``max_torque``, an optimum whose peak torque exceeds it is solved again with that torque limit (the env clips
    there).  ``cold=False``: the descents from ``starts`` only (at least one).  A failed box solve: the Solution
    says so."""
    box = Problem.from_task(task, passive, params, tolerance=tuple(float(v) for v in tolerances))
    if not cold and not len(starts):
        raise ValueError("tolerance_optimum with cold=False needs at least one start")
    best = solve(box) if cold else None
    for u in starts:
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (task.N,) or not np.all(np.isfinite(u)):
            raise ValueError(f"a start's controls must be {task.N} finite numbers, got shape {u.shape}")
        warm = resolve(box, guess_from_controls(box.exact(), u))  # in the box of the winding it ends nearest
        if best is None or (warm.success and (not best.success or warm.cost < best.cost)):
            best = warm
    if best.success and max_torque is not None and float(np.max(np.abs(best.u))) > max_torque:
        limited = dataclasses.replace(box, max_torque=float(max_torque))
        best = resolve(limited, best) if best.success else solve(limited)
    return best


def solve_cold(
    task: Task,
    passive: str,
    tolerances: Sequence[float] | None = None,
    max_torque: float | None = None,
    params: ArmParams | None = None,
) -> OptimalReference:
    """The cold default :func:`expert.solve` of ``task`` for the ``passive`` joint (of the arm ``params``, default
    the paper's); with ``tolerances`` (the env's ``EnvConfig.tolerances``) also J*_tol (:func:`tolerance_optimum`,
    from the exact optimum too)."""
    sol = solve(Problem.from_task(task, passive, params))
    u = np.asarray(sol.u, dtype=np.float64)
    peak = float(np.max(np.abs(u))) if u.size else 0.0
    J_tol, u_tol = None, None
    if tolerances is not None and sol.success:
        box = tolerance_optimum(task, passive, tolerances, starts=[u], max_torque=max_torque, params=params)
        if box.success:
            J_tol, u_tol = float(box.cost), np.asarray(box.u, dtype=np.float64)
    return OptimalReference(
        task,
        float(sol.cost),
        u,
        bool(sol.success),
        peak,
        sol.message,
        tuple(sol.winding),
        J_tol,
        u_tol,
        None if tolerances is None else tuple(float(v) for v in tolerances),
    )


def optimal_references(
    tasks: Sequence[Task],
    env_id: str,
    cache_dir: Path | str | None = DEFAULT_CACHE,
    progress: bool = False,
    env_kwargs: dict | None = None,
) -> list[OptimalReference]:
    """Cold expert solves of ``tasks`` for ``env_id`` (made with ``env_kwargs``), J* and J*_tol of its tolerance box,
    cached as ``<cache_dir>/<task_key>.npz`` (None: no cache)."""
    passive = passive_of(env_id)
    config = env_config(env_id, **dict(env_kwargs or {}))
    tol = tuple(float(v) for v in config.tolerances)
    cache = None if cache_dir is None else Path(cache_dir)
    out = []
    for task in tqdm(tasks, desc="J*, J*_tol (cold solves)", disable=not progress):
        path = None if cache is None else cache / f"{task_key(task, passive, tol)}.npz"
        if path is not None and path.exists():
            z = np.load(path)
            has_tol = bool(z["has_tol"])
            out.append(
                OptimalReference(
                    task,
                    float(z["J_star"]),
                    z["u_star"],
                    bool(z["success"]),
                    float(z["peak"]),
                    winding=tuple(int(k) for k in z["winding"]),
                    J_star_tol=float(z["J_star_tol"]) if has_tol else None,
                    u_star_tol=z["u_star_tol"] if has_tol else None,
                    tolerances=tol,
                )
            )
            continue
        ref = solve_cold(task, passive, tol, max_torque=config.max_torque)
        if path is not None:
            buf = io.BytesIO()
            has_tol = ref.J_star_tol is not None
            np.savez(
                buf,
                J_star=ref.J_star,
                u_star=ref.u_star,
                success=ref.success,
                peak=ref.peak_torque,
                winding=np.array(ref.winding),
                has_tol=has_tol,
                J_star_tol=ref.J_star_tol if has_tol else np.nan,
                u_star_tol=ref.u_star_tol if has_tol else np.zeros(0),
            )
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
        lit = Problem.from_task(task.literal(ref.winding), passive) if task.angles == "modulo" else p
        guess = guess_from_controls(lit, u, x)
        sol = solve(p, guess=guess, options=SolverOptions(fallback=False))
        if sol.success and abs(sol.cost - ref.J_star) <= 1e-6 * max(1.0, abs(ref.J_star)):
            return sol
    return solve(p)
