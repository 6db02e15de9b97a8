"""The neural plan's piece fits against their budget: held-out plan error and wall time per L-BFGS budget.

    python -m benchmarks.neural_plan_fit --atlas ATLAS [--pieces 6] [--lbfgs-steps 1500 5000] [--piece-volume V] [--markdown PATH]

The first ``--pieces`` pieces of the atlas (:func:`training.learners.neural_plan.train.atlas_pieces` with the default
:class:`training.learners.neural_plan.train.NeuralPlanConfig`, its ``piece_volume`` ``--piece-volume`` where given)
that hold at least 8 of the atlas's held-out points
are fitted with each budget of ``--lbfgs-steps`` (the rest of the settings the defaults), one thread, and their
held-out plan errors (``||U - U*|| / ||U*||`` of the canonical controls at the held-out points of the piece's
cell) reported: whether the plan's precision is limited by the fit's budget.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from benchmarks.common import Command, at_least, benchmark_command, check_input_file, parse_command
from benchmarks.report import markdown
from rr_env import ENV_IDS
from rr_env.cli import fail
from training.atlas.store import Atlas
from training.learners.neural_plan.fit import fit_branch
from training.learners.neural_plan.train import NeuralPlanConfig, piece_data

MIN_POINTS = 8
"""Held-out points a piece's cell must hold to be measured."""


@dataclass(frozen=True)
class NeuralPlanFitCommand(Command):
    """The neural plan's piece fits against their budget."""

    atlas: str
    """The branch atlas (.npz)."""
    pieces: int = 6
    """Pieces fitted (the first with enough held-out points)."""
    lbfgs_steps: tuple[int, ...] = (1500, 5000)
    """L-BFGS budgets compared (after the default Adam steps)."""
    piece_volume: float | None = None
    """Target volume of a piece in the key space [rad^d] (default: NeuralPlanConfig's)."""

    def __post_init__(self) -> None:
        at_least("--pieces", (self.pieces,), 1)
        at_least("--lbfgs-steps", self.lbfgs_steps, 0)
        if self.piece_volume is not None and not self.piece_volume > 0:
            raise ValueError(f"--piece-volume must be > 0, got {self.piece_volume:g}")

    def check(self) -> None:
        super().check()
        check_input_file(self.atlas, "--atlas")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(NeuralPlanFitCommand, argv, __file__, __doc__)
    try:
        atlas = Atlas.load(args.atlas)
        base = NeuralPlanConfig(env_id=ENV_IDS[atlas.passive])
        if args.piece_volume is not None:
            base = dataclasses.replace(base, piece_volume=args.piece_volume)
    except ValueError as exc:
        return fail(exc)
    torch.set_num_threads(1)
    chosen = [p for p in piece_data(atlas, base) if p[2] is not None and len(p[2].key) >= MIN_POINTS][: args.pieces]
    lines = [
        f"Piece fits of `{args.atlas}` (pieces of {base.piece_volume:g} rad^{atlas.grid.keys().shape[1]}): the first "
        f"{len(chosen)} pieces with at least {MIN_POINTS} held-out points; "
        f"{base.hidden} tanh, {base.adam_steps} Adam steps then the L-BFGS budget, Sobolev {base.sobolev}, one thread.",
        "",
        "| L-BFGS steps | held-out plan error per piece | median | fit wall [s] |",
        "|---|---|---|---|",
    ]
    for steps in args.lbfgs_steps:
        cfg = dataclasses.replace(base, lbfgs_steps=steps)
        errs, wall = [], 0.0
        for i, train, val in chosen:
            t0 = time.perf_counter()
            _, hist = fit_branch(train, val, cfg.plan_settings(cfg.seed * 1000 + i))
            wall += time.perf_counter() - t0
            errs.append(hist["val_plan_error_median"])
        lines.append(
            f"| {steps} | {', '.join(f'{100 * e:.2f} %' for e in errs)} | {100 * np.median(errs):.2f} % | {wall:.0f} |"
        )
    with markdown(args.markdown, __file__, argv):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
