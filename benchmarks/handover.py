"""Where a learned agent loses the task: it acts for the first N - m steps, the re-solving expert for the last m.

    python benchmarks/handover.py --agent out/benchmark/agents/RRPassiveShoulder-v0/bc --env RRPassiveShoulder-v0
    python benchmarks/handover.py --agent DIR --env ID --n 200 --m 0,1,2,4,8,16 --markdown [results/handover.md]

For each m of the list, every held-out task of the env's suite (its first ``--n``) is rolled out with the
agent's actions for steps ``0 .. N - m - 1`` and :class:`training.agents.ResolvingExpertAgent`'s for the last
``m`` (re-solving the rest of the task while at least 5 steps are left, TVLQR with the terminal weight only in
the last 4): :func:`training.handover.handover_curve`, which the benchmark runs for every learned agent.  ``m = 0`` is the agent alone.  Reported: success at the env's tolerances and at 3x them, the
median final error in tolerances, and the median energy ratio J/J* over the successes, all from the
benchmark's evaluator (:func:`training.evaluate.evaluate`).  If a handover of the last one or
two steps already gives (nearly) every task, the agent brings the arm close enough all the way and loses it
in the final, high-gain correction (docs/experiments/handover.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/report.py

import rr_env  # noqa: E402,F401
from report import markdown  # noqa: E402


def handover(agent_path: str, env_id: str, n: int, ms: list[int]) -> list[dict]:
    """One row per m (:class:`training.handover.HandoverPoint` as a dict) on the env's held-out suite."""
    from training.agents import load_agent
    from training.handover import handover_curve
    from training.suites import default_suite, load_suite

    suite = load_suite(default_suite(env_id), n)
    agent = load_agent(agent_path, env_id=env_id)
    return [p.to_dict() for p in handover_curve(agent, env_id, suite.tasks, suite.references, ms)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agent", required=True, help="a saved agent's directory (or a built-in name)")
    p.add_argument("--env", default="RRPassiveShoulder-v0")
    p.add_argument("--n", type=int, default=200, help="held-out suite tasks")
    p.add_argument("--m", default="0,1,2,4,8,16", help="comma-separated numbers of final steps handed over")
    p.add_argument("--markdown", nargs="?", const="-", default=None, metavar="PATH",
                   help="a Markdown table instead of JSON lines: printed, and with PATH also written there under a "
                        "provenance header (benchmarks/report.py)")
    a = p.parse_args(argv)
    with markdown(None if a.markdown in (None, "-") else a.markdown, __file__, argv):
        return _report(a)


def _report(a) -> int:
    rows = handover(a.agent, a.env, a.n, [int(v) for v in a.m.split(",")])
    if a.markdown:
        print(f"{a.agent} on {a.env}, {a.n} held-out tasks\n")
        print("| last steps by the expert | success | 3x tol | median error / tol | median J/J* |")
        print("|---|---|---|---|---|")
        for r in rows:
            jr = "-" if r["median_J_ratio"] is None else f"{r['median_J_ratio']:.3f}"
            print(f"| {r['m']} | {100 * r['success']:.1f} % | {100 * r['success_3x']:.1f} % | "
                  f"{r['median_scaled_error']:.2f} | {jr} |")
    else:
        for r in rows:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
