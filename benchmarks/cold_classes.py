"""The cold default solve per problem class against CasADi + IPOPT from the straight line, as a user meets it.

For every problem class of ``expert.solver.METHODS`` that a user poses directly, on the paper's arm and on one
other arm (:data:`OTHER_ARM`; no library of solved tasks covers it), ``--n`` sampler-like tasks
(``TaskSampler(passive).sample_many(n, seed)``, target angles ``"literal"`` so that both solvers solve the same
problem; no library applies to them either):

| class | tasks |
|-------|-------|
| fixed T | passive elbow, rest to rest (the sampler's task); on the paper's arm also the paper's problems 1 and 3 |
| final value | free final components: passive elbow with dtheta1(T) free, passive shoulder (theta1(T), dtheta1(T) free: the sampler's task); on the paper's arm also the paper's problems 2 and 4 |
| free initial | passive elbow with dtheta1(0) free (``expert.variants.final_value``: the time-reversed problem) |
| free final time | the sampler's tasks of both joints, ``T_bounds = (1, 3)``, ``time_weight = --w`` (passive elbow; a hundredth of it for the passive shoulder) (IPOPT: T a variable of the same NLP) |
| torque limits | the sampler's tasks of both joints, ``max_torque`` = 0.8 x the peak |u| of the unconstrained optimum (solved before timing) |

Each task is solved ``--repeat`` times by each solver, by turns (expert, IPOPT, expert, ...), and the median
kept; a class's figure is the median over its tasks, and ``x IPOPT`` = IPOPT's median / the expert's (> 1: the
expert is faster).  The first solves of each kind run before any timing (JIT and NLP construction excluded).
Every solution is verified independently (``expert.replay.verify_solution``: the controls replay onto the target
to 1e-6, the cost recomputed); J is compared where both solve (``J_e > J_i (1 + 1e-6)`` counts as higher).
Column "vs all starts": the expert's default J against the same solve with every default start run
(``expert.core.multistart.AGREE`` None for both joints, the multistart before it stopped on agreeing starts), untimed.

    python -m benchmarks.cold_classes [--n 6] [--seed 0] [--repeat 3] [--markdown results/cold_classes.md]
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np
from tqdm.auto import tqdm

from benchmarks import casadi_midpoint as cm
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from expert.core import multistart
from expert.replay import verify_solution
from rr_env import ArmParams, TaskSampler

OTHER_ARM = ArmParams(m1=2.0, m2=0.5, l1=0.8, l2=1.2, r1=0.4, r2=0.6, Iz1=0.1, Iz2=0.06)
"""The arm other than the paper's: a heavy short upper link, a light long forearm."""

CLASSES = ("fixed T", "final value", "free initial", "free final time", "torque limits")
T_BOUNDS = (1.0, 3.0)
WEIGHT = {"elbow": 1.0, "shoulder": 0.01}
"""The time weight of a free-final-time task, times ``--w``: the passive shoulder's sampled tasks cost about a
hundredth of the passive elbow's."""
REL = 1e-6


class Run(NamedTuple):
    ok: bool
    value: float  # J, or J + w T with a free final time
    seconds: float


