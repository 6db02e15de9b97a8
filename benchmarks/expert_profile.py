"""Where the expert's time goes: warm-started and cold solves, and the cost of one Newton iteration.

    python -m benchmarks.expert_profile [--n 25] [--seed 0] [--delta 0.05] [--repeats 5]
                                        [--save FILE.npz] [--compare FILE.npz]

Pairs: the paper's four problems (N = 64) and ``--n`` tasks per passive joint from
``rr_env.tasks.TaskSampler(passive).sample_many(n, seed)``.  For each pair the base problem is solved cold
(default initialiser, timed once), then its *neighbour* (the same task with the theta2(T) target moved by
``--delta`` rad) is solved with ``guess=`` the base solution, ``--repeats`` times; the best time counts.
Times are wall time around ``expert.solve`` (single-threaded Python).

The per-iteration breakdown times the kernels of one Newton iteration at the warm start point of every
neighbour (median of 50 calls each): residual R(U), Jacobian assembly into band storage, banded LU
factorisation and the triangular solves, compiled (what the solver uses) beside the NumPy reference formulas
and LAPACK's banded LU on the same matrix.

The lean re-solve breakdown takes, for every sampler task, the neighbour of ``benchmarks/bench_expert.py``'s warm
rows: the literal problem of the winding its cold solve reached (``Solution.problem``) with the target moved by
``--resolve-delta`` rad (theta1(T) and theta2(T) on the passive elbow, theta2(T) on the passive shoulder), and
re-solves it with
``expert.resolve`` from the cold solution (best of ``--repeats``).  It times, on the same warm start, the compiled
Newton loop alone (``expert.core.newton.damped_newton_compiled``: every factorisation, banded solve and residual of
the re-solve) and a re-solve of the guess's own problem (no Newton iteration: the Python around a re-solve and
one residual).  The loop's time is fitted by least squares as ``a * factorisations + b * reuse steps + c`` (a
factorisation: assembly, LU, the Newton step and its simplified correction; a reuse step: a chord step on the
same LU, one residual and one banded solve), which is what limits the warm re-solve.

``--save`` stores J, x, u of every warm and cold solve; ``--compare`` checks a later run against such a file
(max |dJ| / J, max |dx|, max |du| / (1 + max |u|)), to show that a speed-up did not change the results.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from benchmarks.common import Command, at_least, benchmark_command, check_input_file, parse_command
from benchmarks.report import markdown
from expert import SolverOptions, paper_problem, resolve, solve
from expert.core import discretization as dz
from expert.core.initial import warm_start
from expert.core.newton import damped_newton_compiled
from expert.core.scaling import units
from expert.problem import Problem
from expert.solution import Solution
from rr_env.cli import check_output_file
from rr_env.tasks import TaskSampler
from tests.expert import discretization_reference as ref  # the tests' reference formulas (run from the repository root)


def neighbour(p: Problem, delta: float) -> Problem:
    """The same task with the theta2(T) target moved by ``delta`` rad."""
    xf = list(p.xf)
    xf[1] = xf[1] + delta
    return Problem(p.passive, p.x0, tuple(xf), p.T, p.N, p.params)


def _median_us(f, n: int = 50) -> float:
    f()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def kernel_times(disc: dz.Discretization, U: np.ndarray) -> dict[str, float]:
    """Median microseconds of the kernels of one Newton iteration at ``U`` ``(N, 9)``: the compiled kernels the
    solver uses (through :class:`expert.core.discretization.Workspace`) and, for comparison, the NumPy reference
    formulas (``tests/expert/discretization_reference.py``) and SciPy's LAPACK ``dgbtrf`` / ``dgbtrs`` on the same band matrix."""
    ws = dz.Workspace(disc)
    Uf = np.ascontiguousarray(U, dtype=np.float64).reshape(disc.N, dz.NX)
    R = ws.residual(Uf)
    r = R.ravel().copy()
    ws.assemble(Uf)
    ab = ws._ab.T.copy(order="F")
    lu, piv, _ = lapack.dgbtrf(ab.copy(order="F"), dz.KL, dz.KU)
    b = r[ws.iperm]
    ws.factorise(Uf)
    copy_us = _median_us(lambda: ab.copy(order="F"))
    return {
        "residual (compiled)": _median_us(lambda: ws.residual(Uf)),
        "residual (NumPy reference)": _median_us(lambda: ref.residual_reference(disc, Uf)),
        "Jacobian assembly (compiled)": _median_us(lambda: ws.assemble(Uf)),
        "Jacobian assembly (NumPy reference, sparse map)": _median_us(lambda: ref.jacobian_banded_reference(disc, Uf)),
        "banded LU (compiled, dgbtf2)": _median_us(lambda: ws.factorise()),
        "banded LU (LAPACK dgbtrf via SciPy, copy excluded)": _median_us(
            lambda: lapack.dgbtrf(ab.copy(order="F"), dz.KL, dz.KU, overwrite_ab=1)
        )
        - copy_us,
        "triangular solves (compiled)": _median_us(lambda: ws.solve_factored(r)),
        "triangular solves (LAPACK dgbtrs)": _median_us(lambda: lapack.dgbtrs(lu, dz.KL, dz.KU, b, piv)),
    }


