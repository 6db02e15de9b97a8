"""Command line: ``python -m rr_env demo --out out/demo [--seed 0]`` (a thin layer over :func:`rr_env.demo.run_demo`).

``--seed`` is an integer >= 0, ``--out`` a folder that exists or can be created and written.  Both are
checked before any episode runs; a bad value ends the program with exit status 2 and one line on stderr.
Ctrl-C stops it with one line on stderr and exit status 130; the pictures written before are whole (each is
written aside and renamed into place), and the same command writes them all again.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rr_env.cli import Parser, fail, int_in, output_dir
from rr_env.demo import run_demo


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m rr_env", description="rr_env command line")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="roll out one episode of each environment and write pictures")
    demo.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    demo.add_argument("--seed", type=int_in(0), default=0,
                      help="seed of the demo controller's noise, an integer >= 0 (default: 0)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        try:
            out = output_dir(args.out, "--out")
        except ValueError as exc:
            return fail(exc)
        try:
            paths = run_demo(Path(out), seed=args.seed)
        except KeyboardInterrupt:
            print(f"{parser.prog} demo: interrupted; the pictures finished so far are in {out}; rerun the same "
                  f"command to write them all", file=sys.stderr, flush=True)
            return 130
        for path in paths:
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
