"""``python -m training.learners.neural_plan``: fit a neural plan agent to a branch atlas (:mod:`training.learners.neural_plan.train`).

```bash
python -m training.atlas build --passive elbow --out out/atlas/elbow.npz --workers 2
python -m training.learners.neural_plan --atlas out/atlas/elbow.npz --env RRPassiveElbow-v0 --out out/neural-plan/elbow --workers 2
```
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field

from rr_env.cli import check_output_dir, fail, interruptible, parse
from training.atlas.store import Atlas
from training.common.io import OutputLock
from training.learners.neural_plan.train import NeuralPlanConfig, agent_env, train_neural_plan


@dataclass
class NeuralPlanCommand:
    """``python -m training.learners.neural_plan``: fit a neural plan agent to a branch atlas."""

    atlas: str
    """The atlas file (python -m training.atlas build --out)."""
    out: str
    """Output directory of the agent."""
    neural_plan: NeuralPlanConfig = field(default_factory=NeuralPlanConfig)
    """The agent's settings."""
    workers: int | None = None
    """Local worker processes of the fits (default: every core; 0: inline)."""
    ray_address: str | None = None
    """Run the fits on this Ray cluster instead."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.neural_plan`` (:class:`NeuralPlanCommand`); bad input, an atlas that is missing or
    of another passive joint, arm or N than the env: one ``error:`` line, exit status 2, before any fit."""
    cmd = parse(
        NeuralPlanCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.neural_plan",
        description=__doc__.split("\n\n")[0],
        aliases={"env_id": ["--env"]},
    )
    try:
        check_output_dir(cmd.out)
        if cmd.workers is not None and cmd.workers < 0:
            raise ValueError(f"--workers must be >= 0, got {cmd.workers}")
        agent_env(Atlas.load(cmd.atlas), cmd.neural_plan)  # the atlas's passive joint, arm and N: the env's
        lock = OutputLock(cmd.out, "training").acquire()
    except ValueError as exc:
        return fail(exc)
    try:
        agent, hist = train_neural_plan(
            cmd.atlas,
            cmd.neural_plan,
            cmd.out,
            workers=cmd.workers,
            ray_address=cmd.ray_address,
            progress=lambda m: print(m, file=sys.stderr, flush=True),
        )
    finally:
        lock.release()
    print(
        json.dumps(
            {
                "out": cmd.out,
                "parameters": hist.get("parameters"),
                "bytes": hist.get("bytes"),
                "heldout": hist.get("heldout"),
                "wall_s": hist.get("wall_s"),
                "reused": hist.get("reused", False),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
