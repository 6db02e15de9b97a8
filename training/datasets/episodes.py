"""One dataset episode: a cold expert solve of a task and its replay through the env (``gym.make(env_id)``'s own
core, :func:`rr_env.core.replay`: bit for bit its ``reset`` and ``step``, in one compiled call).

:func:`make_episode` is the unit of work that :mod:`training.datasets.generate` runs on the process pool or
on Ray.  It returns a plain dict (picklable, no Minari objects), saved as one record file (by the local
worker itself, or by the parent for Ray).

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
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401 - registers the environments
from expert import Problem, SolverOptions, solve
from rr_env import core
from rr_env.envs import coerce_task

__all__ = ["EpisodeJob", "make_episode", "replay_actions", "INFO_KEYS", "LEFT_OUT_REASONS"]

LEFT_OUT_REASONS = ("solver_failed", "torque_above_max", "replay_failed", "unreachable", "timeout", "crash", "error")

INFO_KEYS = ("energy", "time", "final_error", "success", "is_success", "integration_failed", "overspeed")
"""Per-step infos stored for each episode (``N + 1`` entries, the first from ``reset``): ``energy`` [J] and
``time`` [s] at every step; ``final_error`` ``(4,)`` (NaN before the last step and for free components),
``success``, ``is_success`` (the same flag under the key SB3 reads, as the env's info), ``integration_failed``
and ``overspeed`` (False before the last step).  Records and datasets of metadata version 1 have no
``is_success`` (:func:`training.datasets.storage.read_record` derives it from ``success``)."""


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
    """``expert.SolverOptions.to_dict()``."""


_ENVS: dict = {}

RANDOM_REFERENCE_TASKS = 100
"""Tasks ``index < 100`` also get the return of uniform random actions (``random_return``; its mean is the
``.npz`` metadata's ``random_return_mean``)."""


def _env(env_id: str, max_torque: float | None):
    """The unwrapped ``gym.make(env_id, max_torque=max_torque)`` of this worker process (made once per setting:
    it costs about a millisecond), for its config and task checks."""
    key = (env_id, max_torque)
    env = _ENVS.get(key)
    if env is None:
        env = _ENVS[key] = gym.make(env_id, **({} if max_torque is None else {"max_torque": max_torque})).unwrapped
    return env


def replay_actions(env_id: str, task: dict, actions: np.ndarray, max_torque: float) -> dict[str, Any]:
    """The episode of ``gym.make(env_id, max_torque=...)`` reset to ``task`` and stepped with ``actions``
    ``(N, 1)``, as arrays.

    The env's own core replays it in one compiled call (:func:`rr_env.core.replay`, bit for bit the env's
    ``reset`` and ``step``; tests/training/test_datasets.py compares them).  Returns ``observations (N+1, 18)
    float32``, ``actions``, ``rewards (N,)``, ``terminations``, ``truncations`` (bool ``(N,)``) and ``infos``
    (dict of ``(N+1, ...)`` arrays, :data:`INFO_KEYS`).
    """
    env = _env(env_id, max_torque)
    r = core.replay(env.config, coerce_task(task, env.passive, env.params), actions)
    steps = r.steps
    infos = {
        "energy": r.energy,
        "time": r.time,
        "final_error": np.full((steps + 1, 4), np.nan),
        "success": np.zeros(steps + 1, dtype=bool),
        "integration_failed": np.zeros(steps + 1, dtype=bool),
        "overspeed": np.zeros(steps + 1, dtype=bool),
    }
    term = np.zeros(steps, dtype=bool)
    if r.terminated:
        term[-1] = True
        infos["final_error"][-1] = r.final_error
        infos["success"][-1], infos["integration_failed"][-1], infos["overspeed"][-1] = (
            r.success,
            r.integration_failed,
            r.overspeed,
        )
    infos["is_success"] = infos["success"].copy()  # the env's info["is_success"] (SB3's key)
    return {
        "observations": r.observations,
        "actions": actions[:steps],
        "rewards": r.rewards,
        "terminations": term,
        "truncations": np.zeros(steps, dtype=bool),
        "infos": infos,
    }


def _random_return(env_id: str, task: dict, max_torque: float, seed: int, index: int) -> float:
    """Return of uniform random actions on this task (for comparison: ``random_return_mean``)."""
    rng = np.random.default_rng([seed, index, 1])
    n = int(task["N"])
    actions = rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
    return float(np.sum(replay_actions(env_id, task, actions, max_torque)["rewards"]))


def make_episode(job: EpisodeJob) -> dict[str, Any]:
    """Solve ``job.task`` cold with the expert and replay it through the env (module docstring).

    Returns ``{"index", "kept", "reason", "meta", "arrays"}``; ``arrays`` is None for a left-out task.
    """
    config = _env(job.env_id, job.max_torque).config
    passive, max_torque = config.passive, config.max_torque
    meta: dict[str, Any] = {"index": job.index, "task": job.task}
    try:
        problem = Problem(
            passive=passive,
            x0=tuple(job.task["x0"]),
            xf=tuple(job.task["xf"]),
            T=job.task["T"],
            N=job.task["N"],
            angles=job.task.get("angles", "modulo"),
        )
    except ValueError as exc:
        meta["message"] = str(exc)
        return {"index": job.index, "kept": False, "reason": "unreachable", "meta": meta, "arrays": None}
    sol = solve(problem, options=SolverOptions.from_dict(job.solver))
    max_abs_u = float(np.max(np.abs(sol.u))) if np.all(np.isfinite(sol.u)) else math.inf
    meta.update(
        {
            "J_star": float(sol.cost),
            "solver_status": int(sol.status),
            "solver_success": bool(sol.success),
            "solver_message": sol.message,
            "how": sol.how,
            "iterations": int(sol.iterations),
            "solve_seconds": float(sol.seconds),
            "max_abs_u": max_abs_u,
            "winding": list(sol.winding),
            "literal_target": list(sol.problem.xf),
        }
    )
    if not sol.success:
        return {"index": job.index, "kept": False, "reason": "solver_failed", "meta": meta, "arrays": None}
    if max_abs_u > max_torque:
        return {"index": job.index, "kept": False, "reason": "torque_above_max", "meta": meta, "arrays": None}
    actions = (sol.u / max_torque).astype(np.float32).reshape(-1, 1)
    arrays = replay_actions(job.env_id, job.task, actions, max_torque)
    infos = arrays["infos"]
    err = infos["final_error"][-1]
    success = bool(infos["success"][-1]) and arrays["actions"].shape[0] == problem.N
    meta.update(
        {
            "final_error": [None if not math.isfinite(e) else float(e) for e in err],
            "replay_max_error": float(np.nanmax(np.abs(err))) if np.any(np.isfinite(err)) else math.nan,
            "success": success,
            "replay_energy": float(infos["energy"][-1]),
            "return": float(np.sum(arrays["rewards"])),
            "random_return": (
                _random_return(job.env_id, job.task, max_torque, job.seed, job.index)
                if job.index < RANDOM_REFERENCE_TASKS
                else math.nan
            ),
        }
    )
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
    """``SolverOptions`` as datasets record it (``SolverOptions.to_dict``; default options when None)."""
    return (SolverOptions() if options is None else options).to_dict()
