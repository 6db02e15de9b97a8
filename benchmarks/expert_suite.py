"""Seeded random robustness suite of the expert: solve sampled tasks, check every solution independently.

The tasks come from :class:`rr_env.tasks.TaskSampler` (its class docstring documents the distribution):

| passive    | tasks |
|------------|-------|
| ``elbow``    | rest-to-rest moves: theta(0) ~ U[-pi, pi]^2, theta(T) = theta(0) + U[-pi/2, pi/2]^2, T ~ U[1, 3] s, N = 64 |
| ``shoulder`` | theta2 targets at rest, theta1 and dtheta1 free: theta(0) ~ U[-pi, pi]^2, dtheta(0) ~ U[-2, 2]^2 rad/s, theta2(T) = theta2(0) + U[-pi, pi], dtheta2(T) = 0, T ~ U[1, 3] s, N = 64 |

Each task is solved with :func:`expert.solve` from its default initialiser, and every returned solution is
checked independently of the solver:

* **replay**: its ``u`` is replayed with :func:`rr_env.integrators.rollout` (implicit midpoint, the same N);
  ``replay_error`` is the largest deviation of the replayed final state from the target over the components
  the solver imposes (``Problem.solver_fixed``: fixed and not implied by the conservation laws);
* **cost**: ``cost_error = |T/N sum u_k^2 - cost| / max(1, |cost|)``.

(:func:`expert.replay.verify_solution`.)

A task counts as solved when the solver reports success *and* both checks pass (``tol`` = 1e-6).
Results are appended to a JSON-lines file as they come (one object per task), so an interrupted run resumes
where it stopped: tasks already in the file (same passive joint, seed, index and task) are not solved again.
The file does not record the solver's version: start a new file after changing the solver.

CLI::

    python -m benchmarks.expert_suite --passive elbow --n 200 --seed 0 --out out/suite_elbow.jsonl
    python -m benchmarks.expert_suite --passive elbow --n 50 --seed 0 --max-torque 400 --out out/suite_elbow_400.jsonl

With ``--max-torque U`` every task is solved with ``|u| <= U`` (:mod:`expert.variants.limits`) and a task counts as solved
only when the torques also replay through ``gym.make(..., max_torque=U)`` onto the target (1e-6) with
``|action| <= 1`` (:func:`benchmarks.limits_check.limited_solver`).

Every argument is checked before the first task is solved: a bad one is one line ``error: ...`` on stderr and exit
status 2 (``--n`` an integer >= 1, ``--seed`` >= 0, ``--tol`` in [1e-15, 1], ``--min-rate`` in [0, 1],
``--max-torque`` in (0, 1e9] N m, ``--out`` a file that can be written, ``--compare`` a readable file).  Ctrl-C
stops the run within a fraction of a second (also inside a compiled solve: :func:`rr_env.cli.run_interruptibly`) with
one line saying how to resume, exit status 130.  ``--markdown PATH`` also writes the report to PATH under a
provenance header.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from benchmarks.common import Command, parse_command
from benchmarks.limits_check import limited_solver
from benchmarks.report import markdown
from expert import Problem
from expert import solve as expert_solve
from expert.replay import DEFAULT_TOL, verify_solution
from rr_env.cli import INTERRUPTED_STATUS as INTERRUPTED
from rr_env.cli import check_output_file, exit_process, run_interruptibly
from rr_env.envs import DEFAULT_MAX_TORQUE
from rr_env.params import ArmParams
from rr_env.tasks import Task, TaskSampler

__all__ = ["TaskResult", "SuiteReport", "run_suite", "load_results", "compare_costs", "ExpertSuiteCommand", "main"]


@dataclass(frozen=True)
class TaskResult:
    """One line of the suite's JSON-lines file."""

    passive: str
    seed: int
    index: int
    task: dict
    """``rr_env.tasks.Task.to_dict()``."""
    solved: bool
    """Solver success and independent verification passed."""
    success: bool
    """What the solver reported."""
    status: str
    message: str
    cost: float | None
    iterations: int | None
    wall_time: float
    """Seconds spent in ``solve`` (the checks excluded)."""
    replay_error: float | None
    cost_error: float | None
    how: str
    """The solver's account of how the solution was found (``Solution.how``), if any."""
    max_abs_u: float | None = None
    """Peak torque ``max_k |u_k|`` of the returned solution [N m] (compare with the env's ``max_torque``)."""

    def to_json(self) -> str:
        d = asdict(self)
        for k in ("cost", "replay_error", "cost_error"):
            v = d[k]
            if v is not None and not math.isfinite(v):
                d[k] = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return json.dumps(d)

    @classmethod
    def from_json(cls, line: str) -> TaskResult:
        d = json.loads(line)
        for k in ("cost", "replay_error", "cost_error"):
            if isinstance(d.get(k), str):
                d[k] = float(d[k])
        return cls(**d)


