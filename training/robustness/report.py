"""The sweep's report: each perturbed episode scored against its reference, the tables, the figures, the plots.

| output | what |
|--------|------|
| ``cells`` (``OUT/results.json``) | per env, agent (the seeds of a learner pooled under its name), family and size: the evaluator's aggregate of the scored episodes (:func:`training.evaluate.aggregate`: success rate with its bootstrap interval, J/J*_tol and J/J* over the successes, ...) and the episodes |
| :func:`success_matrix`, :func:`energy_matrix` | per env, one row per agent: the success at each size of each family, and the median J/J*_tol of the successes |
| :func:`figures_table` | per env and family: the largest size at which the re-solving expert keeps >= 95 % success, and for each learner the smallest size at which its success falls below half its nominal success |
| :func:`long_table` | env x agent x family x size: success, median J/J*_tol and J/J* and the regret over the successful episodes, the successes below J*_tol (a reference missed: never expected), episodes |
| ``OUT/plots/robustness_<env>.png`` | success against size per family, one curve per agent (:func:`plot_success_vs_size`) |

**References.**  An episode of ``mismatch`` or ``start`` (a size > 0) is scored against the optimum of the arm
and start the env ran (the journal ``OUT/references.jsonl``, :mod:`training.robustness.references`); every other
episode against the suite's stored optimum of its task (the task and arm are the nominal ones).  Each cell's
rows say which arm and start they ran; a row whose arm or start is not its reference's is an error.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rr_env import Task
from rr_env.perturbations import FAMILIES
from training.common.references import OptimalReference
from training.evaluate import aggregate, optimum_fields
from training.plots import AGENT_COLORS
from training.robustness.config import REFERENCE_AGENTS, RobustnessConfig
from training.robustness.episodes import NOMINAL
from training.robustness.references import reference_key
from training.suites import default_suite, load_suite

__all__ = [
    "Collated",
    "collate",
    "write_report",
    "success_matrix",
    "energy_matrix",
    "figures_table",
    "long_table",
    "plot_success_vs_size",
    "EXPERT_TARGET",
    "reference_of",
    "label_of",
]

EXPERT_TARGET = 0.95
"""The re-solving expert's success rate that a family's size must keep (the issue's figure)."""
_SEED = re.compile(r"-seed\d+$")


def label_of(name: str) -> str:
    """The row of an agent: its name without a ``-seed<s>`` suffix (the seeds of a learner pooled)."""
    return _SEED.sub("", name)


def reference_of(entry: dict) -> OptimalReference:
    """A journal entry (:func:`training.robustness.run.run_reference`) as an :class:`OptimalReference`: its J*
    and J*_tol, no controls."""
    ok = bool(entry["success"]) and entry["J_star"] is not None
    return OptimalReference(
        Task.from_dict(entry["task"]),
        float(entry["J_star"]) if ok else math.nan,
        np.zeros(0),
        ok,
        float(entry.get("peak_torque") or math.nan),
        J_star_tol=entry.get("J_star_tol"),
    )


@dataclass
class Collated:
    """What :func:`collate` gathers."""

    cells: list[dict] = field(default_factory=list)
    """One per (env, label, family, size), sorted: ``{"env", "agent", "family", "size", "n", "aggregate",
    "rows"}`` (``agent`` the label: seeds pooled)."""
    figures: list[dict] = field(default_factory=list)
    """The rows of :func:`figures_table`."""
    errors: list[dict] = field(default_factory=list)
    """Cells missing or damaged, episodes without their reference."""


def _scored(
    cell: dict, suite_refs: Sequence[OptimalReference], journal: dict[str, dict], errors: list[dict]
) -> list[dict]:
    env, fam, size = cell["env"], cell["family"], float(cell["size"])
    changes = fam != NOMINAL and FAMILIES[fam].changes_optimum and size > 0
    out = []
    for row in cell["rows"]:
        i = int(row["index"])
        ref: Any = suite_refs[i]
        if changes:
            entry = journal.get(reference_key(env, fam, size, i))
            ran_task = row.get("task", suite_refs[i].task.to_dict())
            if entry is None:
                errors.append(
                    {
                        "job": f"{env} {fam}@{size:g} task {i}",
                        "error": "no perturbed optimum (its job "
                        "failed or did not run): the episode is scored without J*",
                    }
                )
                ref = OptimalReference(suite_refs[i].task, math.nan, np.zeros(0), False, math.nan)
            elif Task.from_dict(entry["task"]) != Task.from_dict(ran_task) or (
                "arm" in row and row["arm"] != entry["arm"]
            ):
                errors.append(
                    {
                        "job": f"{cell['agent']} {env} {fam}@{size:g} task {i}",
                        "error": "the episode ran another arm or start than its optimum was solved for",
                    }
                )
                ref = OptimalReference(suite_refs[i].task, math.nan, np.zeros(0), False, math.nan)
            else:
                ref = reference_of(entry)
        out.append({**row, **optimum_fields(float(row["J"]), ref), "agent_name": cell["agent"]})
    return out


def collate(cfg: RobustnessConfig, out: Path, cells: Sequence[Any], journal: dict[str, dict]) -> Collated:
    """Score every finished cell of ``cells`` (the sweep's :class:`training.robustness.run.CellJob` s) against its
    references and pool the seeds of each learner (module docstring)."""
    c = Collated()
    suites = {env: load_suite(default_suite(env), cfg.suite_tasks) for env in cfg.envs}
    pooled: dict[tuple, list[dict]] = {}
    for job in cells:
        path = Path(job.path)
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError):
            c.errors.append(
                {
                    "job": f"{job.agent.env} {job.agent.name} {job.family}@{job.size:g}",
                    "error": f"{path} is missing or damaged",
                }
            )
            continue
        if doc.get("key") != job.key:
            c.errors.append(
                {
                    "job": f"{job.agent.env} {job.agent.name} {job.family}@{job.size:g}",
                    "error": f"{path} is of other settings (an earlier run's)",
                }
            )
            continue
        env = job.agent.env
        rows = _scored(doc, suites[env].references, journal, c.errors)
        pooled.setdefault((env, label_of(job.agent.name), job.family, float(job.size)), []).extend(rows)
    order = {env: k for k, env in enumerate(cfg.envs)}
    fam_order = {f: k for k, f in enumerate([NOMINAL, *FAMILIES])}
    for (env, label, fam, size), rows in sorted(
        pooled.items(), key=lambda kv: (order[kv[0][0]], _agent_order(kv[0][1]), fam_order[kv[0][2]], kv[0][3])
    ):
        c.cells.append(
            {
                "env": env,
                "agent": label,
                "family": fam,
                "size": size,
                "n": len(rows),
                "seeds": sorted({r["agent_name"] for r in rows}),
                "aggregate": aggregate(rows),
                "rows": rows,
            }
        )
    c.figures = _figures(cfg, c.cells)
    return c


