"""The plan library against its size and its design choices, on the env's held-out suite.

Builds one library (``training.learners.plan_library.build_library``) from the first ``--demos`` demonstrations of a
finished dataset (its ``.npz`` twin) and ``max(--extra)`` continued tasks, storing states and gains from the first
step (``feedback_from = 0``) so that every feedback start can be measured, then evaluates:

* the library after each number of ``--extra`` tasks (a build with fewer extra tasks is a prefix of this one: the
  extra tasks are one stream, appended in order), with the default agent settings;
* at the largest size, each selection rule (``trust``, ``nearest``, ``energy``) and each feedback start of
  ``--feedback``;
* the continuation the extra tasks are made with, as a solver of the suite's tasks (``--candidates``): its energy
  against the suite's J* (the cold solve with the windings search), and its time per task.  A task solved below
  J* is one whose J* is not the optimum.

Success at 1x, 3x and 10x the env's tolerances, the median J/J*_tol of the successes and the median final error in
tolerances, J* the suite's (the optimum over the target's windings).

    python -m benchmarks.plan_library_scale --npz out/benchmark-full/datasets/rr-passive-elbow-expert-v1.npz \
        --env RRPassiveElbow-v0 --demos 1000 --extra 0 2000 6000 12000 [--markdown results/plan_library_elbow.md]
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, check_input_file, load_suites, parse_command
from benchmarks.report import markdown
from rr_env import Task
from training.common.references import OptimalReference
from training.common.spec import env_spec
from training.datasets.storage import load_npz
from training.evaluate import evaluate
from training.learners.plan_library import (
    PlanLibraryAgent,
    PlanLibraryConfig,
    build_library,
    canonical_key,
    solve_by_continuation,
)
from training.suites import default_suite


def references_from_npz(path: Path, limit: int, max_torque: float) -> list[OptimalReference]:
    """The first ``limit`` episodes of a dataset's ``.npz`` twin as optimal references (u* = action * max_torque)."""
    d = load_npz(path)
    out = []
    for e in range(min(limit, len(d["T"]))):
        xf = tuple(None if np.isnan(v) else float(v) for v in d["xf"][e])
        task = Task(tuple(float(v) for v in d["x0"][e]), xf, float(d["T"][e]), int(d["N"][e]))
        u = d["actions"][d["step_offsets"][e] : d["step_offsets"][e + 1]].reshape(-1).astype(np.float64) * max_torque
        out.append(OptimalReference(task, float(d["J_star"][e]), u, True, float(np.max(np.abs(u)))))
    return out


def measure(agent, env: str, suite) -> dict:
    a = evaluate(agent, env, suite.tasks, suite.references).aggregate
    return {
        "success": a["success_rate"],
        "3x": a["success_rate_3x"],
        "10x": a["success_rate_10x"],
        "J": a["J_ratio"]["median"] if a["J_ratio"] else None,
        "err": a["scaled_error"]["median"],
    }


