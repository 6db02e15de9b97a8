"""Accuracy of the integrators against the scipy reference on the paper's tasks, as a Markdown section.

    python -m benchmarks.integrator_accuracy            # prints the section
    python -m benchmarks.integrator_accuracy --out FILE # also writes it to FILE

For each case the torque is piecewise constant over N control steps of the task (the same sequence for every
method); the error is the max-norm of the final-state difference to ``rr_env.integrators`` "reference"
(scipy DOP853, rtol = atol = 1e-12, restarted at each control step).  The torque profiles are fixed smooth
stand-ins for optimal controls (a full sine for the rest-to-rest problem 1, whose optimum peaks near 330 N m).
"""

from __future__ import annotations

import timeit
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.common import Command, benchmark_command, parse_command
from benchmarks.report import markdown
from rr_env import ArmParams, dynamics, integrators, paper_task
from rr_env.cli import check_output_file

P = ArmParams()
CASES = [
    ("problem 1 (passive elbow), u = 300 sin(2 pi t) N m", 1, "elbow", lambda t: 300.0 * np.sin(2 * np.pi * t)),
    ("problem 3 (passive shoulder), u = 100 sin(2 pi t) N m", 3, "shoulder", lambda t: 100.0 * np.sin(2 * np.pi * t)),
    ("problem 4 (passive shoulder), u = 60 sin(2 pi t) N m", 4, "shoulder", lambda t: 60.0 * np.sin(2 * np.pi * t)),
]
METHODS = [("midpoint", 1), ("rk4", 1), ("rk4", 4)]


def final_errors(k: int, passive: str, torque, N: int) -> dict[str, float]:
    task = paper_task(k, N=N)
    t = (np.arange(N) + 0.5) * task.dt
    u = torque(t)
    x0 = np.array(task.x0)
    ref = integrators.rollout(P, passive, x0, u, task.dt, "reference")
    out = {"N": N}
    for m, s in METHODS:
        X = integrators.rollout(P, passive, x0, u, task.dt, m, s)
        out[f"{m}/{s}"] = float(np.abs(X[-1] - ref[-1]).max())
        if passive == "shoulder":
            out[f"{m}/{s} momentum"] = float(
                np.abs(dynamics.shoulder_momentum(P, X) - dynamics.shoulder_momentum(P, x0)).max()
            )
    return out


def step_times() -> dict[str, float]:
    x = np.array([0.1, 0.2, 1.0, -0.5])
    res = {}
    for m, s in METHODS:
        n = 2000
        res[f"{m}/{s}"] = (
            1e6
            * min(timeit.repeat(lambda: integrators.step(P, "elbow", x, 10.0, 1 / 64, m, s), number=n, repeat=3))
            / n
        )
    return res


def section() -> str:
    lines = [
        "### Integration",
        "",
        "The environments advance the arm with the **implicit midpoint rule, the torque held constant over each "
        'control step** (`integrator="midpoint"`, the default): `x+ = x + dt f((x + x+)/2, u)`, solved per step by '
        "a 2x2 Newton iteration to round-off.  This is exactly the discretisation of the dynamics constraints that "
        "the paper's hat-function scheme produces (eq. 36-38: piecewise-linear states, derivatives as difference "
        "quotients, everything else at the interval midpoint), so an optimal control sequence computed by the expert "
        "at the same N replays in the environment onto its target to solver tolerance.  It is second order and "
        'symplectic.  `integrator="rk4"` (with `substeps`) is fourth order; `"reference"` is scipy\'s DOP853 at '
        "rtol = 1e-12, for tests.",
        "",
        "A step whose predicted rotation `|dtheta| dt + |ddtheta| dt^2/2` of a joint exceeds `max_step_angle` "
        "(default 1 rad) is split into that many midpoint substeps: without this, full-torque random actions at "
        "dt = 3/64 s make the Newton iteration land on spurious roots (speeds of 10^5 rad/s).  The paper's problems "
        "at N = 64 never trigger it; `max_step_angle=None` switches it off.",
        "",
        "Final-state error (max over the four components, rad or rad/s) against the reference with the same "
        "piecewise-constant torque, T = 1 s (measured by `python -m benchmarks.integrator_accuracy`):",
        "",
        "| case | N | midpoint | rk4 | rk4, 4 substeps |",
        "|---|---:|---:|---:|---:|",
    ]
    momentum_rows = []
    for name, k, passive, torque in CASES:
        for N in (64, 128, 256):
            e = final_errors(k, passive, torque, N)
            lines.append(f"| {name} | {N} | {e['midpoint/1']:.2e} | {e['rk4/1']:.2e} | {e['rk4/4']:.2e} |")
            if passive == "shoulder" and N == 64:
                momentum_rows.append(
                    f"| {name} | {e['midpoint/1 momentum']:.2e} | {e['rk4/1 momentum']:.2e} | {e['rk4/4 momentum']:.2e} |"
                )
    lines += [
        "",
        "Halving dt divides the midpoint error by about 4 and the RK4 error by 16 asymptotically (more at N = 64-128 "
        "here, still pre-asymptotic for RK4); tests/rr_env/test_integrators.py asserts these orders.  Drift of the conserved momentum of eq. (58) at N = 64 (max over the trajectory; p(0) = 0 in "
        "problem 3 and 22.5 N m s in problem 4):",
        "",
        "| case | midpoint | rk4 | rk4, 4 substeps |",
        "|---|---:|---:|---:|",
        *momentum_rows,
        "",
        "Cost of one control step of a single state (us, this machine):",
        "",
        "| midpoint | rk4 | rk4, 4 substeps |",
        "|---:|---:|---:|",
    ]
    t = step_times()
    lines.append(f"| {t['midpoint/1']:.1f} | {t['rk4/1']:.1f} | {t['rk4/4']:.1f} |")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class IntegratorAccuracyCommand(Command):
    """The integrators' accuracy section."""

    out: str | None = None
    """Also write the section to this file."""

    def check(self) -> None:
        super().check()
        if self.out is not None:
            check_output_file(self.out, "--out")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    cmd = parse_command(IntegratorAccuracyCommand, argv, __file__, __doc__)
    with markdown(cmd.markdown, __file__, argv):
        text = section()
        print(text)
        if cmd.out is not None:
            out = Path(cmd.out)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
