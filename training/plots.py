"""Figures of the benchmark (matplotlib, Agg; a bare ``Figure`` so pyplot's backend is left alone)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rr_env.rendering import forward_kinematics

__all__ = [
    "plot_ratio_distributions",
    "plot_ratio_cdf",
    "plot_success_vs_tolerance",
    "plot_handover",
    "plot_learning_curves",
    "plot_example",
    "AGENT_COLORS",
]

AGENT_COLORS = {
    "zero": "0.6",
    "random": "0.4",
    "open-loop-expert": "k",
    "closed-loop-expert": "tab:green",
    "resolving-expert": "tab:olive",
    "bc": "tab:blue",
    "dagger": "tab:purple",
    "ppo": "tab:orange",
    "plan-library": "tab:brown",
    "ppo-residual": "tab:pink",
    "plan-network": "tab:cyan",
    "dart": "tab:red",
}
"""The colour of each agent in every plot (the benchmark's and the robustness sweep's)."""


def _fig(n: int, w: float = 5.0, h: float = 3.6):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * n, h), dpi=110)
    return fig, fig.subplots(1, n, squeeze=False)[0]


def _plain_log_axis(ax, values: Sequence[float]) -> None:
    """A log y axis that spans at least 0.9 .. 1.1 with plain tick labels (1, 1.05, 2, ...), not 9.99999e-1."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    v = np.asarray([x for x in values if np.isfinite(x) and x > 0], dtype=float)
    lo, hi = (float(v.min()), float(v.max())) if v.size else (1.0, 1.0)
    ax.set_ylim(min(0.9, lo / 1.05), max(1.1, hi * 1.05))
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.2, 1.5, 2.0, 3.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _finish_rate_axes(ax, env: str, xlabel: str, ylabel: str) -> None:
    """A success-rate panel: y in [0, 1], labels, the env as title, a grid and the legend beside the curves."""
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(env, fontsize=9)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # off the curves


def _save(fig, path: Path | str) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(p)
    return p


def plot_ratio_distributions(
    ratios: dict[str, dict[str, list[float]]], success: dict[str, dict[str, float]], path: Path | str
) -> Path:
    """Box plots of J/J*_tol over the successful tasks, per env (panel) and agent; the success rate under each box."""
    envs = list(ratios)
    fig, axes = _fig(len(envs))
    for ax, env in zip(axes, envs):
        names = list(ratios[env])
        data = [np.asarray(ratios[env][a], dtype=float) for a in names]
        pos = [i for i, d in enumerate(data) if d.size]
        if pos:
            bp = ax.boxplot([data[i] for i in pos], positions=pos, widths=0.6, showfliers=True, whis=(5, 95))
            for el in bp["medians"]:
                el.set_color("k")
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(
            [f"{a}\n{100 * success[env][a]:.0f} % success" for a in names],
            fontsize=7,
            rotation=30,
            ha="right",
            rotation_mode="anchor",
        )
        ax.set_yscale("log")
        _plain_log_axis(ax, [x for d in data for x in d])
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        ax.set_ylabel("J / J*_tol (successful tasks)")
        ax.set_title(env, fontsize=9)
        ax.grid(True, axis="y", lw=0.3)
    return _save(fig, path)


