"""J* is the optimum of the env's task: the held-out suites' J* against cold solves at other windings.

For every task of a held-out suite (target angles modulo 2 pi, J* from ``expert.solve``'s winding search,
``expert.variants.windings``) this solves, cold and with the default multistart (16 starts), the literal problem at

* the literal target (winding (0, 0)) and its neighbours: the 8 windings around it (passive elbow) or the 2
  (passive shoulder, theta2 only);
* the 8 / 2 neighbours of the winding J* reached (off-diagonal ones included: the passive link's whole absolute
  turns, which the search does not try);
* every winding along the search direction (the elbow's diagonal (k, -k), the shoulder's theta2 axis) whose
  rigorous lower bound (``expert.variants.windings.lower_bound``) does not exclude it, i.e. every winding of that line
  that could still beat J*.

A *violation* is a winding whose cold solve beats J* by more than 1e-6 (relative).  It also times the search
against the plain cold solve of the literal target (the cost of the windings), and reports how far J* moved
from the literal optimum.

    python -m benchmarks.windings_check [--suites elbow-heldout shoulder-heldout] [--n 200] [--workers 2]
        [--markdown results/windings_check.md] [--json out/windings_check.json]
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.common import (
    Command,
    at_least,
    benchmark_command,
    check_input_file,
    load_suites,
    map_tasks,
    parse_command,
)
from benchmarks.report import command, header, write
from expert import Problem, paper_problem, solve
from expert.variants.windings import BOUND_MARGIN, literal, lower_bound, plan
from rr_env import Task
from rr_env.cli import check_output_file
from training.common.references import solution_from_reference
from training.suites import SUITES, load_suite, passive_of

REL = 1e-6
LINE_MAX = 12
"""Largest number of turns along the search line checked (the bound excludes the rest long before)."""


def _neighbours(k: tuple[int, int], passive: str) -> list[tuple[int, int]]:
    if passive == "elbow":
        return [(k[0] + a, k[1] + b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
    return [(0, k[1] - 1), (0, k[1] + 1)]


def _warm_up() -> None:
    """Compile the kernels in a worker before its first timed solve."""
    for k in (1, 3):
        solve(paper_problem(k))


def check_task(args: tuple) -> dict:
    """Everything measured for one suite task (runs in a worker)."""
    index, task_dict, passive, J_star = args
    task = Task.from_dict(task_dict)
    p = Problem.from_task(task, passive)
    t0 = time.perf_counter()
    sol = solve(p)
    t_mod = time.perf_counter() - t0
    t0 = time.perf_counter()
    lit = solve(Problem.from_task(task.literal(), passive))
    t_lit = time.perf_counter() - t0
    found = tuple(sol.winding)
    Js: dict[tuple[int, int], float | None] = {(0, 0): lit.cost if lit.success else None}
    todo = set(_neighbours((0, 0), passive)) | set(_neighbours(found, passive)) | {found}
    d = plan(p).directions[0]
    for s in (1, -1):
        for j in range(0, LINE_MAX + 1):
            k = (found[0] + s * j * d[0], found[1] + s * j * d[1])
            try:
                b = lower_bound(literal(p, k))
            except ValueError:
                break
            if b > (1.0 + BOUND_MARGIN) * J_star:
                break
            todo.add(k)
    for k in sorted(todo - set(Js)):
        try:
            lp = literal(p, k)
        except ValueError:
            continue
        r = solve(lp)
        Js[k] = r.cost if r.success else None
    ok = {k: v for k, v in Js.items() if v is not None}
    kmin = min(ok, key=ok.get)
    off = [v for k, v in ok.items() if (k[0] + k[1] != found[0] + found[1]) and passive == "elbow"]
    return {
        "index": index,
        "J_star": J_star,
        "J_search": sol.cost if sol.success else None,
        "winding": list(found),
        "J_literal": Js[(0, 0)],
        "t_search": t_mod,
        "t_literal": t_lit,
        "checked": len(Js),
        "J_min_checked": ok[kmin],
        "winding_min_checked": list(kmin),
        "violation": ok[kmin] < J_star * (1.0 - REL),
        "off_diagonal_ratio": (min(off) / J_star) if off else None,
    }


def below_optimum(eval_doc: dict, passive: str) -> dict:
    """An agent's successes below J* checked against the optimum of the state it actually reached.

    Within the env's tolerance an agent may stop short of the target and so spend a little less than J*.  For
    every successful task with ``J < J* (1 - 1e-6)`` the expert solves the literal problem whose target is the
    agent's final state (the imposed components, at J*'s winding), warm from J*'s solution and, where the agent is
    below that local optimum, over every winding too (the default solve of the reached state's modulo target: an
    agent may end a whole turn of both links away from J*'s motion); ``J`` below the lower of the two by more than
    1e-6 would mean J* is not the optimum, or that the agent's motion is one the env integrates otherwise than
    the expert's transcription (steps the env refines, ``max_step_angle``).  Returns the smallest J/J* (the exact
    target's optimum) and J/J*_tol (the tolerance box's: the evaluation's ``J_ratio``) of the successes, the
    number of tasks below J* and the ones that contradict the reached state's optimum.
    """
    suite_id = eval_doc.get("suite", {})
    suite = load_suite(suite_id["name"], suite_id.get("n"))
    rows = eval_doc["tasks"]
    below, bad, ratios, exact = 0, [], [], []
    for i, (row, ref) in enumerate(zip(rows, suite.references)):
        if not row["success"] or row["J_ratio"] is None:
            continue
        ratios.append(row["J_ratio"])
        exact.append(row["J"] / ref.J_star)
        if row["J"] >= ref.J_star * (1.0 - REL):
            continue
        below += 1
        task = Task.from_dict(row["task"])
        base = task.literal(tuple(ref.winding))
        xf = [None if v is None else v + (row["final_error"][j] or 0.0) for j, v in enumerate(base.xf)]
        reached = Problem.from_task(Task(base.x0, tuple(xf), base.T, base.N, angles="literal"), passive)
        guess = solution_from_reference(ref, passive)
        r = solve(reached, guess=guess)
        if not r.success or row["J"] < r.cost * (1.0 - REL):
            # a warm solve is local, and the agent may have ended at another winding: the reached state's
            # optimum over the windings (the default solve of its modulo target)
            xf_mod = [None if v is None else v + (row["final_error"][j] or 0.0) for j, v in enumerate(task.xf)]
            cold = solve(Problem.from_task(Task(task.x0, tuple(xf_mod), task.T, task.N, angles="modulo"), passive))
            if cold.success and (not r.success or cold.cost < r.cost):
                r = cold
        if r.success and row["J"] < r.cost * (1.0 - REL):
            bad.append({"index": i, "J": row["J"], "J_star": ref.J_star, "J_star_reached": r.cost})
    return {
        "agent": eval_doc.get("agent", {}).get("kind", "?"),
        "min_J_ratio": min(ratios) if ratios else None,
        "min_J_ratio_exact": min(exact) if exact else None,
        "below_J_star": below,
        "contradictions": bad,
    }


def _q(a, qs=(50, 90)) -> str:
    return " / ".join(f"{np.percentile(a, q):.3g}" for q in qs)


def summarise(name: str, rows: list[dict]) -> tuple[str, dict]:
    J = np.array([r["J_star"] for r in rows])
    L = np.array([r["J_literal"] if r["J_literal"] is not None else math.inf for r in rows])
    ratio = J / L
    moved = ratio < 1.0 - REL
    viol = [r for r in rows if r["violation"]]
    ts, tl = np.array([r["t_search"] for r in rows]), np.array([r["t_literal"] for r in rows])
    off = [r["off_diagonal_ratio"] for r in rows if r["off_diagonal_ratio"] is not None]
    search_dev = max(abs(r["J_search"] - r["J_star"]) / r["J_star"] for r in rows if r["J_search"] is not None)
    s = {
        "suite": name,
        "tasks": len(rows),
        "moved": int(moved.sum()),
        "violations": len(viol),
        "ratio_quantiles": {q: float(np.percentile(ratio, q)) for q in (0, 10, 25, 50, 75, 90, 100)},
        "t_search_median": float(np.median(ts)),
        "t_search_p90": float(np.percentile(ts, 90)),
        "t_literal_median": float(np.median(tl)),
        "t_literal_p90": float(np.percentile(tl, 90)),
        "windings_checked_mean": float(np.mean([r["checked"] for r in rows])),
        "off_diagonal_min_ratio": min(off) if off else None,
        "search_vs_stored_max_rel": search_dev,
        "violating_tasks": [r["index"] for r in viol],
    }
    q = s["ratio_quantiles"]
    offr = "-" if s["off_diagonal_min_ratio"] is None else f"{s['off_diagonal_min_ratio']:.2f}"
    md = (
        f"| {name} | {len(rows)} | {s['moved']} ({100 * s['moved'] / len(rows):.1f} %) | "
        f"{q[0]:.3f} / {q[10]:.3f} / {q[25]:.3f} / {q[50]:.3f} / {q[75]:.3f} / {q[90]:.3f} / {q[100]:.3f} | "
        f"{s['windings_checked_mean']:.1f} | {s['violations']} | {offr} | {_q(tl)} | {_q(ts)} |"
    )
    return md, s


@dataclass(frozen=True)
class WindingsCheckCommand(Command):
    """The held-out suites' J* against cold solves at other windings."""

    suites: tuple[str, ...] = field(default=tuple(sorted(SUITES)), metadata={"cli": {"choices": sorted(SUITES)}})
    """Held-out suites (training.suites)."""
    n: int | None = None
    """First n tasks of each suite (default: all)."""
    workers: int = 2
    """Worker processes (one task at a time each)."""
    markdown: str | None = field(default=None, kw_only=True, metadata={"cli": {"metavar": "PATH"}})
    """Write the table to this file (e.g. results/windings_check.md) under a provenance header: command, date, commit,
    machine, versions."""
    json: str | None = None
    """Write every task's row to this JSON file."""
    evals: tuple[str, ...] | None = field(default=None, metadata={"cli": {"metavar": "EVAL.json"}})
    """Instead: check these evaluation files (training.evaluate / the benchmark's eval/*/*.json): an agent's successes
    below J* against the optimum of the state it reached (default: none)."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--workers", self.workers, 1)

    def check(self) -> None:
        super().check()
        if self.json is not None:
            check_output_file(self.json, "--json")
        for f in self.evals or ():
            check_input_file(f, "--evals")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(WindingsCheckCommand, argv, __file__, __doc__)
    if a.evals:
        lines = [
            "| eval file | agent | min J/J* | min J/J*_tol | successes below J* | below the optimum of the reached state |",
            "|---|---|---|---|---|---|",
        ]
        worst = 0
        for f in a.evals:
            doc = json.loads(Path(f).read_text())
            r = below_optimum(doc, passive_of(doc["env"]))
            worst += len(r["contradictions"])
            mn = "-" if r["min_J_ratio_exact"] is None else f"{r['min_J_ratio_exact']:.4f}"
            mt = "-" if r["min_J_ratio"] is None else f"{r['min_J_ratio']:.4f}"
            lines.append(f"| {f} | {r['agent']} | {mn} | {mt} | {r['below_J_star']} | {len(r['contradictions'])} |")
        print("\n".join(lines))
        if a.markdown:
            write(a.markdown, header(command(__file__, argv)) + "\n".join(lines) + "\n")
        return 1 if worst else 0
    lines = [
        "| suite | tasks | J* below the literal optimum | J* / literal J: min / 10 / 25 / 50 / 75 / 90 % / max "
        "| windings solved per task | violations | closest off-diagonal winding / J* "
        "| cold solve, literal target [s]: median / p90 | winding search [s]: median / p90 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    out = {}
    for name, suite in load_suites(a.suites, a.n).items():
        passive = passive_of(suite.env_id)
        jobs = [(i, t.to_dict(), passive, r.J_star) for i, (t, r) in enumerate(zip(suite.tasks, suite.references))]
        rows = map_tasks(check_task, jobs, workers=a.workers, warm_up=_warm_up, desc=name)
        md, s = summarise(name, rows)
        lines.append(md)
        out[name] = {"summary": s, "tasks": rows}
        print(json.dumps(s), flush=True)
    table = "\n".join(lines) + "\n"
    print(table)
    note = (
        "\nA violation is a winding whose cold solve beats the stored J* by more than 1e-6 (relative).  Times: one "
        f"process per task, {a.workers} worker processes on this machine (the two columns in the same run).\n"
    )
    if a.markdown:
        write(a.markdown, header(command(__file__, argv)) + table + note)
    if a.json:
        write(a.json, json.dumps(out, default=str))
    return 1 if any(v["summary"]["violations"] for v in out.values()) else 0


if __name__ == "__main__":
    raise SystemExit(main())
