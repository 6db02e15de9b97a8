"""The benchmark's report: per env and agent a row of statistics over seeds and tasks, the table, the figures.

| function | gives |
|----------|-------|
| :func:`bootstrap_ci` | a 95 % interval by a two-level bootstrap (seeds, then tasks) |
| :func:`summarise` | one row: success rates with intervals, J/J* statistics, final errors, training budget |
| :func:`collate` | the rows of every env and agent from ``OUT/eval/``, and the series the figures draw |
| :func:`render_table` | the Markdown table of the rows |
| :func:`write_figures` | ``OUT/plots/``: J/J* distributions, success against tolerance, PPO learning curves, examples |

Provenance (versions, git commit) comes from :mod:`training.common.provenance`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import rr_env.integrators as integ
from rr_env import ArmParams
from rr_env.rendering import plot_stroboscope
from training.benchmark.config import BASELINES, BenchmarkConfig, agent_dir, eval_path
from training.common.registry import load_agent
from training.common.spec import passive_of
from training.evaluate import evaluate, iqm, summary_stats
from training.plots import plot_example, plot_learning_curves, plot_ratio_distributions, plot_success_vs_tolerance
from training.suites import default_suite, load_suite

__all__ = ["bootstrap_ci", "summarise", "Collated", "collate", "render_table", "write_figures"]


def bootstrap_ci(values: np.ndarray, n_boot: int = 2000, seed: int = 0, stat=np.mean) -> tuple[float, float]:
    """95 % interval of ``stat`` by a two-level bootstrap of ``values (n_seeds, n_tasks)``: seeds, then tasks."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    rng = np.random.default_rng(seed)
    S, T = v.shape
    out = np.empty(n_boot)
    for b in range(n_boot):
        rows = v[rng.integers(0, S, S)]
        cols = rng.integers(0, T, (S, T))
        out[b] = stat(np.take_along_axis(rows, cols, axis=1))
    lo, hi = np.percentile(out, [2.5, 97.5])
    return float(lo), float(hi)


def _final_error_median(docs: list[dict]) -> list[float | None]:
    out = []
    for i in range(4):
        v = [abs(t["final_error"][i]) for d in docs for t in d["tasks"] if t["final_error"][i] is not None
             and not t["overspeed"] and not t["integration_failed"]]
        out.append(float(np.median(v)) if v else None)
    return out


def summarise(env: str, kind: str, docs: list[dict]) -> dict:
    """The row of ``kind`` on ``env`` from its evaluation files' documents (one per seed)."""
    succ = np.array([[t["success"] for t in d["tasks"]] for d in docs], dtype=float)
    s3 = np.array([[t["success_3x"] for t in d["tasks"]] for d in docs], dtype=float)
    s10 = np.array([[t["success_10x"] for t in d["tasks"]] for d in docs], dtype=float)
    ratios = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"] is not None]
    ratios10 = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success_10x"] and t["J_ratio"] is not None]
    scaled = [t["scaled_error"] if t["scaled_error"] is not None else math.inf for d in docs for t in d["tasks"]]
    per_seed = succ.mean(axis=1)
    lo, hi = bootstrap_ci(succ)
    jr = summary_stats(ratios)
    budgets = [d["job"]["budget"] for d in docs]
    samples = [b.get("samples") for b in budgets if b.get("samples") is not None]
    walls = [b.get("wall_s") for b in budgets if b.get("wall_s") is not None]
    sc = np.array(scaled)
    return {
        "env": env, "agent": kind, "seeds": [d["job"]["seed"] for d in docs], "n_tasks": int(succ.shape[1]),
        "success_rate": {"mean": float(succ.mean()), "ci95": [lo, hi], "iqm_over_seeds": iqm(per_seed),
                         "per_seed": per_seed.tolist()},
        "success_rate_3x": {"mean": float(s3.mean()), "ci95": list(bootstrap_ci(s3))},
        "success_rate_10x": {"mean": float(s10.mean()), "ci95": list(bootstrap_ci(s10))},
        "J_ratio": jr, "J_ratio_ci95_median": (list(bootstrap_ci(np.array(ratios)[None], stat=np.median))
                                               if len(ratios) > 1 else None),
        "J_ratio_10x": summary_stats(ratios10),
        "J_regret": summary_stats([t["J_regret"] for d in docs for t in d["tasks"] if t["success"]
                                   and t["J_regret"] is not None]),
        "scaled_error": {k: float(np.percentile(sc, q, method="nearest")) for k, q in (("median", 50), ("q25", 25), ("q75", 75))},
        "final_error_abs_median": _final_error_median(docs),
        "overspeed_rate": float(np.mean([t["overspeed"] for d in docs for t in d["tasks"]])),
        "budget": {"samples_per_seed": samples, "wall_s_per_seed": walls,
                   "detail": budgets},
        "eval_s": [d["job"]["eval_s"] for d in docs],
    }


@dataclass
class Collated:
    """The rows of every env and agent, and the series of the figures (per env, per agent)."""

    rows: list[dict] = field(default_factory=list)
    ratios: dict = field(default_factory=dict)
    """J/J* of the successful tasks."""
    success: dict = field(default_factory=dict)
    """Mean success rate."""
    curves: dict = field(default_factory=dict)
    """Success against tolerance multiple: ``(multiples, success)``."""
    learning_curves: dict = field(default_factory=dict)
    """PPO: per env and seed the rows of ``eval_curve.jsonl``."""


