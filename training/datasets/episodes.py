"""One dataset episode: a cold expert solve of a task and its replay through ``gym.make(env_id)``.

:func:`make_episode` is the unit of work that :mod:`training.datasets.generate` runs on the process pool or
on Ray.  It returns a plain dict (picklable, no Minari objects), which the parent saves as one record file.

Leaving a task out is never silent; the reasons are:

| reason | meaning |
|--------|---------|
| ``solver_failed`` | ``expert.solve`` (cold, default options) did not converge |
| ``torque_above_max`` | the optimum needs more than the env's ``max_torque`` (the env would clip it) |
| ``replay_failed`` | the replay through the env missed the env's success tolerance |
| ``unreachable`` | the task is not a valid problem for the env (``ValueError`` from the expert) |
| ``timeout`` / ``crash`` / ``error`` | the worker ran past the per-task timeout, died, or raised |
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401 - registers the environments
from expert import Problem, SolverOptions, solve
from training.common.spec import env_spec

__all__ = ["EpisodeJob", "make_episode", "replay_actions", "INFO_KEYS", "LEFT_OUT_REASONS"]

LEFT_OUT_REASONS = ("solver_failed", "torque_above_max", "replay_failed", "unreachable", "timeout", "crash", "error")

INFO_KEYS = ("energy", "time", "final_error", "success", "integration_failed", "overspeed")
"""Per-step infos stored for each episode (``N + 1`` entries, the first from ``reset``): ``energy`` [J] and
``time`` [s] at every step; ``final_error`` ``(4,)`` (NaN before the last step and for free components),
``success``, ``integration_failed`` and ``overspeed`` (False before the last step)."""


@dataclass(frozen=True)
class EpisodeJob:
    """What a worker needs for one task (picklable)."""

    index: int
    """Position of the task in the seeded task stream."""
    task: dict
    """``Task.to_dict()``."""
    env_id: str
    max_torque: float
    seed: int
    """The generation seed (for the random-policy reference return of this task)."""
    solver: dict
    """``expert.SolverOptions`` fields."""


_ENVS: dict = {}

RANDOM_REFERENCE_TASKS = 100
"""Tasks ``index < 100`` also get the return of uniform random actions (``random_return``); Minari's
``ref_min_score`` is its mean over the kept ones among them (Minari's default also averages 100 episodes)."""


def replay_actions(env_id: str, task: dict, actions: np.ndarray, max_torque: float) -> dict[str, Any]:
    """Step ``gym.make(env_id, max_torque=...)`` reset to ``task`` with ``actions`` ``(N, 1)``; the episode's arrays.

    Returns ``observations (N+1, 18) float32``, ``actions``, ``rewards (N,)``, ``terminations``,
    ``truncations`` (bool ``(N,)``) and ``infos`` (dict of ``(N+1, ...)`` arrays, :data:`INFO_KEYS`).
    """
    key = (env_id, float(max_torque))
    env = _ENVS.get(key)
    if env is None:  # one env per worker process and setting (gym.make costs about a millisecond)
        env = _ENVS[key] = gym.make(env_id, max_torque=max_torque)
    obs, info = env.reset(options={"task": task})
    n = actions.shape[0]
    observations = np.empty((n + 1, obs.shape[0]), dtype=np.float32)
    observations[0] = obs
    rewards = np.zeros(n)
    term = np.zeros(n, dtype=bool)
    trunc = np.zeros(n, dtype=bool)
    infos = {"energy": np.zeros(n + 1), "time": np.zeros(n + 1), "final_error": np.full((n + 1, 4), np.nan),
             "success": np.zeros(n + 1, dtype=bool), "integration_failed": np.zeros(n + 1, dtype=bool),
             "overspeed": np.zeros(n + 1, dtype=bool)}
    steps = 0
    for k in range(n):
        obs, r, te, tr, info = env.step(actions[k])
        observations[k + 1] = obs
        rewards[k], term[k], trunc[k] = r, te, tr
        infos["energy"][k + 1] = info["energy"]
        infos["time"][k + 1] = info["time"]
        steps = k + 1
        if te or tr:
            infos["final_error"][k + 1] = info["final_error"]
            for name in ("success", "integration_failed", "overspeed"):
                infos[name][k + 1] = bool(info[name])
            break
    return {"observations": observations[: steps + 1], "actions": actions[:steps], "rewards": rewards[:steps],
            "terminations": term[:steps], "truncations": trunc[:steps],
            "infos": {k: v[: steps + 1] for k, v in infos.items()}}


def _random_return(env_id: str, task: dict, max_torque: float, seed: int, index: int) -> float:
    """Return of uniform random actions on this task (Minari's ``ref_min_score`` is their mean)."""
    rng = np.random.default_rng([seed, index, 1])
    n = int(task["N"])
    actions = rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
    return float(np.sum(replay_actions(env_id, task, actions, max_torque)["rewards"]))


def make_episode(job: EpisodeJob) -> dict[str, Any]:
    """Solve ``job.task`` cold with the expert and replay it through the env (module docstring).

    Returns ``{"index", "kept", "reason", "meta", "arrays"}``; ``arrays`` is None for a left-out task.
    """
    spec = env_spec(job.env_id, max_torque=job.max_torque)
    passive, max_torque = spec.passive, spec.max_torque
    meta: dict[str, Any] = {"index": job.index, "task": job.task}
    try:
        problem = Problem(passive=passive, x0=tuple(job.task["x0"]), xf=tuple(job.task["xf"]), T=job.task["T"],
                          N=job.task["N"], angles=job.task.get("angles", "modulo"))
    except ValueError as exc:
        meta["message"] = str(exc)
        return {"index": job.index, "kept": False, "reason": "unreachable", "meta": meta, "arrays": None}
    sol = solve(problem, options=SolverOptions(**job.solver))
    max_abs_u = float(np.max(np.abs(sol.u))) if np.all(np.isfinite(sol.u)) else math.inf
    meta.update({"J_star": float(sol.cost), "solver_status": int(sol.status), "solver_success": bool(sol.success),
                 "solver_message": sol.message, "how": sol.how, "iterations": int(sol.iterations),
                 "solve_seconds": float(sol.seconds), "max_abs_u": max_abs_u, "winding": list(sol.winding),
                 "literal_target": list(sol.problem.xf)})
    if not sol.success:
        return {"index": job.index, "kept": False, "reason": "solver_failed", "meta": meta, "arrays": None}
    if max_abs_u > max_torque:
        return {"index": job.index, "kept": False, "reason": "torque_above_max", "meta": meta, "arrays": None}
    actions = (sol.u / max_torque).astype(np.float32).reshape(-1, 1)
    arrays = replay_actions(job.env_id, job.task, actions, max_torque)
    infos = arrays["infos"]
    err = infos["final_error"][-1]
    success = bool(infos["success"][-1]) and arrays["actions"].shape[0] == problem.N
    meta.update({"final_error": [None if not math.isfinite(e) else float(e) for e in err],
                 "replay_max_error": float(np.nanmax(np.abs(err))) if np.any(np.isfinite(err)) else math.nan,
                 "success": success, "replay_energy": float(infos["energy"][-1]),
                 "return": float(np.sum(arrays["rewards"])),
                 "random_return": (_random_return(job.env_id, job.task, max_torque, job.seed, job.index)
                                   if job.index < RANDOM_REFERENCE_TASKS else math.nan)})
    if not success:
        return {"index": job.index, "kept": False, "reason": "replay_failed", "meta": meta, "arrays": None}
    return {"index": job.index, "kept": True, "reason": "", "meta": meta, "arrays": arrays}


def meta_json(meta: dict) -> str:
    """Strict JSON of an episode's metadata (non-finite floats as null)."""
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v
    return json.dumps(clean(meta), sort_keys=True)


def job_solver_dict(options: Any = None) -> dict:
    """``SolverOptions`` as a dict (default options when None)."""
    return asdict(SolverOptions() if options is None else options)
