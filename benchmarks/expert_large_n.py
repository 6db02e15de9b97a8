"""How the expert's time and memory grow with N, and the work of a winding search on fast starts.

1. ``python -m expert solve --paper-problem 1 --N N --json`` as a user runs it (one process per N): wall time,
   peak resident memory, outcome, starts, Newton iterations and their cost, the certificate.  (Before the certificate's dense fallback was
   limited to N <= 128, N = 2048 ran for more than 5 minutes at 3 GB in ``scipy.linalg.eigh`` of the
   18432 x 18432 KKT matrix.)
2. The block LDL^T's smallest pivot ratio at the returned optimum (``expert.core.certificate``): it falls like h to
   h^2 with N, which is why a fixed threshold failed at large N; the threshold actually used
   (``expert.core.certificate.pivot_threshold``) beside it.
3. With ``--reference N``: the inertia of paper problem 1's KKT matrix at N by the signs of its eigenvalues
   (``scipy.linalg.eigvals_banded``, O(N^2) time, O(N) memory) against the block method's, and the smallest
   eigenvalues (relative to the largest: they fall like the pivots).
4. The winding search on a shoulder spinning at w rad/s (passive elbow, target (1, 0, 0, 0) at rest, T = 1 s, N =
   16): wall time, windings solved and pruned, or the refusal (``expert.variants.windings.MAX_SPAN``).

    python -m benchmarks.expert_large_n --N 256 512 1024 2048 4096 --extra-tol 1e-9 --reference 2048
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from expert.core import discretization as dz
from expert.core.certificate import equilibrate, inertia_block_ldl, kkt_blocks, pivot_threshold
from rr_env import TaskSampler

ROOT = Path(__file__).resolve().parents[1]


def _cli(N: int, extra: list[str]) -> tuple[float, float, dict | str]:
    """Wall time [s], peak RSS [MB] and the Solution dict (or the error output) of one ``python -m expert solve
    --json`` process."""
    cmd = [sys.executable, "-m", "expert", "solve", "--paper-problem", "1", "--N", str(N), "--json", *extra]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, text=True, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak RSS
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        text, etext = out.read(), err.read()
    try:
        sol = json.loads(text)
    except ValueError:
        sol = (etext or text).strip()[-200:]
    return wall, usage.ru_maxrss / 1024.0, sol


def _row(N: int, extra: list[str], wall: float, rss: float, sol: dict | str) -> str:
    name = f"{N}{' ' + ' '.join(extra) if extra else ''}"
    if isinstance(sol, str):
        return f"| {name} | {wall:.1f} | {rss:.0f} | {sol.replace('|', '/')} | | | | |"
    st = sol["starts"]
    its = sum(r["iterations"] for r in st)
    secs = sum(r["seconds"] for r in st)
    cert = sol["info"].get("certificate", {})
    verdict = f"{cert.get('method')}: {sol['local_minimum']}"
    return (
        f"| {name} | {wall:.1f} | {rss:.0f} | {sol['success']} (status {sol['status']}) | "
        f"{sum(r['converged'] for r in st)}/{len(st)} | {its} | {1e6 * secs / max(its, 1) / N:.2f} | {verdict} |"
    )


def _unknowns(problem: Problem, sol) -> np.ndarray:
    disc = dz.Discretization.from_problem(problem)
    X = np.zeros((problem.N + 1, dz.NX))
    X[:, :4] = sol.x
    X[1:, 4] = np.cumsum(disc.h * sol.u)
    X[:, 5:] = sol.multipliers
    U = X[1:].copy()
    U[-1, disc.fixed] = disc.target[disc.fixed]
    return disc, U


def _min_pivot(problem: Problem) -> tuple[float, float, bool]:
    """(smallest pivot ratio, the threshold at this N, converged) at the optimum ``solve`` returns (literal)."""
    sol = solve(problem)
    disc, U = _unknowns(sol.problem, sol)
    D, L = equilibrate(*kkt_blocks(disc, U))
    _, ratio = inertia_block_ldl(D, L, 0.0)
    return ratio, pivot_threshold(problem.N), sol.success


def _banded_inertia(problem: Problem) -> tuple[tuple[int, int], tuple[int, int] | None, float, list[float]]:
    sol = solve(problem)
    disc, U = _unknowns(sol.problem, sol)
    D, L = equilibrate(*kkt_blocks(disc, U))
    nf = int(disc.fixed.sum())
    N, n = problem.N, dz.NX
    ab = np.zeros((2 * n, N * n))  # lower band storage: ab[i - j, j] = M[i, j], bandwidth 2n - 1
    for k in range(N):
        for i in range(n):
            for j in range(i + 1):
                ab[i - j, k * n + j] = D[k, i, j]
    for k in range(N - 1):
        for i in range(n):
            for j in range(n):
                ab[n + i - j, k * n + j] = L[k, i, j]
    t0 = time.perf_counter()
    ev = scipy.linalg.eigvals_banded(ab, lower=True, check_finite=False)
    dt = time.perf_counter() - t0
    ref = (int(np.sum(ev > 0)) - nf, int(np.sum(ev < 0)))  # by sign: the smallest ones are tiny, not zero
    small = sorted(ev[np.argsort(np.abs(ev))[:3]] / np.max(np.abs(ev)), key=abs)
    inn, _ = inertia_block_ldl(D, L, pivot_threshold(N))
    return ref, None if inn is None else (inn[0] - nf, inn[1]), dt, small


@dataclass(frozen=True)
class ExpertLargeNCommand(Command):
    """How the expert's time and memory grow with N."""

    N: tuple[int, ...] = (256, 512, 1024, 2048)
    """Control steps of paper problem 1, one ``python -m expert solve`` process each."""
    extra_tol: float | None = field(default=None, metadata={"cli": {"metavar": "TOL"}})
    """Also run the largest N with --tol TOL (the default tolerance meets the residual's round-off floor near
    N = 4096); default: not."""
    pivot_N: tuple[int, ...] = (64, 128, 256, 512, 1024, 2048)
    """Control steps of the smallest-pivot table."""
    reference: tuple[int, ...] = field(default=(), metadata={"cli": {"nargs": "*"}})
    """N of the banded-eigenvalue check."""
    spins: tuple[float, ...] = (10.0, 100.0, 1000.0, 1e6)
    """Shoulder speeds w [rad/s] of the winding search's spinning start."""

    def __post_init__(self) -> None:
        at_least("--N", self.N, 2)
        at_least("--pivot-N", self.pivot_N, 2)
        at_least("--reference", self.reference, 2)
        if self.extra_tol is not None and not self.extra_tol > 0:
            raise ValueError(f"--extra-tol must be > 0, got {self.extra_tol:g}")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ExpertLargeNCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        print(
            f"### `python -m expert solve --paper-problem 1 --N N` (one process each; OMP_NUM_THREADS="
            f"{os.environ.get('OMP_NUM_THREADS', 'unset')})\n"
        )
        print(
            "| N | wall [s] | peak RSS [MB] | success | starts converged | Newton iterations (all starts) | "
            "us per iteration and subinterval | certificate: local minimum |"
        )
        print("|---|---|---|---|---|---|---|---|")
        runs = [(N, []) for N in sorted(a.N)] + ([(max(a.N), ["--tol", f"{a.extra_tol:g}"])] if a.extra_tol else [])
        for N, extra in runs:
            print(_row(N, extra, *_cli(N, extra)), flush=True)
        print(
            "\nThe time of one Newton iteration grows linearly with N; the total grows faster where more starts stop "
            "at the iteration limit (200) instead of converging: near N = 4096 the residual's round-off floor "
            "reaches the default tolerance (1e-10 (1 + max |u|))."
        )

        print("\n### Smallest pivot ratio of the block LDL^T at the optimum (and the threshold at that N)\n")
        probs = [(f"paper {k}", lambda N, k=k: paper_problem(k, N=N)) for k in (1, 2, 3, 4)]
        for passive in ("elbow", "shoulder"):
            for i, t in enumerate(TaskSampler(passive).sample_many(2, 0)):
                probs.append(
                    (
                        f"{passive} sampler seed 0 #{i} (literal)",
                        lambda N, t=t, passive=passive: Problem.from_task(t.literal(), passive).with_N(N),
                    )
                )
        print("| problem | " + " | ".join(f"N = {N}" for N in a.pivot_N) + " |")
        print("|---|" + "---|" * len(a.pivot_N))
        for name, make in probs:
            cells = []
            for N in a.pivot_N:
                ratio, thr, ok = _min_pivot(make(N))
                cells.append(f"{ratio:.1e} ({thr:.1e}){'' if ok else ' not converged'}")
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)

        if a.reference:
            print("\n### Inertia at paper problem 1's optimum: banded eigenvalues against the block LDL^T\n")
            print(
                "| N | banded eigenvalues (n_pos, n_neg; 4N negative for a strict minimum) | block LDL^T | "
                "smallest eigenvalues / largest | eigvals_banded [s] |"
            )
            print("|---|---|---|---|---|")
            for N in a.reference:
                ref, blk, dt, small = _banded_inertia(paper_problem(1, N=N))
                print(f"| {N} | {ref} | {blk} | {', '.join(f'{v:+.1e}' for v in small)} | {dt:.1f} |", flush=True)

        print(
            "\n### The winding search on a spinning start (passive elbow, x0 = (0, 0, w, 0), xf = (1, 0, 0, 0), "
            "T = 1 s, N = 16)\n"
        )
        print("| w [rad/s] | wall [s] | outcome |")
        print("|---|---|---|")
        for w in a.spins:
            p = Problem(passive="elbow", x0=(0, 0, w, 0), xf=(1, 0, 0, 0), T=1.0, N=16)
            t0 = time.perf_counter()
            try:
                s = solve(p)
                info = s.info["windings"]
                what = (
                    f"winding {s.winding}, success {s.success} (status {s.status}); {len(info['tried'])} windings "
                    f"solved, {len(info['pruned'])} pruned by the bound; predicted {tuple(info['center'])}, base "
                    f"{tuple(info['base'])}"
                )
            except ValueError as exc:
                what = "ValueError: " + str(exc).split(": ", 1)[-1][:160] + " ..."
            print(f"| {w:g} | {time.perf_counter() - t0:.2f} | {what} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
