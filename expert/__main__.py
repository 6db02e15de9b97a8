"""Command line of the expert (a thin layer over :func:`expert.solve`, on the dataclass layer of :mod:`rr_env.cli`).

    python -m expert solve --paper-problem 1 [--N 64] [--T 1] [--json] [--plot out.png]
    python -m expert solve --passive shoulder --x0 0 0 5 0 --xf free 3.14159 free 0 --T 1 --N 64 [--json]
    python -m expert solve --paper-problem 1 --free-T 0.5 5 --time-weight 1e4     (free final time)
    python -m expert solve --paper-problem 1 --max-torque 250 [--plot out.png]       (torque limit)
    python -m expert table [--N 64] [--out table.md]
    python -m expert paper [--N 64] [--out out/paper]

The flags are the fields of :class:`SolveCommand`, :class:`TableCommand`, :class:`PaperCommand` and
:class:`SolverFlags` (their docstrings are the ``--help``).  ``solve --json`` prints the Solution as one JSON
object (:meth:`expert.Solution.to_dict`), without it a short summary; ``--plot out.png`` writes ``out.png``
(control and states) and ``out_stroboscope.png``.  ``table`` solves the paper's four problems from the default
initialiser and prints a Markdown table beside the paper's numbers; ``paper`` also writes the table, each
Solution as JSON and its figures into a folder (what ``make run`` calls).

Every argument is checked before any solve starts, by the library's own checks (:class:`expert.Problem`,
:class:`expert.SolverOptions`, the winding search's span limit :data:`expert.variants.windings.MAX_SPAN`) with the
flags named: a bad one is one line ``error: ...`` on stderr and exit status 2.  Exit status 0 when every solve
converged, 1 otherwise, 130 for Ctrl-C (one line ``python -m expert solve: interrupted (Ctrl-C)`` on stderr,
within a fraction of a second also inside a compiled solve: :func:`rr_env.cli.interruptible` with
``in_thread=True``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from expert.plotting import plot_solution
from expert.problem import Problem, paper_problem
from expert.solution import Solution, SolverOptions
from expert.solver import solve
from expert.variants.windings import plan, relevant
from rr_env.cli import (
    check_image_file,
    check_output_dir,
    check_output_file,
    exit_process,
    fail,
    interruptible,
    parse_subcommands,
)
from rr_env.dynamics import holonomic_theta1, mass_matrix_c, momentum_c

PROG = "python -m expert"

PAPER = {
    1: {"J": 34518.5},
    2: {"J": 5647.2},
    3: {"theta1": -1.10248},
    4: {"theta1": 6.17172, "dtheta1": 9.00163},
}
"""The paper's reported numbers (Section 7) at N = 64."""

_DEFAULTS = SolverOptions()


def _state_value(text: str) -> float | None:
    """A state component on the command line: a finite number, or ``free`` (None)."""
    if text == "free":
        return None
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number or 'free', got {text!r}")
    return v


_FLAGS = {
    "Problem.T_bounds": "--free-T",
    "Problem.time_weight": "--time-weight",
    "Problem.max_torque": "--max-torque",
    "Problem.T": "--T",
    "Problem.N": "--N",
    "Problem.x0": "--x0",
    "Problem.xf": "--xf",
    "Problem.angles": "--angles",
    "Problem.passive": "--passive",
    "SolverOptions.tol": "--tol",
    "SolverOptions.max_iter": "--max-iter",
    "SolverOptions.n_starts": "--n-starts",
    "SolverOptions.seed": "--seed",
}
_FIELD = re.compile(r"\b(?:" + "|".join(re.escape(k) for k in sorted(_FLAGS, key=len, reverse=True)) + r")\b")


def _flagged(build: Callable[[], Any]) -> Any:
    """``build()``, its ``ValueError`` naming the command line's flags instead of the library's fields
    (``Problem.T`` -> ``--T``): the limits are the library's, checked once, there."""
    try:
        return build()
    except ValueError as exc:
        raise ValueError(_FIELD.sub(lambda m: _FLAGS[m.group(0)], str(exc))) from None


