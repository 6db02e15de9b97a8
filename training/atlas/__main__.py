"""``python -m training.atlas``: build a branch atlas, or measure its coverage of a held-out suite.

```bash
python -m training.atlas build --passive elbow --out out/atlas/elbow.npz --intervals 16 16 16 --workers 2
python -m training.atlas build --passive elbow --out out/atlas/sub.npz --box 1.0 1.3 0.3 0.6 -0.2 0.1 --workers 2
python -m training.atlas build --passive elbow --out out/atlas/elbow.npz --ray-address auto
python -m training.atlas coverage --atlas out/atlas/elbow.npz --suite elbow-heldout --workers 2
```
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from rr_env.cli import check_output_file, fail, interruptible, parse_subcommands
from training.atlas.build import AtlasConfig, atlas_for
from training.atlas.coverage import coverage
from training.atlas.store import Atlas
from training.common.io import OutputLock
from training.common.spec import env_spec, passive_of
from training.suites import SUITES, load_suite


@dataclass
class BuildCommand:
    """Build the branch atlas of a family (training.atlas.build)."""

    out: str
    """The atlas file to write (.npz); an interrupted build resumes from OUT.partial (the rounds' state, kept: a
    build of more --rounds continues from it), a finished one of the same
    settings is kept (OUT.d holds the lock of the build while it runs)."""
    atlas: AtlasConfig = field(default_factory=AtlasConfig)
    """The atlas's settings."""
    workers: int | None = None
    """Local worker processes (default: every core; 0: inline)."""
    ray_address: str | None = None
    """Run the jobs on this Ray cluster instead (e.g. auto)."""


@dataclass
class CoverageCommand:
    """Measure an atlas's coverage of a held-out suite (training.atlas.coverage)."""

    atlas: str
    """The atlas file."""
    suite: str = "elbow-heldout"
    """The held-out suite."""
    n: int | None = None
    """The suite's first n tasks (default: all)."""
    workers: int | None = None
    """Local worker processes (default: every core; 0: inline)."""
    ray_address: str | None = None
    """Ray cluster address."""


def _check_workers(workers: int | None) -> None:
    if workers is not None and workers < 0:
        raise ValueError(f"--workers must be a non-negative integer (0: inline), got {workers}")


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.atlas build|coverage`` (module docstring)."""
    name, cmd = parse_subcommands(
        {"build": (BuildCommand, BuildCommand.__doc__), "coverage": (CoverageCommand, CoverageCommand.__doc__)},
        None if argv is None else list(argv),
        prog="python -m training.atlas",
        description=__doc__.split("\n\n")[0],
    )
    if name == "build":
        lock_dir = Path(cmd.out + ".d")
        try:
            check_output_file(cmd.out)
            _check_workers(cmd.workers)
            lock = OutputLock(lock_dir, "atlas").acquire()
        except ValueError as exc:
            return fail(exc)
        try:
            path = atlas_for(
                cmd.atlas,
                cmd.out,
                workers=cmd.workers,
                ray_address=cmd.ray_address,
                progress=lambda m: print(m, file=sys.stderr, flush=True),
            )
            atlas = Atlas.load(path)
        finally:
            lock.release()
            (lock_dir / ".lock").unlink(missing_ok=True)  # and its folder, if nothing else is in it
            with contextlib.suppress(OSError):
                lock_dir.rmdir()
        print(json.dumps({"out": cmd.out, **atlas.summary(), "build_s": atlas.meta.get("build_s")}))
        return 0
    try:
        if cmd.n is not None and cmd.n < 1:
            raise ValueError(f"--n must be a positive integer, got {cmd.n}")
        _check_workers(cmd.workers)
        if cmd.suite not in SUITES:
            raise ValueError(f"unknown suite {cmd.suite!r}; known: {sorted(SUITES)}")
        atlas = Atlas.load(cmd.atlas)
        suite = load_suite(cmd.suite, cmd.n)
        if passive_of(suite.env_id) != atlas.passive:
            raise ValueError(
                f"{cmd.atlas} is an atlas of the passive {atlas.passive}, the suite {cmd.suite} is of {suite.env_id}"
            )
        # the suite's optima are of its registered env (the default arm)
        atlas.require_env(env_spec(suite.env_id), what=f"the atlas {cmd.atlas}", other_what="the suite's env")
    except ValueError as exc:
        return fail(exc)
    cov = coverage(
        atlas, suite.tasks, [r.J_star for r in suite.references], workers=cmd.workers, ray_address=cmd.ray_address
    )
    print(json.dumps({"atlas": cmd.atlas, "suite": suite.identity, **cov.summary()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
