"""Final-value problems: the expert (time reversal) against CasADi + IPOPT with the free initial
components as free variables, the node-0 transversality residual, and the replay through ``gym.make`` from the
solved initial state.

    python -m benchmarks.final_value_check [--N 64]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import rr_env
from benchmarks.casadi_midpoint import solve_problem
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, solve
from expert.variants.final_value import env_task, node0_transversality
from rr_env.integrators import rollout

PI = math.pi


def _free_residual(sol) -> float:
    """Largest node-0 transversality residual over the free initial components."""
    r = node0_transversality(sol)
    return float(max(abs(r[i]) for i, v in enumerate(sol.problem.x0) if v is None))


@dataclass(frozen=True)
class FinalValueCheckCommand(Command):
    """Final-value problems: the expert against CasADi + IPOPT."""

    N: int = 64
    """Control steps of every problem."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(FinalValueCheckCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        cases = [
            ("elbow, dtheta1(0) free", Problem("elbow", (0, -PI / 2, None, 0), (PI / 2, -PI / 2, 0, 0), N=a.N)),
            ("shoulder, theta1(0), dtheta1(0) free", Problem("shoulder", (None, 0, None, 0), (0.3, PI, 0, 0), N=a.N)),
        ]
        print(
            "| case | expert J | x(0) | certificate | node-0 transversality | IPOPT J (from expert + 0.05) | IPOPT J (line start) | "
            "env replay error |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for name, p in cases:
            sol = solve(p)
            r1 = solve_problem(p, x_guess=sol.x + 0.05, u_guess=sol.u * 1.1)
            r2 = solve_problem(p)
            imposed = [i for i in range(4) if i not in sol.implied]
            try:
                env = gym.make(rr_env.ENV_IDS[p.passive], task=env_task(sol))
            except ValueError as exc:
                # passive shoulder: the env checks the target against the continuous dynamics' conserved momentum,
                # which the midpoint map keeps only to O(h^2); the solved x(0) misses it by about that much
                err_text = (
                    f"env rejects the task ({str(exc).split(':')[1].strip()[:40]}...); rollout "
                    + f"{float(np.max(np.abs(rollout(p.params, p.passive, sol.x[0], sol.u, p.h)[-1, imposed] - np.array(p.xf)[imposed]))):.1e}"
                )
            else:
                env.reset(seed=0)
                for u in sol.u:
                    *_, info = env.step(np.array([u / env.unwrapped.max_torque], dtype=np.float64))
                err_text = f"{float(np.max(np.abs(np.asarray(info['final_error'])[imposed]))):.1e}"
            x0 = ", ".join(f"{v:.6f}" for v in sol.x[0])
            print(
                f"| {name} | {sol.cost:.6f} | ({x0}) | {sol.local_minimum} | {_free_residual(sol):.1e} | "
                f"{r1.cost:.6f} ({r1.status}) | {r2.cost:.6f} ({r2.status}) | {err_text} |"
            )
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
