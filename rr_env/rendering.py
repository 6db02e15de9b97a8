"""Drawing the arm: environment frames and the paper's stroboscopic figures.  Kept apart from the physics.

* :class:`ArmRenderer` draws one configuration (and a ghost of the target pose) into an RGB array with plain
  NumPy, so ``render_mode="rgb_array"`` needs neither pygame nor matplotlib; ``render_mode="human"`` shows
  the same frames in a pygame window (pygame is the optional extra ``render`` and is imported only then).
* :func:`plot_stroboscope` draws a state trajectory as the sequence of configurations of the paper's
  Figures 2, 4, 6 and 8 (the arm every ``every`` steps, e.g. at times k/32 for N = 64, T = 1) to a PNG with
  matplotlib's Agg backend.

The ghost shows the target pose when the task fixes theta1 and/or theta2; a free theta1 is taken from the
current state (so a passive-shoulder ghost shows the target elbow angle on the current link 1), a free theta2
from the current state as well.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rr_env.params import ArmParams

__all__ = ["ArmRenderer", "forward_kinematics", "plot_stroboscope"]

_BACKGROUND = (255, 255, 255)
_LINK1 = (40, 80, 160)
_LINK2 = (200, 90, 40)
_GHOST = (150, 150, 150)
_JOINT = (20, 20, 20)
_REACH = (225, 225, 225)


def forward_kinematics(params: ArmParams, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and tip positions [m], each ``(..., 2)``, of states ``(..., 4)`` (or ``(..., 2)`` angles)."""
    s = np.asarray(states, dtype=np.float64)
    th1, th2 = s[..., 0], s[..., 1]
    elbow = np.stack([params.l1 * np.cos(th1), params.l1 * np.sin(th1)], -1)
    tip = elbow + np.stack([params.l2 * np.cos(th1 + th2), params.l2 * np.sin(th1 + th2)], -1)
    return elbow, tip


def _segment(img: np.ndarray, p: np.ndarray, q: np.ndarray, width: float, color, alpha: float = 1.0) -> None:
    """Blend an anti-aliased thick segment p-q (pixel coordinates x, y) into ``img``."""
    h, w, _ = img.shape
    r = 0.5 * width + 1.0
    x0, x1 = int(max(0, math.floor(min(p[0], q[0]) - r))), int(min(w, math.ceil(max(p[0], q[0]) + r) + 1))
    y0, y1 = int(max(0, math.floor(min(p[1], q[1]) - r))), int(min(h, math.ceil(max(p[1], q[1]) + r) + 1))
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1]
    d = q - p
    L2 = float(d @ d)
    px, py = xs - p[0], ys - p[1]
    t = np.clip((px * d[0] + py * d[1]) / L2, 0.0, 1.0) if L2 > 0 else np.zeros_like(px, dtype=float)
    dist = np.hypot(px - t * d[0], py - t * d[1])
    cover = alpha * np.clip(0.5 * width + 0.5 - dist, 0.0, 1.0)[..., None]
    patch = img[y0:y1, x0:x1].astype(np.float64)
    img[y0:y1, x0:x1] = (patch * (1.0 - cover) + np.asarray(color, dtype=np.float64) * cover).astype(np.uint8)


def _disc(img: np.ndarray, c: np.ndarray, radius: float, color, alpha: float = 1.0) -> None:
    _segment(img, c, c, 2.0 * radius, color, alpha)


def _ring(img: np.ndarray, c: np.ndarray, radius: float, width: float, color) -> None:
    h, w, _ = img.shape
    ys, xs = np.mgrid[0:h, 0:w]
    dist = np.abs(np.hypot(xs - c[0], ys - c[1]) - radius)
    cover = np.clip(0.5 * width + 0.5 - dist, 0.0, 1.0)[..., None]
    img[:] = (img * (1.0 - cover) + np.asarray(color, dtype=np.float64) * cover).astype(np.uint8)