@dataclass(frozen=True)
class SolverFlags:
    """The solver options of every command (:class:`expert.SolverOptions`; limits: theirs)."""

    N: int = 64
    """Subintervals of [0, T], an integer in [2, 100000]."""
    tol: float = _DEFAULTS.tol
    """Relative residual tolerance of Newton's method, in [1e-15, 1e-2]."""
    max_iter: int = _DEFAULTS.max_iter
    """Newton iterations per start, in [1, 10000]."""
    n_starts: int = _DEFAULTS.n_starts
    """Default starts of a cold solve, in [1, 1000]."""
    seed: int = _DEFAULTS.seed
    """Seed of the random starts, an integer >= 0."""

    def options(self) -> SolverOptions:
        """The :class:`expert.SolverOptions` (``ValueError`` naming the flag)."""
        return _flagged(
            lambda: SolverOptions(tol=self.tol, max_iter=self.max_iter, n_starts=self.n_starts, seed=self.seed)
        )

    def paper_problems(self) -> dict[int, Problem]:
        """The paper's four problems on ``N`` subintervals (``ValueError`` naming ``--N``)."""
        return _flagged(lambda: {k: paper_problem(k, N=self.N) for k in (1, 2, 3, 4)})


@dataclass(frozen=True)
class SolveCommand:
    """``python -m expert solve``: solve one problem and print its Solution."""

    paper_problem: Literal[1, 2, 3, 4] | None = None
    """The paper's problem K (Section 7: its boundary conditions, T = 1 s unless --T, literal angles)."""
    passive: Literal["elbow", "shoulder"] | None = None
    """Passive joint of a custom task (with --x0 and --xf)."""
    x0: tuple[float | None, ...] | None = field(
        default=None, metadata={"cli": {"type": _state_value, "nargs": 4, "metavar": "V"}}
    )
    """Initial state th1 th2 dth1 dth2 [rad, rad/s]; 'free' for a free initial component (a final-value problem:
    then --xf fixes all four)."""
    xf: tuple[float | None, ...] | None = field(
        default=None, metadata={"cli": {"type": _state_value, "nargs": 4, "metavar": "V"}}
    )
    """Target state th1 th2 dth1 dth2 [rad, rad/s]; 'free' for a free component."""
    T: float | None = None
    """Horizon [s] in [1e-3, 1e3] (default 1; with --paper-problem it replaces the paper's T = 1)."""
    free_T: tuple[float, ...] | None = field(default=None, metadata={"cli": {"nargs": 2, "metavar": ("TMIN", "TMAX")}})
    """Free final time in [TMIN, TMAX] s (each in [1e-3, 1e3], TMIN < TMAX; not with --T): minimise J + W T."""
    time_weight: float | None = field(default=None, metadata={"cli": {"metavar": "W"}})
    """Weight W >= 0 [J/s] of T in the free-time objective J + W T (only with --free-T; default 0)."""
    max_torque: float | None = field(default=None, metadata={"cli": {"metavar": "UMAX"}})
    """Torque limit |u| <= UMAX [N m], UMAX in (0, 1e9] (the paper's eq. 25, expert.variants.limits)."""
    angles: Literal["modulo", "literal"] | None = None
    """How the target angles count: modulo 2 pi (the environments' scoring: the lowest-energy winding is
    returned; the default for --passive tasks) or literal (exactly as written; the default for --paper-problem)."""
    json: bool = False
    """Print the Solution as one JSON object."""
    plot: str | None = field(default=None, metadata={"cli": {"metavar": "OUT.png"}})
    """Write the figures (controls and states, and the stroboscope beside it); default: none."""
    solver: SolverFlags = field(default_factory=SolverFlags)

    def problem(self) -> Problem:
        """The :class:`expert.Problem` of the flags (``ValueError`` naming the flags), its winding search's span
        checked (:func:`expert.variants.windings.plan`)."""
        problem = _flagged(self._problem)
        if relevant(problem):
            try:
                plan(problem)
            except ValueError as exc:
                raise ValueError(f"{exc}; on this command line: --angles literal") from None
        return problem

    def _problem(self) -> Problem:
        if self.free_T is None and self.time_weight is not None:
            raise ValueError("--time-weight needs --free-T TMIN TMAX")
        if self.free_T is not None and self.T is not None:
            raise ValueError("--T and --free-T exclude each other (a fixed or a free final time)")
        if self.free_T is not None and not self.free_T[0] < self.free_T[1]:
            raise ValueError(f"--free-T needs TMIN < TMAX, got {self.free_T[0]:g} {self.free_T[1]:g}")
        N = self.solver.N
        if self.paper_problem is not None:
            if self.passive or self.x0 or self.xf:
                raise ValueError("--paper-problem cannot be combined with --passive/--x0/--xf")
            base = paper_problem(self.paper_problem, N=N)
            if self.T is not None:
                base = Problem(base.passive, base.x0, base.xf, self.T, N, base.params, angles=base.angles)
            if self.angles is not None:
                base = Problem(base.passive, base.x0, base.xf, base.T, N, base.params, angles=self.angles)
        else:
            if not (self.passive and self.x0 and self.xf):
                raise ValueError("give --paper-problem K, or all of --passive, --x0 and --xf")
            base = Problem(
                passive=self.passive,
                x0=tuple(self.x0),
                xf=tuple(self.xf),
                T=1.0 if self.T is None else self.T,
                N=N,
                angles="modulo" if self.angles is None else self.angles,
            )
        extra: dict[str, Any] = {}
        if self.free_T is not None:
            extra.update(
                T=None, T_bounds=tuple(self.free_T), time_weight=0.0 if self.time_weight is None else self.time_weight
            )
        if self.max_torque is not None:
            extra["max_torque"] = self.max_torque
        return dataclasses.replace(base, **extra) if extra else base


