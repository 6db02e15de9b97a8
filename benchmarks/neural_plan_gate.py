"""The neural plan's gate against its fit: accuracy and wall time per precision, batch and number of steps.

    python -m benchmarks.neural_plan_gate --atlas ATLAS [--variants float64:full:3000 float32:4096:3000] [--markdown PATH]

The gate (:func:`training.learners.neural_plan.fit.fit_gate`) learns the lowest branch at the atlas's grid nodes
among the branches with plan networks (:func:`training.learners.neural_plan.train.gate_data`, the default
:class:`training.learners.neural_plan.train.NeuralPlanConfig`'s pieces).  Each ``--variants`` entry
``DTYPE:BATCH:STEPS`` (``BATCH`` ``full`` or a number of nodes per step) is fitted on one thread, the rest of the
settings the defaults (seed 0), and reported with its wall time, its accuracy on the grid nodes it learned and on
the atlas's held-out points (tasks of the sampler solved on every branch near them, never learned: the share whose
lowest branch the gate picks; a point whose lowest branch has no plan network counts as missed).  The default,
``float64:full:3000``, is the full-batch fit every neural plan so far has used.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from benchmarks.common import Command, benchmark_command, check_input_file, parse_command
from benchmarks.report import markdown
from rr_env import ENV_IDS
from rr_env.cli import fail
from training.atlas.store import Atlas
from training.learners.neural_plan.fit import GateSettings, fit_gate
from training.learners.neural_plan.train import NeuralPlanConfig, atlas_pieces, gate_data


def parse_variant(text: str) -> tuple[str, int | None, int]:
    """``DTYPE:BATCH:STEPS`` as ``(dtype, batch or None, steps)``; ``ValueError`` with a one-line message."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError(f"--variants: {text!r} is not DTYPE:BATCH:STEPS (e.g. float32:4096:3000)")
    dtype, batch, steps = parts
    try:
        n = None if batch == "full" else int(batch)
        k = int(steps)
    except ValueError:
        raise ValueError(f"--variants: {text!r}: BATCH must be 'full' or an integer, STEPS an integer") from None
    GateSettings(steps=k, dtype=dtype, batch=n)  # the settings' own checks
    if k < 1:
        raise ValueError(f"--variants: {text!r}: STEPS must be >= 1")
    return dtype, n, k


@dataclass(frozen=True)
class NeuralPlanGateCommand(Command):
    """The neural plan's gate against its fit."""

    atlas: str
    """The branch atlas (.npz)."""
    variants: tuple[str, ...] = ("float64:full:3000", "float32:full:3000", "float32:4096:3000", "float32:4096:10000")
    """Gate fits compared, each DTYPE:BATCH:STEPS (BATCH 'full' or nodes per step)."""

    def __post_init__(self) -> None:
        for v in self.variants:
            parse_variant(v)

    def check(self) -> None:
        super().check()
        check_input_file(self.atlas, "--atlas")


def heldout_accuracy(gate, atlas: Atlas) -> float | None:
    """The share of the atlas's held-out points whose lowest branch the gate picks (module docstring)."""
    h = atlas.heldout
    if not len(h):
        return None
    low = h.lowest()
    points = np.flatnonzero(low >= 0)
    if not len(points):
        return None
    picked = gate.branches[np.argmax(gate.logits(h.keys[points]), 1)]
    return float(np.mean(picked == h.rows["branch"][low[points]]))


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(NeuralPlanGateCommand, argv, __file__, __doc__)
    try:
        atlas = Atlas.load(args.atlas)
        base = NeuralPlanConfig(env_id=ENV_IDS[atlas.passive])
    except ValueError as exc:
        return fail(exc)
    torch.set_num_threads(1)
    keys, labels, choices = gate_data(atlas, atlas_pieces(atlas, base))
    lines = [
        f"The gate of `{args.atlas}` ({atlas.passive}): {len(keys)} grid nodes, {len(choices)} branches to choose "
        f"from; {base.gate_hidden} tanh, Adam from lr {base.lr} (cosine decay), seed 0, one thread.",
        "",
        "| precision | nodes per step | steps | fit wall [s] | accuracy on the grid nodes | on the held-out points |",
        "|---|---|---|---|---|---|",
    ]
    for text in args.variants:
        dtype, batch, steps = parse_variant(text)
        s = GateSettings(hidden=list(base.gate_hidden), steps=steps, lr=base.lr, seed=0, dtype=dtype, batch=batch)
        t0 = time.perf_counter()
        gate, hist = fit_gate(keys, labels, choices, s)
        wall = time.perf_counter() - t0
        acc = heldout_accuracy(gate, atlas)
        held = "-" if acc is None else f"{100 * acc:.1f} %"
        lines.append(
            f"| {dtype} | {'all' if batch is None else batch} | {steps} | {wall:.0f} | "
            f"{100 * hist['train_accuracy']:.1f} % | {held} |"
        )
    with markdown(args.markdown, __file__, argv):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
