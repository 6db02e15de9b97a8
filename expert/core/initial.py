"""Initial guesses for the Newton solve: default starts (no user input) and warm starts.

## Default starts

Every start is a full node vector ``X`` (states, ``X5 = int u``, multipliers ``X6..X9``) built from a smooth
joint-space path with zero torque and zero multipliers:

* **"line"**: each joint follows the cubic Hermite curve between its initial and final angle and velocity.
  A free final velocity is taken as the mean velocity ``(theta_f - theta_0) / T`` (for the passive shoulder:
  the value the conserved momentum gives); a free final angle as ``theta_0 + dtheta_0 T`` (for the passive
  shoulder's theta1: plus the holonomic offset ``Phi(theta2_f) - Phi(theta2_0)`` of eq. 62).
* **"bump"**: the line plus ``A sin^2(pi t / T)`` on the passive joint (``A = +pi, -pi, +2pi, -2pi``: the
  passive link swinging once or twice around; rest-to-rest moves of the passive-elbow arm need such
  swings because the arm is not linearly controllable at rest, Section 3), then on the actuated joint.
* **"random"**: beyond the ladder, bumps of random amplitude on both joints (``numpy.random.default_rng(seed)``).

These starts are not feasible; :func:`expert.core.globalization.regularized_newton` takes them to a local
minimum (the passive-elbow problems have several, of very different energies: ``results/casadi_midpoint.md``),
so the solver runs several starts and keeps the lowest energy.

## Warm starts

:func:`warm_start` maps a previous :class:`~expert.solution.Solution` (possibly of another task, horizon or N)
onto the problem's grid: states, torques and multipliers are interpolated in normalised time ``t / T`` (taken
as they are when the guess has the problem's N: the same normalised grid), and the states are shifted by a
linear blend so that they start at the new ``x0`` and end on the new fixed target components.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from expert.core.nodes import nodes_from_trajectory, warm_nodes
from expert.problem import Problem
from rr_env.dynamics import holonomic_offset, mass_matrix_c, momentum_c

__all__ = [
    "Start",
    "line_states",
    "bump_states",
    "start_from",
    "default_starts",
    "iter_default_starts",
    "warm_start",
    "LADDER",
]

LADDER: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (math.pi, 0.0),
    (-math.pi, 0.0),
    (2.0 * math.pi, 0.0),
    (-2.0 * math.pi, 0.0),
    (0.0, math.pi),
    (0.0, -math.pi),
)
"""(passive amplitude, actuated amplitude) [rad] of the deterministic starts, in order."""


class Start(NamedTuple):
    """One initial guess for Newton."""

    X: np.ndarray
    """Node values ``(N + 1, 9)`` of the extended vector."""
    label: str
    """How it was built (reported in ``Solution.starts``)."""


def _final_guess(problem: Problem) -> list[float]:
    """The target with free components filled by the guesses of the module docstring."""
    x0, xf, T, p = problem.x0, list(problem.xf), problem.T, problem.params
    out = list(xf)
    th2f = xf[1] if xf[1] is not None else x0[1] + x0[3] * T
    out[1] = th2f
    if problem.passive == "shoulder":
        w2f = xf[3] if xf[3] is not None else (th2f - x0[1]) / T
        out[3] = w2f
        p0 = float(momentum_c(p, x0[1], x0[2], x0[3]))
        b11, b12, _ = mass_matrix_c(p, th2f)
        if xf[2] is None:
            out[2] = (p0 - b12 * w2f) / b11
        if xf[0] is None:
            out[0] = x0[0] + float(holonomic_offset(p, th2f) - holonomic_offset(p, x0[1])) + p0 / p.alpha * T
    else:
        if xf[0] is None:
            out[0] = x0[0] + x0[2] * T
        for i in (2, 3):
            if xf[i] is None:
                out[i] = (out[i - 2] - x0[i - 2]) / T
    return [float(v) for v in out]


def line_states(problem: Problem) -> np.ndarray:
    """States ``(N + 1, 4)`` of the cubic Hermite path between x0 and the (completed) target."""
    xf = _final_guess(problem)
    s = np.linspace(0.0, 1.0, problem.N + 1)
    T = problem.T
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    x = np.zeros((problem.N + 1, 4))
    for i in range(2):
        q0, qf, w0, wf = problem.x0[i], xf[i], problem.x0[2 + i], xf[2 + i]
        x[:, i] = h00 * q0 + h10 * T * w0 + h01 * qf + h11 * T * wf
        x[:, 2 + i] = (d00 * q0 + d10 * T * w0 + d01 * qf + d11 * T * wf) / T
    return x


def bump_states(
    problem: Problem, passive_amp: float, actuated_amp: float, line: np.ndarray | None = None
) -> np.ndarray:
    """The line plus ``A sin^2(pi t / T)`` on the passive and on the actuated joint's angle; ``line``: the
    problem's :func:`line_states`, when already computed (copied, not changed)."""
    x = line_states(problem) if line is None else line.copy()
    s = np.linspace(0.0, 1.0, problem.N + 1)
    b, db = np.sin(np.pi * s) ** 2, np.pi / problem.T * np.sin(2.0 * np.pi * s)
    q = 1 if problem.passive == "elbow" else 0
    for joint, amp in ((q, passive_amp), (1 - q, actuated_amp)):
        x[:, joint] += amp * b
        x[:, 2 + joint] += amp * db
    return x


