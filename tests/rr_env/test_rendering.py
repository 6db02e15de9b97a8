"""Rendering (frames, ghost, human mode), the stroboscope figure, and the demo / CLI."""

import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import matplotlib.image
import numpy as np
import pytest

from rr_env import ArmParams, Task, integrators, paper_task
from rr_env.rendering import ArmRenderer, forward_kinematics, plot_stroboscope


def _colored(img):
    return np.any(np.abs(img.astype(int) - 255) > 30, axis=-1)


def test_forward_kinematics():
    elbow, tip = forward_kinematics(ArmParams(l1=1.0, l2=0.5), np.array([[np.pi / 2, -np.pi / 2, 0, 0]]))
    assert np.allclose(elbow, [[0, 1]]) and np.allclose(tip, [[0.5, 1]])


def test_rgb_array_frames_without_pygame(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # importing pygame would fail
    env = gym.make("RRPassiveElbow-v0", task=1, render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (500, 500, 3) and frame.dtype == np.uint8
    # link 1 points from the centre to (0, -1) m at theta = (0, -pi/2): to the right, link 2 down
    r = ArmRenderer(ArmParams())
    c = r.size // 2
    px = r.scale * 0.5
    assert _colored(frame)[c, int(c + px)] and _colored(frame)[int(c + 1.5 * r.scale * 0.66), int(c + r.scale)]
    # the ghost of problem 1's target (link 1 straight up) is drawn; without a target it is not
    no_ghost = r.frame(paper_task(1).x0, None)
    assert _colored(frame)[int(c - px), c] and not _colored(no_ghost)[int(c - px), c]
    env.step(np.array([1.0], np.float32))
    assert not np.array_equal(env.render(), frame)


def test_human_mode_opens_a_window():
    pytest.importorskip("pygame")
    env = gym.make("RRPassiveShoulder-v0", task=4, render_mode="human")
    env.reset()
    assert env.render() is None
    env.step(np.array([0.1], np.float32))
    env.close()


def test_stroboscope_png(tmp_path):
    X = integrators.rollout(ArmParams(), "shoulder", paper_task(4).x0, np.full(64, 20.0), 1 / 64)
    path = plot_stroboscope(
        X, ArmParams(), tmp_path / "sub" / "strobe.png", every=2, title="problem 4", target=(None, np.pi, None, 0.0)
    )
    img = matplotlib.image.imread(path)
    assert path.exists() and img.shape[1] > 2 * img.shape[0] and img.std() > 0.05
    with pytest.raises(ValueError, match="states must have shape"):
        plot_stroboscope(np.zeros(4), path=tmp_path / "x.png")
    with pytest.raises(ValueError, match="every must be a positive integer"):
        plot_stroboscope(X, path=tmp_path / "x.png", every=0)


def test_vector_env_render():
    from rr_env.vector import RRArmVectorEnv

    v = RRArmVectorEnv(2, "elbow", render_mode="rgb_array")
    v.reset(options={"task": Task((0, 0, 0, 0), (1.0, 1.0, None, None))})
    frames = v.render()
    assert len(frames) == 2 and frames[0].shape == (500, 500, 3) and np.array_equal(frames[0], frames[1])


def test_demo_and_cli(tmp_path):
    from rr_env.__main__ import main
    from rr_env.demo import run_demo

    paths = run_demo(tmp_path / "demo", seed=0)
    assert len(paths) == 4 and all(p.exists() and p.suffix == ".png" for p in paths)
    assert main(["demo", "--out", str(tmp_path / "cli")]) == 0
    assert sorted(p.name for p in (tmp_path / "cli").iterdir()) == sorted(p.name for p in paths)


def test_the_demo_records_each_frames_time_and_writes_them_on_the_strip(tmp_path):
    from rr_env.demo import run_demo, run_episode

    ep = run_episode("shoulder", seed=0, frame_every=8)
    assert len(ep.frame_times) == len(ep.frames) and ep.frame_times[0] == 0.0
    assert ep.frame_times[-1] == pytest.approx(paper_task(4).T)
    assert all(b > a for a, b in zip(ep.frame_times, ep.frame_times[1:]))
    paths = run_demo(tmp_path)
    assert all(p.stat().st_size > 5_000 for p in paths)
