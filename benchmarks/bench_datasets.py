"""Dataset generation speed and the closed-loop expert's robustness.

    python -m benchmarks.bench_datasets                 # optimal episodes/s at N = 64, 1 and 2 workers, both envs
    python -m benchmarks.bench_datasets --closed-loop   # success and J/J* under noise: open-loop vs closed-loop
    python -m benchmarks.bench_datasets --all           # both (make bench)

**Speed.**  ``training.datasets.generate`` end to end (cold default solves, replay through ``gym.make``, the
random-policy reference return, Minari and ``.npz`` assembly) into a temporary directory, for each env and
worker count (dataset seed 5 by default: none of its tasks is in the expert's library of solved tasks,
whose exact hits would flatter the figure): episodes per second end to end (start-up, kernel loading and the Minari / ``.npz`` assembly
included) and in steady state (between the first and the last finished task of the workers), per core
(= per worker), with the mean cold-solve time per task.
Targets: >= 20 optimal episodes/s per core (passive elbow), >= 200 (passive shoulder).
The command line as a user runs it (start-up included, the marginal rate between two sizes, CPU seconds per
episode): ``python -m benchmarks.dataset_command``.

**Robustness.**  Held-out tasks (sampler seed 1000, N = 64) are solved once; each episode then starts from
``x0 + N(0, sigma^2)`` on all four state components (rad, rad/s) and/or adds ``N(0, sigma^2)`` to every
normalised action (so ``sigma * max_torque`` N m of torque noise), for each sigma of the table; the open-loop
replay and the closed-loop expert see the same noise.  Reported: success at the env's tolerances (1e-2) and at
10x them, median J/J* (J* = the unperturbed task's optimum), re-solves per episode.  ``floor`` is the final
velocity error that the noise of the *last* action alone causes, ``sigma * max_torque * |B_N-1|`` (velocity
rows, median over tasks), in units of the tolerance: above 1, no feedback can reach the tolerance.  A second
table varies the trusted-region size (the re-solve criterion) at one noise level (x0 noise 0.1, action noise 1e-4).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import rr_env
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import markdown
from expert import Problem, solve
from rr_env.integrators import midpoint_jacobians
from rr_env.tasks import Task, TaskSampler
from training.agents.experts import ClosedLoopExpertAgent, OpenLoopExpertAgent
from training.common.tvlqr import TVLQRWeights
from training.datasets import GenerateConfig, generate

ENVS = rr_env.ENV_IDS
"""Env id per passive joint (:data:`rr_env.ENV_IDS`)."""


def _generation_run(env_id: str, n: int, seed: int, N: int, workers: int) -> tuple[float, float, int, float]:
    """One generation into a temporary directory: ``(wall s, steady episodes/s, kept, mean cold-solve s)``."""
    with tempfile.TemporaryDirectory() as d:
        solve_s: list[float] = []
        stamps: list[float] = []

        def record(r):
            solve_s.append(r["meta"].get("solve_seconds", np.nan))
            stamps.append(time.perf_counter())

        t0 = time.perf_counter()
        s = generate(
            GenerateConfig(env_id=env_id, episodes=n, seed=seed, N=N),
            d,
            workers=workers,
            on_record=record,
            progress=False,
        )
        wall = time.perf_counter() - t0
    steady = (len(stamps) - workers) / (stamps[-1] - stamps[workers - 1]) if len(stamps) > workers else float("nan")
    return wall, steady, s.kept, float(np.nanmean(solve_s))


def bench_speed(args) -> None:
    r = args.repeats
    print(f"## Generation speed (N = {args.N}; {os.cpu_count()} cores on this machine, shared)\n")
    print(
        f"Each row: {r} run{'s' if r > 1 else ''} of the same generation; the columns give the run with the highest "
        "steady rate (the machine's speed with the least interference from other tenants: this shared VM's speed "
        "varies by up to 1.5x between runs) and, for the steady rate per core, the range over the runs.\n"
    )
    print(
        "| env | workers | episodes | kept | wall s | episodes/s end to end | episodes/s steady | per core (steady) "
        "| per core, all runs | mean cold solve s | target per core |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for passive in args.envs:
        n = args.episodes_elbow if passive == "elbow" else args.episodes_shoulder
        target = 20 if passive == "elbow" else 200
        for w in args.workers:
            runs = [_generation_run(ENVS[passive], n, args.seed, args.N, w) for _ in range(r)]
            wall, steady, kept, solve_mean = max(runs, key=lambda x: x[1])
            per_core = sorted(x[1] / w for x in runs)
            spread = f"{per_core[0]:.1f}-{per_core[-1]:.1f}" if r > 1 else f"{per_core[0]:.1f}"
            print(
                f"| {ENVS[passive]} | {w} | {n} | {kept} | {wall:.2f} | {kept / wall:.2f} | {steady:.2f} | "
                f"{steady / w:.2f} | {spread} | {solve_mean:.3f} | {target} |",
                flush=True,
            )


def _episode(agent, env_id, task, sig_x, sig_a, rng):
    env = gym.make(env_id)
    start = task
    if sig_x:  # the env runs the task from a perturbed x0; the agent was reset with the task itself
        start = Task(x0=tuple(np.array(task.x0) + sig_x * rng.standard_normal(4)), xf=task.xf, T=task.T, N=task.N)
    obs, _ = env.reset(options={"task": start})
    while True:
        a = np.asarray(agent.predict(obs)[0], dtype=np.float32)  # the env's action dtype
        if sig_a:
            a = (a + sig_a * rng.standard_normal(1)).astype(np.float32)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            err = info["final_error"]
            tol = np.array([1e-2] * 4)
            scaled = np.nanmax(np.abs(err) / tol) if not (info["overspeed"] or info["integration_failed"]) else np.inf
            return info["success"], scaled <= 10.0, info["energy"]


def bench_closed_loop(args) -> None:
    sigmas = args.sigma_values
    print(
        f"## Closed-loop vs open-loop expert under noise ({args.tasks} tasks x {args.reps} draws per cell, N = {args.N})\n"
    )
    for passive in args.envs:
        env_id = ENVS[passive]
        tasks = TaskSampler(passive, N=args.N).sample_many(args.tasks, 1000)
        sols = [solve(Problem.from_task(t, passive)) for t in tasks]
        keep = [(t, s) for t, s in zip(tasks, sols) if s.success and np.max(np.abs(s.u)) <= 400.0]
        floors = []
        for t, s in keep:
            _, B = midpoint_jacobians(rr_env.ArmParams(), passive, s.x, s.u, t.dt)
            floors.append(np.max(np.abs(B[-1][2:])) * 400.0 / 1e-2)
        floor = float(np.median(floors))
        print(f"### {env_id} ({len(keep)} tasks)\n")
        if not args.region_only:
            print(
                "| noise on | sigma | floor | open-loop success | closed-loop success | open 10x tol | closed 10x tol "
                "| open median J/J* | closed median J/J* | re-solves / episode |"
            )
            print("|---|---|---|---|---|---|---|---|---|---|")
        ol = OpenLoopExpertAgent(env_id)
        cl = ClosedLoopExpertAgent(env_id)
        for mode in ("x0", "actions", "both"):
            for sig in sigmas if not args.region_only else []:
                sx = sig if mode in ("x0", "both") else 0.0
                sa = sig if mode in ("actions", "both") else 0.0
                res = {"open": [], "closed": []}
                resolves = 0
                for ti, (t, s) in enumerate(keep):
                    for name, agent in (("open", ol), ("closed", cl)):
                        agent.reset(t, solutions=[s])
                        rng = np.random.default_rng([ti, int(sig * 1e6), ("x0", "actions", "both").index(mode)])
                        for _ in range(args.reps):
                            ok, ok10, J = _episode(agent, env_id, t, sx, sa, rng)
                            res[name].append((ok, ok10, J / s.cost))
                            if name == "closed":
                                resolves += cl.resolves
                                agent.reset(t, solutions=[s])
                o, c = np.array(res["open"]), np.array(res["closed"])
                fl = f"{floor * sa:.2g}" if sa else "-"
                print(
                    f"| {mode} | {sig:g} | {fl} | {o[:, 0].mean():.0%} | {c[:, 0].mean():.0%} | {o[:, 1].mean():.0%} | "
                    f"{c[:, 1].mean():.0%} | {np.median(o[:, 2]):.4f} | {np.median(c[:, 2]):.4f} | "
                    f"{resolves / len(c):.1f} |",
                    flush=True,
                )
        # Trusted-region size at one noise level
        sx, sa = args.region_sigma_x, args.region_sigma_a
        print(
            f"\nTrusted region (re-solve when an angle leaves the plan by > angle_scale or a velocity by > "
            f"velocity_scale); x0 noise sigma = {sx:g}, action noise sigma = {sa:g}:\n"
        )
        print("| angle_scale, velocity_scale | success | 10x tol | median J/J* | re-solves / episode | s / episode |")
        print("|---|---|---|---|---|---|")
        for scale in (0.25, 1.0, 4.0, None):
            w = (
                TVLQRWeights()
                if scale is None
                else dataclasses.replace(TVLQRWeights(), angle_scale=0.05 * scale, velocity_scale=0.5 * scale)
            )
            agent = ClosedLoopExpertAgent(env_id, weights=w, resolve=scale is not None)
            out, resolves, t0 = [], 0, time.perf_counter()
            for ti, (t, s) in enumerate(keep):
                agent.reset(t, solutions=[s])
                rng = np.random.default_rng([ti, 7])
                for _ in range(args.reps):
                    out.append(_episode(agent, env_id, t, sx, sa, rng))
                    resolves += agent.resolves
                    agent.reset(t, solutions=[s])
            out = np.array([(a, b, J) for a, b, J in out], dtype=float)
            Js = out[:, 2] / np.repeat([s.cost for _, s in keep], args.reps)
            label = "no re-solve (TVLQR only)" if scale is None else f"{0.05 * scale:g} rad, {0.5 * scale:g} rad/s"
            print(
                f"| {label} | {out[:, 0].mean():.0%} | {out[:, 1].mean():.0%} | {np.median(Js):.4f} | "
                f"{resolves / len(out):.1f} | {(time.perf_counter() - t0) / len(out):.3f} |",
                flush=True,
            )
        print()


@dataclass(frozen=True)
class BenchDatasetsCommand(Command):
    """Dataset generation speed and the closed-loop expert's robustness."""

    closed_loop: bool = False
    """The robustness tables instead of the speed table."""
    all: bool = False
    """The speed table and the robustness tables (make bench)."""
    envs: tuple[str, ...] = field(default=tuple(ENVS), metadata={"cli": {"choices": list(ENVS)}})
    """Arms by passive joint."""
    N: int = 64
    """Control steps of every task."""
    seed: int = 5
    """Dataset seed of the speed table (5: a stream none of whose tasks is in the package's library of solved tasks,
    which holds training seeds' optima; seed 0's tasks are in it)."""
    workers: tuple[int, ...] = (1, 2)
    """Speed: worker counts of the generation."""
    repeats: int = 1
    """Speed: runs of each generation (the table gives the fastest and the range)."""
    episodes_elbow: int = 16
    """Speed: episodes of the passive-elbow generation."""
    episodes_shoulder: int = 64
    """Speed: episodes of the passive-shoulder generation."""
    tasks: int = 8
    """Robustness: tasks per env."""
    reps: int = 3
    """Robustness: noise draws per task and cell."""
    sigmas: str = "1e-4,1e-3,1e-2,1e-1"
    """Robustness: comma-separated noise levels sigma."""
    region_sigma_x: float = 0.1
    """Trusted-region table: x0 noise."""
    region_sigma_a: float = 1e-4
    """Trusted-region table: action noise."""
    region_only: bool = False
    """Only the trusted-region table."""

    def __post_init__(self) -> None:
        at_least("--repeats", self.repeats, 1)
        at_least("--N", self.N, 2)
        at_least("--workers", self.workers, 1)
        at_least("--episodes-elbow", self.episodes_elbow, 1)
        at_least("--episodes-shoulder", self.episodes_shoulder, 1)
        at_least("--tasks", self.tasks, 1)
        at_least("--reps", self.reps, 1)
        at_least("--seed", self.seed, 0)
        self.sigma_values  # noqa: B018 - raises for a bad value

    @property
    def sigma_values(self) -> list[float]:
        """``--sigmas`` as numbers."""
        try:
            return [float(s) for s in self.sigmas.split(",")]
        except ValueError:
            raise ValueError(f"--sigmas must be comma-separated numbers, got {self.sigmas!r}") from None


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(BenchDatasetsCommand, argv, __file__, __doc__)
    with markdown(args.markdown, __file__, argv):
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        if args.closed_loop or args.all:
            bench_closed_loop(args)
        if not args.closed_loop or args.all:
            bench_speed(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