@dataclass(frozen=True)
class SuiteReport:
    """All task results of one suite run (including those resumed from the output file)."""

    passive: str
    seed: int
    results: tuple[TaskResult, ...]

    @property
    def n_tasks(self) -> int:
        return len(self.results)

    @property
    def n_solved(self) -> int:
        return sum(r.solved for r in self.results)

    @property
    def success_rate(self) -> float:
        return self.n_solved / self.n_tasks if self.results else math.nan

    @property
    def failures(self) -> tuple[TaskResult, ...]:
        return tuple(r for r in self.results if not r.solved)

    @property
    def false_successes(self) -> tuple[TaskResult, ...]:
        """Solutions the solver called successful but which failed the independent check (should be none)."""
        return tuple(r for r in self.results if r.success and not r.solved)

    def to_markdown(self) -> str:
        """Summary table, wall-time statistics and one line per failure."""
        ok = [r for r in self.results if r.solved]
        wt = np.array([r.wall_time for r in self.results]) if self.results else np.array([math.nan])
        its = np.array([r.iterations for r in ok if r.iterations is not None] or [math.nan], dtype=float)
        rep = np.array([r.replay_error for r in ok if r.replay_error is not None] or [math.nan])
        lines = [
            "| passive | seed | tasks | solved | success rate | solver-reported success but failed check | "
            "median / max solve s | tasks/s | median iterations | max replay error (solved) |",
            "|---|---|---|---|---|---|---|---|---|---|",
            f"| {self.passive} | {self.seed} | {self.n_tasks} | {self.n_solved} | {100 * self.success_rate:.1f}% | "
            f"{len(self.false_successes)} | {np.median(wt):.4f} / {np.max(wt):.4f} | {(len(wt) / np.sum(wt) if np.sum(wt) > 0 else math.nan):.2f} | "
            f"{np.median(its):.0f} | {np.max(rep):.2e} |",
        ]
        um = np.array([r.max_abs_u for r in ok if r.max_abs_u is not None])
        if um.size:
            lines += [
                "",
                f"Peak optimal torque max_k |u_k| over the solved tasks: median {np.median(um):.1f} N m, "
                f"max {np.max(um):.1f} N m; {int(np.sum(um > DEFAULT_MAX_TORQUE))} tasks above the environments' "
                f"default max_torque of {DEFAULT_MAX_TORQUE:g} N m.",
            ]
        hows: dict[str, int] = {}
        for r in ok:
            hows[_how_key(r.how)] = hows.get(_how_key(r.how), 0) + 1
        if hows:
            lines += [
                "",
                "How the solved tasks were found (from `Solution.how`: the start that gave the returned optimum):",
                "",
            ]
            lines += [f"- {k}: {v}" for k, v in sorted(hows.items(), key=lambda kv: -kv[1])]
        if self.failures:
            lines += [
                "",
                "| index | task | status | message | replay error | cost error |",
                "|---|---|---|---|---|---|",
            ]
            for r in self.failures:
                t = r.task
                lines.append(
                    f"| {r.index} | x0={_fmt(t['x0'])} xf={_fmt(t['xf'])} T={t['T']:.3f} | {r.status} | "
                    f"{r.message.replace('|', '/')} | {_g(r.replay_error)} | {_g(r.cost_error)} |"
                )
        return "\n".join(lines)


