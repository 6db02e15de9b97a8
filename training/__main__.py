"""``python -m training``: the index of the training command lines (each answers ``--help`` and ``--version``)."""

from __future__ import annotations

import sys
from collections.abc import Iterable

from rr_env.cli import Parser
from rr_env.version import __version__

COMMANDS = (
    ("training.datasets generate", "expert demonstrations as a Minari dataset (resumable)"),
    ("training.learners.bc", "behaviour cloning on a dataset"),
    ("training.learners.dagger", "DAgger from a BC agent, labelled by the re-solving expert"),
    ("training.learners.ppo", "PPO on the batched vector env (full-state checkpoints, resumable)"),
    (
        "training.learners.plan_library",
        "the plan-library agent: the expert's optima and their sensitivities (resumable)",
    ),
    ("training.learners.plan_network", "the plan-network agent: a network of plans and gains fitted to a plan library"),
    ("training.atlas", "the branch atlas of a task family, or its coverage of a held-out suite (resumable)"),
    ("training.learners.neural_plan", "the neural-plan agent: a gate and plan networks fitted to a branch atlas"),
    ("training.evaluate", "any agent (built-in, saved, SB3 .zip, rl-zoo3 run, module:function) on a held-out suite"),
    ("training.score", "evaluation files as a row of the benchmark table, with bootstrap intervals"),
    ("training.benchmark", "the whole benchmark from a configuration (quick, medium, full, cluster; resumable)"),
    (
        "training.robustness",
        "a benchmark run's agents under model error, noise, delay, lag, pushes, off starts (resumable)",
    ),
    ("training.suites", "build or show the held-out suites"),
    ("training.suites tolerance", "J*_tol, the optimum over the env's tolerance box, of a stored suite (resumable)"),
    ("training.suite_refine", "lower a suite's J* where continuation from plan libraries finds a lower optimum"),
    ("training.start_library", "build the expert's library of warm starts from training-seed optima"),
)
"""``(module, what it does)`` of every command line of :mod:`training`."""


def index() -> str:
    """The text ``python -m training`` prints."""
    width = max(len(m) for m, _ in COMMANDS) + len("python -m ")
    lines = [f"rr-underactuated {__version__}: the training command lines (each has --help)", ""]
    lines += [f"  {'python -m ' + m:<{width}}  {what}" for m, what in COMMANDS]
    lines += [
        "",
        "Python: import training; training.load_agent(...), training.evaluate_suite(...), "
        "training.score.benchmark_row(...) (docs/agents.md)",
    ]
    return "\n".join(lines)


def main(argv: Iterable[str] | None = None) -> int:
    """Print :func:`index` (``--help`` and ``--version`` as every training command line)."""
    Parser(prog="python -m training", description="The index of the training command lines.").parse_args(
        None if argv is None else list(argv)
    )
    print(index())
    return 0


if __name__ == "__main__":
    sys.exit(main())
