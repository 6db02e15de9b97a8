"""The share of the held-out suites' tasks at the lowest known J, re-solved cold by the current expert.

Every task of a held-out suite (``training/suite_data``) is solved again with the cold default
``expert.solve`` (what datasets and suites use: the windings search with its multistarts; with ``--library K``
warm starts from the K nearest tasks of the package's library of solved tasks first) and its J compared with the suite's stored references: ``J_cold`` (the cold solve of the code
that built the suite) and ``J_star`` (the lowest known optimum: the cold solve or the continuation from the
plan libraries, ``training.suite_refine``).  A task counts *at the lowest J* when the new cold J is within
1e-6 (relative) of ``min(J_star, new J)``; *lower* / *higher* compare it with ``J_cold``.  Times are the
cold solve's wall time in one worker process per task.

    python benchmarks/suite_optimality.py [--suites elbow-heldout shoulder-heldout] [--n 200] [--workers 2]
        [--library default 0] [--markdown results/suite_optimality.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown  # noqa: E402

from expert import Problem, SolverOptions, paper_problem, solve  # noqa: E402
from expert.solution import LIBRARY_STARTS  # noqa: E402
from rr_env.tasks import Task  # noqa: E402
from training.suites import SUITES, load_suite, passive_of  # noqa: E402

REL = 1e-6


def _warm_up() -> None:
    """Compile the kernels in a worker before its first timed solve."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    for k in (1, 3):
        solve(paper_problem(k))


def solve_task(job: tuple[int, dict, str, int]) -> dict:
    """``(index, task dict, passive, library)`` -> the cold solve's J, success and wall time."""
    i, task, passive, library = job
    problem = Problem.from_task(Task.from_dict(task), passive)
    t0 = time.perf_counter()
    sol = solve(problem, options=SolverOptions(library_starts=library))
    return {"i": i, "J": float(sol.cost) if sol.success else float("nan"), "success": bool(sol.success),
            "seconds": time.perf_counter() - t0}


def _library_value(text: str) -> int | None:
    """``--library``: an integer, or ``default`` (None: the arm's default)."""
    return None if text == "default" else int(text)


def _label(library: int | None, passive: str) -> str:
    return f"default ({LIBRARY_STARTS[passive]})" if library is None else str(library)


def summarise(name: str, library: str, rows: list[dict], j_cold: np.ndarray, j_star: np.ndarray) -> tuple[str, list[str]]:
    """One Markdown row for a suite and the list of its tasks above the lowest known J."""
    J = np.array([r["J"] for r in rows])
    t = np.array([r["seconds"] for r in rows])
    ok = np.isfinite(J)
    best = np.minimum(j_star, np.where(ok, J, np.inf))
    at_best = ok & (J <= best * (1 + REL))
    lower = ok & (J < j_cold * (1 - REL))
    higher = ~ok | (J > j_cold * (1 + REL))
    below_star = ok & (J < j_star * (1 - REL))
    worse = [f"#{i} {J[i]:.6g} (J* {j_star[i]:.6g})" for i in np.flatnonzero(~at_best)]
    row = (f"| {name} | {library} | {len(rows)} | {int(ok.sum())} | **{int(at_best.sum())} / {len(rows)}** | "
           f"{int((ok & (np.abs(J - j_cold) <= REL * j_cold)).sum())} / {int(lower.sum())} / {int(higher.sum())} | "
           f"{int(below_star.sum())} | {np.median(t):.3f} / {np.percentile(t, 90):.3f} / {t.max():.3f} |")
    return row, worse


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suites", nargs="+", default=sorted(SUITES), choices=sorted(SUITES))
    ap.add_argument("--n", type=int, default=None, help="first n tasks of each suite (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--library", type=_library_value, nargs="+", default=[None, 0],
                    help="values of SolverOptions.library_starts to compare: warm starts from this many nearest tasks of the "
                         "package's library of solved tasks before the windings' multistarts (0: the multistart "
                         "search alone; 'default': the arm's default, expert.solution.LIBRARY_STARTS; default: "
                         "'default' and 0)")
    ap.add_argument("--markdown", default=None, help="write the table to this file (e.g. results/suite_optimality.md)")
    a = ap.parse_args(argv)
    if a.n is not None and a.n < 1:
        ap.error("--n must be >= 1")
    if a.workers < 1:
        ap.error("--workers must be >= 1")
    if not all(k is None or 0 <= k <= 64 for k in a.library):
        ap.error("--library values must be in [0, 64]")
    lines = ["| suite | library | tasks | solved | at the lowest known J | J vs the suite's cold J: equal / lower / higher "
             "| below the suite's J* | cold solve [s]: median / p90 / max |",
             "|---|---|---|---|---|---|---|---|"]
    notes = []
    for name in a.suites:
        suite = load_suite(name, a.n)
        passive = passive_of(suite.env_id)
        j_star = np.array([r.J_star for r in suite.references])
        j_cold = np.array(suite.J_cold)
        for k in a.library:
            jobs = [(i, t.to_dict(), passive, k) for i, t in enumerate(suite.tasks)]
            with ProcessPoolExecutor(a.workers, initializer=_warm_up) as pool:
                rows = list(tqdm(pool.map(solve_task, jobs), total=len(jobs), desc=f"{name}, library {k}"))
            row, worse = summarise(name, _label(k, passive), rows, j_cold, j_star)
            lines.append(row)
            notes.append(f"* {name}, library {_label(k, passive)}: above the lowest known J: {', '.join(worse) if worse else 'none'}")
    text = "\n".join(lines) + "\n\n" + "\n".join(notes) + (
        f"\n\nSolver: cold `expert.solve(Problem.from_task(task, passive), options=SolverOptions(library_starts=K))`, K in the "
        f"column library (default: the arm's, expert.solution.LIBRARY_STARTS).  "
        f"At the lowest known J: within {REL:g} (relative) of min(suite J*, this solve).  Times: one process per "
        f"task, {a.workers} worker processes on this machine.\n")
    with markdown(a.markdown, __file__, argv):
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
