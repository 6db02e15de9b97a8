"""Free final time: the cold scan at the two ends against a cold solve at every scan point.

:func:`expert.variants.free_time.solve_free_time` warm-chains the scan from one cold solve and adds cold solves
at ``FreeTimeOptions.n_cold_scan`` scan points (the two ends by default) so that a lower branch elsewhere on
the scan is found.  This script solves the same tasks with ``n_cold_scan = n_scan`` (a cold solve at every
scan point, the former default) and with the default, and counts the tasks where the default's ``J + w T``
is higher, equal or lower (``1e-6`` relative), with the cold solves and the wall time of each:

| tasks | |
|-------|-|
| passive shoulder | ``TaskSampler("shoulder").sample_many(--n, --seed)`` on the paper's arm and on :data:`benchmarks.cold_classes.OTHER_ARM`, target angles literal, ``w`` = ``--w`` / 100 |
| passive elbow, moving start | the sampler's elbow tasks with ``(dtheta1, dtheta2)(0) = (0.8, -0.5)`` rad/s (no retiming law), both arms, ``--n-elbow`` each, ``w`` = ``--w`` |
| the paper's problem 4 | ``w`` = 10 and 1, ``T`` in (0.5, 5) |

Shoulder and elbow tasks have ``T`` in ``benchmarks.cold_classes.T_BOUNDS``.

    python -m benchmarks.free_time_scan [--n 32] [--n-elbow 6] [--seed 2] [--markdown results/free_time_scan.md]
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from tqdm.auto import tqdm

from benchmarks.cold_classes import OTHER_ARM, T_BOUNDS, WEIGHT
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from expert.variants.free_time import FreeTimeOptions, FreeTimeSolution, solve_free_time
from rr_env import ArmParams, TaskSampler

REL = 1e-6


@dataclass(frozen=True)
class FreeTimeScanCommand(Command):
    """Free final time: the cold scan at the two ends against a cold solve at every scan point."""

    n: int = 32
    """Sampled passive-shoulder tasks per arm."""
    n_elbow: int = 6
    """Passive-elbow tasks with a moving start per arm."""
    seed: int = 2
    """Seed of the task sampler."""
    w: float = 100.0
    """Time weight of the passive elbow's tasks [J/s] (the passive shoulder's: a hundredth)."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 0)
        at_least("--n-elbow", self.n_elbow, 0)
        at_least("--seed", self.seed, 0)
        at_least("--w", self.w, 0)


def tasks(n: int, n_elbow: int, seed: int, w: float) -> list[tuple[str, str, Problem, tuple[float, float], float]]:
    """``(group, name, problem, T_bounds, w)`` of the module docstring's table."""
    out = []
    for arm, params in (("paper", ArmParams()), ("other", OTHER_ARM)):
        for passive, k in (("shoulder", n), ("elbow", n_elbow)):
            for i, t in enumerate(TaskSampler(passive).sample_many(k, seed)):
                p = dataclasses.replace(Problem.from_task(t, passive, params), angles="literal")
                if passive == "elbow":
                    p = dataclasses.replace(p, x0=(p.x0[0], p.x0[1], 0.8, -0.5))
                group = "passive shoulder" if passive == "shoulder" else "passive elbow, moving start"
                out.append((group, f"{arm} {passive} {i}", p, T_BOUNDS, w * WEIGHT[passive]))
    for w4 in (10.0, 1.0):
        out.append(("paper's problem 4", f"problem 4, w = {w4:g}", paper_problem(4, N=64), (0.5, 5.0), w4))
    return out


def _run(p: Problem, bounds: tuple[float, float], w: float, n_cold_scan: int) -> FreeTimeSolution:
    opts = FreeTimeOptions(n_cold_scan=n_cold_scan)
    return solve_free_time(p, T_bounds=bounds, time_weight=w, options=opts, solve=solve)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(FreeTimeScanCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        solve(paper_problem(1))  # the JIT cache before any timing
        every = FreeTimeOptions().n_scan
        default = FreeTimeOptions().n_cold_scan
        rows: dict[str, list[tuple[FreeTimeSolution, FreeTimeSolution]]] = {}
        todo = tasks(a.n, a.n_elbow, a.seed, a.w)
        for group, _name, p, bounds, w in tqdm(todo, desc="free-time tasks", leave=False):
            full = _run(p, bounds, w, every)
            ends = _run(p, bounds, w, default)
            rows.setdefault(group, []).append((full, ends))
        print(
            f"`solve_free_time` with cold solves at every one of the {every} scan points (`n_cold_scan = {every}`) "
            f"and at the default {default} (the two ends), on the same tasks (seed {a.seed}); J + w T compared to "
            f"{REL:g} relative; cold solves and wall time per task, medians.\n"
        )
        print(
            "| tasks | n | both solved | default J + w T: lower / equal / higher | cold solves: every point / "
            "default | ms: every point / default |"
        )
        print("|---|---|---|---|---|---|")
        for group, rs in rows.items():
            ok = [(f, e) for f, e in rs if f.success and e.success]
            cmp = [
                (-1 if e.objective < f.objective * (1 - REL) else (1 if e.objective > f.objective * (1 + REL) else 0))
                for f, e in ok
            ]
            med = lambda xs: statistics.median(xs) if xs else float("nan")  # noqa: E731
            print(
                f"| {group} | {len(rs)} | {len(ok)} | {cmp.count(-1)} / {cmp.count(0)} / {cmp.count(1)} | "
                f"{med([f.n_cold for f, _ in rs]):g} / {med([e.n_cold for _, e in rs]):g} | "
                f"{med([f.seconds * 1e3 for f, _ in rs]):.1f} / {med([e.seconds * 1e3 for _, e in rs]):.1f} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
