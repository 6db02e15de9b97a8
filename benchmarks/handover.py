"""Where a learned agent loses the task: it acts for the first N - m steps, the re-solving expert for the last m.

    python benchmarks/handover.py --agent out/benchmark/agents/RRPassiveShoulder-v0/bc --env RRPassiveShoulder-v0
    python benchmarks/handover.py --agent DIR --env ID --n 200 --m 0,1,2,4,8,16 --markdown [results/handover.md]

For each m of the list, every held-out task of the env's suite (its first ``--n``) is rolled out with the
agent's actions for steps ``0 .. N - m - 1`` and :class:`training.agents.ResolvingExpertAgent`'s for the last
``m`` (re-solving the rest of the task while at least 5 steps are left, TVLQR with the terminal weight only in
the last 4).  ``m = 0`` is the agent alone.  Reported: success at the env's tolerances and at 3x them, the
median final error in tolerances, and the median energy ratio J/J* over the successes, all from the
benchmark's evaluator (:func:`training.evaluate.evaluate`).  If a handover of the last one or
two steps already gives (nearly) every task, the agent brings the arm close enough all the way and loses it
in the final, high-gain correction (docs/experiments/handover.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/report.py

import rr_env  # noqa: E402,F401
from report import markdown  # noqa: E402


class Handover:
    """An agent for the steps ``k < N - m`` of each episode and the re-solving expert for the last ``m``."""

    def __init__(self, agent, env_id: str, m: int) -> None:
        from training.agents import ResolvingExpertAgent

        self.agent, self.expert, self.m = agent, ResolvingExpertAgent(env_id), int(m)
        self.name = f"{getattr(agent, 'name', 'agent')}+last-{self.m}-resolving-expert"

    def provide_references(self, references) -> None:
        self.agent.provide_references(references)
        self.expert.provide_references(references)

    def reset(self, tasks) -> None:
        self.agent.reset(tasks)
        self.expert.reset(tasks)
        self.N = np.array([t.N for t in self.expert.tasks])

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        from training.agents import step_index

        late = step_index(obs, self.N) >= self.N - self.m
        a = np.asarray(self.agent.predict(obs, deterministic=True)[0], dtype=np.float64)
        if late.any():  # the expert follows every row from here (it needs the whole batch)
            a = np.where(late[:, None], self.expert.predict(obs)[0], a)
        return a, None

    def describe(self) -> dict:
        return {"name": self.name, "agent": self.agent.describe(), "m": self.m}


def handover(agent_path: str, env_id: str, n: int, ms: list[int]) -> list[dict]:
    """One row per m: success, success at 3x, median scaled final error, median J/J* of the successes, from
    :func:`training.evaluate.evaluate` of :class:`Handover` on the env's held-out suite."""
    from training.agents import load_agent
    from training.evaluate import evaluate
    from training.suites import default_suite, load_suite

    suite = load_suite(default_suite(env_id), n)
    agent = load_agent(agent_path, env_id=env_id)
    rows = []
    for m in ms:
        agg = evaluate(Handover(agent, env_id, m), env_id, list(suite.tasks), list(suite.references)).aggregate
        rows.append({"m": m, "success": agg["success_rate"], "success_3x": agg["success_rate_3x"],
                     "median_scaled_error": (agg["scaled_error"] or {}).get("median", math.nan),
                     "median_J_ratio": agg["J_ratio"]["median"] if agg["J_ratio"] else None})
    return rows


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
