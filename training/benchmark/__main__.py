"""``python -m training.benchmark``: the benchmark from a configuration (:mod:`training.benchmark.run`).

Bad input (an unknown config, a bad ``--set``) is one ``error:`` line and exit status 2, before any work.  Exit
status 1: some jobs failed (listed in ``OUT/results.json``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from training.benchmark.config import load_config
from training.benchmark.run import run_benchmark
from training.common.cli import check_output_dir, fail, parse


@dataclass(frozen=True)
class BenchmarkCommand:
    """The benchmark: datasets, BC, DAgger, PPO and the baselines, evaluated on the held-out suites."""

    config: str = "quick"
    """quick, medium, full (training/configs/benchmark_<name>.yml) or a YAML path."""
    out: str = "out/benchmark"
    """Output directory (a rerun into it reuses every finished piece)."""
    set: list[str] = field(default_factory=list, metadata={"cli": {"action": "append", "metavar": "KEY=VALUE"}})
    """Override a config entry (a YAML value), e.g. --set seeds=[0,1]; repeatable."""
    ray_address: str | None = None
    """Run the jobs on this Ray cluster (e.g. auto)."""
    workers: int | None = None
    """Override the config's workers."""
    progress: bool = True
    """Show progress bars."""


def main(argv: Iterable[str] | None = None) -> int:
    cmd = parse(BenchmarkCommand, None if argv is None else list(argv), prog="python -m training.benchmark",
                description=BenchmarkCommand.__doc__)
    try:
        check_output_dir(cmd.out)
        cfg = load_config(cmd.config, cmd.set)
    except ValueError as exc:
        return fail(exc)
    if cmd.workers is not None:
        cfg.workers = cmd.workers
    res = run_benchmark(cfg, cmd.out, cmd.ray_address, progress=cmd.progress,
                        log=lambda m: print(m, file=sys.stderr, flush=True))
    print(Path(cmd.out, "table.md").read_text())
    print(f"wall time {res['wall_s']:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in res['stage_s'].items())}); "
          f"results in {Path(cmd.out) / 'results.json'}; {len(res['errors'])} failed jobs")
    return 0 if not res["errors"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
