"""Command line of the expert (a thin layer over :func:`expert.solve`).

    python -m expert solve --paper-problem 1 [--N 64] [--T 1] [--json] [--plot out.png]
    python -m expert solve --passive shoulder --x0 0 0 5 0 --xf free 3.14159 free 0 --T 1 --N 64 [--json]
    python -m expert solve --paper-problem 1 --free-T 0.5 5 --time-weight 1e4     (free final time)
    python -m expert solve --paper-problem 1 --max-torque 250 [--plot out.png]       (torque limit)
    python -m expert table [--N 64] [--out table.md]
    python -m expert paper [--N 64] [--out out/paper]

``solve --json`` prints the Solution as one JSON object (:meth:`expert.Solution.to_dict`); without it a
short summary.  ``--plot out.png`` writes ``out.png`` (control and states) and ``out_stroboscope.png``.
``table`` solves the paper's four problems from the default initialiser and prints a Markdown table
beside the paper's numbers; ``paper`` does the same and writes the table, each Solution as JSON and its
figures into a folder (what ``make run`` calls).  Exit status 0 when every solve converged, 1 otherwise, 2 for bad
arguments, 130 for Ctrl-C (one line ``python -m expert solve: interrupted (Ctrl-C)`` on stderr, within a fraction
of a second also inside a compiled solve: :func:`rr_env.cli.run_interruptibly`; ``paper`` writes its files after its solves).

Every argument is checked before any solve starts; a bad one ends the program with exit status 2 and one
line on stderr naming the argument and what it allows (no traceback): ``--N`` an integer in [2, 100000],
``--T`` a number in [1e-3, 1e3] s (with ``--paper-problem``: the paper's boundary conditions with this
horizon instead of T = 1 s), ``--x0`` four finite numbers or the word ``free`` (a final-value problem: then ``--xf`` fixes all four), ``--xf`` four finite numbers or the word
``free``, ``--free-T TMIN TMAX`` two horizons in [1e-3, 1e3] s with TMIN < TMAX (not with ``--T``),
``--time-weight`` a number >= 0 (only with ``--free-T``), ``--max-torque`` a number in (0, 1e9] N m, ``--tol`` in [1e-15, 1e-2], ``--max-iter`` in [1, 10000], ``--n-starts`` in [1, 1000], ``--seed``
an integer >= 0, ``--plot``/``--out`` paths that can be written, with an image suffix Matplotlib knows for
``--plot``.  A task the passive shoulder cannot reach is reported the same way, and so is a target whose winding
search would span more windings than :data:`expert.variants.windings.MAX_SPAN` (e.g. a start spinning at 1e6 rad/s).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from typing import Sequence

from rr_env.cli import (INTERRUPTED_STATUS as INTERRUPTED, Parser, exit_process, fail, finite_float, float_in, image_suffixes,
                        int_in, output_dir, output_file, run_interruptibly)
from rr_env.dynamics import holonomic_theta1, mass_matrix_c, momentum_c
from rr_env.tasks import N_MAX, T_RANGE
from expert.plotting import plot_solution
from expert.problem import Problem, paper_problem
from expert.solution import Solution, SolverOptions
from expert.solver import solve
from expert.variants.windings import plan, relevant

PAPER = {
    1: {"J": 34518.5},
    2: {"J": 5647.2},
    3: {"theta1": -1.10248},
    4: {"theta1": 6.17172, "dtheta1": 9.00163},
}
"""The paper's reported numbers (Section 7) at N = 64."""


def _value(s: str) -> float | None:
    if s == "free":
        return None
    try:
        return finite_float(s)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a finite number or 'free', got {s!r}") from None