def _agent_order(label: str) -> tuple:
    return (label in REFERENCE_AGENTS, REFERENCE_AGENTS.index(label) if label in REFERENCE_AGENTS else 0, label)


def _curves(cells: Sequence[dict]) -> dict[tuple[str, str], dict[str, list[tuple[float, float]]]]:
    """(env, agent) -> family -> [(size, success)] with the nominal as size 0 of every family."""
    out: dict[tuple[str, str], dict[str, list[tuple[float, float]]]] = {}
    nominal = {(c["env"], c["agent"]): c["aggregate"]["success_rate"] for c in cells if c["family"] == NOMINAL}
    for c in cells:
        if c["family"] == NOMINAL:
            continue
        per = out.setdefault((c["env"], c["agent"]), {})
        pts = per.setdefault(c["family"], [])
        if not pts and (c["env"], c["agent"]) in nominal:
            pts.append((0.0, nominal[(c["env"], c["agent"])]))
        pts.append((c["size"], c["aggregate"]["success_rate"]))
    return out


def _figures(cfg: RobustnessConfig, cells: Sequence[dict]) -> list[dict]:
    curves = _curves(cells)
    out = []
    for env in cfg.envs:
        for fam in cfg.sizes(env):
            row: dict[str, Any] = {"env": env, "family": fam, "unit": FAMILIES[fam].unit}
            expert = curves.get((env, "resolving-expert"), {}).get(fam)
            if expert:
                # the largest size up to which every size keeps the target (a later recovery, noise, does not count)
                held = None
                for s, v in sorted(expert):
                    if v < EXPERT_TARGET:
                        break
                    held = s
                row["expert_95"] = held
                row["expert_95_all"] = held is not None and held == max(s for s, _ in expert)
            learners = {}
            for (e, label), per in curves.items():
                if e != env or label in REFERENCE_AGENTS or fam not in per:
                    continue
                pts = sorted(per[fam])
                s0 = pts[0][1] if pts and pts[0][0] == 0.0 else None
                below = [s for s, v in pts if s > 0 and v < 0.5 * s0] if s0 else []
                learners[label] = {"nominal": s0, "half_at": below[0] if below else None, "largest": pts[-1][0]}
            row["learners"] = learners
            out.append(row)
    return out


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f}"


