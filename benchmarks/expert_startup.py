"""Start-up cost of the expert's compiled kernels: a fresh checkout (empty numba cache) and a cache hit.

Runs two child processes with ``NUMBA_CACHE_DIR`` set to a new temporary directory: the first compiles every
kernel of :mod:`expert.core` (numba ``@njit(cache=True)``) and writes the cache, the second loads it.
Each reports the wall time of ``import expert``, of the first ``solve(paper_problem(3))`` (which compiles or
loads the cold path's kernels), of a second identical solve (the steady state), and of a first and second warm
solve of a neighbour (which compile or load the compiled damped Newton of the warm path).

    python -m benchmarks.expert_startup [--markdown results/expert_startup.md]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass

from benchmarks.common import Command, benchmark_command, parse_command
from benchmarks.report import markdown

CHILD = r"""
import json, time
t0 = time.perf_counter()
import expert
from expert import paper_problem, solve
t1 = time.perf_counter()
p = paper_problem(3)
t2 = time.perf_counter()
sol = solve(p)
t3 = time.perf_counter()
solve(p)
t4 = time.perf_counter()
xf = list(p.xf)
xf[1] += 0.02
q = expert.Problem(p.passive, p.x0, tuple(xf), p.T, p.N)
solve(q, guess=sol)
t5 = time.perf_counter()
solve(q, guess=sol)
t6 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first solve": t3 - t2, "second solve": t4 - t3,
                  "first warm": t5 - t4, "second warm": t6 - t5}))
"""


@dataclass(frozen=True)
class ExpertStartupCommand(Command):
    """Start-up cost of the expert's compiled kernels."""


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ExpertStartupCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            rows = []
            for name in ("fresh checkout (empty cache: compile)", "second process (cache hit)"):
                out = subprocess.run([sys.executable, "-c", CHILD], env=env, check=True, capture_output=True, text=True)
                rows.append((name, json.loads(out.stdout.strip().splitlines()[-1])))
        print("Command: `python -m benchmarks.expert_startup`\n")
        print(
            "| process | import expert [s] | first cold solve, paper problem 3 [s] | second cold solve [s] | "
            "first warm solve (target moved 0.02 rad) [s] | second warm solve [s] |"
        )
        print("|---|---|---|---|---|---|")
        for name, r in rows:
            print(
                f"| {name} | {r['import']:.2f} | {r['first solve']:.2f} | {r['second solve']:.3f} | "
                f"{r['first warm']:.2f} | {r['second warm']:.4f} |"
            )
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
