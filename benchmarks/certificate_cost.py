"""Cost of the second-order certificate (expert.core.certificate.certify) against the solve it certifies.

For the paper's four problems at each N: the verdict and inertia, the median time of ``certify`` (block
LDL^T, and the dense ``eigh`` reference), a cold solve, and a warm solve of the
neighbouring task (final theta2 moved by 0.02 rad) from the cold solution.  Ratios
measured in the same run survive a loaded machine.

    python benchmarks/certificate_cost.py --N 32 64 128 --repeat 20
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from expert import paper_problem, solve
from expert.core.certificate import certify

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/report.py
from report import MARKDOWN_HELP, markdown  # noqa: E402


def _median_seconds(f, repeat: int) -> float:
    f()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--no-dense", action="store_true", help="skip the dense reference timing")
    ap.add_argument("--markdown", default=None, metavar="PATH", help=MARKDOWN_HELP)
    a = ap.parse_args(argv)
    with markdown(a.markdown, __file__, argv):
        print("| problem | N | verdict | inertia | method | certify [ms] | dense eigh [ms] | cold solve [ms] | warm solve [ms] | certify / warm |")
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
                td = float("nan") if a.no_dense else _median_seconds(lambda: certify(p, sol, method="dense"), 3)
                print(f"| P{k} | {N} | {c.local_minimum} | {c.inertia} | {c.method} | {tc * 1e3:.2f} | {td * 1e3:.1f} | "
                      f"{cold * 1e3:.0f} | {warm * 1e3:.2f} | {tc / warm:.1f} |", flush=True)


if __name__ == "__main__":
    main()
