"""The expert on arms other than the paper's: success rate and J against CasADi + IPOPT.

Seeded random physical arms, each paired with one task of ``TaskSampler(passive)`` (the same task list as the
paper-arm suite, ``sample_many(n, seed)``), solved cold by

* the expert (default options; it works in canonical units, :mod:`expert.core.scaling`),
* IPOPT on the same discrete problem (``benchmarks/casadi_midpoint.py``) from its straight-line start and,
  as the reference J, the best of that and four theta2 bumps (+-pi, +-2pi),
* and, as a control, the expert on the same task with the paper's arm.

Every solution is verified independently (``expert.replay.verify_solution``: replay onto the target to 1e-6,
cost recomputed).  Arm ``i`` belongs to category ``i % 4``, drawn with ``numpy.random.default_rng(seed)``:

| category | masses [kg] | lengths [m] | centres of mass | inertias [kg m^2] |
|----------|-------------|-------------|-----------------|-------------------|
| random | m1, m2 ~ logU[0.2, 5] | l1 ~ U[0.3, 2], l2 = l1 logU[1/3, 3] | r_i = l_i U[0.2, 0.8] | Iz_i = m_i l_i^2 / 12 x U[0.5, 1.5] |
| unequal links | as random | l2 = l1 x (3 or 1/3) x logU[1, 1.5] | as random | as random |
| point masses | as random | as random | r_i = l_i U[0.5, 1] | 0 |
| heavy second link | m2 = m1 x logU[3, 30] | as random | as random | as random |

    python -m benchmarks.physical_arms [--n 40] [--seed 0] [--passive elbow shoulder]
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from benchmarks import casadi_midpoint as cm
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, solve
from expert.replay import verify_solution
from rr_env import ArmParams, TaskSampler

CATEGORIES = ("random", "unequal links", "point masses", "heavy second link")
REL_EQUAL = 1e-6


def _logu(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def random_arm(rng: np.random.Generator, category: str) -> ArmParams:
    """One arm of ``category`` (module docstring)."""
    m1, m2 = _logu(rng, 0.2, 5.0), _logu(rng, 0.2, 5.0)
    l1 = float(rng.uniform(0.3, 2.0))
    l2 = l1 * _logu(rng, 1 / 3, 3.0)
    fr = rng.uniform(0.2, 0.8, 2)
    fi = rng.uniform(0.5, 1.5, 2)
    if category == "unequal links":
        l2 = l1 * (3.0 if rng.random() < 0.5 else 1 / 3) * _logu(rng, 1.0, 1.5)
    if category == "heavy second link":
        m2 = m1 * _logu(rng, 3.0, 30.0)
    r1, r2 = l1 * fr[0], l2 * fr[1]
    Iz1, Iz2 = m1 * l1**2 / 12 * fi[0], m2 * l2**2 / 12 * fi[1]
    if category == "point masses":
        r1, r2 = l1 * rng.uniform(0.5, 1.0), l2 * rng.uniform(0.5, 1.0)
        Iz1 = Iz2 = 0.0
    return ArmParams(m1=m1, m2=m2, l1=l1, l2=l2, r1=r1, r2=r2, Iz1=Iz1, Iz2=Iz2)


def _expert(problem: Problem) -> tuple[bool, float, float]:
    t0 = time.perf_counter()
    sol = solve(problem)
    dt = time.perf_counter() - t0
    ok = sol.success and verify_solution(problem, sol.u, sol.cost).ok
    return ok, sol.cost, dt


def _ipopt(problem: Problem, x_guess=None) -> tuple[bool, float]:
    r = cm.solve_problem(problem, x_guess=x_guess)
    return bool(r.success and verify_solution(problem, r.u, r.cost).ok), float(r.cost)


def _ipopt_best(problem: Problem) -> tuple[bool, float, bool]:
    """(line solved, best J over line + 4 bumps (inf if none), any solved)."""
    ok_line, j_line = _ipopt(problem)
    best = j_line if ok_line else math.inf
    xf = [v if f else None for v, f in zip(problem.xf, problem.solver_fixed)]
    for a2 in (math.pi, -math.pi, 2 * math.pi, -2 * math.pi):
        ok, j = _ipopt(problem, cm.guess_bump(problem.x0, xf, problem.N, problem.T, 0.0, a2))
        if ok:
            best = min(best, j)
    return ok_line, best, math.isfinite(best)


def run(passive: str, n: int, seed: int, progress: bool = True) -> list[dict]:
    rng = np.random.default_rng(seed)
    tasks = TaskSampler(passive).sample_many(n, seed)
    rows = []
    for i, task in enumerate(tqdm(tasks, desc=f"physical arms, passive {passive}", disable=not progress)):
        cat = CATEGORIES[i % len(CATEGORIES)]
        arm = random_arm(rng, cat)
        problem = Problem.from_task(task, passive, arm)
        ok_e, j_e, t_e = _expert(problem)
        ok_l, j_best, ok_any = _ipopt_best(problem)
        ok_p, j_p, t_p = _expert(Problem.from_task(task, passive))
        rows.append(
            dict(
                i=i,
                category=cat,
                alpha=arm.alpha,
                beta=arm.beta,
                delta=arm.delta,
                cond=arm.condition_number,
                expert_ok=ok_e,
                expert_J=j_e,
                expert_s=t_e,
                ipopt_line_ok=ok_l,
                ipopt_best_J=j_best,
                ipopt_any_ok=ok_any,
                paper_arm_ok=ok_p,
                paper_arm_s=t_p,
            )
        )
    return rows


def table(passive: str, rows: list[dict]) -> str:
    out = [
        f"#### Passive {passive}",
        "",
        "| arms | tasks | expert solved | IPOPT (line) solved | IPOPT (best of 5) solved | expert J vs IPOPT best: lower / equal / higher | worst (J_e - J_i) / J_i | expert median s | paper arm, same tasks: solved |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cat in CATEGORIES + ("all",):
        rs = [r for r in rows if cat in ("all", r["category"])]
        if not rs:
            continue
        both = [r for r in rs if r["expert_ok"] and r["ipopt_any_ok"]]
        rel = [(r["expert_J"] - r["ipopt_best_J"]) / r["ipopt_best_J"] for r in both]
        lower = sum(d < -REL_EQUAL for d in rel)
        higher = sum(d > REL_EQUAL for d in rel)
        worst = f"{max(rel):.3g}" if rel else "-"
        out.append(
            f"| {cat} | {len(rs)} | {sum(r['expert_ok'] for r in rs)} | {sum(r['ipopt_line_ok'] for r in rs)} | "
            f"{sum(r['ipopt_any_ok'] for r in rs)} | {lower} / {len(rel) - lower - higher} / {higher} | {worst} | "
            f"{np.median([r['expert_s'] for r in rs]):.3f} | {sum(r['paper_arm_ok'] for r in rs)} |"
        )
    alphas = [r["alpha"] for r in rows]
    conds = [r["cond"] for r in rows]
    out += [
        "",
        f"alpha from {min(alphas):.3g} to {max(alphas):.3g} kg m^2; condition number of B from "
        f"{min(conds):.3g} to {max(conds):.3g}.",
    ]
    flagged = [
        r
        for r in rows
        if r["expert_ok"] and r["ipopt_any_ok"] and r["expert_J"] > r["ipopt_best_J"] * (1 + REL_EQUAL) + 1e-9
    ]
    if flagged:
        out.append(
            "Expert J above IPOPT's best: "
            + ", ".join(f"#{r['i']} ({r['category']}): {r['expert_J']:.6g} vs {r['ipopt_best_J']:.6g}" for r in flagged)
            + "."
        )
    failed = [r for r in rows if not r["expert_ok"]]
    if failed:
        out.append("Expert failures: " + ", ".join(f"#{r['i']} ({r['category']})" for r in failed) + ".")
    return "\n".join(out)


@dataclass(frozen=True)
class PhysicalArmsCommand(Command):
    """The expert on arms other than the paper's."""

    n: int = 40
    """Tasks (and arms) per passive joint."""
    seed: int = 0
    """Seed of the arms and tasks."""
    passive: tuple[str, ...] = field(
        default=("elbow", "shoulder"), metadata={"cli": {"choices": ["elbow", "shoulder"]}}
    )
    """The passive joints."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--seed", self.seed, 0)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(PhysicalArmsCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print(
            f"Command: `python -m benchmarks.physical_arms --n {a.n} --seed {a.seed} --passive {' '.join(a.passive)}`\n"
        )
        for passive in a.passive:
            print(table(passive, run(passive, a.n, a.seed)))
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