def _ratio(stats: dict | None) -> str:
    return "-" if not stats else f"{stats['median']:.3f}"


def _matrix(cells: Sequence[dict], envs: Sequence[str], value, what: str) -> str:
    """Per env, one row per agent: ``value(aggregate)`` of the nominal cell and, per family, of each size."""
    lines = []
    for env in envs:
        mine = [c for c in cells if c["env"] == env]
        fams: dict[str, list[float]] = {}
        for c in mine:
            if c["family"] != NOMINAL:
                fams.setdefault(c["family"], [])
                if c["size"] not in fams[c["family"]]:
                    fams[c["family"]].append(c["size"])
        n = next(
            (c["n"] for c in mine if c["family"] == NOMINAL and c["agent"] == "resolving-expert"),
            mine[0]["n"] if mine else 0,
        )
        lines.append(
            f"**{env}** ({what}, {n} tasks per agent and seed; sizes: "
            + "; ".join(f"{f} {', '.join(f'{s:g}' for s in sorted(v))} [{FAMILIES[f].unit}]" for f, v in fams.items())
            + ")\n"
        )
        lines.append("| agent | nominal | " + " | ".join(fams) + " |")
        lines.append("|---|---|" + "---|" * len(fams))
        by = {(c["agent"], c["family"], c["size"]): c for c in mine}
        agents = list(dict.fromkeys(c["agent"] for c in mine))
        for a in agents:
            nom = by.get((a, NOMINAL, 0.0))
            cols = [value(nom["aggregate"]) if nom else "-"]
            for f, sizes in fams.items():
                cols.append(
                    " / ".join(value(by[(a, f, s)]["aggregate"]) if (a, f, s) in by else "-" for s in sorted(sizes))
                )
            lines.append(f"| {a} | " + " | ".join(cols) + " |")
        lines.append("")
    return "\n".join(lines)


def success_matrix(cells: Sequence[dict], envs: Sequence[str]) -> str:
    """Per env, one row per agent: the nominal success and, per family, the success at each size (in %)."""
    return _matrix(cells, envs, lambda ag: _pct(ag["success_rate"]), "success in %")


def energy_matrix(cells: Sequence[dict], envs: Sequence[str]) -> str:
    """Per env, one row per agent: the median J/J*_tol over the successful episodes, nominal and per family and
    size (- where none succeeded)."""

    def med(ag: dict) -> str:
        r = ag["J_ratio"]
        return "-" if not r else (f"{r['median']:.2f}" if r["median"] < 10 else f"{r['median']:.0f}")

    return _matrix(cells, envs, med, "median J/J*_tol of the successes")


def figures_table(figures: Sequence[dict]) -> str:
    """The issue's figures (module docstring), one row per env and family."""
    learners = list(dict.fromkeys(k for f in figures for k in f.get("learners", {})))
    lines = [
        "| env | family | unit | re-solving expert >= 95 % up to | "
        + " | ".join(f"{a} < half at" for a in learners)
        + " |",
        "|---|---|---|---|" + "---|" * len(learners),
    ]
    for f in figures:
        if "expert_95" not in f:
            e_txt = "-"
        elif f["expert_95"] is None:
            e_txt = "below 95 % at every size, nominal too"
        elif f["expert_95"] == 0.0:
            e_txt = "0 (below 95 % at the smallest size)"
        else:
            e_txt = f"{f['expert_95']:g}" + (" (every size)" if f.get("expert_95_all") else "")
        cols = []
        for a in learners:
            v = f["learners"].get(a)
            if v is None:
                cols.append("-")
            elif not v["nominal"]:
                cols.append("- (nominal 0 %)")
            elif v["half_at"] is None:
                cols.append(f"> {v['largest']:g}")
            else:
                cols.append(f"{v['half_at']:g}")
        lines.append(f"| {f['env']} | {f['family']} | {f['unit']} | {e_txt} | " + " | ".join(cols) + " |")
    return "\n".join(lines) + "\n"


