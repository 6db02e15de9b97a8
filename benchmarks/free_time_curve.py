"""Free final time: the J-T curve of problem 1 (and 4) and the optimal T for several time weights w.

For problem 1 (rest to rest) the discrete J(T) follows J(1) / T^3 exactly (retiming; expert.variants.free_time), so
T* = (3 J(1) / w)^(1/4) is known in closed form; the script compares :func:`expert.variants.free_time.solve_free_time`
with it and with a fine scan (warm solves on 201 horizons within +-10 % of T*, parabola through the three
lowest), and reports the search's cost in inner solves.  Problem 4 (initial velocity 5 rad/s) has no such
law: its curve comes from cold solves and shows several branches.

    python -m benchmarks.free_time_curve --N 64 --w 1e3 1e4 1e5 --out out/free_time

writes ``free_time_curve.png`` and prints a Markdown table.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import paper_problem, solve
from expert.variants.free_time import solve_free_time
from rr_env.cli import check_output_dir


def fine_scan(p, sol, w: float, T0: float, n: int = 201) -> float:
    """Minimiser of J + w T over ``n`` horizons within +-10 % of ``T0`` (warm solves), parabola-refined."""
    Ts = np.linspace(0.9 * T0, 1.1 * T0, n)
    F = np.array([solve(dataclasses.replace(p, T=float(T)), guess=sol).cost + w * T for T in Ts])
    i = int(np.clip(np.argmin(F), 1, n - 2))
    c2, c1, _ = np.polyfit(Ts[i - 1 : i + 2], F[i - 1 : i + 2], 2)
    return float(-c1 / (2.0 * c2))


@dataclass(frozen=True)
class FreeTimeCurveCommand(Command):
    """Free final time: the J-T curve of problem 1 (and 4) and the optimal T for several time weights w."""

    N: int = 64
    """Control steps of the problems."""
    w: tuple[float, ...] = (1e3, 1e4, 1e5)
    """Time weights for problem 1."""
    bounds: tuple[float, ...] = field(default=(0.5, 5.0), metadata={"cli": {"nargs": 2, "metavar": ("TMIN", "TMAX")}})
    """Bounds of the final time T [s]."""
    w4: float = 10.0
    """Time weight for problem 4."""
    n_cold: int = 12
    """Cold solves along the curves."""
    out: str = "out/free_time"
    """Folder of the figure free_time_curve.png."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)
        at_least("--n-cold", self.n_cold, 2)
        at_least("--w", self.w, 0)
        at_least("--w4", self.w4, 0)
        if not 0 < self.bounds[0] < self.bounds[1]:
            raise ValueError(f"--bounds must be 0 < TMIN < TMAX, got {self.bounds[0]:g} {self.bounds[1]:g}")

    def check(self) -> None:
        super().check()
        check_output_dir(self.out)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(FreeTimeCurveCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        lo, hi = a.bounds
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)

        p1 = paper_problem(1, N=a.N)
        sol1 = solve(p1)
        J1 = sol1.cost
        rows = []
        results = {}
        for w in a.w:
            r = solve_free_time(p1, T_bounds=(lo, hi), time_weight=w, solve=solve)
            law = float(np.clip((3.0 * J1 / w) ** 0.25, lo, hi))
            scan = fine_scan(p1, sol1, w, r.T) if r.bound_active is None else float("nan")
            results[w] = r
            rows.append(
                f"| P1 | {w:g} | {r.T:.6f} | {law:.6f} | {abs(r.T - law):.1e} | {abs(r.T - scan):.1e} | "
                f"{r.cost:.2f} | {r.objective:.2f} | {r.dJdT + w:.2g} | {r.bound_active} | {r.n_solves} "
                f"({r.n_cold} cold) | {r.seconds:.2f} |"
            )
        r0 = solve_free_time(p1, T_bounds=(lo, hi), time_weight=0.0, solve=solve)
        rows.append(
            f"| P1 | 0 | {r0.T:.6f} | {hi:.6f} | {abs(r0.T - hi):.1e} | - | {r0.cost:.2f} | {r0.objective:.2f} | "
            f"{r0.dJdT:.3g} | {r0.bound_active} | {r0.n_solves} ({r0.n_cold} cold) | {r0.seconds:.2f} |"
        )

        Tc = np.geomspace(lo, hi, a.n_cold)
        t0 = time.perf_counter()
        cold1 = [solve(dataclasses.replace(p1, T=float(T))).cost for T in Tc]
        t_cold1 = (time.perf_counter() - t0) / len(Tc)

        p4 = paper_problem(4, N=a.N)
        r4 = solve_free_time(p4, T_bounds=(lo, hi), time_weight=a.w4, solve=solve)
        rows.append(
            f"| P4 | {a.w4:g} | {r4.T:.6f} | - | - | {abs(r4.T - fine_scan(p4, r4.solution, a.w4, r4.T)):.1e} | "
            f"{r4.cost:.3f} | {r4.objective:.3f} | {r4.dJdT + a.w4:.2g} | {r4.bound_active} | {r4.n_solves} "
            f"({r4.n_cold} cold) | {r4.seconds:.2f} |"
        )
        cold4 = [solve(dataclasses.replace(p4, T=float(T))).cost for T in Tc]

        from matplotlib.figure import Figure

        fig = Figure(figsize=(13, 4.8), constrained_layout=True)
        ax1, ax2, ax3 = fig.subplots(1, 3)
        Tf = np.geomspace(lo, hi, 400)
        ax1.loglog(Tf, J1 / Tf**3, "k-", lw=1, label=r"$J(1)/T^3$ (retiming law)")
        ax1.loglog(Tc, cold1, "o", mfc="none", label="cold solves")
        ticks = [t for t in (0.5, 1.0, 2.0, 3.0, 5.0, 10.0) if lo <= t <= hi]
        ax1.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax1.minorticks_off()
        ax1.set_xlabel("T [s]")
        ax1.set_ylabel("J [J]")
        ax1.set_title(f"problem 1, N = {a.N}: J(T)")
        ax1.legend(fontsize=8)
        for w, r in results.items():
            (line,) = ax2.plot(Tf, J1 / Tf**3 + w * Tf, lw=1, label=f"w = {w:g}: T* = {r.T:.4f} s")
            ax2.plot([r.T], [r.objective], "o", color=line.get_color())
        ax2.set_yscale("log")
        ax2.set_xlabel("T [s]")
        ax2.set_ylabel("J + w T [J]")
        ax2.set_title("problem 1: J + w T and the optimum found")
        ax2.legend(fontsize=8)
        T4, J4 = np.array(r4.curve).T
        ax3.semilogy(Tc, cold4, "o", mfc="none", label="cold solves")
        ax3.semilogy(T4, J4, ".", ms=3, label="search evaluations")
        ax3.semilogy(T4, J4 + a.w4 * T4, "-", lw=1, color="0.4", label=f"J + {a.w4:g} T (search)")
        ax3.plot([r4.T], [r4.cost], "r*", ms=10, label=f"T* = {r4.T:.4f} s")
        ax3.plot([r4.T], [r4.objective], "r*", ms=10)
        ax3.set_xlabel("T [s]")
        ax3.set_ylabel("J, J + w T [J]")
        ax3.set_title(f"problem 4, N = {a.N}: J(T) and J + w T")
        ax3.legend(fontsize=8)
        png = out / "free_time_curve.png"
        fig.savefig(png, dpi=120)

        print(
            f"problem 1, N = {a.N}: J(1) = {J1:.6f} (cold); J T^3 over {len(Tc)} cold solves in [{lo:g}, {hi:g}]: "
            f"{min(c * T**3 for c, T in zip(cold1, Tc)):.6f} .. {max(c * T**3 for c, T in zip(cold1, Tc)):.6f}; "
            f"{t_cold1:.2f} s per cold solve"
        )
        print()
        print(
            "| problem | w | T* (search) | T* (law) | search - law | search - fine scan | J(T*) | J + w T* | dJ/dT + w | bound | inner solves | seconds |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        print("\n".join(rows))
        print()
        print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
