"""The plan network against its data and its loss, beside the plan library of the same entries, on the held-out suite.

Fits ``training.learners.plan_network`` to the first n entries of a finished plan-library agent (``--sizes``; a library's
first n entries are the library of a build with fewer continued tasks, :meth:`PlanLibrary.prefix`) with each
weight of the Sobolev loss of ``--sobolev``, and evaluates every network and the plan library of the same entries
on all tasks of the env's held-out suite: the network's plan error (``||U^ - U|| / ||U||`` on held-out entries,
the precision ``benchmarks/control_precision.py`` relates to success), its gate's accuracy, and the success at
1x, 3x and 10x the env's tolerances with the median J/J* of the successes.

    python benchmarks/plan_network_scale.py --library out/benchmark/agents/RRPassiveElbow-v0/plan-library \
        --env RRPassiveElbow-v0 --sizes 1000 3116 --sobolev 0 0.1 --epochs 100 [--markdown results/plan_network_elbow.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import MARKDOWN_HELP, markdown  # noqa: E402
from plan_library_scale import measure  # noqa: E402

from training.learners.plan_library import PlanLibraryAgent, PlanLibraryConfig, load_library  # noqa: E402
from training.learners.plan_network import PlanNetworkAgent, PlanNetworkConfig, fit_plan_network  # noqa: E402
from training.suites import default_suite, load_suite  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", type=Path, required=True, help="a plan-library agent's directory or its library.npz")
    ap.add_argument("--env", default="RRPassiveElbow-v0")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000], help="entries used (the first n)")
    ap.add_argument("--sobolev", type=float, nargs="+", default=[0.0, 0.1], help="weights of the derivative loss")
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", type=Path, help=MARKDOWN_HELP)
    args = ap.parse_args(argv)
    try:
        base = PlanNetworkConfig(env_id=args.env, epochs=args.epochs, seed=args.seed)
        library = load_library(args.library, args.env)  # its errors name the path
    except ValueError as exc:
        ap.error(str(exc))
    torch.set_num_threads(1)
    suite = load_suite(default_suite(args.env))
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
            rows.append((f"plan network, Sobolev {sob:g}", n, f"{100 * err['median']:.2f} % / {100 * err['q90']:.1f} %",
                         f"{100 * acc:.1f} %", f"{hist['classes']}", f"{hist['wall_s']:.0f}",
                         measure(agent, args.env, suite)))
    lines = [f"Plan network on {args.env}: {suite.name} ({len(suite.tasks)} tasks); networks of {base.hidden} units, "
             f"{args.epochs} epochs, seed {args.seed}; entries of {args.library}", "",
             "| agent | entries | plan error, median / q90 (held-out entries) | gate accuracy | classes | fit s | "
             "success | 3x tol | 10x tol | median J/J* | median error / tol |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for what, n, err, acc, c, wall, m in rows:
        J = "-" if m["J"] is None else f"{m['J']:.4f}"
        lines.append(f"| {what} | {n} | {err} | {acc} | {c} | {wall} | {100 * m['success']:.1f} % | "
                     f"{100 * m['3x']:.1f} % | {100 * m['10x']:.1f} % | {J} | {m['err']:.3g} |")
    with markdown(args.markdown, __file__):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
