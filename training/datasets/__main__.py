"""CLI of :mod:`training.datasets`: ``python -m training.datasets generate ...`` (the last line printed is JSON).

The flags are the fields of :class:`GenerateCommand` (and of :class:`training.datasets.GenerateConfig` in it).
Bad arguments print one line ``error: ...`` to stderr and exit with status 2, touching nothing.  At the end it
says on stderr how to load the dataset (Minari looks in ``MINARI_DATASETS_PATH``, default ``~/.minari/datasets``:
``--out ~/.minari/datasets`` stores it where ``minari.load_dataset`` finds it without any setting).  Exit status 1:
fewer episodes than asked were kept (``"complete": false`` in the summary).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from rr_env.cli import check_output_dir, fail, interruptible, parse_subcommands
from training.datasets.generate import DEFAULT_TIMEOUT, GenerateConfig, generate

ALIASES = {"env_id": ["--env"]}
"""Short flags (``--env`` for ``--env-id``)."""


@dataclass(frozen=True)
class GenerateCommand:
    """Generate (or resume) a dataset of expert demonstrations."""

    out: str
    """Directory of the dataset (MINARI_DATASETS_PATH to load it with minari)."""
    config: GenerateConfig = field(default_factory=GenerateConfig)
    """The dataset's settings."""
    workers: int | None = None
    """Local worker processes, or Ray tasks in flight (None: all cores; 0 = inline)."""
    ray_address: str | None = None
    """Run on this existing Ray cluster (e.g. auto)."""
    timeout: float = DEFAULT_TIMEOUT
    """Seconds per task."""
    progress: bool = True
    """Show a progress bar."""


@interruptible
def main(argv: list[str] | None = None) -> int:
    """``python -m training.datasets generate ...``; bad input (an unwritable --out too) is one ``error:`` line and
    exit status 2 before any work; Ctrl-C: "interrupted; rerun the same command to resume" (the solved tasks are
    kept), status 130."""
    _, cmd = parse_subcommands(
        {"generate": (GenerateCommand, "generate (or resume) a dataset of expert demonstrations")},
        argv,
        prog="python -m training.datasets",
        description=__doc__.splitlines()[0],
        aliases=ALIASES,
    )
    try:
        check_output_dir(cmd.out)
        summary = generate(
            cmd.config,
            cmd.out,
            workers=cmd.workers,
            ray_address=cmd.ray_address,
            timeout=cmd.timeout,
            progress=cmd.progress,
        )
    except ValueError as exc:
        return fail(exc)
    where = Path(cmd.out).resolve()
    print(
        f'load it with: MINARI_DATASETS_PATH={where} python -c "import minari; '
        f"minari.load_dataset('{summary.dataset_id}')\"  (or training.datasets.open_dataset("
        f"'{summary.dataset_id}', '{where}'), which needs no environment variable)",
        file=sys.stderr,
        flush=True,
    )
    print(summary.to_json(), flush=True)
    return 0 if summary.complete else 1


if __name__ == "__main__":
    sys.exit(main())
