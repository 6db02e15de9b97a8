"""Steps per second of the rr_env environments against Gymnasium's Acrobot-v1, measured in the same run.

    python -m benchmarks.bench_env                 # table on stdout
    python -m benchmarks.bench_env --markdown      # the same as a Markdown section (for the README)
    python -m benchmarks.bench_env --markdown results/bench_env.md   # ... written to a file, with a provenance header
    python -m benchmarks.bench_env --seconds 0.5   # quicker, noisier
    python -m benchmarks.bench_env --threads 1 2   # the vector env on 1 and on 2 numba threads (default)
    python -m benchmarks.bench_env --compile-time  # JIT start-up: empty numba cache, then a cache hit

Single envs are created with ``gym.make`` (default wrappers: OrderEnforcing; for Acrobot-v1 also PassiveEnvChecker
and TimeLimit -- rr_env registers its envs without the checker, which acts on the first reset and step only) and stepped with pre-drawn random actions, resetting at episode end; the vector env is
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (RRArmVectorEnv, autoreset inside) and counts
``num_envs`` env-steps per call, once per ``--threads`` setting (``numba.set_num_threads``).  Each figure is the
best of ``--repeats`` timed runs of about ``--seconds``, alternating with as many Acrobot-v1 runs; each ratio
divides by the best of those adjacent Acrobot-v1 runs, so a load change during the benchmark (the machine may be
shared) affects both sides alike; the ratio of each run to its adjacent Acrobot-v1 run is reported too, as the
range over the runs (how much the load moved).  The Acrobot-v1 row shows its best rate over the whole benchmark.
Targets: one env at least 2x Acrobot-v1; the vector env at 1024 envs at least 100x Acrobot-v1.

``--compile-time`` runs two fresh interpreters with ``NUMBA_CACHE_DIR`` set to a new temporary directory: the
first pays the JIT compilation (a fresh checkout), the second loads the kernels from the cache.  Each reports the
time of ``import rr_env`` and of the first env step (``gym.make`` + ``reset`` + ``step``, then a 1024-env vector
env's first ``step``).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numba
import numpy as np

import rr_env  # noqa: F401  (registers the ids)
from benchmarks.common import Command, at_least, benchmark_command, parse_command
from benchmarks.report import command, header, write
from rr_env.cli import check_output_file


@dataclass(frozen=True)
class Measurement:
    name: str
    num_envs: int
    env_steps_per_s: float
    threads: int = 1
    baseline: float = float("nan")
    """Acrobot-v1's steps/s measured interleaved with this figure (the ratio's denominator)."""
    run_ratios: tuple[float, ...] = ()
    """The ratio of each timed run to its adjacent Acrobot-v1 run."""


class Runner:
    """A benchmark loop calibrated to take about ``seconds`` per timed run; ``rate()`` times one run."""

    def __init__(self, run, steps_per_call: int, seconds: float) -> None:
        self.run, self.steps_per_call = run, steps_per_call
        run(50)  # warm-up
        k = 100
        while True:  # calibrate calls per run
            t = time.perf_counter()
            run(k)
            dt = time.perf_counter() - t
            if dt > 0.1:
                break
            k *= 4
        self.calls = max(1, int(k * seconds / dt))

    def rate(self) -> float:
        t = time.perf_counter()
        self.run(self.calls)
        return self.calls * self.steps_per_call / (time.perf_counter() - t)


def single_runner(env_id: str, seconds: float, seed: int = 0, max_torque: float | None = None) -> Runner:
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

    return Runner(run, 1, seconds)


def vector_runner(env_id: str, num_envs: int, seconds: float, seed: int = 0, max_torque: float | None = None) -> Runner:
    kwargs = {} if max_torque is None else {"max_torque": max_torque}
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (64, num_envs, 1)).astype(np.float32)

    def run(calls: int) -> None:
        step = venv.step
        for i in range(calls):
            step(actions[i & 63])

    return Runner(run, num_envs, seconds)


def paired(target: Runner, baseline: Runner, repeats: int) -> tuple[float, float, tuple[float, ...]]:
    """Best rates of ``target`` and ``baseline`` over ``repeats`` alternating runs (so both see the same load), and
    the ratio of each target run to the baseline run before it."""
    best_t = best_b = 0.0
    ratios = []
    for _ in range(repeats):
        b = baseline.rate()
        t = target.rate()
        best_b, best_t = max(best_b, b), max(best_t, t)
        ratios.append(t / b)
    return best_t, best_b, tuple(ratios)


def run_benchmark(
    seconds: float = 2.0,
    repeats: int = 3,
    sizes: tuple[int, ...] = (1, 64, 1024),
    max_torque: float | None = None,
    threads: tuple[int, ...] = (1, 2),
) -> list[Measurement]:
    """Every rr_env figure interleaved with Acrobot-v1 runs; results[0] is Acrobot-v1's best rate overall."""
    acrobot = single_runner("Acrobot-v1", seconds)
    out = []
    for env_id in rr_env.ENV_IDS.values():
        rate, base, ratios = paired(single_runner(env_id, seconds, max_torque=max_torque), acrobot, repeats)
        out.append(Measurement(env_id, 1, rate, baseline=base, run_ratios=ratios))
        for n in sizes:
            for t in threads:
                numba.set_num_threads(t)
                rate, base, ratios = paired(vector_runner(env_id, n, seconds, max_torque=max_torque), acrobot, repeats)
                out.append(Measurement(f"{env_id} (vector)", n, rate, t, base, ratios))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    best = max(m.baseline for m in out)
    return [Measurement("Acrobot-v1", 1, best, baseline=best)] + out