def collate(cfg: BenchmarkConfig, out: Path) -> Collated:
    """The report's data from ``OUT/eval/`` (and the PPO agents' ``eval_curve.jsonl``)."""
    c = Collated()
    first = cfg.first_seed
    for env in cfg.envs:
        c.ratios[env], c.success[env], c.curves[env], c.learning_curves[env] = {}, {}, {}, {}
        for kind in list(cfg.baselines) + list(cfg.agents):
            seeds = [None] if kind in BASELINES else list(cfg.seeds)
            docs = [json.loads(p.read_text()) for p in (eval_path(out, env, kind, s, first) for s in seeds)
                    if p.exists()]
            if not docs:
                continue
            row = summarise(env, kind, docs)
            c.rows.append(row)
            c.ratios[env][kind] = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"]]
            c.success[env][kind] = row["success_rate"]["mean"]
            curve = np.mean([d["aggregate"]["success_vs_tolerance"]["success"] for d in docs], axis=0)
            c.curves[env][kind] = (docs[0]["aggregate"]["success_vs_tolerance"]["multiples"], curve.tolist())
            if kind == "ppo":
                for s in seeds:
                    f = agent_dir(out, env, "ppo", s, first) / "eval_curve.jsonl"
                    if f.exists():
                        c.learning_curves[env][s] = [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
    return c


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def render_table(rows: list[dict]) -> str:
    """The Markdown table of the results' rows."""
    head = ("| env | agent | seeds | success | 95 % CI | 3x tol | 10x tol | median J/J* [q25, q75] | IQM J/J* "
            "| min J/J* | median error / tol | train samples | train wall [s] |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        sr = r["success_rate"]
        jr = r["J_ratio"]
        b = r["budget"]
        samples = b["samples_per_seed"]
        walls = b["wall_s_per_seed"]
        lines.append(
            f"| {r['env']} | {r['agent']} | {len(r['seeds']) if r['seeds'][0] is not None else '-'} "
            f"| {100 * sr['mean']:.1f} % | [{100 * sr['ci95'][0]:.1f}, {100 * sr['ci95'][1]:.1f}] "
            f"| {100 * r['success_rate_3x']['mean']:.1f} % | {100 * r['success_rate_10x']['mean']:.1f} % "
            f"| {_fmt(jr and jr['median'])} [{_fmt(jr and jr['q25'])}, {_fmt(jr and jr['q75'])}] "
            f"| {_fmt(jr and jr['iqm'])} | {_fmt(jr and jr.get('min'))} | {_fmt(r['scaled_error']['median'], '.3g')} "
            f"| {_fmt(float(np.mean(samples)) if samples else None, '.3g')} "
            f"| {_fmt(float(np.mean(walls)) if walls else None, '.0f')} |"
        )
    return "\n".join(lines) + "\n"


def _examples(cfg: BenchmarkConfig, out: Path, kinds: list[str]) -> list[str]:
    """Example trajectories of each agent against the optimal one (recorded runs on the first suite tasks)."""
    written = []
    first = cfg.first_seed
    for env in cfg.envs:
        suite = load_suite(default_suite(env), cfg.example_tasks)
        passive = passive_of(env)
        for j, (task, ref) in enumerate(zip(suite.tasks, suite.references)):
            runs = {}
            for kind in kinds:
                try:
                    agent = (load_agent(kind, env_id=env) if kind in BASELINES
                             else load_agent(agent_dir(out, env, kind, first, first)))
                except ValueError:
                    continue
                r = evaluate(agent, env, [task], [ref], record=True)
                tr = r.trajectories[0]
                runs[kind] = (tr["x"], tr["u"])
                ok = r.tasks[0]["success"]
                if not cfg.stroboscopes:
                    continue
                p = plot_stroboscope(tr["x"], ArmParams(), out / "plots" / f"example_{env}_{j}_{kind}_stroboscope.png",
                                     every=4, panels=2, title=f"{kind} on {env} task {j}: success {ok}, "
                                     f"J/J* {r.tasks[0]['J_ratio']:.3f}", target=list(task.xf))
                written.append(str(p))
            x_opt = integ.rollout(ArmParams(), passive, np.array(task.x0), ref.u_star, task.dt)
            p = plot_example(ArmParams(), task, x_opt, ref.u_star, runs, out / "plots" / f"example_{env}_{j}.png",
                             title=f"{env}, held-out task {j}: T = {task.T:.2f} s, J* = {ref.J_star:.4g} J")
            written.append(str(p))
    return written


def write_figures(cfg: BenchmarkConfig, out: Path, c: Collated) -> list[str]:
    """The figures of ``OUT/plots/`` (none without rows); their paths."""
    if not c.rows:
        return []
    plots = [str(plot_ratio_distributions(c.ratios, c.success, out / "plots" / "J_ratio_distributions.png")),
             str(plot_success_vs_tolerance(c.curves, out / "plots" / "success_vs_tolerance.png"))]
    if any(c.learning_curves[e] for e in c.learning_curves):
        plots.append(str(plot_learning_curves({e: lc for e, lc in c.learning_curves.items() if lc},
                                              out / "plots" / "ppo_learning_curves.png")))
    if cfg.example_tasks > 0:
        order = list(cfg.baselines) + list(cfg.agents)
        plots += _examples(cfg, out, [k for k in order if k not in ("zero", "random")])
    return plots