def _best_s(f, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def resolve_breakdown(bases: list[Solution], delta: float, repeats: int) -> list[str]:
    """Rows of the lean re-solve table for the cold solutions ``bases`` of one arm (module docstring)."""
    opts = SolverOptions()
    t_res, t_loop, t_floor, n_lu, n_reuse, skipped = [], [], [], [], [], 0
    for base in bases:
        lit = base.problem
        xf = list(lit.xf)
        for i in (0, 1) if lit.passive == "elbow" else (1,):  # as bench_expert.py's warm neighbour
            xf[i] = xf[i] + delta
        q = Problem(lit.passive, lit.x0, tuple(xf), lit.T, lit.N, lit.params, angles=lit.angles)
        sol = resolve(q, base)
        if not (sol.success and len(sol.starts) == 1 and units(q).is_identity):
            skipped += 1  # not a converged damped-Newton warm start in the solver's own units
            continue
        t_res.append(_best_s(lambda: resolve(q, base), repeats))
        disc = dz.Discretization.from_problem(q)
        ws = dz.Workspace(disc)
        U0 = ws.start(warm_start(q, base.problem, base.x, base.u, base.lam).X)
        res = damped_newton_compiled(ws, U0, tol=opts.tol, max_iter=opts.max_iter)
        if res.iterations != sol.iterations:
            raise AssertionError("the compiled loop on the warm start took other steps than the re-solve")
        t_loop.append(_best_s(lambda: damped_newton_compiled(ws, U0, tol=opts.tol, max_iter=opts.max_iter), repeats))
        t_floor.append(_best_s(lambda: resolve(lit, base), repeats))
        n_lu.append(res.iterations)
        n_reuse.append(res.chord_steps)
    if not t_res:
        return [f"| {bases[0].problem.passive if bases else '-'} | 0 | - | - | - | - | - | - | - | - |"]
    tr, tl, tf = (1e3 * np.array(v) for v in (t_res, t_loop, t_floor))
    A = np.column_stack([n_lu, n_reuse, np.ones(len(n_lu))]).astype(float)
    fit = "- | -"  # the counts do not vary enough to separate the two costs
    if np.linalg.matrix_rank(A) == 3:
        (a_lu, b_reuse, _), *_ = np.linalg.lstsq(A, tl, rcond=None)
        fit = f"{1e3 * a_lu:.0f} | {1e3 * b_reuse:.0f}"
    passive = bases[0].problem.passive
    return [
        f"| {passive} | {len(tr)} ({skipped} skipped) | {np.median(tr):.3f} | {np.median(tl):.3f} | "
        f"{np.median(tr - tl):.3f} | {np.median(tf):.3f} | {np.median(n_lu):.0f} ({np.mean(n_lu):.2f}) | "
        f"{np.median(n_reuse):.0f} ({np.mean(n_reuse):.2f}) | {fit} |"
    ]


@dataclass(frozen=True)
class ExpertProfileCommand(Command):
    """Where the expert's time goes."""

    n: int = 25
    """Sampler tasks per passive joint."""
    seed: int = 0
    """Seed of the sampler's tasks."""
    delta: float = 0.05
    """theta2(T) shift of the neighbour [rad]."""
    repeats: int = 5
    """Warm solves per pair (the best counts)."""
    resolve_delta: float = 0.02
    """Target shift of the lean re-solve breakdown's neighbour [rad] (bench_expert's --delta)."""
    save: str | None = None
    """Store J, x, u of every solve in this .npz."""
    compare: str | None = None
    """Compare J, x, u with a file written by --save."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 0)
        at_least("--seed", self.seed, 0)
        at_least("--repeats", self.repeats, 1)

    def check(self) -> None:
        super().check()
        if self.save is not None:
            check_output_file(self.save, "--save")
        check_input_file(self.compare, "--compare")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ExpertProfileCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        names, bases = [], []
        for k in (1, 2, 3, 4):
            names.append(f"paper {k}")
            bases.append(paper_problem(k))
        for passive in ("elbow", "shoulder"):
            for i, task in enumerate(TaskSampler(passive).sample_many(a.n, a.seed)):
                names.append(f"{passive} {i}")
                bases.append(Problem.from_task(task, passive))

        cold_t, warm_t, warm_it, kern, store, sols = [], [], [], [], {}, {}
        fails = []
        for name, p in zip(names, bases):
            t0 = time.perf_counter()
            base = solve(p)
            cold_t.append(time.perf_counter() - t0)
            store[f"{name}/cold/J"] = base.cost
            store[f"{name}/cold/x"] = base.x
            store[f"{name}/cold/u"] = base.u
            if not base.success:
                fails.append(f"{name} cold")
                continue
            sols[len(cold_t) - 1] = base
            q = neighbour(p, a.delta)
            best, sol = np.inf, None
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                sol = solve(q, guess=base)
                best = min(best, time.perf_counter() - t0)
            if not (sol.success and sol.how.startswith("warm start") and "failed" not in sol.how):
                fails.append(f"{name} warm ({sol.how[:40]})")
            warm_t.append(best)
            warm_it.append(sol.iterations)
            store[f"{name}/warm/J"] = sol.cost
            store[f"{name}/warm/x"] = sol.x
            store[f"{name}/warm/u"] = sol.u
            disc = dz.Discretization.from_problem(q)
            st = warm_start(q, p, base.x, base.u, base.lam)
            U0 = dz.Workspace(disc).start(st.X)
            kern.append(kernel_times(disc, U0))

        wt, ct = 1e3 * np.array(warm_t), 1e3 * np.array(cold_t)
        paper_w = wt[:4]
        print(f"Command: `python -m benchmarks.expert_profile {' '.join(sys.argv[1:] if argv is None else argv)}`\n")
        print(
            f"{len(bases)} pairs (paper problems 1-4, {a.n} elbow + {a.n} shoulder TaskSampler tasks, seed {a.seed}); "
            f"neighbour: theta2(T) + {a.delta} rad; N = 64\n"
        )
        print("| solve | median ms | mean ms | min ms | max ms | median iterations |")
        print("|---|---|---|---|---|---|")
        print(
            f"| warm (best of {a.repeats}) | {np.median(wt):.3f} | {np.mean(wt):.3f} | {np.min(wt):.3f} | "
            f"{np.max(wt):.3f} | {np.median(warm_it):.0f} |"
        )
        print(
            f"| warm, paper problems 1-4 | {np.median(paper_w):.3f} | {np.mean(paper_w):.3f} | {np.min(paper_w):.3f} | "
            f"{np.max(paper_w):.3f} | {np.median(warm_it[:4]):.0f} |"
        )
        print(
            f"| cold (default initialiser, once) | {np.median(ct):.2f} | {np.mean(ct):.2f} | {np.min(ct):.2f} | "
            f"{np.max(ct):.2f} | - |"
        )
        print()
        med = {k: float(np.median([d[k] for d in kern])) for k in kern[0]}
        print("| kernel of one Newton iteration (median over pairs) | us |")
        print("|---|---|")
        for k in med:
            print(f"| {k} | {med[k]:.1f} |")
        comp = [k for k in med if "(compiled" in k]
        print(f"| sum of the compiled kernels | {sum(med[k] for k in comp):.1f} |")
        print(
            "\n(compiled: expert.core.system and expert.core.band through expert.core.discretization.Workspace, as the solver calls them; LU = "
            "assembled matrix copied and factorised in place.)"
        )
        print()
        print(
            "Warm solve ms per paper problem: "
            + ", ".join(f"{n}: {t:.3f} ({i} it)" for n, t, i in zip(names[:4], paper_w, warm_it[:4]))
        )
        print(
            f"\n## The lean re-solve (`expert.resolve`): where its time goes\n\nNeighbour (as bench_expert.py's): the "
            f"literal problem of the winding the cold solve reached, target moved {a.resolve_delta} rad (elbow: theta1(T) "
            f"and theta2(T), shoulder: theta2(T)); best of {a.repeats}; fit of the loop's time: a * factorisations + "
            "b * reuse steps + c (module docstring).\n"
        )
        print(
            "| arm | re-solves | re-solve median ms | compiled Newton loop median ms | Python around it, median ms | "
            "re-solve without an iteration, median ms | factorisations, median (mean) | reuse steps, median (mean) | "
            "fit: us per factorisation | fit: us per reuse step |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for passive in ("elbow", "shoulder"):
            arm = [sols[i] for i, nm in enumerate(names) if nm.startswith(passive + " ") and i in sols]
            for line in resolve_breakdown(arm, a.resolve_delta, a.repeats):
                print(line)
        if fails:
            print("Not a converged warm solve / failed cold solve: " + ", ".join(fails))
        if a.save:
            np.savez(a.save, **store)
        if a.compare:
            ref = np.load(a.compare)
            dJ = dx = du = 0.0
            changed = []
            for key in ref.files:
                if key not in store:
                    continue
                if key.endswith("/J"):
                    e = abs(float(store[key]) - float(ref[key])) / max(1.0, abs(float(ref[key])))
                    dJ = max(dJ, e)
                    if e > 1e-6:
                        changed.append(f"{key[:-2]}: J {float(ref[key]):.6f} -> {float(store[key]):.6f}")
                elif key.endswith("/x"):
                    dx = max(dx, float(np.max(np.abs(store[key] - ref[key]))))
                else:
                    du = max(du, float(np.max(np.abs(store[key] - ref[key])) / (1.0 + np.max(np.abs(ref[key])))))
            print(
                f"\nAgainst {a.compare}: max rel dJ = {dJ:.2e}, max |dx| = {dx:.2e}, max |du| / (1 + max|u|) = {du:.2e}"
            )
            if changed:
                print("Solves whose J changed by more than 1e-6 (relative): " + "; ".join(changed))
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
