"""The plan network against its data and its loss, beside the plan library of the same entries, on the held-out suite.

Fits ``training.learners.plan_network`` to the first n entries of a finished plan-library agent (``--sizes``; a library's
first n entries are the library of a build with fewer continued tasks, :meth:`PlanLibrary.prefix`) with each
weight of the Sobolev loss of ``--sobolev``, and evaluates every network and the plan library of the same entries
on all tasks of the env's held-out suite: the network's plan error (``||U^ - U|| / ||U||`` on held-out entries,
the precision ``benchmarks/control_precision.py`` relates to success), its gate's accuracy, and the success at
1x, 3x and 10x the env's tolerances with the median J/J*_tol of the successes.

    python -m benchmarks.plan_network_scale --library out/benchmark/agents/RRPassiveElbow-v0/plan-library \
        --env RRPassiveElbow-v0 --sizes 1000 3116 --sobolev 0 0.1 --epochs 100 [--markdown results/plan_network_elbow.md]
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from benchmarks.common import Command, at_least, benchmark_command, load_suites, parse_command
from benchmarks.plan_library_scale import measure
from benchmarks.report import markdown
from rr_env.cli import fail
from training.learners.plan_library import PlanLibraryAgent, PlanLibraryConfig, load_library
from training.learners.plan_network import PlanNetworkAgent, PlanNetworkConfig, fit_plan_network
from training.suites import default_suite


@dataclass(frozen=True)
class PlanNetworkScaleCommand(Command):
    """The plan network against its data and its loss, beside the plan library of the same entries."""

    library: str
    """A plan-library agent's directory or its library.npz."""
    env: str = "RRPassiveElbow-v0"
    """The library's environment (its held-out suite)."""
    sizes: tuple[int, ...] = (1000, 3000)
    """Entries used (the first n)."""
    sobolev: tuple[float, ...] = (0.0, 0.1)
    """Weights of the derivative loss."""
    epochs: int = 100
    """Training epochs of every network."""
    seed: int = 0
    """Seed of the networks' training."""

    def __post_init__(self) -> None:
        default_suite(self.env)  # a ValueError naming the registered ids for another env
        at_least("--sizes", self.sizes, 1)
        at_least("--sobolev", self.sobolev, 0)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(PlanNetworkScaleCommand, argv, __file__, __doc__)
    try:
        base = PlanNetworkConfig(env_id=args.env, epochs=args.epochs, seed=args.seed)
        library = load_library(Path(args.library), args.env)  # its errors name the path
    except ValueError as exc:
        return fail(exc)
    name = default_suite(args.env)
    suite = load_suites([name])[name]
    torch.set_num_threads(1)
    rows = []
    for n in sorted(set(min(s, library.n) for s in args.sizes)):
        lib = library.prefix(n)
        pl = PlanLibraryAgent(lib, PlanLibraryConfig(env_id=args.env))
        rows.append(("plan library", n, "-", "-", "-", "-", measure(pl, args.env, suite)))
        for sob in args.sobolev:
            cfg = dataclasses.replace(base, sobolev=sob)
            net, classes, hist = fit_plan_network(lib, cfg)
            agent = PlanNetworkAgent(net, classes, lib.passive, lib.N, lib.k0, cfg)
            acc = hist["curve"][-1]["val_gate_accuracy"] if hist["curve"] else float("nan")
            err = hist["val_plan_error"]
            rows.append(
                (
                    f"plan network, Sobolev {sob:g}",
                    n,
                    f"{100 * err['median']:.2f} % / {100 * err['q90']:.1f} %",
                    f"{100 * acc:.1f} %",
                    f"{hist['classes']}",
                    f"{hist['wall_s']:.0f}",
                    measure(agent, args.env, suite),
                )
            )
    lines = [
        f"Plan network on {args.env}: {suite.name} ({len(suite.tasks)} tasks); networks of {base.hidden} units, "
        f"{args.epochs} epochs, seed {args.seed}; entries of {Path(args.library)}",
        "",
        "| agent | entries | plan error, median / q90 (held-out entries) | gate accuracy | classes | fit s | "
        "success | 3x tol | 10x tol | median J/J*_tol | median error / tol |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for what, n, err, acc, c, wall, m in rows:
        J = "-" if m["J"] is None else f"{m['J']:.4f}"
        lines.append(
            f"| {what} | {n} | {err} | {acc} | {c} | {wall} | {100 * m['success']:.1f} % | "
            f"{100 * m['3x']:.1f} % | {100 * m['10x']:.1f} % | {J} | {m['err']:.3g} |"
        )
    with markdown(args.markdown, __file__, argv):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