@dataclass(frozen=True)
class PlanLibraryScaleCommand(Command):
    """The plan library against its size and its design choices."""

    npz: str
    """The .npz twin of a finished dataset."""
    env: str = "RRPassiveElbow-v0"
    """The dataset's environment (its held-out suite)."""
    demos: int = 1000
    """Demonstrations used (the first n)."""
    extra: tuple[int, ...] = (0, 2000, 6000, 12000)
    """Continued tasks."""
    feedback: tuple[float, ...] = (0.0, 0.5, 0.75, 1.0)
    """Feedback starts."""
    seed: int = 0
    """Seed of the continued tasks' stream."""
    candidates: tuple[int, ...] = (1, 3, 8)
    """Continuation candidates."""

    def __post_init__(self) -> None:
        default_suite(self.env)  # a ValueError naming the registered ids for another env
        at_least("--demos", self.demos, 1)
        at_least("--extra", self.extra, 0)
        at_least("--candidates", self.candidates, 1)
        at_least("--seed", self.seed, 0)

    def check(self) -> None:
        super().check()
        check_input_file(self.npz, "--npz")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(PlanLibraryScaleCommand, argv, __file__, __doc__)
    name = default_suite(args.env)
    suite = load_suites([name])[name]
    spec = env_spec(args.env)
    refs = references_from_npz(Path(args.npz), args.demos, spec.max_torque)
    extra = sorted(set(args.extra))
    cfg = PlanLibraryConfig(env_id=args.env, seed=args.seed, extra_tasks=extra[-1], feedback_from=0.0)
    t0 = time.perf_counter()
    marks: dict[int, int] = {}  # entries after each number of continued tasks

    def progress(done: int, total: int, entries: int) -> None:
        marks[done] = entries

    library, hist = build_library(refs, cfg, progress=progress)
    build_s = time.perf_counter() - t0
    marks[0] = hist["demonstrations_kept"]
    default = PlanLibraryConfig(env_id=args.env)
    rows = []
    for e in extra:
        n = marks.get(e, library.n)
        agent = PlanLibraryAgent(library.prefix(n), dataclasses.replace(default, feedback_from=0.75))
        rows.append((f"{len(refs)} demos + {e} continued", n, "trust", 0.75, measure(agent, args.env, suite)))
    for sel in ("nearest", "energy"):
        agent = PlanLibraryAgent(library, dataclasses.replace(default, selection=sel))
        rows.append(
            (f"{len(refs)} demos + {extra[-1]} continued", library.n, sel, 0.75, measure(agent, args.env, suite))
        )
    for fb in args.feedback:
        if fb == 0.75:
            continue
        agent = PlanLibraryAgent(library, dataclasses.replace(default, feedback_from=fb))
        rows.append(
            (f"{len(refs)} demos + {extra[-1]} continued", library.n, "trust", fb, measure(agent, args.env, suite))
        )
    lines = [
        f"Plan library on {args.env}: {suite.name} ({len(suite.tasks)} tasks), library built in {build_s:.0f} s "
        f"({hist['resolves']} warm re-solves; {hist['demonstrations_kept']} of {hist['demonstrations']} "
        f"demonstrations kept, {hist['extra_kept']} of {hist['extra_tasks']} continued tasks)",
        "",
        "| data | entries | selection | feedback from | success | 3x tol | 10x tol | median J/J*_tol | median error / tol |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for what, n, sel, fb, m in rows:
        J = "-" if m["J"] is None else f"{m['J']:.4f}"
        lines.append(
            f"| {what} | {n} | {sel} | {fb:g} N | {100 * m['success']:.1f} % | {100 * m['3x']:.1f} % | "
            f"{100 * m['10x']:.1f} % | {J} | {m['err']:.3g} |"
        )
    lines += [
        "",
        f"Continuation from the {library.n}-entry library as a solver of the suite's tasks (energy against "
        "the suite's J*, the cold solve with the windings search):",
        "",
        "| candidates | ms / task | at J* or below (1e-6) | within 1 % | below J* by > 0.1 % | no optimum |",
        "|---|---|---|---|---|---|",
    ]
    for c in args.candidates:
        t1 = time.perf_counter()
        ratios = []
        for task, ref in zip(suite.tasks, suite.references):
            sol = solve_by_continuation(library, task, candidates=c)
            T = canonical_key(task, library.passive)[1]
            ratios.append(np.inf if sol is None else sol.cost / (ref.J_star * T**3))
        ms = 1e3 * (time.perf_counter() - t1) / len(suite.tasks)
        r = np.array(ratios)
        below = ", ".join(f"#{i}: {r[i]:.3f}" for i in np.flatnonzero(r < 0.999))
        lines.append(
            f"| {c} | {ms:.1f} | {100 * np.mean(r <= 1 + 1e-6):.1f} % | {100 * np.mean(r <= 1.01):.1f} % | "
            f"{int(np.sum(r < 0.999))}{f' ({below})' if below else ''} | {int(np.sum(~np.isfinite(r)))} |"
        )
    with markdown(args.markdown, __file__, argv):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
