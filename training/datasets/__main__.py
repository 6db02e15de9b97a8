"""CLI of :mod:`training.datasets`: ``python -m training.datasets generate ...`` (the last line printed is JSON).

Bad arguments print one line ``error: ...`` to stderr and exit with status 2, touching nothing.  Exit status 1:
fewer episodes than asked were kept (``"complete": false`` in the summary).
"""

from __future__ import annotations

import argparse
import sys

from training.datasets.generate import DEFAULT_TIMEOUT


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2 (argparse prints the usage too)
        self.exit(2, f"error: {message.splitlines()[0]}\n")


def _int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    return v


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m training.datasets", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    g = sub.add_parser("generate", help="generate (or resume) a dataset of expert demonstrations")
    g.add_argument("--env", default="RRPassiveElbow-v0", help="rr_env id (default %(default)s)")
    g.add_argument("--episodes", type=_int, default=1000, help="episodes to keep (default %(default)s)")
    g.add_argument("--seed", type=_int, default=0, help="seed of the task stream (default %(default)s)")
    g.add_argument("--out", required=True, help="directory of the dataset (MINARI_DATASETS_PATH to load it)")
    g.add_argument("--workers", type=_int, default=None,
                   help="local worker processes, or Ray tasks in flight (default: all cores; 0 = inline)")
    g.add_argument("--ray-address", default=None, help="run on this existing Ray cluster (e.g. auto)")
    g.add_argument("--max-torque", type=float, default=None, help="env max_torque [N m] (default: the env's, 400)")
    g.add_argument("--dataset-id", default=None, help="Minari id (default rr/passive-<joint>/expert-v1)")
    g.add_argument("--N", type=_int, default=64, help="control steps per task (default %(default)s)")
    g.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds per task (default %(default)s)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from training.datasets.generate import GenerateConfig, generate

    cfg = GenerateConfig(env_id=args.env, episodes=args.episodes, seed=args.seed, max_torque=args.max_torque,
                         dataset_id=args.dataset_id, N=args.N)
    try:
        summary = generate(cfg, args.out, workers=args.workers, ray_address=args.ray_address, timeout=args.timeout,
                           progress=not args.no_progress)
    except ValueError as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    print(summary.to_json(), flush=True)
    return 0 if summary.complete else 1


if __name__ == "__main__":
    sys.exit(main())
