"""Which library starts of the passive elbow's cold solve are worth solving: duplicates and unanimous windings.

The cold solve of an elbow task solves warm from its 16 nearest solved tasks of the package's library
(:mod:`expert.library`), then continues into the neighbouring windings (:func:`expert.variants.windings.search`).
Two rules cut that work, and this script measures both on the held-out elbow suite and on tasks of a training
seed:

* **Duplicates** (:data:`expert.library.DUPLICATE_TOL`): a start is skipped when its time-scaled controls ``u T^2``
  lie within ``tol`` (relative) of those of a start of the same winding that has converged.  Every one of the 16
  starts of each task is solved once, and the rule is replayed on the outcomes for several ``tol``: the starts
  and the share of their solve time that remain, and the tasks whose best library J would rise.
* **Unanimous windings** (:data:`expert.variants.windings.UNANIMOUS_NEIGHBOURS`): when all 16 neighbours reached
  the same winding, the search does not continue into the neighbouring windings.  Each task is solved cold with
  the rule switched off (for this measurement only) and the tasks are counted where the solve beat the best of
  the 16 library starts, by whether their neighbours were unanimous.

    python benchmarks/library_duplicates.py [--n-suite 200] [--n-seed 300] [--seed 424242] [--workers 2]
        [--markdown results/library_duplicates.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import MARKDOWN_HELP, markdown  # noqa: E402

from expert import Problem, SolverOptions, paper_problem, solve  # noqa: E402
from expert.library import DUPLICATE_TOL, default_library  # noqa: E402
from expert.solver import resolve  # noqa: E402
from expert.targets import literal  # noqa: E402
from expert.variants import windings  # noqa: E402
from expert.variants.windings import LIBRARY_MAX_ITER  # noqa: E402
from rr_env.tasks import Task, TaskSampler  # noqa: E402
from training.suites import check_training_seed, load_suite  # noqa: E402

REL = 1e-6
TOLS = (0.05, 0.1, 0.15, 0.2, 0.3)
K = 16


def _warm_up() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    solve(paper_problem(1))
    windings.UNANIMOUS_NEIGHBOURS = 10**9  # this worker measures what the rule skips: switched off


def measure(task: dict) -> dict:
    """Every one of the K library starts of ``task`` solved (as the search solves them), and its cold solve
    without the unanimity rule."""
    problem = Problem.from_task(Task.from_dict(task), "elbow")
    opts = dataclasses.replace(SolverOptions(), fallback=False, max_iter=LIBRARY_MAX_ITER)
    starts = []
    for st in default_library("elbow").starts(problem, K):
        t0 = time.perf_counter()
        sol = resolve(literal(problem, st.winding), st.guess, opts)
        starts.append({"winding": st.winding, "v": st.guess.u * st.guess.problem.T ** 2, "ok": bool(sol.success),
                       "J": float(sol.cost) if sol.success else np.inf, "seconds": time.perf_counter() - t0})
    full = solve(problem)
    return {"starts": starts, "J": float(full.cost) if full.success else np.inf}


def _duplicate(a: dict, b: dict, tol: float) -> bool:
    return (a["winding"] == b["winding"]
            and np.linalg.norm(a["v"] - b["v"]) < tol * max(np.linalg.norm(a["v"]), np.linalg.norm(b["v"])))


def replay_rule(rows: list[dict], tol: float) -> tuple[float, float, int]:
    """(starts per task, share of the starts' time, tasks whose best library J rises) under the duplicate rule."""
    n = t = t_all = 0.0
    lost = 0
    for r in rows:
        kept = []
        for s in r["starts"]:
            if not any(k["ok"] and _duplicate(k, s, tol) for k in kept):
                kept.append(s)
        n += len(kept)
        t += sum(s["seconds"] for s in kept)
        t_all += sum(s["seconds"] for s in r["starts"])
        best = min((s["J"] for s in r["starts"]), default=np.inf)
        if min((s["J"] for s in kept), default=np.inf) > best * (1 + REL):
            lost += 1
    return n / len(rows), t / t_all, lost


def unanimity(rows: list[dict]) -> tuple[int, int, int, int]:
    """(unanimous tasks, tasks the full search improved beyond the best library start, of which unanimous,
    tasks) ."""
    un = better = better_un = 0
    for r in rows:
        u = len({s["winding"] for s in r["starts"]}) == 1
        b = r["J"] < min((s["J"] for s in r["starts"]), default=np.inf) * (1 - REL)
        un += u
        better += b
        better_un += b and u
    return un, better, better_un, len(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-suite", type=int, default=200, help="first tasks of the held-out elbow suite")
    ap.add_argument("--n-seed", type=int, default=300, help="tasks of the sampler drawn with --seed")
    ap.add_argument("--seed", type=int, default=424242, help="a training seed (not reserved for evaluation)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--markdown", default=None, help=MARKDOWN_HELP)
    a = ap.parse_args(argv)
    if a.n_suite < 1 or a.n_seed < 1 or a.workers < 1:
        ap.error("--n-suite, --n-seed and --workers must be >= 1")
    try:
        check_training_seed(a.seed)
    except ValueError as exc:
        ap.error(str(exc))
    rng = np.random.default_rng(a.seed)
    sampler = TaskSampler("elbow")
    sets = {"elbow-heldout": [t.to_dict() for t in load_suite("elbow-heldout", a.n_suite).tasks],
            f"sampler, seed {a.seed}": [sampler.sample(rng).to_dict() for _ in range(a.n_seed)]}
    results = {}
    with ProcessPoolExecutor(a.workers, initializer=_warm_up) as pool:
        for name, tasks in sets.items():
            results[name] = list(tqdm(pool.map(measure, tasks), total=len(tasks), desc=name))
    with markdown(a.markdown, __file__, argv):
        print(f"## Duplicate library starts (of the {K} nearest; a start is skipped when it duplicates a converged one)\n")
        print("| tasks | tol | starts solved per task | share of the starts' solve time | tasks whose best library J rises |")
        print("|---|---|---|---|---|")
        for name, rows in results.items():
            for tol in TOLS:
                n, share, lost = replay_rule(rows, tol)
                mark = " (default)" if tol == DUPLICATE_TOL else ""
                print(f"| {name} ({len(rows)}) | {tol:g}{mark} | {n:.2f} | {100 * share:.1f} % | {lost} |")
        print("\n## Continuations into the neighbouring windings, by whether the 16 neighbours agree on the winding\n")
        print("| tasks | neighbours unanimous | the full search beat the best library start | of which unanimous |")
        print("|---|---|---|---|")
        for name, rows in results.items():
            un, better, better_un, n = unanimity(rows)
            print(f"| {name} | {un} / {n} | {better} | {better_un} |")
        print("\nFull search: the cold `expert.solve` with the unanimity rule switched off (every task continues into "
              "its neighbouring windings) and the duplicate rule on.  Start times: one process per task, "
              f"{a.workers} worker processes.\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
