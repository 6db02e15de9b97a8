"""The share of the held-out suites' tasks at the lowest known J, re-solved cold by the current expert.

Every task of a held-out suite (``training/suite_data``) is solved again with the cold default
``expert.solve`` (what datasets and suites use: the windings search with its multistarts; with ``--library K``
warm starts from the K nearest tasks of the package's library of solved tasks first) and its J compared with the suite's stored references: ``J_cold`` (the cold solve of the code
that built the suite) and ``J_star`` (the lowest known optimum: the cold solve or the continuation from the
plan libraries, ``training.suite_refine``).  A task counts *at the lowest J* when the new cold J is within
1e-6 (relative) of ``min(J_star, new J)``; *lower* / *higher* compare it with ``J_cold``.  Times are the
cold solve's wall time in one worker process per task.

    python -m benchmarks.suite_optimality [--suites elbow-heldout shoulder-heldout] [--n 200] [--workers 2]
        [--library default 0] [--markdown results/suite_optimality.md]
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, load_suites, map_tasks, parse_command
from benchmarks.report import markdown
from expert import Problem, SolverOptions, paper_problem, solve
from expert.solution import LIBRARY_STARTS
from rr_env.tasks import Task
from training.suites import SUITES, passive_of

REL = 1e-6


def _warm_up() -> None:
    """Compile the kernels in a worker before its first timed solve."""
    for k in (1, 3):
        solve(paper_problem(k))


def solve_task(job: tuple[int, dict, str, int]) -> dict:
    """``(index, task dict, passive, library)`` -> the cold solve's J, success and wall time."""
    i, task, passive, library = job
    problem = Problem.from_task(Task.from_dict(task), passive)
    t0 = time.perf_counter()
    sol = solve(problem, options=SolverOptions(library_starts=library))
    return {
        "i": i,
        "J": float(sol.cost) if sol.success else float("nan"),
        "success": bool(sol.success),
        "seconds": time.perf_counter() - t0,
    }


def _library_value(text: str) -> int | None:
    """A value of ``--library``: an integer in [0, 64], or ``default`` (None: the arm's default); ``ValueError``."""
    if text == "default":
        return None
    try:
        k = int(text)
    except ValueError:
        k = -1
    if not 0 <= k <= 64:
        raise ValueError(f"--library values must be 'default' or integers in [0, 64], got {text!r}")
    return k


def _label(library: int | None, passive: str) -> str:
    return f"default ({LIBRARY_STARTS[passive]})" if library is None else str(library)


def summarise(
    name: str, library: str, rows: list[dict], j_cold: np.ndarray, j_star: np.ndarray
) -> tuple[str, list[str]]:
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
    row = (
        f"| {name} | {library} | {len(rows)} | {int(ok.sum())} | **{int(at_best.sum())} / {len(rows)}** | "
        f"{int((ok & (np.abs(J - j_cold) <= REL * j_cold)).sum())} / {int(lower.sum())} / {int(higher.sum())} | "
        f"{int(below_star.sum())} | {np.median(t):.3f} / {np.percentile(t, 90):.3f} / {t.max():.3f} |"
    )
    return row, worse


@dataclass(frozen=True)
class SuiteOptimalityCommand(Command):
    """The held-out suites' tasks re-solved cold."""

    suites: tuple[str, ...] = field(default=tuple(sorted(SUITES)), metadata={"cli": {"choices": sorted(SUITES)}})
    """Held-out suites (training.suites)."""
    n: int | None = None
    """First n tasks of each suite (default: all)."""
    workers: int = 2
    """Worker processes (one task at a time each)."""
    library: tuple[str, ...] = ("default", "0")
    """Values of SolverOptions.library to compare: warm starts from this many nearest tasks of the package's library
    of solved tasks before the windings' multistarts (0: the multistart search alone; 'default': the arm's default,
    expert.solution.LIBRARY_STARTS); integers in [0, 64]."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--workers", self.workers, 1)
        self.library_values  # noqa: B018 - raises for a bad value

    @property
    def library_values(self) -> list[int | None]:
        """``--library`` as ``SolverOptions.library`` values (None: the arm's default)."""
        return [_library_value(v) for v in self.library]


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(SuiteOptimalityCommand, argv, __file__, __doc__)
    lines = [
        "| suite | library | tasks | solved | at the lowest known J | J vs the suite's cold J: equal / lower / higher "
        "| below the suite's J* | cold solve [s]: median / p90 / max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    for name, suite in load_suites(a.suites, a.n).items():
        passive = passive_of(suite.env_id)
        j_star = np.array([r.J_star for r in suite.references])
        j_cold = np.array(suite.J_cold)
        for k in a.library_values:
            jobs = [(i, t.to_dict(), passive, k) for i, t in enumerate(suite.tasks)]
            rows = map_tasks(solve_task, jobs, workers=a.workers, warm_up=_warm_up, desc=f"{name}, library {k}")
            row, worse = summarise(name, _label(k, passive), rows, j_cold, j_star)
            lines.append(row)
            notes.append(
                f"* {name}, library {_label(k, passive)}: above the lowest known J: {', '.join(worse) if worse else 'none'}"
            )
    text = (
        "\n".join(lines)
        + "\n\n"
        + "\n".join(notes)
        + (
            f"\n\nSolver: cold `expert.solve(Problem.from_task(task, passive), options=SolverOptions(library_starts=K))`, K in the "
            f"column library (default: the arm's, expert.solution.LIBRARY_STARTS).  "
            f"At the lowest known J: within {REL:g} (relative) of min(suite J*, this solve).  Times: one process per "
            f"task, {a.workers} worker processes on this machine.\n"
        )
    )
    with markdown(a.markdown, __file__, argv):
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
