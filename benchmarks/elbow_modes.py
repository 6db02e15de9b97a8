"""The passive elbow's homotopy classes: how the optimal motions of neighbouring tasks differ in kind.

A motion's class is ``(k, s)``: ``k`` the winding of its target along the diagonal (the shoulder's extra turns
while the passive link keeps its orientation, :mod:`expert.variants.windings`) and ``s`` the sign of the passive
link's largest swing away from the straight path (``theta2(t)`` minus the line from ``theta2(0)`` to the literal
``theta2(T)``).  For every task of an expert dataset this reports the class distribution and how often its
nearest neighbours in task space (the library's key: ``theta2(0)``, the two angle changes and ``T``, after the
mirror) have another ``k`` or another ``(k, s)`` -- what one regression ``u(state, target, time)`` would have to
average across.

    python -m benchmarks.elbow_modes --dataset out/benchmark/datasets/rr-passive-elbow-expert-v1.npz \
        [--neighbours 1 4 16] [--markdown results/elbow_modes.md]
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from benchmarks.common import Command, at_least, benchmark_command, check_input_file, parse_command
from benchmarks.report import command, header, write
from rr_env.tasks import wrap_angle
from training.common.homotopy import motion_class
from training.datasets.storage import load_npz


def classes(d: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(k, s, keys)`` per episode of a loaded dataset npz (module docstring)."""
    E = len(d["T"])
    ks, ss, keys = np.zeros(E, int), np.zeros(E, int), np.zeros((E, 4))
    for e in range(E):
        o = d["observations"][d["obs_offsets"][e] : d["obs_offsets"][e + 1]].astype(np.float64)
        x0, xf, T = d["x0"][e], d["xf"][e], float(d["T"][e])
        ang = np.arctan2(o[:, [1, 3]], o[:, [0, 2]])
        th = np.zeros_like(ang)
        th[0] = x0[:2]
        for j in range(1, len(ang)):
            th[j] = th[j - 1] + wrap_angle(ang[j] - th[j - 1])
        d1, d2 = wrap_angle(xf[0] - x0[0]), wrap_angle(xf[1] - x0[1])  # the base (nearest) target
        # diagonal turns (k, -k) against the base target, and the passive link's swing
        k, s = motion_class(np.hstack([th, np.zeros_like(th)]), x0[0] + d1)
        key = np.array([wrap_angle(x0[1]), d1, d2, T])
        if key[0] < 0:  # the mirror maps (k, s) to (-k, -s)
            key[:3] *= -1
            k, s = -k, -s
        ks[e], ss[e], keys[e] = k, s, key
    return ks, ss, keys


@dataclass(frozen=True)
class ElbowModesCommand(Command):
    """The passive elbow's homotopy classes."""

    dataset: str
    """An elbow expert dataset's .npz export."""
    neighbours: tuple[int, ...] = (1, 4, 16)
    """Numbers of nearest neighbours in task space."""
    markdown: str | None = field(default=None, kw_only=True, metadata={"cli": {"metavar": "PATH"}})
    """Also write the tables to PATH under a provenance header: command, date, commit, machine, versions."""

    def __post_init__(self) -> None:
        at_least("--neighbours", self.neighbours, 1)

    def check(self) -> None:
        super().check()
        check_input_file(self.dataset, "--dataset")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ElbowModesCommand, argv, __file__, __doc__)
    d = load_npz(a.dataset)
    k, s, keys = classes(d)
    E = len(k)
    tree = cKDTree(keys)
    dist_k = Counter(k.tolist())
    lines = [
        f"{E} episodes of `{Path(a.dataset).name}` (classes after the mirror, so k >= 0 and k < 0 are both "
        "counted as they occur with theta2(0) >= 0).",
        "",
        "| winding k | episodes | share |",
        "|---|---|---|",
    ]
    for kk in sorted(dist_k):
        lines.append(f"| {kk:+d} | {dist_k[kk]} | {100 * dist_k[kk] / E:.1f} % |")
    lines += [
        "",
        f"{len(set(zip(k.tolist(), s.tolist())))} classes (k, s).",
        "",
        "| neighbours | median distance | another k | another (k, s) |",
        "|---|---|---|---|",
    ]
    for n in a.neighbours:
        dist, idx = tree.query(keys, n + 1)
        nb = idx[:, 1:]
        other_k = np.mean(k[nb] != k[:, None])
        other_ks = np.mean((k[nb] != k[:, None]) | (s[nb] != s[:, None]))
        lines.append(f"| {n} | {np.median(dist[:, 1:]):.3f} | {100 * other_k:.1f} % | {100 * other_ks:.1f} % |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.markdown:
        write(a.markdown, header(command(__file__, argv)) + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
