"""Command line: ``python -m rr_env demo --out out/demo [--seed 0]`` (a thin layer over :func:`rr_env.demo.run_demo`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rr_env", description="rr_env command line")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="roll out one episode of each environment and write pictures")
    demo.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default: out/demo)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the demo controller's noise (default: 0)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from rr_env.demo import run_demo

        for path in run_demo(args.out, seed=args.seed):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
