"""When may the cold multistart stop early?  Rules tested on every multistart of sampled final-value tasks.

Tasks: the paper's four problems, and per seed, arm (the paper's; ``benchmarks.cold_classes.OTHER_ARM``) and
passive joint ``--n`` tasks of ``TaskSampler(passive).sample_many(n, seed)``, the passive elbow's with dtheta1(T)
free (the paper's problem 2 is one), the passive shoulder's as sampled (theta1(T), dtheta1(T) free: problem 4),
each posed with target angles modulo 2 pi (the default: a winding search, many multistarts per task) and
literal (one multistart).  Every task is solved with every default start run
(``expert.core.multistart.AGREE`` None for both joints); every cold multistart it runs (16 default starts or
more; warm-start fallbacks with fewer are left out) is recorded, start by start.  Then, offline, each stop rule
is replayed on each recorded multistart (the starts are independent, so the first k of a full run are the run
that stops at k):

* ``agree k``: stop once k converged starts reach the lowest J so far (to 1e-8);
* ``unanimous k``: stop after the first k starts if all of them converged to one J (the shipped rule, with
  ``k = AGREE[passive]``).

A multistart is "worse" when the rule's J exceeds the full run's by more than 1e-6 relative.  Last, every task is
solved again with the shipped defaults and its J compared with the full run's (the held-out check of the whole
solve, winding search included).

    python -m benchmarks.multistart_stop [--n 50] [--seeds 7 11] [--markdown results/multistart_stop.md]
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from tqdm.auto import tqdm

from benchmarks.cold_classes import OTHER_ARM
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve, solver
from expert.core import multistart
from rr_env import ArmParams, TaskSampler

RULES = (("agree", 3), ("agree", 4), ("agree", 5), ("unanimous", 4), ("unanimous", 5), ("unanimous", 6))
REL = 1e-6


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= multistart.AGREE_RTOL * abs(b)


def replay_rule(starts: list[tuple[bool, float]], rule: str, k: int) -> tuple[float, int]:
    """(J returned, starts run) of the stop ``rule`` with ``k`` on one recorded multistart (converged, J)."""
    conv: list[float] = []
    for j, (ok, J) in enumerate(starts):
        if ok:
            conv.append(J)
        if rule == "agree" and ok and sum(_same(v, min(conv)) for v in conv) >= k:
            return min(conv), j + 1
        if rule == "unanimous" and j + 1 == k:
            if len(conv) == k and all(_same(v, min(conv)) for v in conv):
                return min(conv), j + 1
    return (min(conv) if conv else math.inf), len(starts)


def problems(n: int, seed: int) -> list[tuple[str, Problem]]:
    out = []
    for arm, params in (("paper", ArmParams()), ("other", OTHER_ARM)):
        for passive in ("elbow", "shoulder"):
            for i, t in enumerate(TaskSampler(passive).sample_many(n, seed)):
                p = Problem.from_task(t, passive, params)
                if passive == "elbow":
                    p = dataclasses.replace(p, xf=(*p.xf[:2], None, p.xf[3]))
                out.append((f"{arm} {passive} {i} modulo", p))
                out.append((f"{arm} {passive} {i} literal", dataclasses.replace(p, angles="literal")))
    return out


def record(problem: Problem) -> tuple[float, list[list[tuple[bool, float]]]]:
    """J of the solve with every start run, and every cold multistart it ran (start by start)."""
    calls: list[list[tuple[bool, float]]] = []
    plain = solver.METHODS["plain"]

    def recording(p, *, guess=None, options=None):
        sol = plain.run(p, guess=guess, options=options)
        reps = [r for r in sol.starts if not r.label.startswith("warm start")]
        if len(reps) >= 10:
            calls.append([(r.converged, r.cost) for r in reps])
        return sol

    saved = multistart.AGREE
    solver.METHODS["plain"] = plain._replace(run=recording)
    multistart.AGREE = dict.fromkeys(saved)
    try:
        J = solve(problem).cost
    finally:
        solver.METHODS["plain"], multistart.AGREE = plain, saved
    return J, calls


@dataclass(frozen=True)
class MultistartStopCommand(Command):
    """Stop rules of the cold multistart on sampled final-value tasks."""

    n: int = 50
    """Sampled tasks per seed, arm and passive joint."""
    seeds: tuple[int, ...] = (7, 11)
    """Seeds of the task sets."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--seeds", self.seeds, 0)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(MultistartStopCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        todo = [("paper", f"problem {k}", paper_problem(k)) for k in (1, 2, 3, 4)]
        todo += [(f"seed {s}", name, p) for s in a.seeds for name, p in problems(a.n, s)]
        rows = []
        for group, name, p in tqdm(todo, desc="tasks"):
            full, calls = record(p)
            t0 = time.perf_counter()
            default = solve(p).cost
            rows.append((group, name, p.passive, full, default, calls, time.perf_counter() - t0))
        print(
            f"Every cold multistart of the paper's problems and of {a.n} sampled tasks per seed ({a.seeds}), arm and "
            f"passive joint (modulo and literal targets), replayed under each stop rule; shipped rule: "
            f"unanimous {multistart.AGREE}.\n"
        )
        print("| task set | passive | rule | multistarts | stopped early | starts run / all | worse J |")
        print("|---|---|---|---|---|---|---|")
        groups = ["paper"] + [f"seed {s}" for s in a.seeds]
        for group in groups:
            for passive in ("elbow", "shoulder"):
                calls = [c for g, _, pa, *_, cs, _ in rows if g == group and pa == passive for c in cs]
                if not calls:
                    continue
                total = sum(len(c) for c in calls)
                for rule, k in RULES:
                    worse = stopped = run = 0
                    for c in calls:
                        full = min((J for ok, J in c if ok), default=math.inf)
                        got, m = replay_rule(c, rule, k)
                        run += m
                        stopped += m < len(c)
                        worse += got > full * (1 + REL) + 1e-9
                    print(
                        f"| {group} | {passive} | {rule} {k} | {len(calls)} | {stopped} | {run}/{total} "
                        f"({run / total:.2f}) | {worse} |"
                    )
        print("\nThe whole solve with the shipped defaults against every start run:\n")
        print("| task set | passive | tasks | J lower / equal / higher |")
        print("|---|---|---|---|")
        for group in groups:
            for passive in ("elbow", "shoulder"):
                rs = [(f, d) for g, _, pa, f, d, *_ in rows if g == group and pa == passive]
                if not rs:
                    continue
                lo = sum(d < f * (1 - REL) - 1e-9 for f, d in rs)
                hi = sum(d > f * (1 + REL) + 1e-9 for f, d in rs)
                print(f"| {group} | {passive} | {len(rs)} | {lo} / {len(rs) - lo - hi} / {hi} |")
        bad = [(g, nm, f, d) for g, nm, _, f, d, *_ in rows if d > f * (1 + REL) + 1e-9]
        for g, nm, f, d in bad:
            print(f"* {g}, {nm}: J = {d:.8g} against {f:.8g} with every start")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