@dataclass(frozen=True)
class TableCommand:
    """``python -m expert table``: the paper's four problems beside the paper's numbers (Markdown)."""

    out: str | None = field(default=None, metadata={"cli": {"metavar": "FILE.md"}})
    """Also write the table to this file; default: none."""
    solver: SolverFlags = field(default_factory=SolverFlags)


@dataclass(frozen=True)
class PaperCommand:
    """``python -m expert paper``: solve the paper's four problems; write the table, JSON results and figures."""

    out: str = field(default="out/paper", metadata={"cli": {"metavar": "DIR"}})
    """Output folder."""
    solver: SolverFlags = field(default_factory=SolverFlags)


COMMANDS = {
    "solve": (SolveCommand, "solve one problem"),
    "table": (TableCommand, "the paper's four problems beside the paper's numbers (Markdown)"),
    "paper": (PaperCommand, "solve the paper's four problems; write table, JSON results and figures"),
}


def _g(v: float) -> str:
    """A number to 7 significant digits (34528.68, 3.452868e+13, 3.512346e-05), never a fixed number of decimals."""
    return f"{v:.7g}"


def _summary(sol: Solution, wall_s: float | None = None) -> str:
    x = sol.x[-1]
    xt = f"x(T) = ({', '.join(_g(v) for v in x)})"
    if sol.success:
        energy = f"J = {_g(sol.cost)}   {xt}"
    else:  # the iterate's final state is the imposed target whether or not its dynamics hold
        energy = (
            f"J = {_g(sol.cost)} of the last iterate, not a solution: its {xt} has the target's fixed "
            f"components imposed, not reached (residual ||R||_inf = {sol.residual_norm:.3e})"
        )
    seconds = sol.seconds if wall_s is None else wall_s
    lines = [
        sol.problem.describe(),
        f"success: {sol.success} (status {sol.status}) - {sol.message}",
        energy,
        f"iterations: {sol.iterations}, ||R||_inf = {sol.residual_norm:.3e}, time {seconds:.3f} s (the whole solve)",
        f"how: {sol.how}",
        *(
            [
                f"winding: {sol.winding} (whole turns added to the requested target angles; the target reached is the "
                f"xf above)"
            ]
            if sol.winding != (0, 0)
            else []
        ),
        f"local minimum: {sol.local_minimum} - {sol.info.get('certificate', {}).get('message', 'no certificate')}",
    ]
    if "final_value" in sol.info:
        x0 = sol.x[0]
        lines.append(
            f"x(0) = ({x0[0]:.6f}, {x0[1]:.6f}, {x0[2]:.6f}, {x0[3]:.6f}) (solved initial state of the "
            "final-value problem; expert.variants.final_value.env_task gives the env Task)"
        )
    if "free_time" in sol.info:
        lines.append(f"free final time: {sol.info['free_time']['message']}")
    if "on_limit" in sol.info:
        lines.append(f"torque limit: {sol.info.get('limits', {}).get('message', '')}")
    if sol.implied:
        lines.append(
            "implied components freed: "
            + ", ".join(f"{i} (reached - target = {e:.3e})" for i, e in zip(sol.implied, sol.implied_error))
        )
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
    rows = [
        "| problem | passive | J | theta1(T) | dtheta1(T) | paper | deviation from paper | check | iterations | "
        "starts converged | time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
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
        rows.append(
            f"| {k} | {p.passive} | {sol.cost:.4f} | {x[0]:.6f} | {x[2]:.6f} | {paper} | {dev} | {check} | "
            f"{sol.iterations} | {nconv}/{len(sol.starts)} | {sol.seconds:.3f} |"
        )
    return "\n".join(rows), ok


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m expert solve|table|paper`` (module docstring): 0 when every solve converged, 1 otherwise, 2 for
    bad input (before any work), 130 for Ctrl-C."""
    name, cmd = parse_subcommands(
        COMMANDS, None if argv is None else list(argv), prog=PROG, description=__doc__.split("\n")[0]
    )
    try:  # everything is checked before the first solve
        opts = cmd.solver.options()
        if name == "solve":
            problem = cmd.problem()
            if cmd.plot is not None:
                check_image_file(cmd.plot, "--plot")
            work = lambda: _solve(cmd, problem, opts)  # noqa: E731
        else:
            cmd.solver.paper_problems()
            if name == "paper":
                check_output_dir(cmd.out)
                work = lambda: _paper(cmd.solver.N, opts, Path(cmd.out))  # noqa: E731
            else:
                if cmd.out is not None:
                    check_output_file(cmd.out)
                work = lambda: _table(cmd.solver.N, opts, None if cmd.out is None else Path(cmd.out))  # noqa: E731
    except ValueError as exc:
        return fail(exc)
    return interruptible(work, message=f"{PROG} {name}: interrupted (Ctrl-C)", in_thread=True)()


def _paper(N: int, opts: SolverOptions, folder: Path) -> int:
    solutions = solve_paper(N, opts)
    text, ok = table(N, opts, solutions)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "table.md").write_text(text + "\n")
    for k, sol in solutions.items():
        (folder / f"problem_{k}.json").write_text(json.dumps(sol.to_dict()) + "\n")
        plot_solution(sol, folder / f"problem_{k}.png")
    print(text)
    print(f"wrote {folder}/table.md, problem_k.json, problem_k.png and problem_k_stroboscope.png for k = 1..4")
    return 0 if ok else 1


def _table(N: int, opts: SolverOptions, out: Path | None) -> int:
    text, ok = table(N, opts)
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
    return 0 if ok else 1


def _solve(cmd: SolveCommand, problem: Problem, opts: SolverOptions) -> int:
    t0 = time.perf_counter()
    sol = solve(problem, options=opts)
    wall_s = time.perf_counter() - t0  # the whole solve (a free-T solve's Solution.seconds is its last inner one)
    if cmd.json:
        print(json.dumps(sol.to_dict()))
    else:
        print(_summary(sol, wall_s))
    if cmd.plot is not None:
        plot = Path(cmd.plot)
        plot.parent.mkdir(parents=True, exist_ok=True)
        paths = plot_solution(sol, plot)
        if not cmd.json:
            print("figures: " + ", ".join(str(p) for p in paths))
    return 0 if sol.success else 1


if __name__ == "__main__":  # pragma: no cover
    exit_process(main())
