"""Torque limits: the expert's |u| <= u_max solutions against CasADi + IPOPT with the bound as a
box on the same transcription, replayed through ``gym.make(..., max_torque=u_max)``, and the figure.

    python -m benchmarks.torque_limits --out out/limits          # table on stdout, figure out/limits/torque_limits.png

Cases: the paper's problem 1 (N = 64, unconstrained peak 329 N m) at 250 N m, and the passive-elbow sampler
task 53 of ``TaskSampler("elbow").sample_many(200, 0)`` (unconstrained peak 689 N m, the largest of the first
200) at 400 N m, plus an infeasible limit (problem 1 at 100 N m).  IPOPT starts from the unconstrained expert
solution (its default straight-line start reports ``Infeasible_Problem_Detected`` on both).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.casadi_midpoint import solve_problem
from benchmarks.common import Command, benchmark_command, parse_command
from benchmarks.limits_check import replay_in_env
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from rr_env.cli import check_output_dir
from rr_env.tasks import TaskSampler


def cases(elbow_tasks=(53,)):
    tasks = TaskSampler("elbow").sample_many(200, 0)
    return [("problem 1", paper_problem(1, N=64), 250.0)] + [
        (f"elbow task {i} (seed 0)", Problem.from_task(tasks[i], "elbow"), 400.0) for i in elbow_tasks
    ]


@dataclass(frozen=True)
class TorqueLimitsCommand(Command):
    """Torque limits: the expert's |u| <= u_max solutions against CasADi + IPOPT."""

    out: str = "out/limits"
    """Folder of the figure torque_limits.png."""
    elbow_tasks: tuple[int, ...] = (53,)
    """Indices of TaskSampler('elbow').sample_many(200, 0) solved at 400 N m (the figure shows the first); 53 112 152
    155 166 are the five whose unconstrained peak exceeds 400 N m."""

    def __post_init__(self) -> None:
        if any(not 0 <= i < 200 for i in self.elbow_tasks):
            raise ValueError(f"--elbow-tasks must be in [0, 200), got {' '.join(map(str, self.elbow_tasks))}")

    def check(self) -> None:
        super().check()
        check_output_dir(self.out)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(TorqueLimitsCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        rows = [
            "| case | u_max [N m] | unconstrained J / peak | J with the limit | IPOPT J (box) | relative difference | "
            "steps on the limit | env replay error / max abs(action) | expert s / IPOPT s |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        sols = []
        for name, p, umax in cases(a.elbow_tasks):
            free = solve(p)
            t0 = time.perf_counter()
            sol = solve(dataclasses.replace(p, max_torque=umax))
            ts = time.perf_counter() - t0
            r = solve_problem(sol.problem, x_guess=free.x, u_guess=free.u)
            env = replay_in_env(sol)
            rows.append(
                f"| {name} | {umax:g} | {free.cost:.6f} / {np.max(np.abs(free.u)):.1f} | {sol.cost:.6f} | "
                f"{r.cost:.6f} ({r.status}) | {(sol.cost - r.cost) / r.cost:+.1e} | "
                f"{sum(sol.info['on_limit'])}/{p.N} | {env.final_error:.1e} / {env.max_action:.12g} | "
                f"{ts:.2f} / {r.wall_time:.2f} |"
            )
            sols.append((name, free, sol))
        bad = solve(dataclasses.replace(paper_problem(1, N=64), max_torque=100.0))
        print("\n".join(rows))
        print(f"\nproblem 1 at 100 N m: success = {bad.success}: {bad.message}")

        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 4), constrained_layout=True)
        for ax, (name, free, sol) in zip(fig.subplots(1, 2), sols[:2]):
            umax = sol.problem.max_torque
            ax.stairs(free.u, free.t, color="0.5", lw=1, baseline=None, label=f"unconstrained, J = {free.cost:.1f}")
            ax.stairs(sol.u, sol.t, color="k", lw=1.5, baseline=None, label=f"|u| <= {umax:g}, J = {sol.cost:.1f}")
            for k, on in enumerate(sol.info["on_limit"]):
                if on:
                    ax.axvspan(sol.t[k], sol.t[k + 1], color="r", alpha=0.15, lw=0)
            for s in (1, -1):
                ax.axhline(s * umax, color="r", ls="--", lw=0.8)
            ax.set_title(f"{name}: saturated arcs shaded")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("u1 [N m]")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        fig.savefig(out / "torque_limits.png", dpi=110)
        print(f"\nwrote {out / 'torque_limits.png'}")
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
