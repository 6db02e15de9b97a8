"""Where a cold passive-elbow solve spends its time, and whether its starts could stop early.

    python -m benchmarks.elbow_cold_trace [--suite elbow-heldout] [--n 200] [--every 5] [--workers 2] [--markdown PATH]

**Trace.**  Every task of the suite is solved as ``expert.solve`` solves it cold (the windings search with the
package's library of solved tasks, ``expert.variants.windings.search``), with a ``solve_literal`` that times each
sub-solve and records its kind: a *library* start (warm from a solved neighbour), a *continuation* (warm from
another winding's optimum) or a *cold* one-start solve.  Reported: the share of the total time in each kind and
Newton phase (damped Newton, then the globalised fallback; converged or not), and where each task's optimum
came from (a sub-solve whose J is within 1e-6 of the task's).

**Early stops.**  On every ``--every``-th task the library starts are rerun phase by phase, each Newton loop
restarted with ``max_iter = 1, 2, ...`` to get its iterates, and for each start the first iteration whose
iterate lies within a relative distance r (``max |U - U*| / (1 + |U*|)``) of an optimum an earlier start at the
same winding converged to: the iterations a multi-level-single-linkage stop (stop a start that joins a known
optimum) would save, and how often such a stop would be wrong (the start converges elsewhere).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, load_suites, map_tasks, parse_command
from benchmarks.report import markdown
from expert import Problem, SolverOptions
from expert.core import discretization as dz
from expert.core.globalization import regularized_newton
from expert.core.initial import warm_start
from expert.core.newton import damped_newton_compiled
from expert.library import default_library
from expert.solver import _solve_literal_lean
from expert.targets import literal
from expert.variants import windings
from rr_env.cli import fail
from rr_env.tasks import Task

REL = 1e-6
RADII = (1e-2, 1e-3, 1e-4)
LIBRARY_OPTIONS_ITER = windings.LIBRARY_MAX_ITER


def trace_task(task: dict) -> dict:
    """The cold solve of one task, every sub-solve timed: ``{"J", "seconds", "calls": [...]}``."""
    problem = Problem.from_task(Task.from_dict(task), "elbow")
    calls: list[dict] = []

    def timed(p, guess=None, options=None):
        t0 = time.perf_counter()
        s = _solve_literal_lean(p, guess=guess, options=options)
        kind = (
            "library" if options.max_iter == LIBRARY_OPTIONS_ITER else ("continuation" if guess is not None else "cold")
        )
        calls.append(
            {
                "kind": kind,
                "seconds": time.perf_counter() - t0,
                "ok": bool(s.success),
                "J": float(s.cost),
                "phases": [(r.method, bool(r.converged), float(r.seconds)) for r in s.starts],
            }
        )
        return s

    opts = SolverOptions()
    t0 = time.perf_counter()
    best = windings.search(problem, timed, opts, None, default_library("elbow"))
    return {"J": float(best.cost), "seconds": time.perf_counter() - t0, "calls": calls}


def _distance(U: np.ndarray, K: np.ndarray) -> float:
    return float(np.max(np.abs(U - K) / (1.0 + np.abs(K))))


def early_stops(task: dict) -> list[dict]:
    """Per library start and Newton phase: iterations, convergence, and the first iteration within each radius of
    an optimum an earlier start at the same winding converged to."""
    problem = Problem.from_task(Task.from_dict(task), "elbow")
    tol = SolverOptions().tol
    known: dict[tuple, list[np.ndarray]] = {}
    out = []
    for st in default_library("elbow").starts(problem, SolverOptions().library_starts_for("elbow")):
        try:
            lp = literal(problem, st.winding)
        except ValueError:
            continue
        disc = dz.Discretization.from_problem(lp)
        U0 = warm_start(lp, st.guess.problem, st.guess.x, st.guess.u, st.guess.lam).X[1:].copy()
        U0[-1, disc.fixed] = disc.target[disc.fixed]
        phases = (
            ("damped", lambda k: damped_newton_compiled(dz.Workspace(disc), U0, tol=tol, max_iter=k)),
            ("globalised", lambda k: regularized_newton(disc, U0, tol=tol, max_iter=k, workspace=dz.Workspace(disc))),
        )
        for phase, run in phases:
            res = run(LIBRARY_OPTIONS_ITER)
            roots = known.get(st.winding, [])
            first: dict[float, int] = {}
            for k in range(1, res.iterations + 1) if roots else ():
                Uk = (run(k).z if k < res.iterations else res.z).reshape(disc.N, 9)
                d = min(_distance(Uk, K) for K in roots)
                first.update({r: k for r in RADII if r not in first and d <= r})
                if len(first) == len(RADII):
                    break
            Uf = res.z.reshape(disc.N, 9)
            joins_known = bool(res.converged and roots and min(_distance(Uf, K) for K in roots) <= 1e-6)
            out.append(
                {
                    "phase": phase,
                    "converged": bool(res.converged),
                    "iterations": int(res.iterations),
                    "first": first,
                    "joins_known": joins_known,
                }
            )
            if res.converged:
                known.setdefault(st.winding, []).append(Uf.copy())
                break
    return out


@dataclass(frozen=True)
class ElbowColdTraceCommand(Command):
    """Where a cold passive-elbow solve spends its time."""

    suite: str = "elbow-heldout"
    """A passive-elbow suite of training.suites."""
    n: int | None = None
    """First n tasks (default: all)."""
    every: int = 5
    """Early stops: every k-th task of the trace."""
    workers: int = 2
    """Worker processes (one task at a time each)."""
    markdown: str | None = field(default=None, kw_only=True, metadata={"cli": {"metavar": "PATH"}})
    """Write the tables to this file (under a provenance header: command, date, commit, machine, versions)."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--every", self.every, 1)
        at_least("--workers", self.workers, 1)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ElbowColdTraceCommand, argv, __file__, __doc__)
    suite = load_suites([a.suite], a.n)[a.suite]
    if "Elbow" not in suite.env_id:
        raise SystemExit(fail(f"{a.suite} is not a passive-elbow suite"))
    tasks = [t.to_dict() for t in suite.tasks]
    traces = map_tasks(trace_task, tasks, workers=a.workers, desc="trace")
    sample = tasks[:: a.every]
    stops = map_tasks(early_stops, sample, workers=a.workers, desc="early stops")

    total = sum(t["seconds"] for t in traces)
    share: Counter = Counter()
    sources: Counter = Counter()
    for t in traces:
        won = set()
        for c in t["calls"]:
            for method, conv, sec in c["phases"]:
                phase = "damped Newton" if method == "newton" else "globalised Newton"
                share[(c["kind"], phase, "converged" if conv else "failed")] += sec
            if c["ok"] and abs(c["J"] - t["J"]) <= REL * t["J"]:
                won.add(f"{c['kind']} ({'globalised' if c['phases'][-1][0] != 'newton' else 'damped'})")
        sources[" and ".join(sorted(won)) or "none"] += 1
    lines = [
        f"## Time of the cold solve by sub-solve ({a.suite}, {len(traces)} tasks, median "
        f"{np.median([t['seconds'] for t in traces]):.3f} s)",
        "",
        "| sub-solve | Newton phase | outcome | share of the time |",
        "|---|---|---|---|",
    ]
    for (kind, phase, outcome), sec in sorted(share.items(), key=lambda kv: -kv[1]):
        lines.append(f"| {kind} | {phase} | {outcome} | {100 * sec / total:.1f} % |")
    lines += ["", "| where the task's optimum came from (sub-solves within 1e-6 of its J) | tasks |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in sources.most_common()]
    n_conv = sum(1 for s in sum(stops, []) if s["converged"])
    lines += [
        "",
        f"## Early stops at a known optimum (every {a.every}th task: {len(sample)} tasks, "
        f"{sum(len(s) for s in stops)} Newton phases of library starts, {n_conv} converged)",
        "",
        "| radius r | damped iterations saved | globalised iterations saved | stops | stops at the wrong optimum |",
        "|---|---|---|---|---|",
    ]
    for r in RADII:
        saved = {"damped": 0, "globalised": 0}
        spent = {"damped": 0, "globalised": 0}
        n_stop = wrong = 0
        for s in sum(stops, []):
            spent[s["phase"]] += s["iterations"]
            k = s["first"].get(r)
            if k is not None:
                n_stop += 1
                saved[s["phase"]] += s["iterations"] - k
                wrong += s["converged"] and not s["joins_known"]
        lines.append(
            f"| {r:g} | {saved['damped']} / {spent['damped']} ({100 * saved['damped'] / max(spent['damped'], 1):.1f} %) | "
            f"{saved['globalised']} / {spent['globalised']} ({100 * saved['globalised'] / max(spent['globalised'], 1):.1f} %) | "
            f"{n_stop} | {wrong} |"
        )
    text = "\n".join(lines) + "\n"
    with markdown(a.markdown, __file__, argv):
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
