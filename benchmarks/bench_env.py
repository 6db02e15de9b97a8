"""Steps per second of the rr_env environments against Gymnasium's Acrobot-v1, measured in the same run.

    python benchmarks/bench_env.py                 # table on stdout
    python benchmarks/bench_env.py --markdown      # the same as a Markdown section (for the README)
    python benchmarks/bench_env.py --seconds 0.5   # quicker, noisier

Single envs are created with ``gym.make`` (default wrappers: OrderEnforcing, PassiveEnvChecker, and for
Acrobot-v1 TimeLimit) and stepped with pre-drawn random actions, resetting at episode end; the vector env is
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (RRArmVectorEnv, autoreset inside) and counts
``num_envs`` env-steps per call.  Each figure is the best of ``--repeats`` timed runs of about ``--seconds``.
Targets (issue 2): one env at least as fast as Acrobot-v1; the vector env at 1024 envs at least 50x Acrobot-v1.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import rr_env  # noqa: F401  (registers the ids)


@dataclass(frozen=True)
class Measurement:
    name: str
    num_envs: int
    env_steps_per_s: float


def _time_loop(run, steps_per_call: int, seconds: float, repeats: int) -> float:
    """Best env-steps/s over ``repeats`` runs; ``run(k)`` performs k calls."""
    run(50)  # warm-up
    k = 100
    while True:  # calibrate calls per run
        t = time.perf_counter()
        run(k)
        dt = time.perf_counter() - t
        if dt > 0.1:
            break
        k *= 4
    calls = max(1, int(k * seconds / dt))
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        run(calls)
        best = max(best, calls * steps_per_call / (time.perf_counter() - t))
    return best


def bench_single(env_id: str, seconds: float, repeats: int, seed: int = 0, max_torque: float | None = None) -> float:
    env = gym.make(env_id) if max_torque is None else gym.make(env_id, max_torque=max_torque)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(4096)]

    def run(calls: int) -> None:
        step, reset = env.step, env.reset
        for i in range(calls):
            _, _, term, trunc, _ = step(actions[i & 4095])
            if term or trunc:
                reset()

    return _time_loop(run, 1, seconds, repeats)


def bench_vector(
    env_id: str, num_envs: int, seconds: float, repeats: int, seed: int = 0, max_torque: float | None = None
) -> float:
    kwargs = {} if max_torque is None else {"max_torque": max_torque}
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (64, num_envs, 1)).astype(np.float32)

    def run(calls: int) -> None:
        step = venv.step
        for i in range(calls):
            step(actions[i & 63])

    return _time_loop(run, num_envs, seconds, repeats)


def run_benchmark(
    seconds: float = 2.0, repeats: int = 3, sizes: tuple[int, ...] = (1, 64, 1024), max_torque: float | None = None
) -> list[Measurement]:
    out = [Measurement("Acrobot-v1", 1, bench_single("Acrobot-v1", seconds, repeats))]
    for env_id in rr_env.ENV_IDS.values():
        out.append(Measurement(env_id, 1, bench_single(env_id, seconds, repeats, max_torque=max_torque)))
        for n in sizes:
            out.append(Measurement(f"{env_id} (vector)", n, bench_vector(env_id, n, seconds, repeats, max_torque=max_torque)))
    return out


def format_table(results: list[Measurement], markdown: bool) -> str:
    base = results[0].env_steps_per_s
    rows = [(m.name, m.num_envs, m.env_steps_per_s, 1e6 / m.env_steps_per_s, m.env_steps_per_s / base) for m in results]
    lines = []
    if markdown:
        lines.append("| environment | num_envs | env-steps/s | us per env-step | x Acrobot-v1 |")
        lines.append("|---|---:|---:|---:|---:|")
        lines += [f"| {n} | {k} | {s:,.0f} | {us:.2f} | {r:.2f} |" for n, k, s, us, r in rows]
    else:
        lines.append(f"{'environment':34s} {'num_envs':>8s} {'env-steps/s':>13s} {'us/env-step':>12s} {'x Acrobot':>10s}")
        lines += [f"{n:34s} {k:8d} {s:13,.0f} {us:12.2f} {r:10.2f}" for n, k, s, us, r in rows]
    single = min(r[4] for r in rows[1:] if r[1] == 1 and "vector" not in r[0])
    big = [r for r in rows if "vector" in r[0] and r[1] == max(x[1] for x in rows)]
    verdict = (
        f"single env vs Acrobot-v1: {single:.2f}x (target >= 1); "
        f"vector env at {big[0][1]} envs vs Acrobot-v1: {min(r[4] for r in big):.1f}x (target >= 50)"
    )
    lines += ["", verdict]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=2.0, help="approximate duration of each timed run")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per figure (best is kept)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown section instead of a plain table")
    p.add_argument("--max-torque", type=float, default=None, help="max_torque of the rr_env envs (default: theirs, 400 N m)")
    args = p.parse_args(argv)
    results = run_benchmark(args.seconds, args.repeats, max_torque=args.max_torque)
    table = format_table(results, args.markdown)
    if args.markdown:
        torque = "default max_torque = 400 N m" if args.max_torque is None else f"max_torque = {args.max_torque:g} N m"
        flag = "" if args.max_torque is None else f" --max-torque {args.max_torque:g}"
        print(f"#### Speed, random actions, {torque}\n")
        print(
            f"Measured by `python benchmarks/bench_env.py --markdown{flag}` (Python {platform.python_version()}, "
            f"gymnasium {gym.__version__}, numpy {np.__version__}, {platform.processor() or platform.machine()}; "
            "best of 3 runs of ~2 s). Single envs via `gym.make` with default wrappers and random actions, "
            "resetting at episode end; the vector env via `gym.make_vec(..., vectorization_mode=\"vector_entry_point\")`.\n"
        )
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
