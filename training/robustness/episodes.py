"""Perturbed episodes: an agent, told the nominal tasks, on envs wrapped in a perturbation family at one size.

:func:`run_episodes` makes one env per task, ``perturb(gym.make(env_id), family, size)``
(:mod:`rr_env.perturbations`), resets it with the task and the episode's seed, and steps all of them together:
each step the agent gets the ``(n, 18)`` observations of the n episodes (a finished row keeps its last
observation and gets action 0, as in :func:`training.common.rollout.rollout`) and is held to the evaluator's rules
(:func:`training.common.agent.check_actions`, actions beyond [-1, 1] clipped and counted).  The agent is reset
with the *nominal* tasks and given their optimal references (what it is told), whatever the env runs: another
arm (``mismatch``) or another start (``start``) is the perturbation, deliberately not the agent's to know.

Seeds: the episode of suite task ``i`` has the seed :func:`episode_seed` ``(seed, i)`` in every family, size and
for every agent, so all agents meet the same draws (arms, noise, push steps, offsets), and the sizes of a family
scale the same draws.  At size zero every wrapper is the env itself, so the rows are those of
:func:`training.evaluate.evaluate` on the plain env, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401 - registers the environments
from rr_env import ArmParams, Task
from rr_env.perturbations import perturb
from training.common.agent import check_actions
from training.common.rollout import EpisodeEnd
from training.evaluate import episode_fields

__all__ = ["episode_seed", "Setup", "draw_setups", "run_episodes", "NOMINAL"]

NOMINAL = "nominal"
"""The family name of the unperturbed evaluation (the plain env: size 0 of every family)."""


def episode_seed(seed: int, index: int) -> int:
    """The seed of the perturbed episode of suite task ``index`` in a run of base ``seed`` (module docstring)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


@dataclass(frozen=True)
class Setup:
    """What a perturbed episode runs: the task and arm the env has, beside the task the agent is told."""

    told: Task
    """The nominal task (the agent's)."""
    task: Task
    """The task the env runs (another start for ``start``)."""
    arm: ArmParams
    """The arm the env runs (another arm for ``mismatch``)."""
    drawn: dict
    """Other draws of the episode, JSON-able (``push``: its step and velocity change)."""

    def record(self, nominal_arm: ArmParams) -> dict:
        """The JSON fields of a row that say what differed: ``task`` (the start the env ran) and ``arm`` when they
        are not the nominal ones, and the other draws."""
        out: dict[str, Any] = dict(self.drawn)
        if self.task != self.told:
            out["task"] = self.task.to_dict()
        if self.arm != nominal_arm:
            out["arm"] = self.arm.to_dict()
        return out


def _setup(told: Task, env: gym.Env, info: dict) -> Setup:
    drawn = {}
    if "push" in info:
        drawn["push"] = {
            "step": int(info["push"]["step"]),
            "delta_velocity": [float(v) for v in info["push"]["delta_velocity"]],
        }
    return Setup(told, info["task"], env.unwrapped.params, drawn)


def _make(env_id: str, family: str, size: float, env_kwargs: dict | None) -> gym.Env:
    env = gym.make(env_id, **dict(env_kwargs or {}))
    return env if family == NOMINAL else perturb(env, family, size)


def draw_setups(
    env_id: str, family: str, size: float, tasks: Sequence[Task], seeds: Sequence[int], env_kwargs: dict | None = None
) -> list[Setup]:
    """The setups of the episodes of ``tasks`` with ``seeds`` (one each), without running them: what
    :func:`run_episodes` runs (the same resets)."""
    out = []
    for task, seed in zip(tasks, seeds):
        env = _make(env_id, family, size, env_kwargs)
        _, info = env.reset(seed=int(seed), options={"task": task})
        out.append(_setup(task, env, info))
        env.close()
    return out


def run_episodes(
    agent: Any,
    env_id: str,
    tasks: Sequence[Task],
    references: Sequence[Any],
    family: str,
    size: float,
    seeds: Sequence[int],
    *,
    env_kwargs: dict | None = None,
) -> tuple[list[dict], list[Setup]]:
    """One episode per task (module docstring): ``agent`` told ``tasks`` and their ``references``, each env
    wrapped in ``family`` at ``size`` (:data:`NOMINAL`: the plain env) and reset with its seed.  Returns per task the evaluator's episode fields
    (:func:`training.evaluate.episode_fields`: J, success at 1x / 3x / 10x, errors, clipped steps) with
    ``"seed"``, and the episodes' :class:`Setup`."""
    tasks = list(tasks)
    n = len(tasks)
    if not (len(references) == len(seeds) == n):
        raise ValueError(f"{n} tasks need as many references and seeds, got {len(references)} and {len(seeds)}")
    envs = [_make(env_id, family, size, env_kwargs) for _ in range(n)]
    obs, setups = [], []
    for env, task, seed in zip(envs, tasks, seeds):
        o, info = env.reset(seed=int(seed), options={"task": task})
        obs.append(o)
        setups.append(_setup(task, env, info))
    obs_b = np.stack(obs)
    tolerances = envs[0].unwrapped.config.tolerances
    agent.provide_references(list(references))
    agent.reset(tasks)
    done = np.zeros(n, dtype=bool)
    frozen = obs_b.copy()
    ends: list[EpisodeEnd | None] = [None] * n
    steps = np.zeros(n, dtype=np.int64)
    clipped_steps = np.zeros(n, dtype=np.int64)
    what = f"{type(agent).__name__}.predict"
    for _ in range(max(t.N for t in tasks) + 1):
        if done.all():
            break
        o_in = np.where(done[:, None], frozen, obs_b)
        a = check_actions(agent.predict(o_in, deterministic=True)[0], n, what=what)
        c = getattr(agent, "last_clipped", None)
        clipped = c if isinstance(c, np.ndarray) and c.shape == (n,) else np.abs(a[:, 0]) > 1.0
        clipped_steps[~done & clipped] += 1
        a = np.where(done[:, None], 0.0, np.clip(a, -1.0, 1.0))
        for i in np.flatnonzero(~done).tolist():
            o, _, term, trunc, info = envs[i].step(a[i])
            obs_b[i] = o
            steps[i] += 1
            if term or trunc:
                done[i] = True
                frozen[i] = o
                err = np.asarray(info["final_error"], dtype=np.float64).copy()
                err[~np.asarray(info["fixed"], dtype=bool)] = np.nan
                ends[i] = EpisodeEnd(
                    float(info["energy"]),
                    bool(info["success"]),
                    err,
                    bool(info["overspeed"]),
                    bool(info["integration_failed"]),
                    int(steps[i]),
                )
    for env in envs:
        env.close()
    rows = [
        {**episode_fields(end, tolerances, int(k)), "seed": int(s)}
        for end, k, s in zip(ends, clipped_steps.tolist(), seeds)
    ]
    return rows, setups
