"""How precise must a learned controller be?  The expert's own controllers with errors of a known size.

A learned agent approximates the expert; this measures the success the approximation leaves, as a function of
its relative error, on the held-out suites (J* over the target's windings, the env's own tolerances):

* ``plan``: a *plan-and-gain* agent whose nominal plan (u*, x*) carries a smooth relative error eps (a sum of 4
  random sines, each component scaled by eps times its typical size: the torques by |u*|, the angles by 1 rad, the
  velocities by 5 rad/s), zero at t = 0 and t = T (the ends exact, as a network trained on the boundary values
  could get them), tracked by TVLQR gains computed along the perturbed plan (the closed-loop expert's weights);
* ``plan-free-ends``: the same error, not pinned at the ends;
* ``feedback``: the closed-loop expert (TVLQR, re-solving outside its trusted region: an exact optimal feedback)
  whose every action carries independent noise of standard deviation delta times the RMS of u*: the error of a
  policy that is right on average.

The levels are relative errors 1e-3 ... 1e-1.  The learned agents of the benchmark regress u* with a relative
error of a few percent at best (the validation loss of BC on the passive elbow), so a row that needs ~0.3 % says
which approach can work at the data scale of the benchmark.

    python -m benchmarks.control_precision [--envs RRPassiveElbow-v0 RRPassiveShoulder-v0] [--n 30] [--workers 2]
        [--levels 0.001 0.003 0.01 0.03 0.1] [--markdown results/control_precision.md]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401  (registers the envs)
from benchmarks.common import Command, benchmark_command, load_suites, map_tasks, parse_command
from benchmarks.report import markdown
from rr_env import ArmParams
from rr_env.integrators import midpoint_jacobians
from training.common.references import solution_from_reference
from training.common.spec import env_spec
from training.common.tvlqr import TVLQRController, TVLQRWeights, tvlqr_gains
from training.suites import load_suite

EXPERIMENTS = ("plan", "plan-free-ends", "feedback")
LEVELS = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)
STATE_SCALE = np.array([1.0, 1.0, 5.0, 5.0])
"""Typical sizes of the state's components [rad, rad, rad/s, rad/s] that scale the plan's state error."""
TOL = np.array([1e-2, 1e-2, 1e-2, 1e-2])


def _smooth(rng: np.random.Generator, n: int, pinned: bool, terms: int = 4) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    s = sum(rng.normal() * np.sin(math.pi * (j + 1) * t + rng.uniform(0, 2 * math.pi)) for j in range(terms))
    s = s / math.sqrt(terms)
    return s * np.sin(math.pi * t) if pinned else s


def _episode_plan(env_id, task, sol, eps, pinned, rng):
    spec = env_spec(env_id)
    N, dt = task.N, task.dt
    u = sol.u * (1.0 + eps * _smooth(rng, N, pinned))
    x = sol.x + eps * np.stack([_smooth(rng, N + 1, pinned) * s for s in STATE_SCALE], -1)
    Ak, Bk = midpoint_jacobians(ArmParams(), spec.passive, x, u, dt)
    w = TVLQRWeights()
    imposed = np.array(sol.problem.solver_fixed, dtype=bool)
    K = tvlqr_gains(Ak, Bk, dt, np.diag(np.where(imposed, w.terminal_weight / TOL**2, 0.0)), w)
    env = gym.make(env_id)
    env.reset(options={"task": task})
    mt = env.unwrapped.max_torque
    info = {}
    for k in range(N):
        s = env.unwrapped.state.copy()  # continuous (unwrapped) angles, as the plan's
        a = np.clip((u[k] - K[k] @ (s - x[k])) / mt, -1.0, 1.0)
        _, _, term, trunc, info = env.step(np.array([a], dtype=np.float32))
        if term or trunc:
            break
    env.close()
    return bool(info.get("success", False)), float(info.get("energy", math.nan))


def _episode_feedback(env_id, task, sol, delta, rng):
    spec = env_spec(env_id)
    c = TVLQRController(
        spec.passive,
        task,
        sol,
        params=ArmParams(),
        weights=TVLQRWeights(),
        resolve=True,
        resolve_fallback=False,
        tolerances=TOL,
        solver_options=None,
    )
    sig = float(np.sqrt(np.mean(sol.u**2)))
    env = gym.make(env_id)
    obs, _ = env.reset(options={"task": task})
    mt = env.unwrapped.max_torque
    info = {}
    while True:
        u = float(c.torques(np.asarray(obs, dtype=np.float64)[None])[0]) + delta * sig * rng.normal()
        obs, _, term, trunc, info = env.step(np.array([np.clip(u / mt, -1.0, 1.0)], dtype=np.float32))
        if term or trunc:
            break
    env.close()
    return bool(info.get("success", False)), float(info.get("energy", math.nan))


def run_task(job) -> dict:
    """Every experiment and level on one suite task: ``{(experiment, level): (success, J / J*)}`` as a list."""
    env_id, suite_name, index, levels, experiments = job
    suite = load_suite(suite_name, index + 1)
    task, ref = suite.tasks[index], suite.references[index]
    sol = solution_from_reference(ref, env_spec(env_id).passive)
    out = []
    for e_i, exp in enumerate(experiments):
        for l_i, lev in enumerate(levels):
            rng = np.random.default_rng([index, e_i, l_i])
            if exp == "feedback":
                ok, J = _episode_feedback(env_id, task, sol, lev, rng)
            else:
                ok, J = _episode_plan(env_id, task, sol, lev, exp == "plan", rng)
            out.append((exp, lev, ok, J / ref.J_star))
    return {"index": index, "rows": out}


ENVS = ("RRPassiveElbow-v0", "RRPassiveShoulder-v0")


@dataclass(frozen=True)
class ControlPrecisionCommand(Command):
    """The expert's own controllers with errors of a known size."""

    envs: tuple[str, ...] = field(default=ENVS, metadata={"cli": {"choices": list(ENVS)}})
    """Environments (their held-out suites)."""
    n: int = 30
    """First n tasks of each held-out suite, in [1, 200]."""
    levels: tuple[float, ...] = LEVELS
    """Relative errors eps / delta, each in [0, 1)."""
    experiments: tuple[str, ...] = field(default=EXPERIMENTS, metadata={"cli": {"choices": list(EXPERIMENTS)}})
    """Experiments (module docstring)."""
    workers: int = 2
    """Worker processes (one task at a time each)."""

    def __post_init__(self) -> None:
        if not 1 <= self.n <= 200:
            raise ValueError(f"--n must be in 1..200, got {self.n}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
        if any(not (0.0 <= v < 1.0) for v in self.levels):
            raise ValueError(f"--levels must be in [0, 1), got {' '.join(f'{v:g}' for v in self.levels)}")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    a = parse_command(ControlPrecisionCommand, argv, __file__, __doc__)
    load_suites([f"{env_spec(env_id).passive}-heldout" for env_id in a.envs], a.n)  # present and current
    with markdown(a.markdown, __file__, argv):
        print("| env | experiment | " + " | ".join(f"{v:g}" for v in a.levels) + " |")
        print("|---|---|" + "---|" * len(a.levels))
        for env_id in a.envs:
            suite_name = f"{env_spec(env_id).passive}-heldout"
            jobs = [(env_id, suite_name, i, tuple(a.levels), tuple(a.experiments)) for i in range(a.n)]
            res = map_tasks(run_task, jobs, workers=a.workers, desc=env_id)
            for exp in a.experiments:
                cells = []
                for lev in a.levels:
                    r = [(ok, q) for t in res for (e, lv, ok, q) in t["rows"] if e == exp and lv == lev]
                    succ = 100.0 * sum(ok for ok, _ in r) / len(r)
                    qs = [q for ok, q in r if ok]
                    cells.append(f"{succ:.0f} %" + (f" ({np.median(qs):.3f})" if qs else ""))
                print(f"| {env_id} | {exp} | " + " | ".join(cells) + " |")
        print(
            f"\nSuccess over the first {a.n} tasks of each held-out suite at the env's tolerances (median J/J* of "
            "the successes in brackets), by relative error of the plan (eps) or of the actions (delta)."
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