def _how_key(how: str) -> str:
    m = re.search(r"from start \d+ \(([^)]*)\)", how or "")
    if m:
        return f"start '{m.group(1)}'"
    return (how or "(no how)").split(";")[0].split(":")[0].strip()


def _fmt(v: Iterable) -> str:
    return "(" + ", ".join("free" if c is None else f"{c:.3f}" for c in v) + ")"


def _g(v: float | None) -> str:
    return "-" if v is None else f"{v:.2e}"


def _load_done(path: Path, passive: str, seed: int, tasks: list[Task]) -> dict[int, TaskResult]:
    done: dict[int, TaskResult] = {}
    if not path.exists():
        return done
    with path.open() as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                r = TaskResult.from_json(line)
            except (ValueError, TypeError, KeyError):
                continue  # a line cut short by an interruption
            if (
                r.passive == passive
                and r.seed == seed
                and 0 <= r.index < len(tasks)
                and r.task == tasks[r.index].to_dict()
            ):
                done[r.index] = r
    return done


def _solve_one(
    solve: Callable, problem: Any, passive: str, seed: int, index: int, task: Task, tol: float
) -> TaskResult:
    t0 = time.perf_counter()
    try:
        sol = solve(problem)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # noqa: BLE001 - a crash on one task is a reported failure, not a crashed suite
        return TaskResult(
            passive,
            seed,
            index,
            task.to_dict(),
            False,
            False,
            "exception",
            f"{type(exc).__name__}: {exc}",
            None,
            None,
            time.perf_counter() - t0,
            None,
            None,
            "",
        )
    wall = time.perf_counter() - t0
    success = bool(getattr(sol, "success", False))
    status = str(getattr(sol, "status", ""))
    message = str(getattr(sol, "message", ""))
    cost = float(getattr(sol, "cost", math.nan))
    iters = getattr(sol, "iterations", None)
    how = str(getattr(sol, "how", "") or "")
    v = verify_solution(problem, sol.u, cost, tol)
    solved = success and v.ok
    if success and not v.ok:
        status, message = "verification_failed", f"solver reported success but {v.message}"
    u = np.asarray(sol.u, dtype=np.float64)
    umax = float(np.max(np.abs(u))) if u.size and np.all(np.isfinite(u)) else None
    return TaskResult(
        passive,
        seed,
        index,
        task.to_dict(),
        solved,
        success,
        status,
        message,
        cost,
        None if iters is None else int(iters),
        wall,
        v.replay_error,
        v.cost_error,
        how,
        umax,
    )