def plot_ratio_cdf(
    ratios: dict[str, dict[str, list[float]]], n_tasks: dict[str, dict[str, int]], path: Path | str
) -> Path:
    """The distribution of J/J*_tol over all tasks per env and agent: the fraction of tasks (seeds pooled) solved at
    J/J*_tol <= x.  A failed task never counts, so each curve ends at the agent's success rate."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    envs = list(ratios)
    fig, axes = _fig(len(envs), w=6.2)
    for ax, env in zip(axes, envs):
        hi = 1.1
        for a, r in ratios[env].items():
            n = n_tasks[env].get(a, 0)
            v = np.sort(np.asarray(r, dtype=float))
            if not n or not v.size:
                continue
            hi = max(hi, float(v[-1]))
            x = np.concatenate([[v[0]], v])
            y = np.concatenate([[0.0], np.arange(1, v.size + 1) / n])
            ax.step(x, y, where="post", label=a, color=AGENT_COLORS.get(a), lw=1.4)
        ax.set_xscale("log")
        ax.set_xlim(0.98, min(hi * 1.05, 20.0))
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.5, 2.0, 3.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axvline(1.0, color="0.5", lw=0.8, ls="--")
        _finish_rate_axes(
            ax,
            env,
            "J / J*_tol (energy over the optimum of the task the env scores)",
            "fraction of tasks solved at J/J*_tol <= x",
        )
    return _save(fig, path)


def plot_success_vs_tolerance(
    curves: dict[str, dict[str, tuple[Sequence[float], Sequence[float]]]], path: Path | str
) -> Path:
    """Success rate against the tolerance multiple (1 = the env's tolerances), per env and agent."""
    envs = list(curves)
    fig, axes = _fig(len(envs), w=6.2)
    for ax, env in zip(axes, envs):
        for a, (m, s) in curves[env].items():
            kind = a.split("-seed")[0]
            # the open-loop expert on top, dashed: it coincides with the closed-loop one where both succeed
            top = kind == "open-loop-expert"
            ax.plot(
                m,
                s,
                label=a,
                color=AGENT_COLORS.get(kind),
                lw=2.0 if top else 1.4,
                ls=(0, (4, 2)) if top else "-",
                zorder=3 if top else 2,
            )
        ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
        ax.set_xscale("log")
        _finish_rate_axes(ax, env, "tolerance / env tolerance", "success rate")
    return _save(fig, path)


def plot_handover(curves: dict[str, dict[str, tuple[Sequence[int], Sequence[float]]]], path: Path | str) -> Path:
    """Success rate against the number of final steps handed to the re-solving expert, per env and agent
    (:mod:`training.handover`; 0 = the agent alone)."""
    envs = list(curves)
    fig, axes = _fig(len(envs), w=6.2)
    for ax, env in zip(axes, envs):
        ms: set[int] = set()
        for a, (m, s) in curves[env].items():
            ax.plot(m, s, label=a, color=AGENT_COLORS.get(a), lw=1.4, marker="o", ms=3)
            ms.update(int(v) for v in m)
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_xticks(sorted(ms))
        ax.set_xticklabels([str(v) for v in sorted(ms)])
        _finish_rate_axes(
            ax, env, "final steps handed to the re-solving expert [of N = 64]", "success rate (held-out, env tolerance)"
        )
    return _save(fig, path)


def plot_learning_curves(curves: dict[str, dict[str, list[dict]]], path: Path | str) -> Path:
    """PPO runs: success (at 1x and 10x tolerance) and median J/J*_tol (10x successes) against env steps, per env and
    run (``curves[env][label]``, e.g. label ``"ppo, seed 0"``)."""
    envs = list(curves)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0 * max(1, len(envs)), 6.0), dpi=110)
    axes = fig.subplots(2, max(1, len(envs)), squeeze=False)
    for j, env in enumerate(envs):
        shades = (
            "tab:orange",
            "tab:red",
            "tab:brown",
            "tab:olive",
            "tab:pink",
            "tab:cyan",
            "tab:blue",
            "tab:green",
            "tab:purple",
        )  # one per run
        for i, (label, rows) in enumerate(curves[env].items()):
            c = shades[i % len(shades)]
            t = [r["timesteps"] for r in rows]
            axes[0, j].plot(t, [r["success_rate"] for r in rows], color=c, lw=1.4, label=f"{label}, env tol")
            axes[0, j].plot(
                t, [r["success_rate_10x"] for r in rows], color=c, lw=1.0, ls="--", label=f"{label}, 10x tol"
            )
            jr = [r["J_ratio_10x_median"] if r["J_ratio_10x_median"] is not None else math.nan for r in rows]
            axes[1, j].plot(t, jr, color=c, lw=1.4, label=label)
        axes[0, j].set_title(env, fontsize=9)
        axes[0, j].set_ylabel("success rate (held-out)")
        axes[0, j].set_ylim(-0.02, 1.02)
        axes[1, j].set_ylabel("median J/J*_tol (10x-tolerance successes)")
        axes[1, j].set_xlabel("env steps")
        for ax in axes[:, j]:
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # off the curves
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))  # 1e6, not overlapping 1000000 labels
    return _save(fig, path)


def plot_example(
    params,
    task,
    x_opt: np.ndarray,
    u_opt: np.ndarray,
    runs: dict[str, tuple[np.ndarray, np.ndarray]],
    path: Path | str,
    title: str = "",
) -> Path:
    """One task: the arm at 9 instants (optimal dashed grey, each agent in colour) and the torques over time."""
    from matplotlib.figure import Figure

    names = list(runs)
    fig = Figure(figsize=(3.0 * (len(names) + 1), 6.2), dpi=110)
    gs = fig.add_gridspec(2, len(names) + 1, height_ratios=(1.0, 0.8))
    reach = 1.08 * (params.l1 + params.l2)
    N = len(u_opt)
    idx = np.linspace(0, N, 9).round().astype(int)

    def draw(ax, x, color, ls, lw):
        e, tip = forward_kinematics(params, x)
        for j, i in enumerate(idx):
            if i >= len(x):
                break
            f = 0.3 + 0.7 * j / (len(idx) - 1)
            ax.plot([0, e[i, 0], tip[i, 0]], [0, e[i, 1], tip[i, 1]], ls, color=color, lw=lw, alpha=f)

    for k, name in enumerate(["optimal"] + names):
        ax = fig.add_subplot(gs[0, k])
        draw(ax, x_opt, "0.55", "--", 1.0)
        if name != "optimal":
            draw(ax, runs[name][0], AGENT_COLORS.get(name, "tab:red"), "-", 1.6)
        ax.plot([0], [0], "s", color="k", ms=4)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_title(name if name == "optimal" else f"{name} (solid) vs optimal (dashed)", fontsize=8)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.tick_params(labelsize=6)
    ax = fig.add_subplot(gs[1, :])
    t = np.arange(N) * task.dt
    ax.step(t, u_opt, where="post", color="k", lw=2.0, label="optimal u*")
    for name in names:
        u = runs[name][1]
        ax.step(
            np.arange(len(u)) * task.dt, u, where="post", color=AGENT_COLORS.get(name, "tab:red"), lw=1.2, label=name
        )
    every = [np.asarray(u_opt, dtype=float)] + [np.asarray(runs[n][1], dtype=float) for n in names]
    span = max([float(np.max(np.abs(u))) for u in every if len(u) and np.all(np.isfinite(u))] or [1.0])
    ax.set_ylim(-1.1 * span, 1.1 * span)  # every torque on the axis
    ax.set_xlabel("t [s]")
    ax.set_ylabel("torque u [N m]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, ncol=4)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)