class ArmRenderer:
    """Frames of the arm seen from above; ``mode`` is ``"rgb_array"`` (return arrays) or ``"human"`` (pygame window)."""

    def __init__(self, params: ArmParams, mode: str = "rgb_array", size: int = 500, fps: int = 30) -> None:
        if mode not in ("rgb_array", "human"):
            raise ValueError(f"mode must be 'rgb_array' or 'human', got {mode!r}")
        if isinstance(size, bool) or not isinstance(size, int) or size < 32:
            raise ValueError(f"size must be an integer >= 32 pixels, got {size!r}")
        self.params, self.mode, self.size, self.fps = params, mode, size, fps
        self.scale = 0.45 * size / (params.l1 + params.l2)  # pixels per metre
        self.center = np.array([0.5 * size, 0.5 * size])
        self._background = np.full((size, size, 3), _BACKGROUND, dtype=np.uint8)
        _ring(self._background, self.center, self.scale * (params.l1 + params.l2), 1.5, _REACH)
        self._screen = None
        self._clock = None

    def _px(self, xy: np.ndarray) -> np.ndarray:
        return self.center + self.scale * np.array([xy[0], -xy[1]])

    def _draw_arm(self, img: np.ndarray, th1: float, th2: float, colors, alpha: float, width: float) -> None:
        elbow, tip = forward_kinematics(self.params, np.array([th1, th2]))
        base, e, t = self.center, self._px(elbow), self._px(tip)
        _segment(img, base, e, width, colors[0], alpha)
        _segment(img, e, t, width, colors[1], alpha)
        for c in (base, e):
            _disc(img, c, 0.45 * width, _JOINT, alpha)

    def frame(self, state: Sequence[float], target: Sequence[float | None] | None = None) -> np.ndarray:
        """The RGB frame ``(size, size, 3)`` uint8 of ``state`` with a ghost of ``target`` (``None`` = free)."""
        img = self._background.copy()
        th1, th2 = float(state[0]), float(state[1])
        width = max(3.0, 0.03 * self.size)
        if target is not None and (target[0] is not None or target[1] is not None):
            g1 = th1 if target[0] is None else float(target[0])
            g2 = th2 if target[1] is None else float(target[1])
            self._draw_arm(img, g1, g2, (_GHOST, _GHOST), 0.45, width)
        self._draw_arm(img, th1, th2, (_LINK1, _LINK2), 1.0, width)
        return img

    def render(self, state: Sequence[float], target: Sequence[float | None] | None = None, time: float = 0.0):
        """``rgb_array``: return the frame; ``human``: show it in the pygame window and return None."""
        img = self.frame(state, target)
        if self.mode == "rgb_array":
            return img
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - depends on the optional extra
            raise ImportError('render_mode="human" needs pygame: pip install "rr-underactuated[render]"') from e
        if self._screen is None:
            pygame.display.init()  # display only: no audio/mixer initialisation
            pygame.display.set_caption("rr_env")
            self._screen = pygame.display.set_mode((self.size, self.size))
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.transpose(img, (1, 0, 2)))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)
        return None

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None


def plot_stroboscope(
    states: np.ndarray,
    params: ArmParams = ArmParams(),
    path: str | Path = "stroboscope.png",
    every: int = 2,
    title: str | None = None,
    panels: int = 4,
    target: Sequence[float | None] | None = None,
) -> Path:
    """Draw the arm at every ``every``-th state of ``states (n, 4)`` (the paper's Figures 2, 4, 6, 8) to a PNG.

    As in the paper, the overlapping sequence is split into ``panels`` consecutive sub-sequences drawn side by
    side (each panel repeats the last configuration of the previous one); the colour goes from light (early) to
    dark (late), link 1 blue and link 2 orange, the first and last configuration of each panel thicker.  For
    N = 64 steps over T = 1 s, ``every=2`` shows the times k/32, k = 0..32.  If ``target`` (a task's ``xf``) fixes
    theta1 and theta2, the target pose is drawn dashed in every panel.  Returns the path written.
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # a bare Figure renders with Agg; pyplot's backend is left alone

    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] < 2 or s.shape[0] < 1:
        raise ValueError(f"states must have shape (n, 4) (or (n, 2) angles), got {s.shape}")
    if not np.all(np.isfinite(s[:, :2])):
        raise ValueError("states must be finite")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    if isinstance(panels, bool) or not isinstance(panels, int) or panels < 1:
        raise ValueError(f"panels must be a positive integer, got {panels!r}")
    idx = list(range(0, s.shape[0], every))
    if idx[-1] != s.shape[0] - 1:
        idx.append(s.shape[0] - 1)
    panels = min(panels, max(1, len(idx) - 1))
    bounds = np.linspace(0, len(idx) - 1, panels + 1).round().astype(int)
    elbow, tip = forward_kinematics(params, s)
    reach = 1.08 * (params.l1 + params.l2)
    fig = Figure(figsize=(3.2 * panels, 3.7), dpi=110)
    axes = fig.subplots(1, panels, squeeze=False)[0]
    blues, oranges = colormaps["Blues"], colormaps["Oranges"]
    for p, ax in enumerate(axes):
        sel = idx[bounds[p] : bounds[p + 1] + 1]
        for j, i in enumerate(sel):
            f = 0.35 + 0.65 * (j / max(1, len(sel) - 1))
            lw = 2.6 if j in (0, len(sel) - 1) else 1.2
            ax.plot([0, elbow[i, 0]], [0, elbow[i, 1]], color=blues(f), lw=lw, solid_capstyle="round")
            ax.plot([elbow[i, 0], tip[i, 0]], [elbow[i, 1], tip[i, 1]], color=oranges(f), lw=lw, solid_capstyle="round")
            ax.plot([elbow[i, 0]], [elbow[i, 1]], "o", color="k", ms=2.0)
        if target is not None and target[0] is not None and target[1] is not None:
            te, tt = forward_kinematics(params, np.array([target[0], target[1]]))
            ax.plot([0, te[0], tt[0]], [0, te[1], tt[1]], "--", color="0.4", lw=1.2)
        ax.plot([0], [0], "s", color="k", ms=5)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.set_title(f"steps {sel[0]}-{sel[-1]}", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        if p == 0:
            ax.set_ylabel("y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=blues(0.8), lw=2, label="link 1 (light: early, dark: late)"),
        Line2D([], [], color=oranges(0.8), lw=2, label="link 2"),
    ]
    if target is not None and target[0] is not None and target[1] is not None:
        handles.append(Line2D([], [], color="0.4", ls="--", lw=1.2, label="target pose"))
    axes[-1].legend(handles=handles, fontsize=6, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