def run_suite(
    passive: str,
    n_tasks: int = 200,
    seed: int = 0,
    *,
    out: str | os.PathLike | None = None,
    params: ArmParams = ArmParams(),
    sampler: TaskSampler | None = None,
    solve: Callable[[Any], Any] | None = None,
    tol: float = DEFAULT_TOL,
    progress: bool = True,
) -> SuiteReport:
    """Solve ``n_tasks`` tasks of ``TaskSampler(passive).sample_many(n_tasks, seed)`` and check every solution.

    | argument | meaning |
    |----------|---------|
    | ``out`` | JSON-lines file; results are appended as they come, tasks already in it are skipped (resume) |
    | ``sampler`` | the task distribution (default ``TaskSampler(passive)``; its ``passive`` must match) |
    | ``solve`` | ``problem -> solution`` (default :func:`expert.solve` from its default initialiser) |
    | ``tol`` | tolerance of the replay and cost checks |
    | ``progress`` | show a tqdm bar |
    """
    sampler = TaskSampler(passive) if sampler is None else sampler
    if sampler.passive != passive:
        raise ValueError(f"sampler.passive = {sampler.passive!r} differs from passive = {passive!r}")
    if isinstance(n_tasks, bool) or not isinstance(n_tasks, int) or n_tasks < 0:
        raise ValueError(f"n_tasks must be a non-negative integer, got {n_tasks!r}")
    if not (tol > 0):
        raise ValueError(f"tol must be positive, got {tol!r}")
    if solve is None:
        solve = expert_solve
    tasks = sampler.sample_many(n_tasks, seed)
    path = None if out is None else Path(out)
    done = {} if path is None else _load_done(path, passive, seed, tasks)
    results: dict[int, TaskResult] = dict(done)
    fh = None
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = path.open("a+")
        fh.seek(0, os.SEEK_END)
        if fh.tell() > 0:
            fh.seek(fh.tell() - 1)
            if fh.read(1) != "\n":
                fh.write("\n")  # end a line cut short by an interruption
    try:
        todo = [i for i in range(n_tasks) if i not in done]
        bar = tqdm(todo, desc=f"suite {passive}", disable=not progress, initial=len(done), total=n_tasks)
        n_bad = sum(not r.solved for r in done.values())
        for i in bar:
            try:
                problem = Problem.from_task(tasks[i], passive, params)
            except ValueError as exc:  # e.g. unreachable with a passive shoulder: a reported failure
                r = TaskResult(
                    passive,
                    seed,
                    i,
                    tasks[i].to_dict(),
                    False,
                    False,
                    "invalid_problem",
                    str(exc),
                    None,
                    None,
                    0.0,
                    None,
                    None,
                    "",
                )
            else:
                r = _solve_one(solve, problem, passive, seed, i, tasks[i], tol)
            results[i] = r
            n_bad += not r.solved
            if fh is not None:
                fh.write(r.to_json() + "\n")
                fh.flush()
            bar.set_postfix(failed=n_bad)
    finally:
        if fh is not None:
            fh.close()
    return SuiteReport(passive, seed, tuple(results[i] for i in sorted(results)))


def load_results(path: str | os.PathLike) -> list[TaskResult]:
    """All task results of a JSON-lines file written by :func:`run_suite` (last entry per index wins)."""
    out: dict[int, TaskResult] = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            try:
                r = TaskResult.from_json(line)
            except (ValueError, TypeError):
                continue  # a line cut short by an interruption
            out[r.index] = r
    return [out[i] for i in sorted(out)]


def compare_costs(base: Iterable[TaskResult], new: Iterable[TaskResult], rel: float = 1e-6) -> str:
    """Markdown comparison of the optima of two runs of the same suite (e.g. before and after a solver change).

    Per task solved by both: J lower / equal (within ``rel``) / higher in ``new``; and the share of tasks at
    which each run found the lowest J that either run found (it must not fall when the solver changes)."""
    b = {r.index: r for r in base}
    n = {r.index: r for r in new}
    both = [i for i in sorted(set(b) & set(n)) if b[i].solved and n[i].solved]
    lower, equal, higher = [], [], []
    at_min_b = at_min_n = 0
    for i in both:
        jb, jn = float(b[i].cost), float(n[i].cost)
        d = (jn - jb) / max(1.0, abs(jb))
        (lower if d < -rel else higher if d > rel else equal).append((i, jb, jn))
        jmin = min(jb, jn)
        at_min_b += jb <= jmin + rel * max(1.0, abs(jmin))
        at_min_n += jn <= jmin + rel * max(1.0, abs(jmin))
    lines = [
        "| tasks solved by both | new J lower | equal (rel 1e-6) | new J higher | at the lowest J found: base | new |",
        "|---|---|---|---|---|---|",
        f"| {len(both)} | {len(lower)} | {len(equal)} | {len(higher)} | {at_min_b} | {at_min_n} |",
    ]
    for name, rows in (("lower", lower), ("higher", higher)):
        if rows:
            lines.append(f"\nNew J {name}: " + ", ".join(f"#{i}: {jb:.6g} -> {jn:.6g}" for i, jb, jn in rows))
    only_b = sum(1 for i in set(b) & set(n) if b[i].solved and not n[i].solved)
    only_n = sum(1 for i in set(b) & set(n) if n[i].solved and not b[i].solved)
    lines.append(f"\nSolved only by the base run: {only_b}; only by the new run: {only_n}.")
    return "\n".join(lines)


