"""Convergence order of the expert's discretisation.

For the paper's problems 1 and 4 at N = 32, 64, 128, 256, 512: J_N (and for problem 4 theta1(T), dtheta1(T)),
the successive differences d_N = J_N - J_{N/2}, their ratios d_{N/2} / d_N (about 4 for O(h^2)) and the
Richardson extrapolation J_N + (J_N - J_{N/2}) / 3 of the continuous-time value.

Each N after the first is warm-started from the previous N's solution (``solve(problem, guess=previous)``;
the expert interpolates a guess given on another grid).  If the expert refuses a guess from another N the
script falls back to the default initialiser and says so in the table.  With ``--casadi`` (needs casadi) the
CasADi + IPOPT solution of the same discrete problem is shown beside each J as an independent check.

    python -m benchmarks.convergence_order [--problems 1 4] [--N 32 64 128 256 512] [--casadi]
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import paper_problem, solve


class Row(NamedTuple):
    N: int
    J: float
    theta1: float
    dtheta1: float
    success: bool
    seconds: float
    start: str
    J_casadi: float


def _interp_guess(x: np.ndarray, u: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    s0 = np.linspace(0.0, 1.0, x.shape[0])
    s = np.linspace(0.0, 1.0, N + 1)
    xg = np.stack([np.interp(s, s0, x[:, i]) for i in range(4)], 1)
    m0 = (np.arange(u.shape[0]) + 0.5) / u.shape[0]
    ug = np.interp((np.arange(N) + 0.5) / N, m0, u)
    return xg, ug


def study(k: int, Ns: list[int], with_casadi: bool) -> list[Row]:
    cm = None
    if with_casadi:
        from benchmarks import casadi_midpoint as cm  # casadi: the bench extra, only with --casadi
    rows: list[Row] = []
    prev = None
    for N in Ns:
        pb = paper_problem(k, N=N)
        t0 = time.perf_counter()
        start = "default"
        if prev is None:
            sol = solve(pb)
        else:
            try:
                sol = solve(pb, guess=prev)
                start = f"warm from N={prev.x.shape[0] - 1}"
            except ValueError:
                sol = solve(pb)
                start = "default (guess from another N refused)"
        dt = time.perf_counter() - t0
        jc = math.nan
        if cm is not None:
            xg, ug = _interp_guess(np.asarray(sol.x), np.asarray(sol.u), N)
            r = cm.solve_problem(pb, x_guess=xg, u_guess=ug)
            jc = r.cost if r.success else math.nan
        rows.append(Row(N, float(sol.cost), float(sol.x[-1, 0]), float(sol.x[-1, 2]), bool(sol.success), dt, start, jc))
        if sol.success:
            prev = sol
    return rows


def table(k: int, rows: list[Row]) -> str:
    out = [
        f"### Problem {k}",
        "",
        "| N | success | J_N | J_N - J_N/2 | ratio | Richardson J | theta1(T) | ratio | dtheta1(T) | ratio | CasADi J_N | s | start |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    d_prev = {"J": math.nan, "t": math.nan, "w": math.nan}
    for i, r in enumerate(rows):
        cells = {"J": "", "t": "", "w": ""}
        ratio = {"J": "", "t": "", "w": ""}
        rich = ""
        if i > 0:
            p = rows[i - 1]
            for key, a, b in (("J", r.J, p.J), ("t", r.theta1, p.theta1), ("w", r.dtheta1, p.dtheta1)):
                d = a - b
                if abs(d) <= 1e-9 * (1.0 + abs(a)):  # a fixed component: no convergence to measure
                    d = math.nan
                cells[key] = f"{d:.6g}"
                if math.isfinite(d_prev[key]) and math.isfinite(d):
                    ratio[key] = f"{d_prev[key] / d:.3f}"
                d_prev[key] = d
            rich = f"{r.J + (r.J - p.J) / 3:.6f}"
        out.append(
            f"| {r.N} | {r.success} | {r.J:.6f} | {cells['J']} | {ratio['J']} | {rich} | {r.theta1:.7f} | {ratio['t']} | "
            f"{r.dtheta1:.7f} | {ratio['w']} | {'' if math.isnan(r.J_casadi) else f'{r.J_casadi:.6f}'} | {r.seconds:.3f} | {r.start} |"
        )
    out.append("")
    out.append(
        "ratio = (X_{N/2} - X_{N/4}) / (X_N - X_{N/2}); about 4 for second order. "
        "Richardson J = J_N + (J_N - J_{N/2}) / 3."
    )
    return "\n".join(out)


@dataclass(frozen=True)
class ConvergenceOrderCommand(Command):
    """Convergence order of the expert on the paper's problems."""

    problems: tuple[int, ...] = (1, 4)
    """The paper's problems, 1 to 4."""
    N: tuple[int, ...] = (32, 64, 128, 256, 512)
    """Control steps, each solve warm from the previous N's."""
    casadi: bool = False
    """Also solve each N with CasADi + IPOPT (an independent check; needs casadi, the bench extra)."""

    def __post_init__(self) -> None:
        if any(k not in (1, 2, 3, 4) for k in self.problems):
            raise ValueError(f"--problems must be in 1..4, got {' '.join(map(str, self.problems))}")
        at_least("--N", self.N, 2)
        if self.casadi and importlib.util.find_spec("casadi") is None:
            raise ValueError("--casadi needs casadi: pip install 'rr-underactuated[bench]'")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ConvergenceOrderCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print(
            f"Command: `python -m benchmarks.convergence_order --problems {' '.join(map(str, a.problems))} "
            f"--N {' '.join(map(str, a.N))}{' --casadi' if a.casadi else ''}`\n"
        )
        for k in a.problems:
            print(table(k, study(k, sorted(a.N), a.casadi)))
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
