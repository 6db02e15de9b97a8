"""Cost of the second-order certificate (expert.core.certificate.certify) against the solve it certifies.

For the paper's four problems at each N: the verdict and inertia, the median time of ``certify`` (block
LDL^T, and the dense ``eigh`` reference), a cold solve, and a warm solve of the
neighbouring task (final theta2 moved by 0.02 rad) from the cold solution.  Ratios
measured in the same run survive a loaded machine.

    python -m benchmarks.certificate_cost --N 32 64 128 --repeat 20
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import paper_problem, solve
from expert.core.certificate import certify


def _median_seconds(f, repeat: int) -> float:
    f()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


@dataclass(frozen=True)
class CertificateCostCommand(Command):
    """Cost of the second-order certificate against the solve it certifies."""

    N: tuple[int, ...] = (32, 64, 128)
    """Control steps of the paper's problems."""
    repeat: int = 20
    """Timed calls of certify (the median counts; a quarter of them, at least 3, for the warm solve)."""
    dense: bool = True
    """Also time the dense reference (eigh)."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)
        at_least("--repeat", self.repeat, 1)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(CertificateCostCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print(
            "| problem | N | verdict | inertia | method | certify [ms] | dense eigh [ms] | cold solve [ms] | warm solve [ms] | certify / warm |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for N in a.N:
            for k in (1, 2, 3, 4):
                p = paper_problem(k, N=N)
                t0 = time.perf_counter()
                sol = solve(p)
                cold = time.perf_counter() - t0
                xf = list(p.xf)
                xf[1] += 0.02  # a neighbouring task: the final elbow angle moved by 0.02 rad
                pn = dataclasses.replace(p, xf=tuple(xf))
                warm = _median_seconds(lambda: solve(pn, guess=sol), max(3, a.repeat // 4))
                c = certify(p, sol)
                tc = _median_seconds(lambda: certify(p, sol), a.repeat)
                td = float("nan") if not a.dense else _median_seconds(lambda: certify(p, sol, method="dense"), 3)
                print(
                    f"| P{k} | {N} | {c.local_minimum} | {c.inertia} | {c.method} | {tc * 1e3:.2f} | {td * 1e3:.1f} | "
                    f"{cold * 1e3:.0f} | {warm * 1e3:.2f} | {tc / warm:.1f} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
