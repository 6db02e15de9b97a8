"""The optimum over the env's tolerance box, J*_tol, against the exact target's J*, at several tolerances, and the
expert's J*_tol against IPOPT's on the same discretisation with box bounds on the final state.

For the first ``--n`` tasks of each held-out suite and every tolerance ``tol`` of ``--tolerances`` (one value for
every component, rad and rad/s), the expert's J*_tol is :func:`training.common.references.tolerance_optimum`
(the cold ``expert.solve(Problem(..., tolerance=(tol,) * 4))`` and a descent into the box from the suite's stored
exact optimum u*, the lowest).  With ``--ipopt``, CasADi + IPOPT solves the same box problem
(``benchmarks/casadi_midpoint.py``, exact Hessian, the final state's fixed components bounded to
``xf +- tol``): at the winding of the suite's optimum from the exact optimum u* and from the 20 starts of the
script's multistart (the straight line, bumps of the passive and both angles, random torques), and at the two
neighbouring windings along the diagonal (passive elbow) or theta2's axis (passive shoulder), each from the
expert's exact optimum there and the straight line; IPOPT's lowest successful J is its J*_tol.  IPOPT relaxes its
bounds outward by 1e-8 (``bound_relax_factor``) and the expert's box lies 1e-10 rad inside, so the expert "agrees"
when its J*_tol is within 1e-5 relative of IPOPT's or below it.

    python -m benchmarks.tolerance_optimum [--n 60] [--tolerances 0.01 0.003 0.001] [--ipopt] [--workers 2]
        [--markdown results/tolerance_optimum.md]
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from benchmarks.common import Command, benchmark_command, load_suites, parse_command
from benchmarks.report import command, markdown
from expert import Problem, solve
from expert.targets import literal
from rr_env import ArmParams
from rr_env.integrators import rollout
from rr_env.tasks import Task
from training.common.parallel import run_tasks
from training.common.references import tolerance_optimum
from training.suites import SUITES, load_suite, passive_of

AGREE = 1e-5


def _ipopt(passive: str, task: Task, winding: tuple[int, int], u_star: np.ndarray, tol: float) -> float:
    """IPOPT's lowest box optimum (module docstring), nan if no start converged."""
    from benchmarks import casadi_midpoint as cm  # casadi: the bench extra, imported in the worker that needs it

    rng = np.random.default_rng(0)
    best = math.inf
    p = Problem.from_task(task, passive)
    direction = (1, -1) if passive == "elbow" else (0, 1)
    for dk in (0, 1, -1):
        k = (winding[0] + dk * direction[0], winding[1] + dk * direction[1])
        try:
            lp = literal(p, k)
        except ValueError:
            continue
        if dk == 0:
            u0 = np.asarray(u_star, dtype=np.float64)
        else:
            s = solve(lp)
            if not s.success:
                continue
            u0 = s.u
        xf = [v if f else None for v, f in zip(lp.xf, lp.fixed)]
        starts = [(rollout(ArmParams(), passive, np.asarray(task.x0, dtype=np.float64), u0, task.dt), u0)]
        generic = cm._starts(passive, list(task.x0), xf, task.N, task.T, rng, 4 if dk == 0 else 0)
        starts += [(xg, ug) for n, (_, xg, ug) in enumerate(generic) if dk == 0 or n == 0]
        for xg, ug in starts:
            r = cm.solve_casadi(passive, task.x0, xf, task.T, task.N, x_guess=xg, u_guess=ug, xf_tol=(tol,) * 4)
            if r.success and r.cost < best:
                best = r.cost
    return best if math.isfinite(best) else math.nan


def solve_item(item: tuple) -> dict:
    """``(suite, index, task dict, u*, J*, winding, tol, ipopt)`` -> the expert's (and IPOPT's) J*_tol and times."""
    suite, i, task_d, u_star, J_star, winding, tol, ipopt = item
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    task = Task.from_dict(task_d)
    passive = passive_of(load_suite(suite, 1).env_id)
    t0 = time.perf_counter()
    sol = tolerance_optimum(task, passive, (tol,) * 4, starts=[np.asarray(u_star)])
    t1 = time.perf_counter()
    out = {
        "suite": suite,
        "i": i,
        "tol": tol,
        "J_star": J_star,
        "J_tol": float(sol.cost) if sol.success else math.nan,
        "seconds": t1 - t0,
        "faces": (sol.info.get("tolerance") or {}).get("faces"),
    }
    if ipopt:
        out["J_ipopt"] = _ipopt(passive, task, tuple(winding), np.asarray(u_star), tol)
        out["seconds_ipopt"] = time.perf_counter() - t1
    return out


