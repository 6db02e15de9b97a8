"""Replay a torque-limited expert solution through the Gymnasium environment (the torque limit's acceptance check).

    from benchmarks.limits_check import replay_in_env
    r = replay_in_env(sol)          # sol = solve(Problem(..., max_torque=400)); env max_torque = the same limit
    r.final_error, r.max_action, r.energy, r.ok

The actions are ``u / max_torque`` as float64 (the env's action space is float32, which would round the
torque at ~6e-8 relative), so ``|action| <= 1`` is exactly the torque limit, and the env integrates with the
implicit midpoint rule the expert's dynamics rows are.  :func:`limited_solver` is the ``solve`` callable of
``python -m benchmarks.expert_suite --max-torque U``: a solve with the limit whose success additionally requires this
replay (to 1e-6 on the imposed target components, ``|action| <= 1 + 1e-9``).

The env refines a step whose angle change exceeds ``max_step_angle`` (1 rad by default), which departs from the
expert's grid; at the sampler's N = 64 that never happens, but coarse grids (N = 16 for problem 1) do trigger it
and then the replay misses the target.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import gymnasium as gym
import numpy as np

import rr_env
from expert import Problem, Solution, solve

__all__ = ["EnvReplay", "replay_in_env", "limited_solver"]


class EnvReplay(NamedTuple):
    final_error: float
    """Max deviation of the env's final state from the target over the components the solver imposes."""
    max_action: float
    """Largest |action| sent (``|u| / max_torque``)."""
    energy: float
    """The env's ``info["energy"]`` at the end of the episode."""
    ok: bool
    message: str


def replay_in_env(sol: Solution, max_torque: float | None = None, tol: float = 1e-6) -> EnvReplay:
    """Step ``gym.make(<env of sol's passive joint>, task=<sol's task>, max_torque=...)`` with ``sol.u``."""
    p = sol.problem
    umax = float(p.max_torque if max_torque is None else max_torque)
    env = gym.make(rr_env.ENV_IDS[p.passive], task=p.task(), params=p.params, max_torque=umax)
    try:
        env.reset(seed=0)
        act = np.asarray(sol.u, dtype=np.float64) / umax
        info: dict = {}
        for a in act:
            _, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float64))
            if (terminated or truncated) and info.get("overspeed"):
                break
    finally:
        env.close()
    fixed = [i for i in range(4) if p.solver_fixed[i]]
    err = float(np.max(np.abs(np.asarray(info.get("final_error", [math.inf] * 4))[fixed]))) if fixed else 0.0
    ma = float(np.max(np.abs(act))) if act.size else 0.0
    msgs = []
    if not err <= tol:
        msgs.append(f"the env misses the target by {err:.3g} > {tol:g}")
    if not ma <= 1.0 + 1e-9:
        msgs.append(f"|action| reaches {ma:.12g} > 1")
    return EnvReplay(err, ma, float(info.get("energy", math.nan)), not msgs, "; ".join(msgs))


def limited_solver(max_torque: float, tol: float = 1e-6) -> Callable[[Problem], Solution]:
    """``problem -> Solution``: :func:`expert.solve` with ``max_torque`` and the env replay as part of success."""

    def run(problem: Problem) -> Solution:
        sol = solve(dataclasses.replace(problem, max_torque=float(max_torque)))
        if not sol.success:
            return sol
        r = replay_in_env(sol, tol=tol)
        info = {**sol.info, "env_replay": r._asdict()}
        if not r.ok:
            return dataclasses.replace(
                sol, success=False, status=1, info=info, message=f"env replay failed: {r.message}; {sol.message}"
            )
        return dataclasses.replace(sol, info=info)

    return run
