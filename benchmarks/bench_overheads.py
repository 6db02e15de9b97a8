"""The small costs around a dataset episode and a cold solve, each beside the path it replaced where that still exists.

    python -m benchmarks.bench_overheads [--tasks 20] [--markdown PATH]

On sampler tasks (seed 5) of both arms, the median over the tasks of the best of 5 timings of each call:

* a dataset episode's replay of the optimal actions: ``rr_env.core.replay`` (one compiled call) against the
  ``gym.make`` ``reset`` / ``step`` loop it replaced (the same arrays, bit for bit: tests/rr_env/test_envs.py);
* ``rr_env.integrators.rollout`` of one state (a library guess's states): the fast path (float64 arrays) against
  the general path (the same call with Python lists);
* the passive shoulder's winding lower bound ``expert.variants.windings.lower_bound`` of a literal problem;
* the second-order certificate ``expert.core.certificate.certify`` of a cold solve's Solution (N = 64).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, solve
from expert.core.certificate import certify
from expert.targets import literal
from expert.variants.windings import lower_bound
from rr_env import ENV_IDS, core, integrators
from rr_env.tasks import TaskSampler

ENVS = ENV_IDS
"""Env id per passive joint (:data:`rr_env.ENV_IDS`)."""


def per_call(fn, items, repeats: int = 5) -> float:
    """Median over ``items`` of the best of ``repeats`` timings [us] of ``fn(item)``."""
    for it in items[:2]:
        fn(it)
    best = []
    for it in items:
        t = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(it)
            t = min(t, time.perf_counter() - t0)
        best.append(t)
    return 1e6 * float(np.median(best))


def gym_replay(env, task, actions) -> None:
    env.reset(options={"task": task})
    for a in actions:
        *_, term, _, _ = env.step(a)
        if term:
            break


@dataclass(frozen=True)
class BenchOverheadsCommand(Command):
    """The small costs around a dataset episode and a cold solve."""

    tasks: int = 20
    """Sampler tasks per arm."""

    def __post_init__(self) -> None:
        at_least("--tasks", self.tasks, 1)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(BenchOverheadsCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print("| arm | what | per call [us] | the path it replaced [us] |")
        print("|---|---|---:|---:|")
        for passive, env_id in ENVS.items():
            tasks = TaskSampler(passive).sample_many(a.tasks, seed=5)
            sols = [solve(Problem.from_task(t, passive)) for t in tasks]
            env = gym.make(env_id)
            cfg = env.unwrapped.config
            eps = [(t, (s.u / cfg.max_torque).astype(np.float32).reshape(-1, 1)) for t, s in zip(tasks, sols)]
            fast = per_call(lambda e: core.replay(cfg, e[0], e[1]), eps)
            slow = per_call(lambda e: gym_replay(env, e[0], e[1]), eps)
            print(
                f"| {passive} | episode replay: `core.replay` vs the `gym.make` step loop | {fast:.1f} | {slow:.1f} |"
            )
            rolls = [
                (
                    s.problem.params,
                    np.asarray(s.x[0], dtype=np.float64),
                    np.asarray(s.u, dtype=np.float64),
                    float(s.problem.h),
                )
                for s in sols
            ]
            fast = per_call(lambda r: integrators.rollout(r[0], passive, r[1], r[2], r[3]), rolls)
            slow = per_call(lambda r: integrators.rollout(r[0], passive, list(r[1]), list(r[2]), r[3]), rolls)
            print(
                f"| {passive} | `integrators.rollout` of one state: float64 arrays vs lists | {fast:.1f} | {slow:.1f} |"
            )
            if passive == "shoulder":
                lits = [literal(Problem.from_task(t, passive), (0, 0)) for t in tasks]
                print(
                    f"| {passive} | winding lower bound of a literal problem | {per_call(lower_bound, lits):.1f} | - |"
                )
            print(
                f"| {passive} | certificate of a cold solve (N = 64) | "
                f"{per_call(lambda s: certify(s.problem, s), sols):.1f} | - |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
