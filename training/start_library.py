"""The expert's library of warm starts: solved tasks (``expert/data/library-<passive>.npz``) from the optima of training seeds.

A cold :func:`expert.solve` of a sampler task first re-solves warm from the ``SolverOptions.library_starts`` nearest
solved tasks of this library ("memory of motion", :mod:`expert.library`), and runs the windings' multistart
search only when none converges.  This command builds the library from expert datasets (their episodes'
optimal controls) and from plan libraries (their entries: optima of the datasets' tasks and of the tasks added by
continuation, in the canonical frame theta1(0) = 0, T = 1; the library's keys are invariant under theta1, the
mirror and the time scale).  The shipped files were built from the full benchmark's training seeds:

```bash
python -m training.start_library --passive elbow --datasets-path out/benchmark-full/datasets \
    --dataset rr/passive-elbow/expert-v1 \
    --plan-library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library \
    --plan-library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library-seed1 \
    --plan-library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library-seed2
python -m training.start_library --passive shoulder --datasets-path out/benchmark-full/datasets \
    --dataset rr/passive-shoulder/expert-v1
```

(``python -m training.benchmark --config full --out out/benchmark-full`` makes those inputs.)  None of them holds
a task of the held-out suites (training seeds only); ``benchmarks/suite_optimality.py`` measures what the library
does to the cold solve on those suites.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from expert.library import DATA_DIR, Library
from rr_env import ENV_IDS, Task
from rr_env.cli import fail, interruptible, parse
from training.datasets.reader import load_references
from training.learners.plan_library import PlanLibrary, entry_tasks, library_file

__all__ = ["build_start_library", "StartLibraryCommand"]


def build_start_library(
    passive: str,
    datasets: Sequence[str] = (),
    plan_libraries: Sequence[str | Path] = (),
    datasets_path: str | Path | None = None,
) -> Library:
    """The :class:`expert.library.Library` of the optima in ``datasets`` (dataset ids under ``datasets_path``) and
    ``plan_libraries`` (agent directories or ``library.npz`` files); ``ValueError`` for a source of another
    passive joint."""
    pairs: list[tuple[Task, np.ndarray]] = []
    for did in datasets:
        refs = load_references(did, datasets_path, env_id=ENV_IDS[passive])  # ValueError for another arm's dataset
        pairs += [(r.task, r.u_star) for r in refs]
    for path in plan_libraries:
        lib, _ = PlanLibrary.load(library_file(path))
        if lib.passive != passive:
            raise ValueError(f"{path}: a plan library of the passive {lib.passive}, not {passive}")
        pairs += entry_tasks(lib)
    return Library.from_controls(pairs, passive)


@dataclass
class StartLibraryCommand:
    """``python -m training.start_library``: build the expert's library of solved tasks."""

    passive: Literal["elbow", "shoulder"]
    """The passive joint."""
    dataset: list[str] = field(default_factory=list, metadata={"cli": {"action": "append"}})
    """An expert dataset id of a training seed (repeat for several)."""
    plan_library: list[str] = field(default_factory=list, metadata={"cli": {"action": "append"}})
    """A plan-library agent directory or library.npz of a training seed (repeat for several)."""
    datasets_path: str | None = None
    """Directory of the datasets (None: minari's default)."""
    out: str | None = None
    """Where to write the library (None: the package's expert/data/library-<passive>.npz)."""


@interruptible(message="interrupted; nothing was written; rerun the same command")
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.start_library`` (:class:`StartLibraryCommand`); bad input: one ``error:`` line, status 2."""
    cmd = parse(
        StartLibraryCommand,
        None if argv is None else list(argv),
        prog="python -m training.start_library",
        description=__doc__.split("\n\n")[0],
    )
    try:
        if not cmd.dataset and not cmd.plan_library:
            raise ValueError("give at least one --dataset or --plan-library")
        for p in cmd.plan_library:
            if not library_file(p).exists():
                raise ValueError(f"--plan-library {p}: no plan library there (an agent directory or a library.npz)")
        lib = build_start_library(cmd.passive, cmd.dataset, cmd.plan_library, cmd.datasets_path)
    except ValueError as exc:
        return fail(exc)
    if len(lib) == 0:
        return fail("no entry: the sources hold no task the library covers")
    out = Path(cmd.out) if cmd.out is not None else DATA_DIR / f"library-{cmd.passive}.npz"
    lib.save(out)
    print(json.dumps({"out": str(out), **lib.identity()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