def _row(name: str, tol: float, rows: list[dict], ipopt: bool) -> tuple[str, list[str]]:
    J = np.array([r["J_tol"] for r in rows])
    Js = np.array([r["J_star"] for r in rows])
    ratio = J / Js
    ok = np.isfinite(ratio)
    r = ratio[ok]
    t = np.array([r_["seconds"] for r_ in rows])
    cells = [
        name,
        f"{tol:g}",
        str(len(rows)),
        str(int(ok.sum())),
        f"{np.median(r):.3f}",
        f"{np.percentile(r, 25):.3f}",
        f"{np.percentile(r, 10):.3f}",
        f"{r.min():.3g}",
        str(int((r < 0.5).sum())),
        f"{np.median(t):.2f}",
    ]
    worse = []
    if ipopt:
        Ji = np.array([r_["J_ipopt"] for r_ in rows])
        both = ok & np.isfinite(Ji)
        rel = (J - Ji) / np.maximum(Ji, 1e-12)
        agree = both & (rel <= AGREE)
        worse = [f"#{rows[k]['i']}: expert {J[k]:.6g}, IPOPT {Ji[k]:.6g}" for k in np.flatnonzero(both & ~agree)]
        lower = both & (rel < -AGREE)
        ti = np.array([r_["seconds_ipopt"] for r_ in rows])
        cells += [
            f"{int(agree.sum())} / {int(both.sum())}",
            str(int(lower.sum())),
            f"{np.max(rel[both]):.2e}" if both.any() else "-",
            f"{np.median(ti):.2f}",
        ]
    return "| " + " | ".join(cells) + " |", worse


@dataclass(frozen=True)
class ToleranceOptimumCommand(Command):
    """The optimum over the env's tolerance box, J*_tol, against the exact target's J*."""

    suites: tuple[str, ...] = field(
        default=("elbow-heldout", "shoulder-heldout"), metadata={"cli": {"choices": sorted(SUITES)}}
    )
    """Held-out suites (training.suites)."""
    n: int = 60
    """The first n tasks of each suite."""
    tolerances: tuple[float, ...] = (0.01, 0.003, 0.001)
    """Tolerances of the box (every component, rad and rad/s), each in (0, 1]."""
    ipopt: bool = False
    """Also IPOPT's box optimum (needs casadi, the bench extra)."""
    workers: int = 2
    """Worker processes (one task and tolerance at a time each)."""

    def __post_init__(self) -> None:
        if self.n < 1 or self.workers < 1 or any(not 0 < t <= 1 for t in self.tolerances):
            raise ValueError("--n and --workers must be at least 1, each tolerance in (0, 1]")
        if self.ipopt and importlib.util.find_spec("casadi") is None:
            raise ValueError("--ipopt needs casadi: pip install 'rr-underactuated[bench]'")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ToleranceOptimumCommand, argv, __file__, __doc__)
    suites = load_suites(a.suites, a.n)
    items = []
    for name, s in suites.items():
        for tol in a.tolerances:
            for i, ref in enumerate(s.references):
                items.append((name, i, ref.task.to_dict(), ref.u_star, ref.J_star, ref.winding, tol, a.ipopt))
    t0 = time.perf_counter()
    results, failed = [], []
    for j, outcome in run_tasks(solve_item, items, workers=a.workers):
        if outcome.ok:
            results.append(outcome.value)
        else:
            failed.append(f"{items[j][0]} #{items[j][1]} tol {items[j][6]:g}: {outcome.error}")
        print(f"\r{len(results) + len(failed)} / {len(items)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    cmd = command(__file__, argv)
    with markdown(a.markdown, __file__, argv):
        head = ["suite", "tol", "tasks", "solved", "median J*_tol/J*", "q25", "q10", "min", "< 0.5", "median s"]
        if a.ipopt:
            head += [
                "expert <= IPOPT (1e-5)",
                "expert lower by > 1e-5",
                "max (expert - IPOPT) / IPOPT",
                "IPOPT median s",
            ]
        lines = [
            "# J*_tol, the optimum over the tolerance box, against J* (and IPOPT's box optimum)",
            "",
            f"Command: `{cmd.strip()}`; the first {a.n} tasks of each suite, every fixed component boxed by "
            f"+-tol; {a.workers} worker processes, {time.perf_counter() - t0:.0f} s in all.",
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
        ]
        notes = []
        for name in a.suites:
            for tol in a.tolerances:
                rows = sorted((r for r in results if r["suite"] == name and r["tol"] == tol), key=lambda r: r["i"])
                if not rows:
                    continue
                line, worse = _row(name, tol, rows, a.ipopt)
                lines.append(line)
                notes += [f"- {name}, tol {tol:g}: {w}" for w in worse]
        if notes:
            lines += ["", "Tasks where IPOPT's box optimum is lower than the expert's by more than 1e-5:", *notes]
        if failed:
            lines += ["", "Failed items:", *[f"- {f}" for f in failed]]
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