# ------------------------------------------------------------------------------------------------------------
# IPOPT with a free final time: T a variable of the midpoint NLP of benchmarks.casadi_midpoint
# ------------------------------------------------------------------------------------------------------------
class FreeTimeNLP:
    """min sum_k (T/N) u_k^2 + w T over x, u and T in bounds, the implicit-midpoint dynamics as constraints."""

    def __init__(self, passive: str, N: int) -> None:
        X = ca.SX.sym("X", 4, N + 1)
        U = ca.SX.sym("U", N)
        Tv = ca.SX.sym("T")
        P = ca.SX.sym("P", 4)  # alpha, beta, delta, w
        al, be, de, w = P[0], P[1], P[2], P[3]
        dt = Tv / N
        g = cm.midpoint_constraints(passive, X, U, dt, al, be, de)
        nlp = {"x": ca.vertcat(ca.vec(X), U, Tv), "f": dt * ca.sumsqr(U) + w * Tv, "g": ca.vertcat(*g), "p": P}
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 3000,
            "ipopt.hessian_approximation": "exact",
        }
        self.N = N
        self.solver = ca.nlpsol("midpoint_free_time", "ipopt", nlp, opts)

    def solve(self, problem: Problem) -> tuple[bool, np.ndarray, float, float]:
        """(IPOPT's success, u, T, J + w T) from the straight line at the geometric mean of the bounds."""
        N = self.N
        lo, hi = problem.T_bounds
        T0 = math.sqrt(lo * hi)
        xf = [v if f else None for v, f in zip(problem.xf, problem.solver_fixed)]
        xg = cm.guess_line(problem.x0, xf, N, T0)
        lbx, ubx = np.full(5 * N + 5, -np.inf), np.full(5 * N + 5, np.inf)
        lbx[:4] = ubx[:4] = problem.x0
        for i, v in enumerate(xf):
            if v is not None:
                lbx[4 * N + i] = ubx[4 * N + i] = v
        lbx[-1], ubx[-1] = lo, hi
        w0 = np.concatenate([xg.reshape(-1), np.zeros(N), [T0]])
        pr = problem.params
        sol = self.solver(x0=w0, p=[pr.alpha, pr.beta, pr.delta, problem.time_weight], lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        w = np.asarray(sol["x"]).reshape(-1)
        return bool(self.solver.stats()["success"]), w[4 * (N + 1) : -1], float(w[-1]), float(sol["f"])


_FREE_TIME: dict[tuple[str, int], FreeTimeNLP] = {}


def _ipopt(problem: Problem) -> Run:
    if problem.T is None:
        key = (problem.passive, problem.N)
        if key not in _FREE_TIME:
            _FREE_TIME[key] = FreeTimeNLP(*key)
        t0 = time.perf_counter()
        ok, u, T, value = _FREE_TIME[key].solve(problem)
        dt = time.perf_counter() - t0
        fixed = dataclasses.replace(problem, T=T, T_bounds=None, time_weight=0.0)
        J = float(fixed.h * np.sum(u * u))
        return Run(ok and verify_solution(fixed, u, J).ok, value, dt)
    t0 = time.perf_counter()
    r = cm.solve_problem(problem)
    dt = time.perf_counter() - t0
    ok = r.success and _verified(problem, r.x, r.u, r.cost)
    return Run(ok, r.cost, dt)


def _verified(problem: Problem, x: np.ndarray, u: np.ndarray, cost: float) -> bool:
    """The replay check; a problem with free initial components is checked from the solved x(0)."""
    if problem.final_value:
        problem = dataclasses.replace(problem, x0=tuple(float(v) for v in x[0]))
    return verify_solution(problem, u, cost).ok


def _expert(problem: Problem) -> Run:
    t0 = time.perf_counter()
    sol = solve(problem)
    dt = time.perf_counter() - t0
    value = sol.cost + (problem.time_weight * sol.problem.T if problem.T is None else 0.0)
    return Run(bool(sol.success) and _verified(sol.problem, sol.x, sol.u, sol.cost), float(value), dt)


def _all_starts(problem: Problem) -> Run:
    """The expert with every default start run (the multistart before its early stop)."""
    saved = getattr(multistart, "AGREE", None)  # None: code before the early stop
    if saved is None:
        return _expert(problem)
    multistart.AGREE = dict.fromkeys(saved)
    try:
        return _expert(problem)
    finally:
        multistart.AGREE = saved


# ------------------------------------------------------------------------------------------------------------
# Tasks
# ------------------------------------------------------------------------------------------------------------
def _sampled(passive: str, n: int, seed: int, params: ArmParams) -> list[Problem]:
    tasks = TaskSampler(passive).sample_many(n, seed)
    return [dataclasses.replace(Problem.from_task(t, passive, params), angles="literal") for t in tasks]


def _peak(problem: Problem) -> float:
    return float(np.max(np.abs(solve(problem).u)))


def tasks(cls: str, arm: str, n: int, seed: int, w: float) -> list[tuple[str, Problem]]:
    """The tasks of class ``cls`` on ``arm`` ("paper" or "other") (module docstring)."""
    params = ArmParams() if arm == "paper" else OTHER_ARM
    elbow = _sampled("elbow", n, seed, params)
    paper = arm == "paper"
    if cls == "fixed T":
        out = [(f"problem {k}", paper_problem(k)) for k in (1, 3)] if paper else []
        return out + [(f"elbow {i}", p) for i, p in enumerate(elbow)]
    if cls == "final value":
        out = [(f"problem {k}", paper_problem(k)) for k in (2, 4)] if paper else []
        out += [(f"elbow {i}", dataclasses.replace(p, xf=(*p.xf[:2], None, p.xf[3]))) for i, p in enumerate(elbow)]
        return out + [(f"shoulder {i}", p) for i, p in enumerate(_sampled("shoulder", n, seed, params))]
    if cls == "free initial":
        return [(f"elbow {i}", dataclasses.replace(p, x0=(*p.x0[:2], None, p.x0[3]))) for i, p in enumerate(elbow)]
    shoulder = _sampled("shoulder", n, seed, params)
    if cls == "free final time":
        return [
            (f"{p.passive} {i}", dataclasses.replace(p, T=None, T_bounds=T_BOUNDS, time_weight=w * WEIGHT[p.passive]))
            for ps in (elbow, shoulder)
            for i, p in enumerate(ps)
        ]
    if cls == "torque limits":
        return [
            (f"{p.passive} {i}", dataclasses.replace(p, max_torque=0.8 * _peak(p)))
            for ps in (elbow, shoulder)
            for i, p in enumerate(ps)
        ]
    raise ValueError(f"unknown class {cls!r}")


# ------------------------------------------------------------------------------------------------------------
# Measurement and report
# ------------------------------------------------------------------------------------------------------------
def measure(problem: Problem, repeat: int, check_all_starts: bool) -> dict:
    e, i = [], []
    for _ in range(repeat):  # by turns: the load of the shared machine varies
        e.append(_expert(problem))
        i.append(_ipopt(problem))
    row = dict(
        expert_ok=e[-1].ok,
        expert_value=e[-1].value,
        expert_s=statistics.median(r.seconds for r in e),
        ipopt_ok=i[-1].ok,
        ipopt_value=i[-1].value,
        ipopt_s=statistics.median(r.seconds for r in i),
    )
    if check_all_starts:
        a = _all_starts(problem)
        row.update(all_ok=a.ok, all_value=a.value)
    return row


def _compare(a: float, b: float) -> int:
    """-1 / 0 / 1: ``a`` lower than, equal to (``REL``), higher than ``b``."""
    tol = REL * abs(b) + 1e-9
    return -1 if a < b - tol else (1 if a > b + tol else 0)


def table(results: dict[tuple[str, str, str], list[tuple[str, dict]]], check_all_starts: bool) -> str:
    head = (
        "| class | arm | passive | tasks | expert solved | IPOPT solved | expert median ms | IPOPT median ms | "
        "x IPOPT | expert J vs IPOPT: lower / equal / higher |"
    )
    sep = "|---|---|---|---|---|---|---|---|---|---|"
    if check_all_starts:
        head += " expert J vs all starts: lower / equal / higher |"
        sep += "---|"
    out = [head, sep]
    notes = []
    for (cls, arm, passive), rows in results.items():
        rs = [r for _, r in rows]
        te = statistics.median(r["expert_s"] for r in rs) * 1e3
        ti = statistics.median(r["ipopt_s"] for r in rs) * 1e3
        cmp = [_compare(r["expert_value"], r["ipopt_value"]) for r in rs if r["expert_ok"] and r["ipopt_ok"]]
        line = (
            f"| {cls} | {arm} | {passive} | {len(rs)} | {sum(r['expert_ok'] for r in rs)} | {sum(r['ipopt_ok'] for r in rs)} | "
            f"{te:.1f} | {ti:.1f} | {ti / te:.2f} | {cmp.count(-1)} / {cmp.count(0)} / {cmp.count(1)} |"
        )
        if check_all_starts:
            ca_ = [_compare(r["expert_value"], r["all_value"]) for r in rs if r["expert_ok"] and r["all_ok"]]
            line += f" {ca_.count(-1)} / {ca_.count(0)} / {ca_.count(1)} |"
            notes += [
                f"{cls}, {arm} arm, {name}: J = {r['expert_value']:.8g}, with every start {r['all_value']:.8g}"
                for name, r in rows
                if r["expert_ok"] and r["all_ok"] and _compare(r["expert_value"], r["all_value"]) != 0
            ]
        out.append(line)
        notes += [
            f"{cls}, {arm} arm, {name}: expert {r['expert_value']:.8g} (ok {r['expert_ok']}), "
            f"IPOPT {r['ipopt_value']:.8g} (ok {r['ipopt_ok']}); {r['expert_s'] * 1e3:.1f} ms against "
            f"{r['ipopt_s'] * 1e3:.1f} ms"
            for name, r in rows
            if name.startswith("problem")
        ]
    return "\n".join(out + [""] + [f"* {s}" for s in notes])


@dataclass(frozen=True)
class ColdClassesCommand(Command):
    """The cold default solve per problem class against IPOPT."""

    n: int = 6
    """Sampled tasks per passive joint, class and arm."""
    seed: int = 0
    """Seed of the tasks (``TaskSampler.sample_many``)."""
    repeat: int = 3
    """Timed solves of each task by each solver (by turns); the median is kept."""
    w: float = 100.0
    """Time weight of the passive elbow's free-final-time tasks [J/s] (the passive shoulder's: a hundredth)."""
    classes: tuple[str, ...] = dataclasses.field(default=CLASSES, metadata={"cli": {"choices": list(CLASSES)}})
    """The problem classes."""
    check_all_starts: bool = True
    """Also solve each task with every default start run (untimed) and compare J."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 1)
        at_least("--seed", self.seed, 0)
        at_least("--repeat", self.repeat, 1)
        at_least("--w", self.w, 0)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ColdClassesCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        solve(paper_problem(1))  # compile / load the JIT cache before any timing
        _ipopt(paper_problem(1))
        results: dict[tuple[str, str, str], list[tuple[str, dict]]] = {}
        for cls in a.classes:
            for arm in ("paper", "other"):
                todo = tasks(cls, arm, a.n, a.seed, a.w)
                _expert(todo[0][1]), _ipopt(todo[0][1])  # warm-up of this class's code paths (untimed)
                for name, p in tqdm(todo, desc=f"{cls}, {arm} arm", leave=False):
                    results.setdefault((cls, arm, p.passive), []).append(
                        (name, measure(p, a.repeat, a.check_all_starts))
                    )
        print(
            f"Cold default `expert.solve` against CasADi + IPOPT (exact Hessian, the same midpoint transcription, "
            f"from the straight line), N = 64, target angles literal; {a.n} sampled tasks per passive joint, class "
            f"and arm (seed {a.seed}), median of {a.repeat} solves per task by turns; the other arm: {OTHER_ARM}; "
            f"free final time: T in {T_BOUNDS}, w = {a.w:g} (passive elbow), {a.w * WEIGHT['shoulder']:g} (passive "
            f"shoulder), J + w T compared.\n"
        )
        print(table(results, a.check_all_starts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
