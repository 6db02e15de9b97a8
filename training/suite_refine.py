"""J* of the held-out suites refined by continuation from plan libraries: the lowest optimum found, not the first.

```bash
python -m training.suite_refine --suite elbow-heldout \
    --library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library \
    --library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library-seed1 \
    --library out/benchmark-full/agents/RRPassiveElbow-v0/plan-library-seed2
```

The cold multistart of :func:`expert.solve` misses a lower optimum of some elbow tasks (6 of the 200 of suite
version 2, up to 29 % lower), which plan-library agents then "beat" (J/J* < 1).  Continuation from a library of
solved tasks of the training seeds (:func:`training.learners.plan_library.solve_by_continuation`: warm expert re-solves
from the ``candidates`` most trustworthy predictions of the ``neighbours`` nearest entries) reaches optima in
the classes of the task's neighbours, a search the cold solve's generic starts do not make.  For every suite task
this command solves by continuation from each ``--library`` (agents of different training seeds: different
extra-task streams), maps the lowest optimum from the canonical frame to the task (controls ``u / T**2``) and
hands it to :func:`training.suites.refine_suite`, which keeps it only if the env's replay succeeds within its
torque limit at a lower energy.  The libraries never saw a suite task (training seeds only), and J* stays an
optimum of the task (a converged expert solve), only a better one.  About 0.1 s per task and library.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rr_env import Task
from rr_env.cli import fail, interruptible, parse
from training.learners.plan_library import PlanLibrary, library_file, solve_by_continuation, task_controls
from training.suites import Refinement, SuiteName, load_suite, passive_of, refine_suite

__all__ = ["refine_with_libraries", "library_identity", "RefineCommand"]


def library_identity(path: Path | str, library: PlanLibrary) -> dict:
    """What a refinement records of the ``library`` loaded from ``path``: its file, sha256 (first 16 hex digits),
    entries and the seed of its agent."""
    f = library_file(path)
    agent = f.parent / "agent.json"
    seed = json.loads(agent.read_text()).get("config", {}).get("seed") if agent.exists() else None
    return {
        "file": str(f),
        "sha256": hashlib.sha256(f.read_bytes()).hexdigest()[:16],
        "entries": library.n,
        "seed": seed,
    }


def refine_with_libraries(
    suite: str,
    libraries: Sequence[Path | str],
    *,
    candidates: int = 8,
    neighbours: int = 8,
    suite_dir: Path | str | None = None,
    progress: bool = True,
) -> Refinement:
    """Refine the stored suite ``suite`` (module docstring); ``ValueError`` for a library of another joint or N."""
    su = load_suite(suite, suite_dir=suite_dir)
    passive, N = passive_of(su.env_id), su.tasks[0].N
    libs = []
    for path in libraries:
        lib, _ = PlanLibrary.load(library_file(path))
        if lib.passive != passive or lib.N != N:
            raise ValueError(
                f"{path}: a plan library of the passive {lib.passive} with N = {lib.N}; suite {suite} "
                f"needs the passive {passive} with N = {N}"
            )
        libs.append(lib)

    def solve(task: Task) -> np.ndarray | None:
        best = None
        for lib in libs:
            s = solve_by_continuation(lib, task, candidates=candidates, neighbours=neighbours)
            if s is not None and (best is None or s.cost < best.cost):
                best = s
        return None if best is None else task_controls(best, task)

    description = {
        "by": "training.suite_refine (continuation from plan libraries)",
        "candidates": candidates,
        "neighbours": neighbours,
        "libraries": [library_identity(p, lib) for p, lib in zip(libraries, libs)],
    }
    return refine_suite(suite, solve, description, suite_dir=suite_dir, progress=progress)


@dataclass
class RefineCommand:
    """``python -m training.suite_refine``: lower a held-out suite's J* by continuation from plan libraries."""

    suite: SuiteName
    """The suite to refine (rewritten in place)."""
    library: list[str] = field(default_factory=list, metadata={"cli": {"action": "append"}})
    """A plan-library agent directory or library.npz of a training seed (repeat for several)."""
    candidates: int = 8
    """Predictions re-solved per task and library (the most trustworthy distinct ones)."""
    neighbours: int = 8
    """Nearest library entries (of the task and its mirror image) whose predictions are compared."""
    suite_dir: str | None = None
    """Directory of the suite files (None: training/suite_data/)."""


@interruptible(
    message="interrupted; nothing was written (the suite is rewritten when every task is done); rerun the same command"
)
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.suite_refine`` (:class:`RefineCommand`); bad input: one ``error:`` line, status 2."""
    cmd = parse(
        RefineCommand,
        None if argv is None else list(argv),
        prog="python -m training.suite_refine",
        description=__doc__.split("\n\n")[0],
    )
    try:
        if not cmd.library:
            raise ValueError("give at least one --library")
        if cmd.candidates < 1 or cmd.neighbours < 1:
            raise ValueError("--candidates and --neighbours must be >= 1")
        for p in cmd.library:
            if not library_file(p).exists():
                raise ValueError(f"--library {p}: no plan library there (an agent directory or a library.npz)")
        load_suite(cmd.suite, suite_dir=cmd.suite_dir)  # unknown, missing or damaged: refused here
    except ValueError as exc:
        return fail(exc)
    try:
        r = refine_with_libraries(
            cmd.suite, cmd.library, candidates=cmd.candidates, neighbours=cmd.neighbours, suite_dir=cmd.suite_dir
        )
    except ValueError as exc:
        return fail(exc)
    print(
        json.dumps(
            {
                "suite": str(r.path),
                "improved": list(r.improved),
                "ratios": [round(x, 4) for x in r.ratios],
                "tried": r.tried,
                "rejected": r.rejected,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