def _options(a: argparse.Namespace) -> SolverOptions:
    return SolverOptions(tol=a.tol, max_iter=a.max_iter, n_starts=a.n_starts, seed=a.seed)


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    d = SolverOptions()
    p.add_argument("--N", type=int_in(2, N_MAX), default=64, help=f"number of subintervals, 2..{N_MAX} (default 64)")
    p.add_argument("--tol", type=float_in(1e-15, 1e-2), default=d.tol,
                   help=f"relative residual tolerance in [1e-15, 1e-2] (default {d.tol:g})")
    p.add_argument("--max-iter", type=int_in(1, 10_000), default=d.max_iter,
                   help=f"Newton iterations per start, 1..10000 ({d.max_iter})")
    p.add_argument("--n-starts", type=int_in(1, 1000), default=d.n_starts, help=f"default starts, 1..1000 ({d.n_starts})")
    p.add_argument("--seed", type=int_in(0), default=d.seed, help="seed of the random starts, an integer >= 0 (0)")


def _parser() -> argparse.ArgumentParser:
    ap = Parser(prog="python -m expert", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("solve", help="solve one problem")
    s.add_argument("--paper-problem", type=int, choices=(1, 2, 3, 4), help="the paper's problem k")
    s.add_argument("--passive", choices=("elbow", "shoulder"), help="passive joint of a custom task")
    s.add_argument("--x0", type=_value, nargs=4, metavar="V",
                   help="initial state th1 th2 dth1 dth2, 'free' for a free initial component (final-value problem)")
    s.add_argument("--xf", type=_value, nargs=4, metavar="V", help="target state, 'free' for a free component")
    s.add_argument("--T", type=float_in(*T_RANGE, unit=" s"), default=None,
                   help="horizon [s] in [1e-3, 1e3] (default 1; with --paper-problem it replaces the paper's T = 1)")
    _add_solver_args(s)
    # free final time and torque limits
    s.add_argument("--free-T", type=float_in(*T_RANGE, unit=" s"), nargs=2, metavar=("TMIN", "TMAX"), default=None,
                   help="free final time in [TMIN, TMAX] s (each in [1e-3, 1e3], TMIN < TMAX): minimise J + W T")
    s.add_argument("--time-weight", type=float_in(0.0, 1e12, unit=" J/s"), default=None, metavar="W",
                   help="weight W >= 0 of T in the free-time objective J + W T (only with --free-T; default 0)")
    s.add_argument("--max-torque", type=float_in(1e-9, 1e9, unit=" N m"), default=None, metavar="UMAX",
                   help="torque limit |u| <= UMAX N m, UMAX in (0, 1e9] (paper eq. 25, expert.variants.limits)")
    s.add_argument("--angles", choices=("modulo", "literal"), default=None,
                   help="how the target angles count: modulo 2 pi (the environments' scoring; the lowest-energy "
                        "winding is returned; default for --passive tasks) or literal (exactly as written; default "
                        "for --paper-problem)")
    s.add_argument("--json", action="store_true", help="print the Solution as one JSON object")
    s.add_argument("--plot", metavar="OUT.png", help="write the figures (controls/states and stroboscope)")
    t = sub.add_parser("table", help="the paper's four problems beside the paper's numbers (Markdown)")
    _add_solver_args(t)
    t.add_argument("--out", metavar="FILE.md", help="also write the table to this file")
    q = sub.add_parser("paper", help="solve the paper's four problems; write table, JSON results and figures")
    _add_solver_args(q)
    q.add_argument("--out", metavar="DIR", default="out/paper", help="output folder (default out/paper)")
    return ap


def _g(v: float) -> str:
    """A number to 7 significant digits (34528.68, 3.452868e+13, 3.512346e-05), never a fixed number of decimals."""
    return f"{v:.7g}"


def _summary(sol: Solution, wall_s: float | None = None) -> str:
    x = sol.x[-1]
    xt = f"x(T) = ({', '.join(_g(v) for v in x)})"
    if sol.success:
        energy = f"J = {_g(sol.cost)}   {xt}"
    else:  # the iterate's final state is the imposed target whether or not its dynamics hold
        energy = (f"J = {_g(sol.cost)} of the last iterate, not a solution: its {xt} has the target's fixed "
                  f"components imposed, not reached (residual ||R||_inf = {sol.residual_norm:.3e})")
    seconds = sol.seconds if wall_s is None else wall_s
    lines = [
        sol.problem.describe(),
        f"success: {sol.success} (status {sol.status}) - {sol.message}",
        energy,
        f"iterations: {sol.iterations}, ||R||_inf = {sol.residual_norm:.3e}, time {seconds:.3f} s (the whole solve)",
        f"how: {sol.how}",
        *([f"winding: {sol.winding} (whole turns added to the requested target angles; the target reached is the "
           f"xf above)"] if sol.winding != (0, 0) else []),
        f"local minimum: {sol.local_minimum} - {sol.info.get('certificate', {}).get('message', 'no certificate')}",
    ]
    if "final_value" in sol.info:
        x0 = sol.x[0]
        lines.append(f"x(0) = ({x0[0]:.6f}, {x0[1]:.6f}, {x0[2]:.6f}, {x0[3]:.6f}) (solved initial state of the "
                     "final-value problem; expert.variants.final_value.env_task gives the env Task)")
    if "free_time" in sol.info:
        lines.append(f"free final time: {sol.info['free_time']['message']}")
    if "on_limit" in sol.info:
        lines.append(f"torque limit: {sol.info.get('limits', {}).get('message', '')}")
    if sol.implied:
        lines.append("implied components freed: " + ", ".join(
            f"{i} (reached - target = {e:.3e})" for i, e in zip(sol.implied, sol.implied_error)))
    return "\n".join(lines)


def _rel(a: float, b: float) -> str:
    return f"{100.0 * (a - b) / abs(b):+.3f} %"


def solve_paper(N: int, options: SolverOptions) -> dict[int, Solution]:
    """The paper's four problems solved from the default initialiser, by problem number."""
    return {k: solve(paper_problem(k, N=N), options=options) for k in (1, 2, 3, 4)}


def table(N: int, options: SolverOptions, solutions: dict[int, Solution] | None = None) -> tuple[str, bool]:
    """Markdown table of the paper's problems solved from the default initialiser; (text, all converged)."""
    if solutions is None:
        solutions = solve_paper(N, options)
    rows = ["| problem | passive | J | theta1(T) | dtheta1(T) | paper | deviation from paper | check | iterations | "
            "starts converged | time [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    ok = True
    for k, sol in solutions.items():
        p = sol.problem
        ok &= sol.success
        x = sol.x[-1]
        ref = PAPER[k]
        paper = ", ".join(f"{name} = {v:g}" for name, v in ref.items())
        dev = ", ".join(_rel({"J": sol.cost, "theta1": x[0], "dtheta1": x[2]}[name], v) for name, v in ref.items())
        if k == 3:
            holo = float(holonomic_theta1(p.params, p.x0, x[1]))
            check = f"eq. 62: theta1 = {holo:.6f} ({x[0] - holo:+.1e})"
        elif k == 4:
            b11, b12, _ = mass_matrix_c(p.params, float(x[1]))
            c1 = -float(momentum_c(p.params, p.x0[1], p.x0[2], p.x0[3]))  # eq. 78
            w1 = (-c1 - b12 * x[3]) / b11  # eq. 81
            check = f"eq. 81: dtheta1 = {w1:.6f} ({x[2] - w1:+.1e})"
        else:
            check = "-"
        nconv = sum(r.converged for r in sol.starts)
        rows.append(f"| {k} | {p.passive} | {sol.cost:.4f} | {x[0]:.6f} | {x[2]:.6f} | {paper} | {dev} | {check} | "
                    f"{sol.iterations} | {nconv}/{len(sol.starts)} | {sol.seconds:.3f} |")
    return "\n".join(rows), ok


def _paper(N: int, opts: SolverOptions, folder) -> int:
    solutions = run_interruptibly(lambda: solve_paper(N, opts))
    text, ok = table(N, opts, solutions)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "table.md").write_text(text + "\n")
    for k, sol in solutions.items():
        (folder / f"problem_{k}.json").write_text(json.dumps(sol.to_dict()) + "\n")
        plot_solution(sol, folder / f"problem_{k}.png")
    print(text)
    print(f"wrote {folder}/table.md, problem_k.json, problem_k.png and problem_k_stroboscope.png for k = 1..4")
    return 0 if ok else 1


def _problem(a: argparse.Namespace, ap: argparse.ArgumentParser) -> Problem:
    base = _problem_fixed(a, ap)
    if a.free_T is None and a.time_weight is not None:
        raise ValueError("--time-weight needs --free-T TMIN TMAX")
    if a.free_T is not None and a.T is not None:
        raise ValueError("--T and --free-T exclude each other (a fixed or a free final time)")
    extra = {}
    if a.free_T is not None:
        lo, hi = a.free_T
        if not lo < hi:
            raise ValueError(f"--free-T needs TMIN < TMAX, got {lo:g} {hi:g}")
        extra.update(T=None, T_bounds=(lo, hi), time_weight=0.0 if a.time_weight is None else a.time_weight)
    if a.max_torque is not None:
        extra["max_torque"] = a.max_torque
    return dataclasses.replace(base, **extra) if extra else base


def _problem_fixed(a: argparse.Namespace, ap: argparse.ArgumentParser) -> Problem:
    if a.paper_problem is not None:
        if a.passive or a.x0 or a.xf:
            ap.error("--paper-problem cannot be combined with --passive/--x0/--xf")
        problem = paper_problem(a.paper_problem, N=a.N)
        if a.T is not None:
            problem = Problem(problem.passive, problem.x0, problem.xf, a.T, a.N, problem.params, angles=problem.angles)
        if a.angles is not None:
            problem = Problem(problem.passive, problem.x0, problem.xf, problem.T, a.N, problem.params, angles=a.angles)
        return problem
    if not (a.passive and a.x0 and a.xf):
        ap.error("give --paper-problem K, or all of --passive, --x0 and --xf")
    return Problem(passive=a.passive, x0=tuple(a.x0), xf=tuple(a.xf), T=1.0 if a.T is None else a.T, N=a.N,
                   angles="modulo" if a.angles is None else a.angles)


def _check_windings(problem: Problem) -> None:
    """The winding search's plan, for its limits (``ValueError`` beyond expert.variants.windings.MAX_SPAN)."""
    try:
        plan(problem)
    except ValueError as exc:
        raise ValueError(f"{exc}; on this command line: --angles literal") from None


def main(argv: Sequence[str] | None = None) -> int:
    ap = _parser()
    a = ap.parse_args(argv)
    try:  # everything is checked before the first solve
        opts = _options(a)
        if a.cmd == "paper":
            out = output_dir(a.out, "--out")
        elif a.cmd == "table":
            out = None if a.out is None else output_file(a.out, "--out")
        else:
            problem = _problem(a, ap)
            if relevant(problem):
                _check_windings(problem)
            plot = None if a.plot is None else output_file(a.plot, "--plot", image_suffixes())
    except ValueError as exc:
        return fail(exc)
    try:  # Ctrl-C: one line, status 130 (rr_env.cli.run_interruptibly), also inside a compiled solve
        if a.cmd == "paper":
            return _paper(a.N, opts, out)
        if a.cmd == "table":
            return _table(a.N, opts, out)
        return _solve(a, problem, opts, plot)
    except KeyboardInterrupt:
        print(f"{ap.prog} {a.cmd}: interrupted (Ctrl-C)", file=sys.stderr)
        return INTERRUPTED


def _table(N: int, opts: SolverOptions, out) -> int:
    text, ok = run_interruptibly(lambda: table(N, opts))
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
    return 0 if ok else 1


def _solve(a: argparse.Namespace, problem: Problem, opts: SolverOptions, plot) -> int:
    t0 = time.perf_counter()
    sol = run_interruptibly(lambda: solve(problem, options=opts))
    wall_s = time.perf_counter() - t0  # the whole solve (a free-T solve's Solution.seconds is its last inner one)
    if a.json:
        print(json.dumps(sol.to_dict()))
    else:
        print(_summary(sol, wall_s))
    if plot is not None:
        plot.parent.mkdir(parents=True, exist_ok=True)
        paths = plot_solution(sol, plot)
        if not a.json:
            print("figures: " + ", ".join(str(p) for p in paths))
    return 0 if sol.success else 1


if __name__ == "__main__":  # pragma: no cover
    exit_process(main())
