"""Speed and optimality of the expert beside CasADi + IPOPT on the same discrete problem.

Both solve the implicit-midpoint transcription at the same N (IPOPT: exact Hessian, SX expressions, tol 1e-10;
see ``benchmarks/casadi_midpoint.py``; its NLP is built once per (passive, N) before any timing).  Every
solution of either solver is checked independently (replay with rr_env's midpoint rollout reaches the target
to 1e-6 and the recomputed cost matches, ``expert.replay.verify_solution``); a solve counts as solved only then.

What is measured (wall time around the solve call; single-threaded Python on the same machine, one run; set
``OMP_NUM_THREADS=1`` on a shared machine, as ``make bench`` does, so that neither solver's BLAS oversubscribes
the cores; the speed-up columns are ratios of medians measured in the same run):

1. **Cold**: the paper's four problems and a suite sample (``TaskSampler(passive).sample_many(n, seed)``),
   the expert from its default initialiser, IPOPT from the straight-line initial guess (states interpolated
   from x0 to the target, zero torque).  Also IPOPT's best J over a few extra starts (theta2 bumps +-pi, +-2pi)
   as a reference for the expert's J.
2. **Warm, perturbed neighbour**: for every task, the *neighbour* is the same task with the target moved by
   ``--delta`` rad (theta1(T) and theta2(T) for the passive elbow, theta2(T) for the passive shoulder).  Both
   solvers start the neighbour from the same guess, the expert's cold solution of the task (the expert gets
   ``guess=solution``, IPOPT gets its x and u).  This is what dataset generation along a continuation does.
   On the suites the neighbour is the literal problem of the winding the expert's cold solve reached
   (``solution.problem``, target angles as written), so both solvers solve the same problem (IPOPT solves
   target angles as written; the expert would search the windings of a modulo target).
   The expert is timed twice per task, interleaved with IPOPT: ``expert.solve`` (with its second-order
   certificate) and the lean re-solve ``expert.resolve`` (the same solution without the certificate, what the
   re-solving experts of ``training.agents.experts`` call; absent from runs of code that has no ``expert.resolve``).
3. **Warm, sorted chain**: the suite tasks ordered by a greedy nearest-neighbour walk in task space
   (x0, target and T, T scaled by 1 rad/s); each task is warm-started from the previous task's solution of the
   same solver.  Neighbours in a random 200-task suite are far apart, so this is the harder warm start.

J comparison: a task is flagged when both solve it and J_expert > J_ipopt (1 + 1e-6) + 1e-9.

    python -m benchmarks.bench_expert [--quick] [--n 200] [--seed 0] [--delta 0.02]
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

import expert
from benchmarks import casadi_midpoint as cm
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import paper_problem, solve
from expert.problem import Problem
from expert.replay import verify_solution
from rr_env.tasks import TaskSampler

REL_FLAG = 1e-6


@dataclass
class Run:
    solved: bool
    cost: float
    seconds: float
    iterations: int | None
    status: str
    x: np.ndarray | None
    u: np.ndarray | None
    sol: Any = None


LEAN = getattr(expert, "resolve", None)
"""``expert.resolve`` (the lean warm re-solve), None in code that predates it."""


def _expert(problem: Problem, guess: Any = None, lean: bool = False) -> Run:
    t0 = time.perf_counter()
    try:
        if lean:
            sol = LEAN(problem, guess)
        else:
            sol = solve(problem) if guess is None else solve(problem, guess=guess)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # noqa: BLE001
        return Run(
            False, math.nan, time.perf_counter() - t0, None, f"exception {type(exc).__name__}: {exc}", None, None
        )
    dt = time.perf_counter() - t0
    ok = bool(sol.success) and verify_solution(problem, sol.u, sol.cost).ok
    status = f"{getattr(sol, 'status', '')}: {str(getattr(sol, 'message', ''))[:100]}"
    return Run(
        ok, float(sol.cost), dt, getattr(sol, "iterations", None), status, np.asarray(sol.x), np.asarray(sol.u), sol
    )


def _ipopt(problem: Problem, x_guess: np.ndarray | None = None, u_guess: np.ndarray | None = None) -> Run:
    t0 = time.perf_counter()
    r = cm.solve_problem(problem, x_guess=x_guess, u_guess=u_guess)
    dt = time.perf_counter() - t0
    ok = r.success and verify_solution(problem, r.u, r.cost).ok
    return Run(ok, r.cost, dt, r.iterations, r.status, r.x, r.u)


def _ipopt_best(problem: Problem) -> float:
    best = math.inf
    fixed = problem.solver_fixed
    xf = [v if f else None for v, f in zip(problem.xf, fixed)]
    for a2 in (math.pi, -math.pi, 2 * math.pi, -2 * math.pi):
        xg = cm.guess_bump(problem.x0, xf, problem.N, problem.T, 0.0, a2)
        r = _ipopt(problem, xg)
        if r.solved:
            best = min(best, r.cost)
    return best


def _perturbed(problem: Problem, delta: float) -> Problem:
    xf = list(problem.xf)
    idx = (0, 1) if problem.passive == "elbow" else (1,)
    for i in idx:
        if xf[i] is not None:
            xf[i] = xf[i] + delta
    return Problem(problem.passive, problem.x0, tuple(xf), problem.T, problem.N, problem.params, angles=problem.angles)


def _flag(e: Run, i: Run) -> bool:
    return e.solved and i.solved and e.cost > i.cost * (1 + REL_FLAG) + 1e-9


def _greedy_order(problems: list[Problem]) -> list[int]:
    def vec(p: Problem) -> np.ndarray:
        return np.array(list(p.x0) + [0.0 if v is None else v for v in p.xf] + [p.T])

    V = np.stack([vec(p) for p in problems])
    left = set(range(1, len(problems)))
    order = [0]
    while left:
        last = V[order[-1]]
        j = min(left, key=lambda k: float(np.sum((V[k] - last) ** 2)))
        order.append(j)
        left.remove(j)
    return order


def _stats(runs: list[Run]) -> str:
    t = np.array([r.seconds for r in runs])
    n_ok = sum(r.solved for r in runs)
    return (
        f"{n_ok}/{len(runs)} | {1e3 * np.median(t):.2f} | {1e3 * np.percentile(t, 90):.2f} | {1e3 * np.mean(t):.2f} | "
        f"{1e3 * np.max(t):.2f} | {len(t) / np.sum(t):.1f}"
    )


def _ratio(a: list[Run], b: list[Run]) -> str:
    ta, tb = np.median([r.seconds for r in a]), np.median([r.seconds for r in b])
    pa, pb = np.percentile([r.seconds for r in a], 90), np.percentile([r.seconds for r in b], 90)
    return f"{tb / ta:.1f}x | {pb / pa:.1f}x"


def bench_paper(delta: float, repeats: int) -> str:
    lines = [
        "## Paper problems (N = 64)",
        "",
        "| problem | expert J | expert cold ms | IPOPT(line) J | IPOPT cold ms | IPOPT best-of-starts J | flag | "
        "expert warm ms | lean re-solve ms | IPOPT warm ms | warm speed-up | lean speed-up | expert warm J | "
        "IPOPT warm J |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k in (1, 2, 3, 4):
        pb = paper_problem(k)
        e = min((_expert(pb) for _ in range(repeats)), key=lambda r: r.seconds)
        i = min((_ipopt(pb) for _ in range(repeats)), key=lambda r: r.seconds)
        best = _ipopt_best(pb)
        nb = _perturbed(pb, delta)
        if e.solved:
            runs = [
                (_expert(nb, e.sol), _expert(nb, e.sol, lean=True) if LEAN else None, _ipopt(nb, e.x, e.u))
                for _ in range(repeats)
            ]  # interleaved
            ew = min((r[0] for r in runs), key=lambda r: r.seconds)
            iw = min((r[2] for r in runs), key=lambda r: r.seconds)
            lw = min((r[1] for r in runs), key=lambda r: r.seconds) if LEAN else None
            lean = (f"{1e3 * lw.seconds:.2f}", f"{iw.seconds / lw.seconds:.1f}x") if lw else ("-", "-")
            warm = (
                f"{1e3 * ew.seconds:.2f} | {lean[0]} | {1e3 * iw.seconds:.2f} | {iw.seconds / ew.seconds:.1f}x | "
                f"{lean[1]} | {ew.cost:.6f} | {iw.cost:.6f}"
            )
        else:
            warm = "- | - | - | - | - | - | -"
        lines.append(
            f"| {k} | {e.cost:.6f}{'' if e.solved else ' (FAILED: ' + e.status + ')'} | {1e3 * e.seconds:.2f} | "
            f"{i.cost:.6f}{'' if i.solved else ' (failed)'} | {1e3 * i.seconds:.2f} | {best:.6f} | "
            f"{'**J higher**' if e.solved and e.cost > best * (1 + REL_FLAG) + 1e-9 else ''} | {warm} |"
        )
    lines += [
        "",
        f"Cold: best of {repeats}. Warm: neighbour = target moved by {delta} rad, both from the expert's "
        "cold solution; best of the same repeats. Best-of-starts: IPOPT from theta2 bumps +-pi, +-2pi.",
    ]
    return "\n".join(lines)


def bench_suite(passive: str, n: int, seed: int, delta: float, chain: bool, multistart: bool) -> str:
    tasks = TaskSampler(passive).sample_many(n, seed)
    problems = [Problem.from_task(t, passive) for t in tasks]
    ec, ic, ew, lw, iw, flags, flags_w, best = [], [], [], [], [], [], [], []
    for j, pb in enumerate(tqdm(problems, desc=f"bench {passive}")):
        e, i = _expert(pb), _ipopt(pb)
        ec.append(e)
        ic.append(i)
        if multistart:
            best.append(min(i.cost if i.solved else math.inf, _ipopt_best(pb)))
        if _flag(e, i):
            flags.append((j, e.cost, i.cost))
        if e.solved:
            nb = _perturbed(e.sol.problem, delta)  # the literal problem of the winding the cold solve reached
            a = _expert(nb, e.sol)
            if LEAN:
                lean = _expert(nb, e.sol, lean=True)
                lw.append(lean)
                if lean.cost != a.cost and not (math.isnan(lean.cost) and math.isnan(a.cost)):
                    raise AssertionError(f"task {j}: expert.resolve's J {lean.cost!r} differs from solve's {a.cost!r}")
            b = _ipopt(nb, e.x, e.u)
            ew.append(a)
            iw.append(b)
            if _flag(a, b):
                flags_w.append((j, a.cost, b.cost))
    both = sum(a.solved and b.solved for a, b in zip(ec, ic))
    lines = [
        f"## Suite sample: passive {passive}, {n} tasks, seed {seed}, N = {problems[0].N if problems else '-'}",
        "",
        "| run | solver | solved | median ms | p90 ms | mean ms | max ms | tasks/s | median speed-up vs IPOPT | "
        "p90 speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|",
        f"| cold (default init / straight line) | expert | {_stats(ec)} | {_ratio(ec, ic)} |",
        f"| cold (default init / straight line) | IPOPT | {_stats(ic)} | | |",
    ]
    if ew:
        lines += [f"| warm, target moved {delta} rad | expert (`solve`, certified) | {_stats(ew)} | {_ratio(ew, iw)} |"]
        if lw:
            lines += [
                f"| warm, target moved {delta} rad | expert (`resolve`, lean) | {_stats(lw)} | {_ratio(lw, iw)} |"
            ]
        lines += [f"| warm, target moved {delta} rad | IPOPT | {_stats(iw)} | | |"]
    fc: list = []
    ech: list = []
    ich: list = []
    if chain and problems:
        order = _greedy_order(problems)
        prev_e: Run | None = None
        prev_i: Run | None = None
        for j in tqdm(order, desc=f"chain {passive}"):
            pb = problems[j]
            a = _expert(pb, prev_e.sol if prev_e is not None and prev_e.solved else None)
            b = _ipopt(pb, *((prev_i.x, prev_i.u) if prev_i is not None and prev_i.solved else (None, None)))
            ech.append(a)
            ich.append(b)
            prev_e, prev_i = a, b
            if _flag(a, b):
                fc.append((j, a.cost, b.cost))
        lines += [
            f"| warm, sorted chain (previous task's own solution) | expert | {_stats(ech)} | {_ratio(ech, ich)} |",
            f"| warm, sorted chain | IPOPT | {_stats(ich)} | | |",
        ]
    lines += [
        "",
        f"Tasks solved by both (cold): {both}. Expert failures (cold): "
        + (", ".join(f"#{j} {r.status}" for j, r in enumerate(ec) if not r.solved) or "none")
        + ". IPOPT failures (cold): "
        + (", ".join(f"#{j} {r.status}" for j, r in enumerate(ic) if not r.solved) or "none")
        + ".",
    ]
    lines += [
        "",
        "| J comparison (both solved) | tasks | expert lower by > 1e-6 rel | equal within 1e-6 | expert higher | "
        "min / median / max (J_e - J_i) / J_i |",
        "|---|---|---|---|---|---|",
    ]
    for name, A, B in (
        ("cold", ec, ic),
        (f"warm, target moved {delta} rad (same guess)", ew, iw),
        ("sorted chain (each solver follows its own path)", ech, ich),
    ):
        cmp_ = [(a.cost, b.cost) for a, b in zip(A, B) if a.solved and b.solved]
        if not cmp_:
            continue
        d = np.array([(a - b) / max(1.0, abs(b)) for a, b in cmp_])
        lines.append(
            f"| {name} | {len(d)} | {int(np.sum(d < -REL_FLAG))} | {int(np.sum(np.abs(d) <= REL_FLAG))} | "
            f"{int(np.sum(d > REL_FLAG))} | {d.min():.3g} / {np.median(d):.3g} / {d.max():.3g} |"
        )
    lines.append("")
    if best:
        hi = [
            (j, a.cost, b)
            for j, (a, b) in enumerate(zip(ec, best))
            if a.solved and math.isfinite(b) and a.cost > b * (1 + REL_FLAG) + 1e-9
        ]
        lo = sum(a.solved and math.isfinite(b) and a.cost < b * (1 - REL_FLAG) for a, b in zip(ec, best))
        lines.append(
            f"Against IPOPT's best of 5 starts (line, theta2 bumps +-pi, +-2pi): expert J higher on {len(hi)} tasks "
            f"({', '.join(f'#{j}: {a:.4f} vs {b:.4f}' for j, a, b in hi[:10])}{' ...' if len(hi) > 10 else ''}), lower on {lo}."
        )
    if flags or flags_w:
        lines += [
            "",
            "| flagged task (expert J higher than IPOPT's from the same kind of start) | run | J expert | J IPOPT |",
            "|---|---|---|---|",
        ]
        lines += [f"| {j} | cold | {a:.6f} | {b:.6f} |" for j, a, b in flags]
        lines += [f"| {j} | warm (same guess) | {a:.6f} | {b:.6f} |" for j, a, b in flags_w]
    else:
        lines.append(
            "No cold or same-guess warm task where the expert's J is higher than IPOPT's by more than 1e-6 relative."
        )
    if fc:
        lines.append(
            f"Sorted chain: the expert's J is higher on {len(fc)} tasks (path dependence: each solver walks its own "
            "sequence of local optima; not a like-for-like comparison)."
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class BenchExpertCommand(Command):
    """Expert vs CasADi + IPOPT on the same discrete problem."""

    quick: bool = False
    """10 tasks per variant, 1 repeat, no chain."""
    n: int = 200
    """Suite tasks per variant."""
    seed: int = 0
    """Seed of the sampler's tasks."""
    delta: float = 0.02
    """Target perturbation of the warm-start neighbour [rad]."""
    repeats: int = 3
    """Repeats of the paper-problem timings (the best is shown)."""
    passive: Literal["elbow", "shoulder", "both"] = "both"
    """The passive joint(s) of the suite."""
    chain: bool = True
    """The warm sorted chain (module docstring)."""
    multistart: bool = True
    """IPOPT's extra starts on the suite (the reference J)."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--seed", self.seed, 0)
        at_least("--repeats", self.repeats, 1)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(BenchExpertCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        n, repeats, chain = (10, 1, False) if a.quick else (a.n, a.repeats, a.chain)
        t0 = time.perf_counter()
        for passive in ("elbow", "shoulder"):  # build the IPOPT NLPs before timing anything
            cm.solve_casadi(
                passive, (0, 0, 0, 0), (0.1, 0.1, 0, 0) if passive == "elbow" else (None, 0.1, None, 0), 1.0, 64
            )
        for k in (
            1,
            2,
            3,
            4,
        ):  # and the expert's compiled kernels (numba; loaded from the on-disk cache after the first run)
            solve(paper_problem(k))
        print(
            f"Command: `python -m benchmarks.bench_expert {' '.join(argv if argv is not None else sys.argv[1:])}`  "
            f"(IPOPT NLP construction and expert JIT warm-up: {time.perf_counter() - t0:.2f} s, excluded)\n"
        )
        print(bench_paper(a.delta, repeats))
        print()
        for passive in ("elbow", "shoulder") if a.passive == "both" else (a.passive,):
            print(bench_suite(passive, n, a.seed, a.delta, chain, a.multistart and not a.quick))
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
