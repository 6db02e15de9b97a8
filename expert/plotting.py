"""Figures of a :class:`~expert.solution.Solution`, like the paper's Figures 2-9.

* :func:`plot_controls_states`: the control (piecewise constant) and the four states against time
  (Figures 3, 5, 7, 9);
* :func:`plot_stroboscope`: the sequence of arm configurations at times ``k T / 32`` split into panels
  (Figures 2, 4, 6, 8), drawn by :func:`rr_env.rendering.plot_stroboscope`;
* :func:`plot_solution`: both, ``path`` and ``<stem>_stroboscope<suffix>``.

Matplotlib is used through a bare ``Figure`` (Agg), so pyplot's global state is left alone.
"""

from __future__ import annotations

from pathlib import Path

from expert.solution import Solution
from rr_env.cli import check_image_file
from rr_env.rendering import plot_stroboscope as _strobe

__all__ = ["plot_controls_states", "plot_stroboscope", "plot_solution"]

_STATE_LABELS = (r"$\theta_1$ [rad]", r"$\theta_2$ [rad]", r"$\dot\theta_1$ [rad/s]", r"$\dot\theta_2$ [rad/s]")


def _title(sol: Solution) -> str:
    p = sol.problem
    act = "u1 (shoulder)" if p.passive == "elbow" else "u2 (elbow)"
    status = "" if sol.success else f"  [NOT CONVERGED: status {sol.status}]"
    return f"passive {p.passive}, N = {p.N}, T = {p.T:g} s, J = {sol.cost:.6g}, control {act}{status}"


def plot_controls_states(sol: Solution, path: str | Path) -> Path:
    """Control and state variables against time (the paper's Figures 3, 5, 7, 9) to ``path``."""
    from matplotlib.figure import Figure

    p = sol.problem
    fig = Figure(figsize=(10, 8), constrained_layout=True)
    axes = fig.subplots(3, 2)
    ax = axes[0, 0]
    ax.stairs(sol.u, sol.t, color="k", lw=1.5, baseline=None)
    ax.set_ylabel(("$u_1$" if p.passive == "elbow" else "$u_2$") + " [N m]")
    ax.set_title("control")
    if p.max_torque is not None:  # the torque limit and the steps on it
        _limit_marks(ax, sol)
    ax = axes[0, 1]
    ax.plot(sol.t[:-1] + 0.5 * p.h, sol.lam, lw=1)
    ax.set_title(r"multipliers $X_6' .. X_9'$")
    ax.legend([r"$X_6'$", r"$X_7'$", r"$X_8'$", r"$X_9'$"], fontsize=8)
    for i in range(4):
        ax = axes[1 + i // 2, i % 2]
        ax.plot(sol.t, sol.x[:, i], "b.-", lw=1, ms=3)
        target = p.xf[i]
        if target is not None:
            ax.axhline(target, color="gray", ls="--", lw=0.8)
        ax.set_ylabel(_STATE_LABELS[i])
        ax.set_xlabel("t [s]")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    fig.suptitle(_title(sol), fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def _limit_marks(ax, sol: Solution) -> None:
    """Dashed lines at +-max_torque and shading over the steps on the limit (``info["on_limit"]``)."""
    p = sol.problem
    for sgn in (1, -1):
        ax.axhline(
            sgn * p.max_torque,
            color="r",
            ls="--",
            lw=0.8,
            label=f"|u| = {p.max_torque:g} N m (limit)" if sgn == 1 else None,
        )
    first = True
    for k, on in enumerate(sol.info.get("on_limit", ())):
        if on:
            ax.axvspan(
                sol.t[k], sol.t[k + 1], color="r", alpha=0.15, lw=0, label="steps on the limit" if first else None
            )
            first = False
    ax.legend(fontsize=7, loc="best")


def plot_stroboscope(sol: Solution, path: str | Path, frames: int = 32, panels: int = 4) -> Path:
    """Configurations at ``frames + 1`` equally spaced node times, split into ``panels`` (Figures 2, 4, 6, 8)."""
    N = sol.problem.N
    every = max(1, N // frames)
    return Path(
        _strobe(
            sol.x, sol.problem.params, path=path, every=every, title=_title(sol), panels=panels, target=sol.problem.xf
        )
    )


def plot_solution(sol: Solution, path: str | Path) -> list[Path]:
    """Both figures: controls/states to ``path``, the stroboscope to ``<stem>_stroboscope<suffix>``.

    ``ValueError`` before anything is drawn if ``path`` has a suffix Matplotlib cannot write or its folder
    cannot be written (the folder is created if missing).
    """
    if not isinstance(sol, Solution):
        raise ValueError(f"sol must be an expert.Solution, got {type(sol).__name__}")
    check_image_file(path, "path")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    strobe = path.with_name(path.stem + "_stroboscope" + (path.suffix or ".png"))
    return [plot_controls_states(sol, path), plot_stroboscope(sol, strobe)]
