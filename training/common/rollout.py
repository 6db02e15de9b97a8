"""Episodes of the natively batched vector env, one per task: the loop the evaluator and the data collection share.

:func:`rollout` runs ``n`` tasks at once on ``gym.make_vec(env_id, num_envs=n,
vectorization_mode="vector_entry_point", **env_kwargs)``.  Each step, ``act(obs)`` gives the actions of every row;
a row whose episode has ended keeps its last observation and gets action 0 (the env is not reset: each row is
exactly one episode).  The end of each episode is returned as an :class:`EpisodeEnd`.

:func:`collect` rolls out the mixture ``beta * oracle + (1 - beta) * actor`` and labels every visited state with
the oracle's action (DAgger's data; with ``beta = 1`` and the open-loop expert, the demonstrations themselves).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401 - registers the environments
from rr_env import Task
from rr_env.core import EnvConfig
from training.common.demonstrations import Demonstrations
from training.common.spec import EnvSpec, bare_env_id

__all__ = ["EpisodeEnd", "Rollout", "StepCallback", "rollout", "collect"]


@dataclass(frozen=True)
class EpisodeEnd:
    """How one episode ended (the env's final ``info``)."""

    energy: float
    """``info["energy"]``: the energy spent [J]."""
    success: bool
    """``info["success"]``: every fixed component within its tolerance, no overspeed or integration failure."""
    final_error: np.ndarray
    """``(4,)`` x(T) - xf, angles wrapped; NaN for free (or implied) components."""
    overspeed: bool
    integration_failed: bool
    steps: int
    """Control steps taken."""

    def scaled_error(self, tolerances: Sequence[float]) -> float:
        """max_i |e_i| / tol_i over the fixed components (free ones count 0): the tolerance multiple this episode
        would need; inf after an overspeed or an integration failure."""
        if self.overspeed or self.integration_failed:
            return math.inf
        err = self.final_error
        return float(np.max(np.where(np.isnan(err), 0.0, np.abs(err) / np.asarray(tolerances, dtype=np.float64))))


@dataclass
class Rollout:
    """What :func:`rollout` returns."""

    ends: list[EpisodeEnd]
    config: EnvConfig
    """The env's settings (tolerances, ``max_torque``, ...)."""
    states: list[np.ndarray] | None = None
    """With ``record``: per task the states ``(steps + 1, 4)``."""
    torques: list[np.ndarray] | None = None
    """With ``record``: per task the torques ``(steps,)`` [N m] the env applied."""


StepCallback = Callable[[np.ndarray, np.ndarray, np.ndarray], None]
"""``on_step(obs, actions, active)`` before each step: the observations ``(n, 18)`` acted on, the actions
``(n, 1)`` sent and the mask ``(n,)`` of the rows still running."""


def rollout(
    env_id: str,
    tasks: Sequence[Task],
    act: Callable[[np.ndarray], np.ndarray],
    *,
    env_kwargs: dict | None = None,
    record: bool = False,
    on_step: StepCallback | None = None,
) -> Rollout:
    """One episode of every task on the batched vector env (module docstring); ``act(obs (n, 18)) -> (n, 1)``."""
    tasks = list(tasks)
    n = len(tasks)
    venv = gym.make_vec(
        bare_env_id(env_id), num_envs=n, vectorization_mode="vector_entry_point", **dict(env_kwargs or {})
    )
    base = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    config: EnvConfig = base.config
    obs, _ = venv.reset(options={"tasks": tasks})
    done = np.zeros(n, dtype=bool)
    ends: list[EpisodeEnd | None] = [None] * n
    xs = [[s.copy()] for s in base.states] if record else None
    us: list[list[float]] | None = [[] for _ in range(n)] if record else None
    frozen = obs.copy()
    steps = np.zeros(n, dtype=np.int64)
    for _ in range(max(t.N for t in tasks) + 1):
        if done.all():
            break
        o_in = np.where(done[:, None], frozen, obs)
        a = np.where(done[:, None], 0.0, np.asarray(act(o_in), dtype=np.float64).reshape(n, 1))
        if on_step is not None:
            on_step(o_in, a, ~done)
        obs, _, term, trunc, info = venv.step(a)
        states = base.states if record else None
        steps[~done] += 1
        for i in np.flatnonzero(~done).tolist():
            if record:
                xs[i].append(states[i].copy())
                us[i].append(float(np.clip(a[i, 0], -1, 1) * config.max_torque))
            if term[i] or trunc[i]:
                done[i] = True
                frozen[i] = obs[i]
                err = np.asarray(info["final_error"][i], dtype=np.float64).copy()
                err[~np.asarray(info["fixed"][i], dtype=bool)] = np.nan  # free (or implied) components: no error
                ends[i] = EpisodeEnd(
                    float(info["energy"][i]),
                    bool(info["success"][i]),
                    err,
                    bool(info["overspeed"][i]),
                    bool(info["integration_failed"][i]),
                    int(steps[i]),
                )
    venv.close()
    return Rollout(
        ends,
        config,
        None if xs is None else [np.array(x) for x in xs],
        None if us is None else [np.array(u) for u in us],
    )


def collect(
    env_id: str | EnvSpec,
    tasks: Sequence[Task],
    actor: Any,
    oracle: Any,
    beta: float,
    references: Sequence[Any] | None = None,
    rng: np.random.Generator | None = None,
    trusted_only: bool = False,
    action_noise: float = 0.0,
    in_class_only: bool = False,
) -> Demonstrations:
    """Roll out ``beta * oracle + (1 - beta) * actor`` on ``tasks`` (batched) and label every state with the oracle.

    ``env_id`` may be an :class:`EnvSpec` (the env is then made with its ``max_torque``).  Per step each row
    takes the oracle's action with probability ``beta`` (``rng``); with ``action_noise`` > 0 the env executes it
    plus Gaussian noise of that standard deviation (in actions, i.e. a fraction of ``max_torque``; clipped to
    [-1, 1]) while the label stays the oracle's action: DART's noise-injected rollouts (Laskey et al. 2017).  Returns the visited observations with the
    oracle's actions (with ``trusted_only``, only where the oracle's ``last_trusted`` flag is set; with
    ``in_class_only``, only where its ``last_in_class`` flag is set: the label's motion in the homotopy class of the
    task's optimum, :class:`training.agents.experts.ResolvingExpertAgent`), episode by
    episode in time order; ``source`` holds the rollouts' success rate, the fraction of steps the oracle acted
    and the fraction of labels kept; ``spec`` is the env's.
    """
    spec = env_id if isinstance(env_id, EnvSpec) else None
    bare = spec.env_id if spec is not None else bare_env_id(env_id)
    rng = np.random.default_rng(0) if rng is None else rng
    tasks = list(tasks)
    n = len(tasks)
    for ag in {id(actor): actor, id(oracle): oracle}.values():
        if references is not None:
            ag.provide_references(list(references))
        ag.reset(tasks)
    O, A, E = [], [], []
    counts = {"expert": 0, "total": 0, "labels": 0}
    last: dict[str, np.ndarray] = {}

    if not action_noise >= 0.0:
        raise ValueError(f"action_noise must be >= 0, got {action_noise!r}")

    def act(o_in: np.ndarray) -> np.ndarray:
        a_o, _ = oracle.predict(o_in)
        use = rng.random(n) < beta
        last["oracle"], last["use"] = a_o, use
        if actor is oracle or use.all():
            a = a_o
        else:
            a_l, _ = actor.predict(o_in)
            a = np.where(use[:, None], a_o, a_l)
        if action_noise > 0.0:
            a = np.clip(a + rng.normal(0.0, action_noise, size=np.shape(a)), -1.0, 1.0)
        return a

    def on_step(o_in: np.ndarray, _a: np.ndarray, active: np.ndarray) -> None:
        rows = np.flatnonzero(active)
        labelled = rows
        trusted = getattr(oracle, "last_trusted", None)
        if trusted_only and trusted is not None and len(trusted) == n:
            labelled = rows[trusted[rows]]
        in_class = getattr(oracle, "last_in_class", None)
        if in_class_only and in_class is not None and len(in_class) == n:
            labelled = labelled[in_class[labelled]]
        counts["labels"] += len(labelled)
        O.append(o_in[labelled])
        A.append(last["oracle"][labelled])
        E.append(labelled)
        counts["expert"] += int(last["use"][rows].sum())
        counts["total"] += len(rows)

    kwargs = spec.env_kwargs() if spec is not None else {}
    out = rollout(bare, tasks, act, env_kwargs=kwargs, on_step=on_step)
    success = np.array([e is not None and e.success for e in out.ends])
    E_all = np.concatenate(E)
    order = np.argsort(E_all, kind="stable")  # episode by episode, in time order
    total = max(1, counts["total"])
    return Demonstrations(
        np.concatenate(O)[order],
        np.concatenate(A)[order],
        E_all[order],
        {
            "rollout_success": float(success.mean()),
            "beta": beta,
            "action_noise": action_noise,
            "expert_step_fraction": counts["expert"] / total,
            "episodes": n,
            "label_fraction": counts["labels"] / total,
        },
        EnvSpec.from_config(bare, out.config, None if spec is None else spec.N),
    )