def _spread(m: Measurement) -> str:
    return f"{min(m.run_ratios):.1f}-{max(m.run_ratios):.1f}" if m.run_ratios else "-"


def format_table(results: list[Measurement], markdown: bool) -> str:
    rows = [
        (
            m.name,
            m.num_envs,
            "-" if "vector" not in m.name else m.threads,
            m.env_steps_per_s,
            1e6 / m.env_steps_per_s,
            m.env_steps_per_s / m.baseline,
            _spread(m),
        )
        for m in results
    ]
    lines = []
    if markdown:
        lines.append(
            "| environment | num_envs | threads | env-steps/s | us per env-step | x Acrobot-v1 (interleaved) "
            "| range over runs |"
        )
        lines.append("|---|---:|---:|---:|---:|---:|---:|")
        lines += [f"| {n} | {k} | {t} | {s:,.0f} | {us:.2f} | {r:.2f} | {sp} |" for n, k, t, s, us, r, sp in rows]
    else:
        lines.append(
            f"{'environment':34s} {'num_envs':>8s} {'threads':>7s} {'env-steps/s':>13s} {'us/env-step':>12s} "
            f"{'x Acrobot':>10s} {'run range':>11s}"
        )
        lines += [
            f"{n:34s} {k:8d} {t!s:>7s} {s:13,.0f} {us:12.2f} {r:10.2f} {sp:>11s}" for n, k, t, s, us, r, sp in rows
        ]
    single = min(r[5] for r in rows[1:] if r[1] == 1 and "vector" not in r[0])
    big = max(r[1] for r in rows)
    per_thread = {}
    for r in rows:
        if "vector" in r[0] and r[1] == big:
            per_thread[r[2]] = min(per_thread.get(r[2], np.inf), r[5])
    vec = ", ".join(f"{v:.1f}x on {t} thread{'s' if t != 1 else ''}" for t, v in sorted(per_thread.items()))
    lines += [
        "",
        f"single env vs Acrobot-v1: {single:.2f}x (target >= 2); "
        f"vector env at {big} envs vs Acrobot-v1 (slower variant): {vec} (target >= 100)",
    ]
    return "\n".join(lines)


_STARTUP = """
import json, time
t0 = time.perf_counter()
import numpy as np, gymnasium as gym, rr_env
t1 = time.perf_counter()
env = gym.make("RRPassiveElbow-v0"); env.reset(seed=0); env.step(np.zeros(1, np.float32))
t2 = time.perf_counter()
venv = gym.make_vec("RRPassiveElbow-v0", num_envs=1024, vectorization_mode="vector_entry_point")
venv.reset(seed=0); venv.step(np.zeros((1024, 1), np.float32))
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_step": t2 - t1, "first_vector_step": t3 - t2}))
"""


