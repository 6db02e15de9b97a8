"""The optimum of a perturbed episode: J* and J*_tol of the task the env ran, on the arm it ran, from its start.

A perturbation that changes the arm (``mismatch``) or the start (``start``) changes the task's optimum; the
others (noise, delay, lag, a push) leave the task and the arm as they were, and the episode's reference is the
held-out suite's stored optimum of the task.  The torque an episode applies is a control of its task on its arm,
so a successful episode never spends less than that reference -- except under a push, the one perturbation that
gives the arm energy from outside: a push along the motion can save torque, and such an episode can spend less
than the unpushed task's optimum (the report counts the successes below J*_tol; in any other family one would be
a reference missed).  For the first kind, :func:`perturbed_reference` solves the true
task on the true arm:

| candidate | J* (exact target) | J*_tol (the env's tolerance box) |
|-----------|-------------------|----------------------------------|
| warm (always) | :func:`expert.resolve` from the nominal task's optimum (the suite's u*, its states and multipliers), from the nominal u*_tol's motion, and from the box optimum found (the exact optimum nearest it) | descents into the box (:func:`training.common.references.tolerance_optimum`, ``cold=False``) from the lowest J*'s controls and from the nominal u*_tol |
| cold (``cold=True``) | the cold default :func:`expert.solve` (multistart over the windings) | the cold box solve (:func:`expert.solve` of the box) |

Each optimum is the lowest successful candidate; the record keeps each candidate's energy, so a cold solve that
finds a lower optimum than the continuation is visible.  J*_tol is replayed on the true arm through the env's own
step (:func:`rr_env.core.replay`): ``replay_success`` says whether the env counts it as a success.  For a small
perturbation the continuation is the optimum (the nominal optimum moves continuously with the arm and the start);
for a large one it is a local optimum, which a cold solve (``cold_references``) may undercut: on the passive elbow
the box descents from the two starts already differ by factors of 2-20 at start offsets of 0.3 rad and 0.3 rad/s.
A cold solve costs 1-3 s per passive-shoulder task and 10-30 s per passive-elbow task on one core, the warm
candidates milliseconds for J* and 0.2-40 s for J*_tol (the descents, SLSQP in the 64 controls).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from expert import Problem, Solution, resolve, solve
from expert.solution import guess_from_controls
from rr_env import ArmParams, Task
from rr_env.core import EnvConfig, replay
from training.common.references import OptimalReference, solution_from_reference, tolerance_optimum

__all__ = ["perturbed_reference", "reference_key", "REFERENCE_VERSION"]

REFERENCE_VERSION = 2
"""Version of :func:`perturbed_reference` (part of a journal entry's hash: an optimum of another version is solved
again): 2 adds the exact warm starts from the nominal u*_tol and from the box optimum."""


def reference_key(env_id: str, family: str, size: float, index: int) -> str:
    """The key of a perturbed episode's reference: its env, family, size and suite task (the draws are the
    episode seed's, shared by every agent)."""
    return f"{env_id}|{family}|{float(size)!r}|{int(index)}"


def _lowest(candidates: Sequence[tuple[str, Solution]]) -> tuple[str, Solution] | None:
    ok = [(how, s) for how, s in candidates if s.success and np.all(np.isfinite(s.u))]
    return min(ok, key=lambda c: c[1].cost) if ok else None


def _exact_warm(exact: Problem, guess: Solution) -> Solution:
    try:
        return resolve(exact, guess)
    except ValueError as exc:  # a guess the solver cannot start from: that candidate fails
        return dataclasses.replace(guess, success=False, message=str(exc))


def perturbed_reference(
    task: Task,
    passive: str,
    params: ArmParams,
    nominal: OptimalReference,
    *,
    tolerances: Sequence[float],
    max_torque: float,
    cold: bool,
) -> dict[str, Any]:
    """J* and J*_tol of ``task`` (the start the env ran) on the arm ``params`` (module docstring), continued from
    ``nominal`` (the suite's reference of the task the agent was told, of the default arm).

    Returns ``{"J_star", "J_star_tol", "success", "how", "how_tol", "candidates", "candidates_tol",
    "replay_success", "peak_torque", "seconds"}`` (``success`` False and None energies when no candidate
    succeeds)."""
    t0 = time.perf_counter()
    exact = Problem.from_task(task, passive, params)
    nom = solution_from_reference(nominal, passive)
    has_tol = nominal.u_star_tol is not None and np.size(nominal.u_star_tol) == task.N
    candidates: list[tuple[str, Solution]] = [("warm", _exact_warm(exact, dataclasses.replace(nom, problem=exact)))]
    if has_tol:
        candidates.append(("warm-from-box", _exact_warm(exact, guess_from_controls(exact, nominal.u_star_tol))))
    if cold:
        candidates.append(("cold", solve(exact)))
    best = _lowest(candidates)
    out: dict[str, Any] = {
        "J_star": None,
        "J_star_tol": None,
        "success": False,
        "how": None,
        "how_tol": None,
        "candidates": {},
        "candidates_tol": {},
        "replay_success": None,
        "peak_torque": None,
    }
    if best is None:
        out["candidates"] = {how: None for how, _ in candidates}
        out["seconds"] = round(time.perf_counter() - t0, 3)
        return out
    starts = [np.asarray(best[1].u, dtype=np.float64)]
    if has_tol:
        starts.append(np.asarray(nominal.u_star_tol, dtype=np.float64))
    tol_candidates = [
        (
            "warm",
            tolerance_optimum(
                task, passive, tolerances, starts=starts, max_torque=max_torque, params=params, cold=False
            ),
        )
    ]
    if cold:
        tol_candidates.append(
            ("cold", tolerance_optimum(task, passive, tolerances, max_torque=max_torque, params=params))
        )
    best_tol = _lowest(tol_candidates)
    if best_tol is not None:  # the exact optimum nearest the box's: another candidate of J*, cheap
        candidates.append(
            ("warm-from-box-optimum", _exact_warm(exact, guess_from_controls(exact, np.asarray(best_tol[1].u))))
        )
        best = _lowest(candidates)
    how, sol = best
    out.update(
        {
            "J_star": float(sol.cost),
            "how": how,
            "success": best_tol is not None,
            "candidates": {h: (float(c.cost) if c.success else None) for h, c in candidates},
            "candidates_tol": {h: (float(c.cost) if c.success else None) for h, c in tol_candidates},
        }
    )
    if best_tol is not None:
        how_tol, box = best_tol
        u = np.asarray(box.u, dtype=np.float64)
        cfg = EnvConfig(
            passive=passive,
            params=params,
            max_torque=max_torque,
            angle_tol=float(tolerances[0]),
            velocity_tol=float(tolerances[2]),
        )
        run = replay(cfg, task, u / max_torque)
        out.update(
            {
                "J_star_tol": float(box.cost),
                "how_tol": how_tol,
                "replay_success": bool(run.success),
                "peak_torque": float(np.max(np.abs(u))) if u.size else 0.0,
            }
        )
    out["seconds"] = round(time.perf_counter() - t0, 3)
    return out
