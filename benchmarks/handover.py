"""Where a learned agent loses the task: it acts for the first N - m steps, the re-solving expert for the last m.

    python -m benchmarks.handover --agent out/benchmark/agents/RRPassiveShoulder-v0/bc --env RRPassiveShoulder-v0
    python -m benchmarks.handover --agent DIR --env ID --n 200 --m 0,1,2,4,8,16 --markdown [results/handover.md]

For each m of the list, every held-out task of the env's suite (its first ``--n``) is rolled out with the
agent's actions for steps ``0 .. N - m - 1`` and :class:`training.agents.ResolvingExpertAgent`'s for the last
``m`` (re-solving the rest of the task while at least 5 steps are left, TVLQR with the terminal weight only in
the last 4): :func:`training.handover.handover_curve`, which the benchmark runs for every learned agent.  ``m = 0`` is the agent alone.  Reported: success at the env's tolerances and at 3x them, the
median final error in tolerances, and the median energy ratios J/J*_tol and J/J* over the successes, all from the
benchmark's evaluator (:func:`training.evaluate.evaluate`).  If a handover of the last one or
two steps already gives (nearly) every task, the agent brings the arm close enough all the way and loses it
in the final, high-gain correction (docs/experiments/handover.md).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field

import rr_env  # noqa: F401
from benchmarks.common import Command, at_least, benchmark_command, load_suites, parse_command
from benchmarks.report import markdown
from rr_env.cli import check_output_file
from training import load_agent
from training.handover import handover_curve
from training.suites import Suite, default_suite


def handover(agent_path: str, env_id: str, suite: Suite, ms: list[int]) -> list[dict]:
    """One row per m (:class:`training.handover.HandoverPoint` as a dict) on the env's held-out suite ``suite``."""
    agent = load_agent(agent_path, env_id=env_id)
    return [p.to_dict() for p in handover_curve(agent, env_id, suite.tasks, suite.references, ms)]


@dataclass(frozen=True)
class HandoverCommand(Command):
    """Where a learned agent loses the task."""

    agent: str
    """A saved agent's directory (or a built-in name)."""
    env: str = "RRPassiveShoulder-v0"
    """The environment (its held-out suite)."""
    n: int = 200
    """Held-out suite tasks."""
    m: str = "0,1,2,4,8,16"
    """Comma-separated numbers of final steps handed over."""
    markdown: str | None = field(
        default=None, kw_only=True, metadata={"cli": {"nargs": "?", "const": "-", "metavar": "PATH"}}
    )
    """A Markdown table instead of JSON lines: printed, and with PATH also written there under a provenance header
    (benchmarks/report.py); default: JSON lines."""

    def __post_init__(self) -> None:
        default_suite(self.env)  # a ValueError naming the registered ids for another env
        at_least("--n", self.n, 1)
        at_least("--m", self.steps, 0)

    @property
    def steps(self) -> list[int]:
        """``--m`` as integers."""
        try:
            return [int(v) for v in self.m.split(",")]
        except ValueError:
            raise ValueError(f"--m must be comma-separated integers, got {self.m!r}") from None

    def check(self) -> None:
        if self.markdown not in (None, "-"):
            check_output_file(self.markdown, "--markdown")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(HandoverCommand, argv, __file__, __doc__)
    name = default_suite(a.env)
    suite = load_suites([name], a.n)[name]
    with markdown(None if a.markdown in (None, "-") else a.markdown, __file__, argv):
        return _report(a, suite)


def _report(a: HandoverCommand, suite: Suite) -> int:
    rows = handover(a.agent, a.env, suite, a.steps)
    if a.markdown:
        print(f"{a.agent} on {a.env}, {a.n} held-out tasks\n")
        print("| last steps by the expert | success | 3x tol | median error / tol | median J/J*_tol | median J/J* |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            jr, je = ("-" if r[k] is None else f"{r[k]:.3f}" for k in ("median_J_ratio", "median_J_ratio_exact"))
            print(
                f"| {r['m']} | {100 * r['success']:.1f} % | {100 * r['success_3x']:.1f} % | "
                f"{r['median_scaled_error']:.2f} | {jr} | {je} |"
            )
    else:
        for r in rows:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
