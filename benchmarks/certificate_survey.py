"""How often are the expert's stationary points strict local minima?  (expert.core.certificate.certify)

1. The paper's problems: every default start (expert.core.initial.default_starts) solved by the globalised Newton
   of the cold path; each converged start certified.  Counts minima, saddles (more negative eigenvalues than
   constraints) and undecided points, and the certificate of the lowest-J start (what ``solve`` returns).
2. Sampler tasks: the solution ``solve`` returns for each of ``--tasks`` tasks per passive joint, certified.

    python benchmarks/certificate_survey.py --N 64 --starts 16 --tasks 20
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import numpy as np

from expert import Problem, paper_problem, solve
from expert.core import discretization as dz
from expert.core.certificate import certify
from expert.core.globalization import regularized_newton
from expert.core.initial import default_starts
from rr_env.tasks import TaskSampler

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/report.py
from report import MARKDOWN_HELP, markdown  # noqa: E402


def _verdict(c) -> str:
    return {True: "minimum", False: "saddle", None: "undecided"}[c.local_minimum]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=64)
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--tasks", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", default=None, metavar="PATH", help=MARKDOWN_HELP)
    a = ap.parse_args(argv)
    with markdown(a.markdown, __file__, argv):
        print("| problem | converged starts | minima | saddles (index) | undecided | distinct J of saddles | lowest-J start |")
        print("|---|---|---|---|---|---|---|")
        for k in (1, 2, 3, 4):
            p = paper_problem(k, N=a.N)
            disc = dz.Discretization.from_problem(p)
            ws = dz.Workspace(disc)
            found = []
            for s in default_starts(p, a.starts, a.seed):
                U0 = s.X[1:].copy()
                U0[-1, disc.fixed] = disc.target[disc.fixed]
                with np.errstate(all="ignore"):
                    r = regularized_newton(disc, U0, tol=1e-10, workspace=ws)  # the compiled loop (scale: its own 1 + max |u|)
                if r.converged:
                    found.append((dz.objective(disc, r.z), certify(disc, r.z)))
            cnt = collections.Counter(_verdict(c) for _, c in found)
            idx = collections.Counter(c.inertia[1] - c.n_constraints for _, c in found if c.local_minimum is False)
            sJ = sorted({round(J, 2) for J, c in found if c.local_minimum is False})
            best = min(found, key=lambda f: f[0])
            print(f"| P{k} | {len(found)}/{a.starts} | {cnt['minimum']} | {cnt['saddle']} {dict(idx) if idx else ''} | "
                  f"{cnt['undecided']} | {', '.join(f'{j:g}' for j in sJ) or '-'} | J = {best[0]:.6g}: {_verdict(best[1])} |",
                  flush=True)
        print()
        print("| passive | tasks | solved | certified minima | saddles | undecided | median certify [ms] | median solve [s] |")
        print("|---|---|---|---|---|---|---|---|")
        for passive in ("elbow", "shoulder"):
            tasks = TaskSampler(passive, N=a.N).sample_many(a.tasks, a.seed)
            cnt = collections.Counter()
            tc, ts, solved = [], [], 0
            for t in tasks:
                p = Problem.from_task(t, passive)
                t0 = time.perf_counter()
                sol = solve(p)
                ts.append(time.perf_counter() - t0)
                solved += sol.success
                c = certify(p, sol)
                tc.append(c.seconds)
                cnt[_verdict(c)] += 1
            print(f"| {passive} | {a.tasks} | {solved} | {cnt['minimum']} | {cnt['saddle']} | {cnt['undecided']} | "
                  f"{np.median(tc) * 1e3:.2f} | {np.median(ts):.2f} |", flush=True)


if __name__ == "__main__":
    main()