def long_table(cells: Sequence[dict]) -> str:
    """env x agent x family x size: success, median J/J*_tol and J/J* over the successful episodes, episodes."""
    lines = [
        "| env | agent | family | size | success | 95 % CI | median J/J*_tol | median J/J* | median regret [J] | "
        "below J*_tol | episodes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        ag = c["aggregate"]
        ci = ag.get("success_rate_ci95")
        ci_txt = "-" if not ci else f"[{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"
        reg = ag.get("J_regret")
        lines.append(
            f"| {c['env']} | {c['agent']} | {c['family']} | {c['size']:g} | "
            f"{100 * ag['success_rate']:.1f} % | {ci_txt} | {_ratio(ag['J_ratio'])} | "
            f"{_ratio(ag['J_ratio_exact'])} | {'-' if not reg else format(reg['median'], '.3g')} | "
            f"{ag['below_optimum']} | {c['n']} |"
        )
    return "\n".join(lines) + "\n"


def plot_success_vs_size(curves: dict[str, dict[str, list[tuple[float, float]]]], env: str, path: Path) -> Path:
    """One panel per family: success against size (log axis; the nominal, size 0, drawn at the left edge and
    marked 0), one curve per agent."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    fams = [f for f in FAMILIES if any(f in per for per in curves.values())]
    cols = min(4, max(1, len(fams)))
    rows = max(1, math.ceil(len(fams) / cols))
    fig = Figure(figsize=(4.2 * cols + 1.8, 3.2 * rows), dpi=110)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, fam in zip(axes, fams):
        sizes = sorted({s for per in curves.values() for s, _ in per.get(fam, []) if s > 0})
        if not sizes:
            continue
        zero_at = sizes[0] / (3.0 if len(sizes) == 1 else max(3.0, sizes[1] / sizes[0]))
        for agent, per in curves.items():
            pts = sorted(per.get(fam, []))
            if not pts:
                continue
            x = [zero_at if s == 0 else s for s, _ in pts]
            style = "--" if agent in REFERENCE_AGENTS else "-"
            ax.plot(x, [v for _, v in pts], style, marker="o", ms=3, lw=1.2, label=agent, color=AGENT_COLORS.get(agent))
        ax.set_xscale("log")
        ax.set_xticks([zero_at, *sizes])
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _, z=zero_at: "0" if math.isclose(v, z) else f"{v:g}"))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
        ax.axhline(EXPERT_TARGET, color="0.7", lw=0.6, ls=":")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{fam}", fontsize=9)
        ax.set_xlabel(f"{FAMILIES[fam].size} [{FAMILIES[fam].unit}]", fontsize=7)
        ax.set_ylabel("success")
        ax.grid(True, lw=0.3)
    for ax in axes[len(fams) :]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="upper right")
    fig.suptitle(f"{env}: success under perturbation", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1 - 1.6 / (4.2 * cols + 1.8), 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def render(cfg: RobustnessConfig, c: Collated) -> str:
    """The whole Markdown report (what the command prints and ``OUT/table.md`` holds)."""
    return (
        "## Success under perturbation\n\n"
        + success_matrix(c.cells, cfg.envs)
        + "\n## Energy under perturbation\n\n"
        + energy_matrix(c.cells, cfg.envs)
        + "\n## Where the agents break\n\n"
        + figures_table(c.figures)
        + "\n## Every cell\n\n"
        + long_table(c.cells)
    )


def write_report(cfg: RobustnessConfig, out: Path, c: Collated) -> list[str]:
    """``OUT/table.md`` and ``OUT/plots/robustness_<env>.png``; the plots' paths."""
    (out / "table.md").write_text(render(cfg, c))
    curves = _curves(c.cells)
    paths = []
    for env in cfg.envs:
        mine = {agent: per for (e, agent), per in curves.items() if e == env}
        if mine:
            paths.append(str(plot_success_vs_size(mine, env, out / "plots" / f"robustness_{env}.png")))
    return paths
