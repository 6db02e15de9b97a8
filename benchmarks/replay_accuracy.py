"""How accurately the expert's optimal torques replay through the environments (docs/environments.md).

For the paper's four problems and a seeded sample of sampler tasks of each passive joint (N = 64), the expert's
``u`` is fed to ``gym.make(env_id, task=..., max_torque=...)`` as normalised actions ``u / max_torque`` in
float64 and in float32 (the action space's dtype), and the final state is compared with the target:

* **imposed** components: fixed in the task and imposed by the solver (``Problem.solver_fixed``);
* **implied** components: fixed in the task but implied by the passive shoulder's conservation laws (freed by
  the solver, ``Solution.implied``; e.g. dtheta1(T) in problem 3).  Their error is the discrete O(h^2) drift of
  the conserved quantity (``Solution.implied_error``), not a replay error;
* the episode's energy against the expert's J (relative).

``max_torque`` is the env's default 400 N m, or 1.01 max|u| for the few sampler tasks that need more (so that
no action is clipped).  Angles are compared modulo 2 pi (``info["final_error"]``).

    python -m benchmarks.replay_accuracy [--n 20] [--seed 0] [--N 64]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import rr_env
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, paper_problem, solve
from rr_env.envs import DEFAULT_MAX_TORQUE
from rr_env.tasks import TaskSampler, wrap_angle


def replay(problem: Problem, u: np.ndarray, dtype) -> tuple[np.ndarray, float]:
    """Final-state errors (4,) (angles wrapped; NaN for free components) and the episode's energy."""
    max_torque = max(DEFAULT_MAX_TORQUE, 1.01 * float(np.max(np.abs(u))))
    env = gym.make(rr_env.ENV_IDS[problem.passive], task=problem.task(), max_torque=max_torque, params=problem.params)
    env.reset(seed=0)
    info = {}
    for uk in u:
        _, _, terminated, _, info = env.step(np.array([uk / max_torque], dtype=dtype))
    assert terminated
    x = env.unwrapped.state
    err = np.full(4, np.nan)
    for i, v in enumerate(problem.xf):
        if v is not None:
            err[i] = wrap_angle(x[i] - v) if i < 2 else x[i] - v
    env.close()
    return err, float(info["energy"])


def measure(problems: list[tuple[str, Problem]]) -> list[dict]:
    rows = []
    for name, p in tqdm(problems, desc="replay"):
        sol = solve(p)
        if not sol.success:
            rows.append(dict(name=name, passive=p.passive, ok=False))
            continue
        imposed = [i for i, f in enumerate(p.solver_fixed) if f]
        implied = list(sol.implied)
        row = dict(name=name, passive=p.passive, ok=True, umax=float(np.max(np.abs(sol.u))))
        for label, dtype in (("f64", np.float64), ("f32", np.float32)):
            err, energy = replay(p, sol.u, dtype)
            row[f"{label}_imposed"] = float(np.max(np.abs(err[imposed]))) if imposed else 0.0
            row[f"{label}_implied"] = float(np.max(np.abs(err[implied]))) if implied else float("nan")
            row[f"{label}_energy"] = abs(energy - sol.cost) / sol.cost if sol.cost > 0 else abs(energy)
        rows.append(row)
    return rows


def _fmt(v: float) -> str:
    return "-" if v != v else f"{v:.2g}"


def report(rows: list[dict]) -> str:
    out = [
        "| problem | passive | max abs u [N m] | float64: imposed | float64: implied | float64: energy vs J (rel) | "
        "float32: imposed | float32: implied | float32: energy vs J (rel) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if not r["ok"]:
            out.append(f"| {r['name']} | {r['passive']} | expert did not converge | | | | | | |")
            continue
        out.append(
            f"| {r['name']} | {r['passive']} | {r['umax']:.4g} | "
            + " | ".join(_fmt(r[f"{d}_{k}"]) for d in ("f64", "f32") for k in ("imposed", "implied", "energy"))
            + " |"
        )
    ok = [r for r in rows if r["ok"]]
    out.append("")
    for d, name in (("f64", "float64"), ("f32", "float32")):
        imp = [r[f"{d}_implied"] for r in ok if r[f"{d}_implied"] == r[f"{d}_implied"]]
        out.append(
            f"Max over all rows, {name} actions: imposed components {max(r[f'{d}_imposed'] for r in ok):.2g}, "
            f"implied components {max(imp) if imp else float('nan'):.2g}, "
            f"energy vs J {max(r[f'{d}_energy'] for r in ok):.2g} (relative)."
        )
    return "\n".join(out)


@dataclass(frozen=True)
class ReplayAccuracyCommand(Command):
    """The expert's torques replayed through the environments."""

    n: int = 20
    """Sampler tasks per passive joint."""
    seed: int = 0
    """Seed of the sampler's tasks."""
    N: int = 64
    """Control steps of every task."""

    def __post_init__(self) -> None:
        at_least("--n", self.n, 0)
        at_least("--seed", self.seed, 0)
        at_least("--N", self.N, 2)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ReplayAccuracyCommand, argv, __file__, __doc__)
    with markdown(a.markdown, __file__, argv):
        problems = [(f"paper {k}", paper_problem(k, N=a.N)) for k in (1, 2, 3, 4)]
        for passive in ("elbow", "shoulder"):
            sampler = TaskSampler(passive, N=a.N)
            problems += [
                (f"{passive} #{i}", Problem.from_task(t, passive))
                for i, t in enumerate(sampler.sample_many(a.n, a.seed))
            ]
        print(f"Command: `python -m benchmarks.replay_accuracy --n {a.n} --seed {a.seed} --N {a.N}`\n")
        rows = measure(problems)
        text = report(rows)
        # Paper problems in full, the sampler tasks summarised per passive joint.
        lines = text.split("\n")
        head, body = lines[:2], lines[2 : 2 + len(rows)]
        keep = [ln for ln, r in zip(body, rows) if r["name"].startswith("paper")]
        summary = []
        for passive in ("elbow", "shoulder"):
            rs = [r for r in rows if r["name"].startswith(passive) and r["ok"]]
            if rs:
                cells = [f"max over {len(rs)} sampler tasks", passive, f"{max(r['umax'] for r in rs):.4g}"]
                for d in ("f64", "f32"):
                    for k in ("imposed", "implied", "energy"):
                        vals = [r[f"{d}_{k}"] for r in rs if r[f"{d}_{k}"] == r[f"{d}_{k}"]]
                        cells.append(_fmt(max(vals)) if vals else "-")
                summary.append("| " + " | ".join(cells) + " |")
        failed = [r["name"] for r in rows if not r["ok"]]
        print("\n".join(head + keep + summary + lines[2 + len(rows) :]))
        if failed:
            print("\nExpert did not converge (not replayed): " + ", ".join(failed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
