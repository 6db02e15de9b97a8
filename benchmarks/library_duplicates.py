"""Which library starts and continuations of the passive elbow's cold solve are worth solving.

The cold solve of an elbow task solves warm from its 16 nearest solved tasks of the package's library
(:mod:`expert.library`), then continues into the neighbouring windings (:func:`expert.variants.windings.search`).
Two rules cut that work, and this script measures both on the held-out elbow suite and on tasks of two training
seeds:

* **Redundant starts** (:func:`expert.library.redundant`): a start is skipped when its time-scaled controls
  ``u T^2`` lie within ``DUPLICATE_TOL`` (relative) of those of a start of the same winding that has converged, or
  within ``OPTIMUM_TOL`` of the optimum that start reached.  Every one of the 16 starts of each task is solved
  once, and the rule is replayed on the outcomes for several pairs of tolerances: the starts and the share of
  their solve time that remain, and the tasks whose best library J would rise.
* **Continuations toward the neighbours' windings** (:data:`expert.variants.windings.VOTE_NEIGHBOURS`): from the
  best library winding ``kb`` the search continues one winding toward each side only where one of the 16
  neighbours reached a winding, or the predicted winding (``windings.plan``'s center) lies, on that side (none
  when they all agree with ``kb``).  Each task is solved cold with the rule switched off (for this measurement
  only: every task continues both ways) and the tasks are counted where that solve beat the best of the 16
  library starts, by whether a neighbour or the predicted winding lay on the side of the winding it won.

End to end, each task is also solved cold without both rules (the search before them) and with both (the
default), in the same worker: their J and times.

    python -m benchmarks.library_duplicates [--n-suite 200] [--n-seed 300 400] [--seed 424242 99] [--workers 2]
        [--markdown results/library_duplicates.md]
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, load_suites, map_tasks, parse_command
from benchmarks.report import markdown
from expert import Problem, SolverOptions, paper_problem, solve
from expert.library import DUPLICATE_TOL, OPTIMUM_TOL, default_library, redundant
from expert.solver import resolve
from expert.targets import literal
from expert.variants import windings
from expert.variants.windings import LIBRARY_MAX_ITER
from rr_env.tasks import Task, TaskSampler
from training.suites import check_training_seed

REL = 1e-6
TOLS = (
    (0.05, 0.0),
    (0.1, 0.0),
    (0.15, 0.0),
    (0.2, 0.0),
    (0.3, 0.0),
    (0.15, 0.15),
    (0.15, 0.3),
    (0.15, 0.5),
    (0.15, 0.7),
    (0.15, 1.0),
)
"""(DUPLICATE_TOL, OPTIMUM_TOL) pairs replayed (0: that test off)."""
K = 16


_VOTE, _REDUNDANT = windings.VOTE_NEIGHBOURS, windings.redundant


def _warm_up() -> None:
    """Compile the kernels in a worker before its first timed solve."""
    solve(paper_problem(1))


def _cold(problem: Problem, continuation_rule: bool, redundancy_rule: bool) -> tuple[float, tuple, float]:
    """``(J, winding, seconds)`` of the cold ``expert.solve`` with either rule switched off (for this measurement
    only: the module's constant and function are restored after the solve)."""
    windings.VOTE_NEIGHBOURS = _VOTE if continuation_rule else 10**9
    windings.redundant = _REDUNDANT if redundancy_rule else (lambda *args, **kwargs: False)
    try:
        t0 = time.perf_counter()
        sol = solve(problem)
        return (float(sol.cost) if sol.success else np.inf), tuple(sol.winding), time.perf_counter() - t0
    finally:
        windings.VOTE_NEIGHBOURS, windings.redundant = _VOTE, _REDUNDANT


def measure(task: dict) -> dict:
    """Every one of the K library starts of ``task`` solved (as the search solves them); the cold solve without
    the continuation rule (VOTE_NEIGHBOURS), without both rules (the search before them) and with both."""
    problem = Problem.from_task(Task.from_dict(task), "elbow")
    opts = dataclasses.replace(SolverOptions(), fallback=False, max_iter=LIBRARY_MAX_ITER)
    library = default_library("elbow")
    starts = []
    for nb in library.neighbours(problem, K):  # as the search solves them, each once
        t0 = time.perf_counter()
        sol = resolve(literal(problem, nb.winding), library.guess(nb), opts)
        starts.append(
            {
                "winding": nb.winding,
                "v": library.scaled_controls(nb),
                "ok": bool(sol.success),
                "J": float(sol.cost) if sol.success else np.inf,
                "seconds": time.perf_counter() - t0,
                "optimum": sol.u * sol.problem.T**2 if sol.success else None,
            }
        )
    J, winding, _ = _cold(problem, continuation_rule=False, redundancy_rule=True)
    J_before, _, t_before = _cold(problem, continuation_rule=False, redundancy_rule=False)
    J_now, _, t_now = _cold(problem, continuation_rule=True, redundancy_rule=True)
    return {
        "starts": starts,
        "J": J,
        "winding": winding,
        "center": tuple(windings.plan(problem).center),
        "J_before": J_before,
        "seconds_before": t_before,
        "J_now": J_now,
        "seconds_now": t_now,
    }


def end_to_end(rows: list[dict]) -> str:
    """A Markdown row: the cold solve with both rules against the search without them."""
    jb = np.array([r["J_before"] for r in rows])
    jn = np.array([r["J_now"] for r in rows])
    tb = np.array([r["seconds_before"] for r in rows])
    tn = np.array([r["seconds_now"] for r in rows])
    lower = int(np.sum(jn < jb * (1 - REL)))
    higher = int(np.sum(jn > jb * (1 + REL)))
    worse = ", ".join(f"{i}: {jn[i] / jb[i]:.4f}" for i in np.flatnonzero(jn > jb * (1 + REL)))
    return (
        f"{len(rows) - lower - higher} / {lower} / {higher}{f' ({worse})' if worse else ''} | "
        f"{np.median(tb):.3f} / {np.mean(tb):.3f} | {np.median(tn):.3f} / {np.mean(tn):.3f} | "
        f"{np.mean(tb) / np.mean(tn):.2f}x"
    )


def replay_rule(rows: list[dict], dup: float, opt: float) -> tuple[float, float, int]:
    """(starts per task, share of the starts' time, tasks whose best library J rises) under the redundancy rule
    with these tolerances."""
    n = t = t_all = 0.0
    lost = 0
    for r in rows:
        kept, converged = [], []
        for s in r["starts"]:  # the search's rule (expert.library.redundant) with these tolerances
            if not redundant(s["winding"], s["v"], converged, duplicate_tol=dup, optimum_tol=opt):
                kept.append(s)
                if s["ok"]:
                    converged.append((s["winding"], s["v"], s["optimum"]))
        n += len(kept)
        t += sum(s["seconds"] for s in kept)
        t_all += sum(s["seconds"] for s in r["starts"])
        best = min((s["J"] for s in r["starts"]), default=np.inf)
        if min((s["J"] for s in kept), default=np.inf) > best * (1 + REL):
            lost += 1
    return n / len(rows), t / t_all, lost


def sides(rows: list[dict]) -> dict[str, int]:
    """Counts over the tasks: the neighbours all at one winding / on one side of the best library winding / on
    both sides; the tasks whose full search beat the best library start, and of those the ones whose winning
    winding lies on a side with no neighbour (the rule would have lost them)."""
    c = {
        "unanimous": 0,
        "one side": 0,
        "both sides": 0,
        "beat": 0,
        "beat, no neighbour on its side": 0,
        "beat, only the predicted winding on its side": 0,
    }
    for r in rows:
        ok = [s for s in r["starts"] if s["ok"]]
        if not ok:
            continue
        kb = min(ok, key=lambda s: s["J"])["winding"]
        rel = [(w[0] - kb[0], w[1] - kb[1]) for w in {s["winding"] for s in r["starts"]}]
        signs = {np.sign(a - b) for a, b in rel if (a, b) != (0, 0)}  # along the elbow's diagonal (1, -1)
        c["unanimous" if not signs else "one side" if len(signs) == 1 else "both sides"] += 1
        if r["J"] < min(s["J"] for s in ok) * (1 - REL):
            c["beat"] += 1
            side = (r["winding"][0] - kb[0], r["winding"][1] - kb[1])
            if not any(a * side[0] + b * side[1] > 0 for a, b in rel):
                ctr = (r["center"][0] - kb[0], r["center"][1] - kb[1])
                c[
                    "beat, only the predicted winding on its side"
                    if ctr[0] * side[0] + ctr[1] * side[1] > 0
                    else "beat, no neighbour on its side"
                ] += 1
    return c


@dataclass(frozen=True)
class LibraryDuplicatesCommand(Command):
    """Which library starts and continuations of the passive elbow's cold solve are worth solving."""

    n_suite: int = 200
    """First tasks of the held-out elbow suite."""
    n_seed: tuple[int, ...] = (300, 400)
    """Tasks of the sampler drawn with each --seed."""
    seed: tuple[int, ...] = (424242, 99)
    """Training seeds (not reserved for evaluation), one per --n-seed."""
    workers: int = 2
    """Worker processes (one task at a time each)."""

    def __post_init__(self) -> None:
        at_least("--n-suite", self.n_suite, 1)
        at_least("--n-seed", self.n_seed, 1)
        at_least("--workers", self.workers, 1)
        if len(self.n_seed) != len(self.seed):
            raise ValueError("give one --n-seed per --seed")
        for seed in self.seed:
            check_training_seed(seed)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(LibraryDuplicatesCommand, argv, __file__, __doc__)
    sampler = TaskSampler("elbow")
    suite = load_suites(["elbow-heldout"], a.n_suite)["elbow-heldout"]
    sets = {"elbow-heldout": [t.to_dict() for t in suite.tasks]}
    for seed, n in zip(a.seed, a.n_seed):
        rng = np.random.default_rng(seed)
        sets[f"sampler, seed {seed}"] = [sampler.sample(rng).to_dict() for _ in range(n)]
    # one pool for every set, as the rows' times compare sets measured by the same worker processes
    flat = [task for tasks in sets.values() for task in tasks]
    measured = iter(map_tasks(measure, flat, workers=a.workers, warm_up=_warm_up, desc="tasks"))
    results = {name: [next(measured) for _ in tasks] for name, tasks in sets.items()}
    with markdown(a.markdown, __file__, argv):
        print(
            f"## Redundant library starts (of the {K} nearest; a start is skipped when it would repeat a converged one)\n"
        )
        print(
            "| tasks | DUPLICATE_TOL | OPTIMUM_TOL | starts solved per task | share of the starts' solve time "
            "| tasks whose best library J rises |"
        )
        print("|---|---|---|---|---|---|")
        for name, rows in results.items():
            for dup, opt in TOLS:
                n, share, lost = replay_rule(rows, dup, opt)
                mark = " (default)" if (dup, opt) == (DUPLICATE_TOL, OPTIMUM_TOL) else ""
                print(f"| {name} ({len(rows)}) | {dup:g} | {opt:g}{mark} | {n:.2f} | {100 * share:.1f} % | {lost} |")
        print("\n## Continuations from the best library winding, by where the 16 neighbours' windings lie\n")
        print(
            "| tasks | neighbours at one winding | on one side | on both sides | the full search beat the best "
            "library start | of which on a side with no neighbour but the predicted winding | on a side with "
            "neither (lost by the rule) |"
        )
        print("|---|---|---|---|---|---|---|")
        for name, rows in results.items():
            c = sides(rows)
            print(
                f"| {name} | {c['unanimous']} | {c['one side']} | {c['both sides']} | {c['beat']} | "
                f"{c['beat, only the predicted winding on its side']} | {c['beat, no neighbour on its side']} |"
            )
        print("\n## Both rules, end to end (the cold `expert.solve` against the same search without them)\n")
        print(
            "| tasks | J with the rules vs without: equal / lower / higher | without: median / mean s | with: "
            "median / mean s | mean speed-up |"
        )
        print("|---|---|---|---|---|")
        for name, rows in results.items():
            print(f"| {name} ({len(rows)}) | {end_to_end(rows)} |")
        print(
            "\nFull search: the cold `expert.solve` with the continuation rule switched off (every task continues "
            "both ways from its best library winding) and the redundancy rule on.  Start times: one process per task, "
            f"{a.workers} worker processes.\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
