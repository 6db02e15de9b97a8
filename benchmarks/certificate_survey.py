"""How often are the expert's stationary points strict local minima?  (expert.core.certificate.certify)

1. The paper's problems: every default start (expert.core.initial.default_starts) solved by the globalised Newton
   of the cold path; each converged start certified.  Counts minima, saddles (more negative eigenvalues than
   constraints) and undecided points, and the certificate of the lowest-J start (what ``solve`` returns).
2. Sampler tasks: the solution ``solve`` returns for each of ``--tasks`` tasks per passive joint, certified.

    python -m benchmarks.certificate_survey --N 64 --starts 16 --tasks 20
"""

from __future__ import annotations

import collections
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from expert.core import discretization as dz
from expert.core.certificate import certify
from expert.core.globalization import regularized_newton
from expert.core.initial import default_starts
from rr_env.tasks import TaskSampler


def _verdict(c) -> str:
    return {True: "minimum", False: "saddle", None: "undecided"}[c.local_minimum]


@dataclass(frozen=True)
class CertificateSurveyCommand(Command):
    """How often are the expert's stationary points strict local minima?"""

    N: int = 64
    """Control steps of every problem."""
    starts: int = 16
    """Default starts per paper problem."""
    tasks: int = 20
    """Sampler tasks per passive joint."""
    seed: int = 0
    """Seed of the starts and of the sampler's tasks."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)
        at_least("--starts", self.starts, 1)
        at_least("--tasks", self.tasks, 1)
        at_least("--seed", self.seed, 0)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(CertificateSurveyCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print(
            "| problem | converged starts | minima | saddles (index) | undecided | distinct J of saddles | lowest-J start |"
        )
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
                    r = regularized_newton(
                        disc, U0, tol=1e-10, workspace=ws
                    )  # the compiled loop (scale: its own 1 + max |u|)
                if r.converged:
                    found.append((dz.objective(disc, r.z), certify(disc, r.z)))
            cnt = collections.Counter(_verdict(c) for _, c in found)
            idx = collections.Counter(c.inertia[1] - c.n_constraints for _, c in found if c.local_minimum is False)
            sJ = sorted({round(J, 2) for J, c in found if c.local_minimum is False})
            best = min(found, key=lambda f: f[0])
            print(
                f"| P{k} | {len(found)}/{a.starts} | {cnt['minimum']} | {cnt['saddle']} {dict(idx) if idx else ''} | "
                f"{cnt['undecided']} | {', '.join(f'{j:g}' for j in sJ) or '-'} | J = {best[0]:.6g}: {_verdict(best[1])} |",
                flush=True,
            )
        print()
        print(
            "| passive | tasks | solved | certified minima | saddles | undecided | median certify [ms] | median solve [s] |"
        )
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
                c = certify(sol.problem, sol)  # the literal problem of the winding solve returned
                tc.append(c.seconds)
                cnt[_verdict(c)] += 1
            print(
                f"| {passive} | {a.tasks} | {solved} | {cnt['minimum']} | {cnt['saddle']} | {cnt['undecided']} | "
                f"{np.median(tc) * 1e3:.2f} | {np.median(ts):.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
