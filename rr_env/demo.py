"""A demo for ``make run``: one episode of each environment, drawn as a frame strip and a stroboscope.

Each environment runs a paper problem (problem 1 for ``RRPassiveElbow-v0``, problem 4 for
``RRPassiveShoulder-v0``) under a saturated PD law on the actuated joint, ``u = kp * (target - angle) - kd *
velocity``, plus a small torque noise drawn from ``seed`` (a naive controller, not the energy-optimal expert:
it shows the passive joint swinging along).  For each environment two PNGs are written: a strip of
``rgb_array`` frames at six equally spaced times and the paper-style stroboscope (:func:`plot_stroboscope`).
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np

from rr_env import ENV_IDS
from rr_env.dynamics import actuated_index
from rr_env.rendering import plot_stroboscope
from rr_env.tasks import paper_task

__all__ = ["DemoEpisode", "run_episode", "run_demo"]

_DEMO_TASK = {"elbow": 1, "shoulder": 4}
_GAINS = {"elbow": (300.0, 60.0), "shoulder": (150.0, 25.0)}


class DemoEpisode:
    """States ``(N + 1, 4)``, torques ``(N,)`` [N m], frames (and their times [s]), and the final info of one demo
    episode."""

    def __init__(
        self,
        passive: str,
        states: np.ndarray,
        torques: np.ndarray,
        frames: list[np.ndarray],
        info: dict,
        frame_times: list[float] | None = None,
    ) -> None:
        self.passive, self.states, self.torques, self.frames, self.info = passive, states, torques, frames, info
        self.frame_times = frame_times


def _check(passive: str, seed: int, frame_every: int = 1) -> None:
    from numbers import Integral

    if passive not in _DEMO_TASK:
        raise ValueError(f"passive must be 'elbow' or 'shoulder', got {passive!r}")
    for name, v, lo in (("seed", seed, 0), ("frame_every", frame_every, 1)):
        if isinstance(v, bool) or not isinstance(v, Integral) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")


def run_episode(passive: str, seed: int = 0, frame_every: int = 1) -> DemoEpisode:
    """Roll out the demo controller on the paper problem of ``passive`` and record states and frames.

    ``seed`` (an integer >= 0) seeds the controller's noise; ``ValueError`` for bad arguments.
    """
    _check(passive, seed, frame_every)
    env = gym.make(ENV_IDS[passive], task=_DEMO_TASK[passive], render_mode="rgb_array")
    rng = np.random.default_rng(seed)
    kp, kd = _GAINS[passive]
    j = actuated_index(passive)
    target = paper_task(_DEMO_TASK[passive]).xf[j]
    env.reset(seed=seed)
    base = env.unwrapped
    states, torques, frames = [base.state], [], [env.render()]
    times = [0.0]
    done, k, info = False, 0, {}
    while not done:
        x = base.state
        u = kp * (target - x[j]) - kd * x[2 + j] + 5.0 * rng.standard_normal()
        a = np.array([np.clip(u / base.max_torque, -1.0, 1.0)], dtype=np.float32)
        _, _, done, _, info = env.step(a)
        k += 1
        states.append(base.state)
        torques.append(float(a[0]) * base.max_torque)
        if k % frame_every == 0 or done:
            frames.append(env.render())
            times.append(float(info.get("time", k * base.task.dt)))
    env.close()
    return DemoEpisode(passive, np.array(states), np.array(torques), frames, info, times)


def _write_strip(path: Path, frames: list[np.ndarray], times: list[float], count: int = 6) -> Path:
    """The frame strip as a PNG with each frame's time above it."""
    from matplotlib.figure import Figure

    idx = np.linspace(0, len(frames) - 1, count).round().astype(int)
    h, w = frames[0].shape[:2]
    fig = Figure(figsize=(count * 2.0 * w / max(h, 1), 2.0 + 0.3), dpi=110)
    for j, i in enumerate(idx):
        ax = fig.add_subplot(1, count, j + 1)
        ax.imshow(frames[i])
        ax.set_title(f"t = {times[i]:.2f} s", fontsize=8)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path)
    return path


def _written_aside(path: Path, write) -> Path:
    """``write(tmp)`` a picture to a temporary name beside ``path`` and rename it into place (an interrupted
    write leaves no partial picture under the final name)."""
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def run_demo(out_dir: Path, seed: int = 0) -> list[Path]:
    """Write ``<id>_frames.png`` and ``<id>_stroboscope.png`` for both environments into ``out_dir``; return the paths.

    Each picture is written aside and renamed into place, so an interrupted run (Ctrl-C) leaves whole pictures only.
    """
    _check("elbow", seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for passive, env_id in ENV_IDS.items():
        ep = run_episode(passive, seed=seed)
        paths.append(
            _written_aside(out_dir / f"{env_id}_frames.png", lambda p: _write_strip(p, ep.frames, ep.frame_times))
        )
        k = _DEMO_TASK[passive]
        title = (
            f"{env_id}, paper problem {k}, PD demo controller: energy {ep.info['energy']:.0f} J, "
            f"success {ep.info['success']}"
        )
        paths.append(
            _written_aside(
                out_dir / f"{env_id}_stroboscope.png",
                lambda p: plot_stroboscope(ep.states, path=p, every=2, title=title, target=paper_task(k).xf),
            )
        )
    return paths