def _readable_file(path: str, what: str) -> Path:
    p = Path(path)
    if not p.is_file() or not os.access(p, os.R_OK):
        raise ValueError(f"{what}: {path} is not a readable file" + (" (it is a directory)" if p.is_dir() else ""))
    return p


@dataclass(frozen=True)
class ExpertSuiteCommand(Command):
    """Seeded random robustness suite of the expert."""

    passive: Literal["elbow", "shoulder"]
    """The passive joint (it chooses the tasks' distribution: below)."""
    n: int = 200
    """Number of tasks, an integer >= 1."""
    seed: int = 0
    """Seed of the task sampler, an integer >= 0."""
    out: str | None = None
    """JSON-lines results file (appended; resumes)."""
    tol: float = DEFAULT_TOL
    """Tolerance of the replay and cost checks, in [1e-15, 1]."""
    min_rate: float = 0.99
    """Exit status 1 when the success rate is lower, in [0, 1]."""
    progress: bool = True
    """Show a progress bar (stderr)."""
    compare: str | None = field(default=None, metadata={"cli": {"metavar": "BASE.jsonl"}})
    """After the run, compare its optima with an earlier run's results file (e.g. of another solver version)."""
    max_torque: float | None = field(default=None, metadata={"cli": {"metavar": "U"}})
    """Solve every task with |u| <= U N m, U in (0, 1e9] (expert.variants.limits); a task then counts as solved only
    if its torques also replay through gym.make(..., max_torque=U) onto the target with |action| <= 1 (default: no
    limit)."""

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"--n: must be an integer >= 1, got {self.n}")
        if self.seed < 0:
            raise ValueError(f"--seed: must be an integer >= 0, got {self.seed}")
        if not 1e-15 <= self.tol <= 1.0:
            raise ValueError(f"--tol: must lie in [1e-15, 1], got {self.tol!r}")
        if not 0.0 <= self.min_rate <= 1.0:
            raise ValueError(f"--min-rate: must lie in [0, 1], got {self.min_rate!r}")
        if self.max_torque is not None and not 1e-9 <= self.max_torque <= 1e9:
            raise ValueError(f"--max-torque: must lie in (0, 1e9] N m, got {self.max_torque!r}")

    def check(self) -> None:
        super().check()
        if self.out is not None:
            check_output_file(self.out, "--out")
        if self.compare is not None:
            _readable_file(self.compare, "--compare")


PROG = "python -m benchmarks.expert_suite"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks.expert_suite``: run the suite, print the Markdown report; exit status 1 below
    ``--min-rate``, 2 for a bad argument (one ``error:`` line, checked before any task is solved), 130 for Ctrl-C (one
    line; the finished tasks are in ``--out``, and the same command resumes from them)."""
    a = parse_command(ExpertSuiteCommand, argv, __file__, __doc__)
    solver = None if a.max_torque is None else limited_solver(a.max_torque, tol=a.tol)
    try:
        report = run_interruptibly(
            lambda: run_suite(a.passive, a.n, a.seed, out=a.out, tol=a.tol, progress=a.progress, solve=solver)
        )
    except KeyboardInterrupt:
        where = f"rerun the same command to resume from {a.out}" if a.out is not None else "nothing was kept (no --out)"
        print(f"{PROG}: interrupted (Ctrl-C); {where}", file=sys.stderr)
        return INTERRUPTED
    with markdown(a.markdown, __file__, argv):
        print(report.to_markdown())
        if a.compare is not None:
            base = [r for r in load_results(a.compare) if r.passive == a.passive and r.seed == a.seed and r.index < a.n]
            print(f"\n### Optima against {a.compare}\n")
            print(compare_costs(base, report.results))
    return 0 if report.success_rate >= a.min_rate else 1


if __name__ == "__main__":
    exit_process(main())