def compile_times() -> list[dict[str, float]]:
    """Start-up times of two fresh interpreters sharing a new, empty numba cache directory."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = []
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True, text=True, check=True)
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    return runs


def format_compile_times(runs: list[dict[str, float]]) -> str:
    lines = [
        "| process | import rr_env [s] | first single-env step [s] | first 1024-env vector step [s] |",
        "|---|---:|---:|---:|",
    ]
    for name, r in zip(("fresh checkout (empty numba cache)", "second process (cache hit)"), runs):
        lines.append(f"| {name} | {r['import']:.2f} | {r['first_step']:.2f} | {r['first_vector_step']:.2f} |")
    return "\n".join(lines)


@dataclass(frozen=True)
class BenchEnvCommand(Command):
    """Steps per second of the rr_env environments against Gymnasium's Acrobot-v1."""

    seconds: float = 2.0
    """Approximate duration of each timed run [s]."""
    repeats: int = 3
    """Timed runs per figure (the best is kept)."""
    markdown: str | None = field(
        default=None, kw_only=True, metadata={"cli": {"nargs": "?", "const": "-", "metavar": "PATH"}}
    )
    """A Markdown section instead of a plain table: printed, or written to PATH with a provenance header (command,
    date, commit, machine, versions); default: the plain table."""
    max_torque: float | None = None
    """max_torque of the rr_env envs (default: theirs, 400 N m)."""
    threads: tuple[int, ...] = (1, 2)
    """Numba thread counts for the vector env."""
    compile_time: bool = False
    """Also measure the JIT start-up (two fresh processes)."""

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"--seconds must be > 0, got {self.seconds:g}")
        at_least("--repeats", self.repeats, 1)
        at_least("--threads", self.threads, 1)
        if self.max_torque is not None and not self.max_torque > 0:
            raise ValueError(f"--max-torque must be > 0, got {self.max_torque:g}")

    def check(self) -> None:
        if self.markdown not in (None, "-"):
            check_output_file(self.markdown, "--markdown")


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(BenchEnvCommand, argv, __file__, __doc__)
    markdown = args.markdown is not None
    sections = []
    if args.compile_time:
        runs = compile_times()
        intro = (
            (
                "#### JIT start-up\n\nMeasured by `python -m benchmarks.bench_env --compile-time --markdown` "
                "(two fresh "
                "interpreters with `NUMBA_CACHE_DIR` set to a new empty directory).\n\n"
            )
            if markdown
            else ""
        )
        sections.append(intro + format_compile_times(runs) + "\n")
    results = run_benchmark(args.seconds, args.repeats, max_torque=args.max_torque, threads=tuple(args.threads))
    table = format_table(results, markdown)
    if markdown:
        torque = "default max_torque = 400 N m" if args.max_torque is None else f"max_torque = {args.max_torque:g} N m"
        flag = "" if args.max_torque is None else f" --max-torque {args.max_torque:g}"
        table = (
            f"#### Speed, random actions, {torque}\n\n"
            f"Measured by `python -m benchmarks.bench_env --markdown{flag}` (Python {platform.python_version()}, "
            f"gymnasium {gym.__version__}, numpy {np.__version__}, numba {numba.__version__} "
            f"(threading layer {numba.config.THREADING_LAYER}), {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores; best of {args.repeats} runs of ~{args.seconds:g} s, each alternating with an "
            "Acrobot-v1 run, the ratio taken against those, and the range of the runs' own ratios). Single envs via "
            "`gym.make` with default wrappers and random actions, resetting at episode end; the vector env via "
            '`gym.make_vec(..., vectorization_mode="vector_entry_point")`.\n\n' + table
        )
    sections.append(table)
    text = "\n".join(sections)
    if args.markdown not in (None, "-"):
        print(f"wrote {write(args.markdown, header(command(__file__, argv)) + text)}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
