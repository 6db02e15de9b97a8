"""The benchmark's report: per env and agent a row of statistics over seeds and tasks, the table, the figures.

| function | gives |
|----------|-------|
| :func:`bootstrap_ci` | a 95 % interval by a two-level bootstrap (seeds, then tasks) |
| :func:`summarise` | one row: success rates with intervals, J/J*_tol statistics, final errors, training budget |
| :func:`collate` | the rows of every env and agent from ``OUT/eval/``, and the series the figures draw |
| :func:`render_table` | the Markdown table of the rows |
| :func:`write_figures` | ``OUT/plots/``: J/J*_tol distributions (box plots and CDFs), success against tolerance, handover curves, PPO learning curves, examples |

:func:`summarise` and :func:`render_table` are :mod:`training.score`'s (one's own agent's row is made the same
way), :func:`bootstrap_ci` :mod:`training.common.stats`'s.  Provenance (versions, git commit) comes from
:mod:`training.common.provenance`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import rr_env.integrators as integ
from rr_env import ArmParams
from rr_env.rendering import plot_stroboscope
from training.benchmark.config import BASELINES, BenchmarkConfig, agent_dir, eval_path, external_agents
from training.common.registry import load_agent
from training.common.spec import passive_of
from training.common.stats import bootstrap_ci
from training.evaluate import evaluate
from training.plots import (
    plot_example,
    plot_handover,
    plot_learning_curves,
    plot_ratio_cdf,
    plot_ratio_distributions,
    plot_success_vs_tolerance,
)
from training.score import render_table, summarise
from training.suites import default_suite, load_suite

__all__ = ["bootstrap_ci", "summarise", "Collated", "collate", "render_table", "write_figures"]


@dataclass
class Collated:
    """The rows of every env and agent, and the series of the figures (per env, per agent)."""

    rows: list[dict] = field(default_factory=list)
    ratios: dict = field(default_factory=dict)
    """J/J*_tol of the successful tasks."""
    success: dict = field(default_factory=dict)
    """Mean success rate."""
    n_tasks: dict = field(default_factory=dict)
    """Tasks evaluated (seeds pooled): the denominator of the J/J*_tol distribution."""
    curves: dict = field(default_factory=dict)
    """Success against tolerance multiple: ``(multiples, success)``."""
    learning_curves: dict = field(default_factory=dict)
    """PPO and residual PPO: per env and ``"<kind>, seed <s>"`` the rows of ``eval_curve.jsonl``."""
    handover: dict = field(default_factory=dict)
    """Per env and agent: ``(m, success)``, the success rate (mean over seeds) with the last m steps handed to the
    re-solving expert."""


def collate(cfg: BenchmarkConfig, out: Path) -> Collated:
    """The report's data from ``OUT/eval/`` (and the PPO agents' ``eval_curve.jsonl``)."""
    c = Collated()
    first = cfg.first_seed
    for env in cfg.envs:
        c.ratios[env], c.success[env], c.curves[env], c.learning_curves[env], c.handover[env] = {}, {}, {}, {}, {}
        c.n_tasks[env] = {}
        external = {
            name: [None] if len(srcs) == 1 else list(range(len(srcs)))
            for name, srcs in external_agents(cfg, env).items()
        }
        for kind in list(cfg.baselines) + cfg.agents_of(env) + list(external):
            seeds = [None] if kind in BASELINES else external.get(kind, list(cfg.seeds))
            f0 = 0 if kind in external else first
            docs = [json.loads(p.read_text()) for p in (eval_path(out, env, kind, s, f0) for s in seeds) if p.exists()]
            if not docs:
                continue
            row = summarise(env, kind, docs)
            c.rows.append(row)
            c.ratios[env][kind] = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"]]
            c.success[env][kind] = row["success_rate"]["mean"]
            c.n_tasks[env][kind] = sum(len(d["tasks"]) for d in docs)
            curve = np.mean([d["aggregate"]["success_vs_tolerance"]["success"] for d in docs], axis=0)
            c.curves[env][kind] = (docs[0]["aggregate"]["success_vs_tolerance"]["multiples"], curve.tolist())
            with_handover = [d["handover"] for d in docs if d.get("handover")]
            if with_handover and all([p["m"] for p in h] == [p["m"] for p in with_handover[0]] for h in with_handover):
                c.handover[env][kind] = (
                    [p["m"] for p in with_handover[0]],
                    np.mean([[p["success"] for p in h] for h in with_handover], axis=0).tolist(),
                )
            if kind in ("ppo", "ppo-residual"):
                for s in seeds:
                    f = agent_dir(out, env, kind, s, first) / "eval_curve.jsonl"
                    if f.exists():
                        c.learning_curves[env][f"{kind}, seed {s}"] = [
                            json.loads(x) for x in f.read_text().splitlines() if x.strip()
                        ]
    return c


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
                    agent = (
                        load_agent(kind, env_id=env)
                        if kind in BASELINES
                        else load_agent(agent_dir(out, env, kind, first, first))
                    )
                except ValueError:
                    continue
                r = evaluate(agent, env, [task], [ref], record=True)
                tr = r.trajectories[0]
                runs[kind] = (tr["x"], tr["u"])
                ok = r.tasks[0]["success"]
                if not cfg.stroboscopes:
                    continue
                p = plot_stroboscope(
                    tr["x"],
                    ArmParams(),
                    out / "plots" / f"example_{env}_{j}_{kind}_stroboscope.png",
                    every=4,
                    panels=2,
                    title=f"{kind} on {env} task {j}: success {ok}, J/J*_tol {r.tasks[0]['J_ratio']:.3f}",
                    target=list(task.xf),
                )
                written.append(str(p))
            x_opt = integ.rollout(ArmParams(), passive, np.array(task.x0), ref.u_star, task.dt)
            p = plot_example(
                ArmParams(),
                task,
                x_opt,
                ref.u_star,
                runs,
                out / "plots" / f"example_{env}_{j}.png",
                title=f"{env}, held-out task {j}: T = {task.T:.2f} s, J*_tol = {ref.J_star_tol:.4g} J, J* = {ref.J_star:.4g} J",
            )
            written.append(str(p))
    return written


def write_figures(cfg: BenchmarkConfig, out: Path, c: Collated) -> list[str]:
    """The figures of ``OUT/plots/`` (none without rows); their paths."""
    if not c.rows:
        return []
    plots = [
        str(plot_ratio_distributions(c.ratios, c.success, out / "plots" / "J_ratio_distributions.png")),
        str(plot_ratio_cdf(c.ratios, c.n_tasks, out / "plots" / "J_ratio_cdf.png")),
        str(plot_success_vs_tolerance(c.curves, out / "plots" / "success_vs_tolerance.png")),
    ]
    if any(c.handover[e] for e in c.handover):
        plots.append(str(plot_handover({e: h for e, h in c.handover.items() if h}, out / "plots" / "handover.png")))
    if any(c.learning_curves[e] for e in c.learning_curves):
        plots.append(
            str(
                plot_learning_curves(
                    {e: lc for e, lc in c.learning_curves.items() if lc}, out / "plots" / "ppo_learning_curves.png"
                )
            )
        )
    if cfg.example_tasks > 0:
        order = list(cfg.baselines) + list(cfg.agents)
        plots += _examples(cfg, out, [k for k in order if k not in ("zero", "random")])
    return plots
