"""Command line of the expert (a thin layer over :func:`expert.solve`).

    python -m expert solve --paper-problem 1 [--N 64] [--json] [--plot out.png]
    python -m expert solve --passive shoulder --x0 0 0 5 0 --xf free 3.14159 free 0 --T 1 --N 64 [--json]
    python -m expert table [--N 64] [--out table.md]
    python -m expert paper [--N 64] [--out out/paper]

``solve --json`` prints the Solution as one JSON object (:meth:`expert.Solution.to_dict`); without it a
short summary.  ``--plot out.png`` writes ``out.png`` (control and states) and ``out_stroboscope.png``.
``table`` solves the paper's four problems from the default initialiser and prints a Markdown table
beside the paper's numbers; ``paper`` does the same and writes the table, each Solution as JSON and its
figures into a folder (what ``make run`` calls).  Exit status 0 when every solve converged, 1 otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from rr_env.dynamics import holonomic_theta1, mass_matrix_c, momentum_c
from expert.problem import Problem, paper_problem
from expert.solver import Solution, SolverOptions, solve

PAPER = {
    1: {"J": 34518.5},
    2: {"J": 5647.2},
    3: {"theta1": -1.10248},
    4: {"theta1": 6.17172, "dtheta1": 9.00163},
}
"""The paper's reported numbers (Section 7) at N = 64."""


def _value(s: str) -> float | None:
    if s.lower() in ("free", "none", "nan"):
        return None
    try:
        return float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'free', got {s!r}") from None


def _number(s: str) -> float:
    v = _value(s)
    if v is None:
        raise argparse.ArgumentTypeError("x0 components cannot be free")
    return v


def _options(a: argparse.Namespace) -> SolverOptions:
    return SolverOptions(tol=a.tol, max_iter=a.max_iter, n_starts=a.n_starts, seed=a.seed)


def _add_solver_args(p: argparse.ArgumentParser) -> None:
    d = SolverOptions()
    p.add_argument("--N", type=int, default=64, help="number of subintervals (default 64)")
    p.add_argument("--tol", type=float, default=d.tol, help=f"relative residual tolerance (default {d.tol:g})")
    p.add_argument("--max-iter", type=int, default=d.max_iter, help=f"Newton iterations per start ({d.max_iter})")
    p.add_argument("--n-starts", type=int, default=d.n_starts, help=f"default starts ({d.n_starts})")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the random starts (0)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m expert", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("solve", help="solve one problem")
    s.add_argument("--paper-problem", type=int, choices=(1, 2, 3, 4), help="the paper's problem k")
    s.add_argument("--passive", choices=("elbow", "shoulder"), help="passive joint of a custom task")
    s.add_argument("--x0", type=_number, nargs=4, metavar="V", help="initial state th1 th2 dth1 dth2")
    s.add_argument("--xf", type=_value, nargs=4, metavar="V", help="target state, 'free' for a free component")
    s.add_argument("--T", type=float, default=1.0, help="horizon [s] (default 1)")
    _add_solver_args(s)
    s.add_argument("--json", action="store_true", help="print the Solution as one JSON object")
    s.add_argument("--plot", metavar="OUT.png", help="write the figures (controls/states and stroboscope)")
    t = sub.add_parser("table", help="the paper's four problems beside the paper's numbers (Markdown)")
    _add_solver_args(t)
    t.add_argument("--out", metavar="FILE.md", help="also write the table to this file")
    q = sub.add_parser("paper", help="solve the paper's four problems; write table, JSON results and figures")
    _add_solver_args(q)
    q.add_argument("--out", metavar="DIR", default="out/paper", help="output folder (default out/paper)")
    return ap


def _summary(sol: Solution) -> str:
    x = sol.x[-1]
    lines = [
        sol.problem.describe(),
        f"success: {sol.success} (status {sol.status}) - {sol.message}",
        f"J = {sol.cost:.6f}   x(T) = ({x[0]:.6f}, {x[1]:.6f}, {x[2]:.6f}, {x[3]:.6f})",
        f"iterations: {sol.iterations}, ||R||_inf = {sol.residual_norm:.3e}, time {sol.seconds:.3f} s",
        f"how: {sol.how}",
    ]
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


def _paper(N: int, opts: SolverOptions, out: str) -> int:
    from pathlib import Path

    from expert.plotting import plot_solution

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    solutions = solve_paper(N, opts)
    text, ok = table(N, opts, solutions)
    (folder / "table.md").write_text(text + "\n")
    for k, sol in solutions.items():
        (folder / f"problem_{k}.json").write_text(json.dumps(sol.to_dict()) + "\n")
        plot_solution(sol, folder / f"problem_{k}.png")
    print(text)
    print(f"wrote {folder}/table.md, problem_k.json, problem_k.png and problem_k_stroboscope.png for k = 1..4")
    return 0 if ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    ap = _parser()
    a = ap.parse_args(argv)
    try:
        opts = _options(a)
        if a.cmd == "paper":
            return _paper(a.N, opts, a.out)
        if a.cmd == "table":
            text, ok = table(a.N, opts)
            print(text)
            if a.out:
                with open(a.out, "w") as fh:
                    fh.write(text + "\n")
            return 0 if ok else 1
        if a.paper_problem is not None:
            if a.passive or a.x0 or a.xf:
                ap.error("--paper-problem cannot be combined with --passive/--x0/--xf")
            problem = paper_problem(a.paper_problem, N=a.N)
        else:
            if not (a.passive and a.x0 and a.xf):
                ap.error("give --paper-problem K, or all of --passive, --x0 and --xf")
            problem = Problem(passive=a.passive, x0=tuple(a.x0), xf=tuple(a.xf), T=a.T, N=a.N)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sol = solve(problem, options=opts)
    if a.json:
        print(json.dumps(sol.to_dict()))
    else:
        print(_summary(sol))
    if a.plot:
        from expert.plotting import plot_solution

        paths = plot_solution(sol, a.plot)
        if not a.json:
            print("figures: " + ", ".join(str(p) for p in paths))
    return 0 if sol.success else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
