"""Behaviour cloning against the number of demonstrations: does more data close the gap?

Trains the benchmark's BC (``training.learners.bc.fit_bc``, the quick configuration's network and schedule unless given)
on the first n episodes of one expert dataset for every n of ``--sizes``, and evaluates each agent on the env's
held-out suite (J* over the target's windings): success at 1x, 3x and 10x the env's tolerances, the median final
error in tolerances and the median J/J* of the successes.  The demonstrations are read from a finished dataset
(``--npz``, the ``.npz`` twin a generation writes beside the Minari files) or from the records of a generation in
progress or interrupted (``--records OUT/.work/<name>/records``), so a long generation can be measured while it runs.

    python -m training.datasets generate --env RRPassiveElbow-v0 --episodes 4000 --seed 100 --out out/elbow-4000
    python benchmarks/bc_data_scale.py --records out/elbow-4000/.work/rr-passive-elbow-expert-v1/records \
        --env RRPassiveElbow-v0 --sizes 150 300 600 1100 [--epochs 150] [--markdown results/bc_data_scale_elbow.md]

Class consistency: ``--winding K1 K2`` trains on the demonstrations whose optimum has that winding only and
evaluates on the suite tasks whose J* has it; ``--winding-all K1 K2`` trains on all demonstrations (the same n)
and evaluates on those tasks, the comparison that says whether one class at a time is easier to learn.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import MARKDOWN_HELP, markdown  # noqa: E402

from training.learners.bc import BCConfig, fit_bc  # noqa: E402
from training.common.demonstrations import Demonstrations  # noqa: E402
from training.common.spec import env_spec  # noqa: E402
from training.datasets.storage import load_npz, read_record  # noqa: E402
from training.evaluate import evaluate, evaluate_suite  # noqa: E402
from training.suites import load_suite  # noqa: E402


def episodes_from_records(records: Path, limit: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    """``(observations without the last, actions, winding)`` of the first ``limit`` kept records, by task index."""
    out = []
    for p in sorted(q for q in records.glob("ep_*") if q.suffix in (".rec", ".npz")):
        rec = read_record(p, arrays=True)
        if rec is None or not rec["kept"]:
            continue
        a = rec["arrays"]
        act = np.asarray(a["actions"], dtype=np.float32).reshape(-1, 1)
        out.append((np.asarray(a["observations"], dtype=np.float32)[: len(act)], act,
                    tuple(rec["meta"].get("winding", (0, 0)))))
        if len(out) >= limit:
            break
    return out


def episodes_from_npz(path: Path, limit: int) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
    d = load_npz(path)
    out = []
    for e in range(min(limit, len(d["T"]))):
        o = d["observations"][d["obs_offsets"][e]:d["obs_offsets"][e + 1]]
        a = d["actions"][d["step_offsets"][e]:d["step_offsets"][e + 1]].reshape(-1, 1)
        w = tuple(d["winding"][e]) if "winding" in d else (0, 0)
        out.append((np.asarray(o[: len(a)], np.float32), np.asarray(a, np.float32), w))
    return out


def demonstrations(eps, n: int, env_id: str) -> Demonstrations:
    sub = eps[:n]
    return Demonstrations(np.concatenate([o for o, _, _ in sub]), np.concatenate([a for _, a, _ in sub]),
                          np.concatenate([np.full(len(a), k) for k, (_, a, _) in enumerate(sub)]),
                          {"episodes": n}, env_spec(env_id))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--records", type=Path, help="records folder of a dataset generation")
    src.add_argument("--npz", type=Path, help="a finished dataset's .npz")
    ap.add_argument("--env", default="RRPassiveElbow-v0", choices=["RRPassiveElbow-v0", "RRPassiveShoulder-v0"])
    ap.add_argument("--sizes", type=int, nargs="+", default=[150, 300, 600, 1100])
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--seed", type=int, default=0)
    cls = ap.add_mutually_exclusive_group()
    cls.add_argument("--winding", type=int, nargs=2, default=None, metavar=("K1", "K2"),
                     help="train on this winding's demonstrations only, evaluate on the suite tasks of this winding")
    cls.add_argument("--winding-all", type=int, nargs=2, default=None, metavar=("K1", "K2"),
                     help="train on all demonstrations, evaluate on the suite tasks of this winding")
    ap.add_argument("--markdown", default=None, metavar="PATH", help=MARKDOWN_HELP)
    a = ap.parse_args(argv)
    src_path = a.records if a.records is not None else a.npz
    if not src_path.exists():
        ap.error(f"{src_path} does not exist")
    if any(s < 2 for s in a.sizes) or a.epochs < 1:
        ap.error("--sizes must be >= 2 and --epochs >= 1")
    sizes = sorted(set(a.sizes))
    limit = 10 ** 9 if a.winding else sizes[-1]
    eps = (episodes_from_records(a.records, limit) if a.records is not None else episodes_from_npz(a.npz, limit))
    only = tuple(a.winding or a.winding_all or ()) or None
    if a.winding:
        eps = [e for e in eps if tuple(e[2]) == only][: sizes[-1]]
    if len(eps) < sizes[0]:
        ap.error(f"{src_path} has {len(eps)} episodes, fewer than the smallest size {sizes[0]}")
    suite = f"{env_spec(a.env).passive}-heldout"
    with markdown(a.markdown, __file__, argv):
        print(f"| demonstrations | distinct windings | success | 3x tol | 10x tol | median final error / tol "
              f"| median J/J* (successes) | validation loss |")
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
                st = load_suite(suite)
                sel = [i for i, r in enumerate(st.references) if tuple(r.winding) == only]
                res = evaluate(agent, st.env_id, [st.tasks[i] for i in sel], [st.references[i] for i in sel])
            g = res.aggregate
            jr = g["J_ratio"]["median"] if g["J_ratio"] else None
            val = hist.get("best_val_loss")
            print(f"| {n} | {len({w for _, _, w in eps[:n]})} | {100 * g['success_rate']:.1f} % "
                  f"| {100 * g['success_rate_3x']:.1f} % | {100 * g['success_rate_10x']:.1f} % "
                  f"| {g['scaled_error']['median']:.3g} | {'-' if jr is None else f'{jr:.3f}'} "
                  f"| {'-' if val is None else f'{val:.3g}'} |", flush=True)
        which = "all 200 tasks" if only is None else f"the tasks whose J* has the winding {only}"
        trained = f"the first n demonstrations of winding {only}" if a.winding else "the first n demonstrations"
        print(f"\nBC ({a.epochs} epochs at most, seed {a.seed}, the quick configuration's network) on {trained} of "
              f"{src_path}, evaluated on {which} of {suite}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
