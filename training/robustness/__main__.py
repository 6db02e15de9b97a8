"""``python -m training.robustness``: the robustness sweep of a benchmark run's agents (:mod:`training.robustness.run`).

Bad input (an unknown config, a bad ``--set``, a missing benchmark run or agent, an agent made for another env,
an unwritable ``--out``) is one ``error:`` line and exit status 2, before any work.  Exit status 1: some jobs
failed (listed in ``OUT/results.json``).  Ctrl-C: one line saying how to resume, exit status 130.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from pathlib import Path

from rr_env.cli import check_output_dir, fail, field_docs, interruptible, parse, plain_doc
from training.common.yaml_config import config_names
from training.robustness.config import RobustnessConfig, load_config
from training.robustness.run import find_agents, run_robustness


@dataclass(frozen=True)
class RobustnessCommand:
    """The robustness sweep: every agent of a benchmark run and the reference experts under perturbation, each
    episode scored against the optimum of the arm it ran."""

    config: str = "quick"
    """quick or full (training/configs/robustness_<name>.yml) or a YAML path."""
    benchmark: str = "out/benchmark"
    """The benchmark run whose agents are evaluated (its --out: BENCHMARK/agents/<env>/<agent>/)."""
    out: str = "out/robustness"
    """Output directory (a rerun into it reuses every finished cell and optimum)."""
    set: list[str] = field(default_factory=list, metadata={"cli": {"action": "append", "metavar": "KEY=VALUE"}})
    """Override a config entry (a YAML value; dotted keys reach into blocks), e.g. --set suite_tasks=20
    --set families.push=[0.3,1]; repeatable (the keys are listed below)."""
    workers: int | None = None
    """Override the config's workers (processes; 0: in this process)."""
    progress: bool = True
    """Show a progress bar."""


INTERRUPTED = "interrupted; rerun the same command to resume (the finished cells and optima are kept in --out)"


def epilog() -> str:
    docs = field_docs(RobustnessConfig)
    keys = "\n".join(
        f"  {f.name:<16} {' '.join(plain_doc(docs.get(f.name, '')).split())}" for f in fields(RobustnessConfig)
    )
    return (
        f"configurations: {', '.join(config_names('robustness'))} (training/configs/robustness_<name>.yml): quick is make "
        f"run's (a few minutes on 2 cores), full the published sweep.\n\nconfig keys (YAML, or --set KEY=VALUE):\n"
        f"{keys}\n\nresuming: rerun the same command after an interruption: finished cells (an agent under one "
        f"family at one size) and optima in --out are reused when they were made with the same settings."
    )


@interruptible(message=INTERRUPTED)
def main(argv: Iterable[str] | None = None) -> int:
    cmd = parse(
        RobustnessCommand,
        None if argv is None else list(argv),
        prog="python -m training.robustness",
        description=RobustnessCommand.__doc__,
        epilog=epilog(),
    )
    try:
        check_output_dir(cmd.out)
        cfg = load_config(cmd.config, cmd.set)
        if cmd.workers is not None:
            if cmd.workers < 0:
                raise ValueError(f"--workers must be a non-negative integer, got {cmd.workers}")
            cfg.workers = cmd.workers
        bench = Path(cmd.benchmark)
        if not bench.is_dir():
            raise ValueError(f"--benchmark {bench}: no such directory (the --out of a training.benchmark run)")
        agents = find_agents(cfg, bench)  # every agent loaded and checked before any work
    except ValueError as exc:
        return fail(exc)
    try:
        res = run_robustness(
            cfg,
            bench,
            cmd.out,
            progress=cmd.progress,
            agents=agents,
            log=lambda m: print(m, file=sys.stderr, flush=True),
        )
    except ValueError as exc:  # another run writing --out
        return fail(exc)
    print(Path(cmd.out, "table.md").read_text())
    ran = res["ran"]
    print(
        f"wall time {res['wall_s']:.0f} s ({ran['cells']} of {ran['of_cells']} cells and {ran['optima']} of "
        f"{ran['of_optima']} perturbed optima run now, the others reused); results in "
        f"{Path(cmd.out) / 'results.json'}, plots {', '.join(res['plots'])}; {len(res['errors'])} failed jobs"
    )
    return 0 if not res["errors"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
