"""``python -m training.benchmark``: the benchmark from a configuration (:mod:`training.benchmark.run`).

Bad input (an unknown config, a bad ``--set``) is one ``error:`` line and exit status 2, before any work.  Exit
status 1: some jobs failed (listed in ``OUT/results.json``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path

from rr_env.cli import check_output_dir, fail, field_docs, interruptible, parse, plain_doc
from training.benchmark.config import BenchmarkConfig, load_config
from training.benchmark.run import run_benchmark
from training.common.yaml_config import config_names


@dataclass(frozen=True)
class BenchmarkCommand:
    """The benchmark: datasets, BC, DAgger, PPO and the baselines, evaluated on the held-out suites."""

    config: str = "quick"
    """quick, medium, full, cluster (training/configs/benchmark_<name>.yml) or a YAML path."""
    out: str = "out/benchmark"
    """Output directory (a rerun into it reuses every finished piece)."""
    set: list[str] = field(default_factory=list, metadata={"cli": {"action": "append", "metavar": "KEY=VALUE"}})
    """Override a config entry (a YAML value; dotted keys reach into blocks, a mapping merges), e.g.
    --set seeds=[0,1] --set bc.epochs=5; repeatable (the keys are listed below)."""
    ray_address: str | None = None
    """Run the jobs on this Ray cluster (e.g. auto)."""
    workers: int | None = None
    """Override the config's workers."""
    progress: bool = True
    """Show progress bars."""


def epilog() -> str:
    """The end of ``--help``: the shipped configurations, the config keys, resuming, your own agents."""
    docs = field_docs(BenchmarkConfig)
    keys = "\n".join(
        f"  {f.name:<17} {' '.join(plain_doc(docs.get(f.name, '')).split())}" for f in fields(BenchmarkConfig)
    )
    return (
        f"configurations: {', '.join(config_names('benchmark'))} (training/configs/benchmark_<name>.yml): quick is make run's "
        f"(one seed, ~20 min on 2 cores), medium an ablation of full (invariant features, no mirrored data, "
        f"three seeds, ~80 min), full the published table (~2.5 hours on 2 cores), cluster the full configuration at "
        f"the experiments' data scale (five seeds, ~20 core-hours: --ray-address).\n\n"
        f"config keys (YAML, or --set KEY=VALUE; dotted KEY reaches into a block, e.g. bc.epochs=5, "
        f"ppo.timesteps.RRPassiveElbow-v0=100000, per_env.RRPassiveElbow-v0.dagger.rounds=1):\n{keys}\n\n"
        "resuming: rerun the same command after an interruption (Ctrl-C, a kill): finished datasets, agents and "
        "evaluations in --out are reused when they were made with the same settings (a config hash in each), "
        "a PPO run continues from its checkpoint; a piece of other settings is made again.  Two runs into one "
        "--out at once are refused.\n\n"
        "your own agents: --set external.NAME.ENV_ID=PATH (an SB3 .zip, an rl-zoo3 run, a saved agent or "
        "module:function) evaluates them on the same suites and adds their rows to the table (docs/benchmark.md)."
    )


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    cmd = parse(
        BenchmarkCommand,
        None if argv is None else list(argv),
        prog="python -m training.benchmark",
        description=BenchmarkCommand.__doc__,
        epilog=epilog(),
    )
    try:
        check_output_dir(cmd.out)
        cfg = load_config(cmd.config, cmd.set + ([] if cmd.workers is None else [f"workers={cmd.workers}"]))
    except ValueError as exc:
        return fail(exc)
    try:
        res = run_benchmark(
            cfg, cmd.out, cmd.ray_address, progress=cmd.progress, log=lambda m: print(m, file=sys.stderr, flush=True)
        )
    except ValueError as exc:  # another run writing --out, a dataset of other settings in it
        return fail(exc)
    print(Path(cmd.out, "table.md").read_text())
    print(
        f"wall time {res['wall_s']:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in res['stage_s'].items())}); "
        f"results in {Path(cmd.out) / 'results.json'}; {len(res['errors'])} failed jobs"
    )
    return 0 if not res["errors"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
