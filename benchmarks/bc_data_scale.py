"""Behaviour cloning against the number of demonstrations: does more data close the gap?

Trains the benchmark's BC (``training.learners.bc.fit_bc``, the quick configuration's network and schedule unless given)
on the first n episodes of one expert dataset for every n of ``--sizes``, and evaluates each agent on the env's
held-out suite (J* over the target's windings): success at 1x, 3x and 10x the env's tolerances, the median final
error in tolerances and the median J/J*_tol of the successes.  The demonstrations are read from a finished dataset
(``--npz``, the ``.npz`` twin a generation writes beside the Minari files) or from the records of a generation in
progress or interrupted (``--records OUT/.work/<name>/records``), so a long generation can be measured while it runs.

    python -m training.datasets generate --env RRPassiveElbow-v0 --episodes 4000 --seed 100 --out out/elbow-4000
    python -m benchmarks.bc_data_scale --records out/elbow-4000/.work/rr-passive-elbow-expert-v1/records \
        --env RRPassiveElbow-v0 --sizes 150 300 600 1100 [--epochs 150] [--markdown results/bc_data_scale_elbow.md]

Class consistency: ``--winding K1 K2`` trains on the demonstrations whose optimum has that winding only and
evaluates on the suite tasks whose J* has it; ``--winding-all K1 K2`` trains on all demonstrations (the same n)
and evaluates on those tasks, the comparison that says whether one class at a time is easier to learn.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from benchmarks.common import (
    Command,
    at_least,
    benchmark_command,
    check_input_dir,
    check_input_file,
    load_suites,
    parse_command,
)
from benchmarks.report import markdown
from rr_env.cli import fail
from training.common.demonstrations import Demonstrations
from training.common.spec import env_spec
from training.datasets.storage import load_npz, read_record
from training.evaluate import evaluate, evaluate_suite
from training.learners.bc import BCConfig, fit_bc


def episodes_from_records(records: Path, limit: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """``(observations without the last, actions, winding)`` of the first ``limit`` kept records, by task index."""
    out = []
    for p in sorted(q for q in records.glob("ep_*") if q.suffix in (".rec", ".npz")):
        rec = read_record(p, arrays=True)
        if rec is None or not rec["kept"]:
            continue
        a = rec["arrays"]
        act = np.asarray(a["actions"], dtype=np.float32).reshape(-1, 1)
        out.append(
            (
                np.asarray(a["observations"], dtype=np.float32)[: len(act)],
                act,
                tuple(rec["meta"].get("winding", (0, 0))),
            )
        )
        if len(out) >= limit:
            break
    return out


def episodes_from_npz(path: Path, limit: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    d = load_npz(path)
    out = []
    for e in range(min(limit, len(d["T"]))):
        o = d["observations"][d["obs_offsets"][e] : d["obs_offsets"][e + 1]]
        a = d["actions"][d["step_offsets"][e] : d["step_offsets"][e + 1]].reshape(-1, 1)
        w = tuple(d["winding"][e]) if "winding" in d else (0, 0)
        out.append((np.asarray(o[: len(a)], np.float32), np.asarray(a, np.float32), w))
    return out


def demonstrations(eps, n: int, env_id: str) -> Demonstrations:
    sub = eps[:n]
    return Demonstrations(
        np.concatenate([o for o, _, _ in sub]),
        np.concatenate([a for _, a, _ in sub]),
        np.concatenate([np.full(len(a), k) for k, (_, a, _) in enumerate(sub)]),
        {"episodes": n},
        env_spec(env_id),
    )


_WINDING = {"cli": {"nargs": 2, "metavar": ("K1", "K2")}}


@dataclass(frozen=True)
class BCDataScaleCommand(Command):
    """Behaviour cloning against the number of demonstrations."""

    records: str | None = None
    """Records folder of a dataset generation (this or --npz)."""
    npz: str | None = None
    """A finished dataset's .npz (this or --records)."""
    env: Literal["RRPassiveElbow-v0", "RRPassiveShoulder-v0"] = "RRPassiveElbow-v0"
    """The dataset's environment (its held-out suite evaluates the agents)."""
    sizes: tuple[int, ...] = (150, 300, 600, 1100)
    """Numbers of demonstrations, each >= 2."""
    epochs: int = 150
    """Most BC epochs."""
    seed: int = 0
    """Seed of the BC training."""
    winding: tuple[int, ...] | None = field(default=None, metadata=_WINDING)
    """Train on this winding's demonstrations only, evaluate on the suite tasks of this winding (default: all)."""
    winding_all: tuple[int, ...] | None = field(default=None, metadata=_WINDING)
    """Train on all demonstrations, evaluate on the suite tasks of this winding (default: all)."""

    def __post_init__(self) -> None:
        if (self.records is None) == (self.npz is None):
            raise ValueError("give one of --records and --npz")
        if self.winding is not None and self.winding_all is not None:
            raise ValueError("give at most one of --winding and --winding-all")
        if any(s < 2 for s in self.sizes) or self.epochs < 1:
            raise ValueError("--sizes must be >= 2 and --epochs >= 1")
        at_least("--seed", self.seed, 0)

    def check(self) -> None:
        super().check()
        check_input_dir(self.records, "--records")
        check_input_file(self.npz, "--npz")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(BCDataScaleCommand, argv, __file__, __doc__)
    src_path = Path(a.records if a.records is not None else a.npz)
    sizes = sorted(set(a.sizes))
    suite = f"{env_spec(a.env).passive}-heldout"
    st = load_suites([suite])[suite]
    limit = 10**9 if a.winding else sizes[-1]
    eps = episodes_from_records(src_path, limit) if a.records is not None else episodes_from_npz(src_path, limit)
    only = tuple(a.winding or a.winding_all or ()) or None
    if a.winding:
        eps = [e for e in eps if tuple(e[2]) == only][: sizes[-1]]
    if len(eps) < sizes[0]:
        return fail(f"{src_path} has {len(eps)} episodes, fewer than the smallest size {sizes[0]}")
    with markdown(a.markdown, __file__, argv):
        print(
            "| demonstrations | distinct windings | success | 3x tol | 10x tol | median final error / tol "
            "| median J/J*_tol (successes) | validation loss |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for n in sizes:
            if n > len(eps):
                print(f"| {n} | - | (only {len(eps)} episodes available) | | | | | |")
                continue
            cfg = BCConfig(env_id=a.env, epochs=a.epochs, seed=a.seed)
            agent, hist = fit_bc(demonstrations(eps, n, a.env), cfg)
            if only is None:
                res = evaluate_suite(agent, suite)
            else:
                sel = [i for i, r in enumerate(st.references) if tuple(r.winding) == only]
                res = evaluate(agent, st.env_id, [st.tasks[i] for i in sel], [st.references[i] for i in sel])
            g = res.aggregate
            jr = g["J_ratio"]["median"] if g["J_ratio"] else None
            val = hist.get("best_val_loss")
            print(
                f"| {n} | {len({w for _, _, w in eps[:n]})} | {100 * g['success_rate']:.1f} % "
                f"| {100 * g['success_rate_3x']:.1f} % | {100 * g['success_rate_10x']:.1f} % "
                f"| {g['scaled_error']['median']:.3g} | {'-' if jr is None else f'{jr:.3f}'} "
                f"| {'-' if val is None else f'{val:.3g}'} |",
                flush=True,
            )
        which = "all 200 tasks" if only is None else f"the tasks whose J* has the winding {only}"
        trained = f"the first n demonstrations of winding {only}" if a.winding else "the first n demonstrations"
        print(
            f"\nBC ({a.epochs} epochs at most, seed {a.seed}, the quick configuration's network) on {trained} of "
            f"{src_path}, evaluated on {which} of {suite}."
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