def start_from(
    problem: Problem, x: np.ndarray, label: str, u: np.ndarray | None = None, lam: np.ndarray | None = None
) -> Start:
    """A :class:`Start` from states (torques and multipliers zero unless given)."""
    N = problem.N
    u = np.zeros(N) if u is None else u
    lam = np.zeros((N, 4)) if lam is None else lam
    return Start(nodes_from_trajectory(x, u, lam, problem.h), label)


def _label(pa: float, aa: float, passive: str) -> str:
    if pa == 0.0 and aa == 0.0:
        return "line"
    act = "shoulder" if passive == "elbow" else "elbow"
    parts = [f"{name} {a / math.pi:+.3g}pi" for name, a in ((passive, pa), (act, aa)) if a != 0.0]
    return "bump " + ", ".join(parts)


def default_starts(problem: Problem, n_starts: int, seed: int = 0) -> list[Start]:
    """The first ``n_starts`` default starts (see the module docstring)."""
    return list(iter_default_starts(problem, n_starts, seed))


def iter_default_starts(problem: Problem, n_starts: int, seed: int = 0) -> Iterator[Start]:
    """The first ``n_starts`` default starts, each built when it is asked for (the same starts, to the bit, as
    :func:`default_starts`: the random amplitudes are all drawn first, the line computed once)."""
    if n_starts < 1:
        raise ValueError(f"n_starts must be >= 1, got {n_starts}")
    amps = list(LADDER[:n_starts])
    rng = np.random.default_rng(seed)
    while len(amps) < n_starts:
        amps.append((float(rng.uniform(-2.5 * math.pi, 2.5 * math.pi)), float(rng.uniform(-math.pi, math.pi))))
    line = line_states(problem)
    for i, (pa, aa) in enumerate(amps):
        label = _label(pa, aa, problem.passive) if i < len(LADDER) else "random " + _label(pa, aa, problem.passive)
        yield start_from(problem, bump_states(problem, pa, aa, line), label)


def warm_start(
    problem: Problem, guess_problem: Problem, x: np.ndarray, u: np.ndarray, lam: np.ndarray, label: str = "warm start"
) -> Start:
    """Map a solution ``(x, u, lam)`` of ``guess_problem`` onto ``problem``'s grid (module docstring)."""
    x, u, lam = (np.asarray(a, dtype=np.float64) for a in (x, u, lam))
    Ng = x.shape[0] - 1
    N = problem.N
    r = guess_problem.T / problem.T  # time scaling: same path in normalised time
    if Ng != N:  # onto the problem's nodes and midpoints (on the same grid these are the guess's own values)
        s = np.linspace(0.0, 1.0, N + 1)
        sg_nodes = np.linspace(0.0, 1.0, Ng + 1)
        sg_mid = (np.arange(Ng) + 0.5) / Ng
        smid = (np.arange(N) + 0.5) / N
        x = np.stack([np.interp(s, sg_nodes, x[:, i]) for i in range(4)], -1)
        u = np.interp(smid, sg_mid, u)
        lam = np.stack([np.interp(smid, sg_mid, lam[:, i]) for i in range(4)], -1)
    return Start(warm_nodes(x, u, lam, r, problem), label)  # time-scaled, blended onto the boundary values
