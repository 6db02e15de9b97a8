"""A neural plan, piece by piece, against the precision each piece needs: atlas, coverage, fit, gate, feedback, speed.

    python -m benchmarks.neural_plan --atlas ATLAS --agent AGENT [--compare plan-library=DIR bc=DIR] \
        [--suite elbow-heldout] [--workers 2] [--markdown results/neural_plan_elbow.md]

For the neural plan ``AGENT`` (``python -m training.learners.neural_plan``) fitted to the branch atlas ``ATLAS``
(``python -m training.atlas build``), on every task of the held-out suite (default: the agent's env's):

* **the atlas**: branches, nodes, grid, the build's wall time (from the atlas's own record);
* **its coverage of the suite** (:func:`training.atlas.coverage.coverage`): the share of tasks whose lowest branch
  the atlas holds (it reaches the task's J*), and how far above J* the atlas's best is where it does not;
* **the model** (from the agent's training record): parameters, bytes, plan error on the atlas's held-out points
  (each branch's network at the points where the atlas solved that branch; the policy's plan against the lowest
  branch), the gate's accuracy and the energy of its mistakes;
* **the evaluation** at the env's tolerances (success, 3x and 10x, J/J* and J/J*_tol of the successes), and what
  limits it: the tasks split by *covered* (the atlas holds their lowest branch) and *success*;
* **the plan against the optimum**: each agent's planned torques after ``reset`` against the suite's optimal
  controls (the exact target's optimum, the one J* is), ``||U - u*|| / ||u*||``, for every agent that plans
  (the neural plan, the plan library);
* **speed**: per agent, the median wall time of ``reset`` (one task: the plan and, for the plan agents, the TVLQR
  gains along it) and of one ``predict`` (one observation), on the suite's first tasks, one thread.

``--compare NAME=PATH`` adds agents (a saved agent's directory, e.g. the benchmark's plan library and BC of the
same env) to the evaluation, the plan error and the speed rows.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import rr_env  # noqa: F401
from benchmarks.common import Command, benchmark_command, check_input_dir, check_input_file, parse_command
from benchmarks.report import markdown
from rr_env.cli import fail
from training.atlas.coverage import REACH, coverage
from training.atlas.store import Atlas
from training.common.registry import load_agent, read_agent_json
from training.common.spec import env_spec
from training.evaluate import evaluate
from training.learners.neural_plan.train import evaluate_on_points
from training.suites import SUITES, default_suite, load_suite

LATENCY_TASKS = 20
"""Tasks (the suite's first) each agent's ``reset`` and ``predict`` are timed on."""


@dataclass(frozen=True)
class NeuralPlanCommand(Command):
    """A neural plan, piece by piece, against the precision each piece needs."""

    atlas: str
    """The branch atlas the agent was fitted to (.npz)."""
    agent: str
    """The neural-plan agent's directory."""
    suite: str | None = None
    """The held-out suite (default: the agent's env's)."""
    compare: tuple[str, ...] = field(default_factory=tuple)
    """Other saved agents of the same env as NAME=PATH (e.g. plan-library=DIR bc=DIR)."""
    workers: int = 2
    """Worker processes of the coverage's solves (0: inline)."""

    def __post_init__(self) -> None:
        if self.suite is not None and self.suite not in SUITES:
            raise ValueError(f"--suite: unknown suite {self.suite!r}; known: {sorted(SUITES)}")
        for item in self.compare:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise ValueError(f"--compare takes NAME=PATH items, got {item!r}")
        if self.workers < 0:
            raise ValueError(f"--workers must be >= 0 (0: inline), got {self.workers}")

    def check(self) -> None:
        super().check()
        check_input_file(self.atlas, "--atlas")
        check_input_dir(self.agent, "--agent")
        for item in self.compare:
            check_input_dir(item.partition("=")[2], "--compare")


def plan_error(agent, tasks, references) -> np.ndarray:
    """Per task: ``||U - u*|| / ||u*||`` of the agent's planned torques after ``reset`` against the optimum."""
    agent.reset(list(tasks))
    U = np.array([p.U for p in agent.plans])
    u = np.array([np.asarray(r.u_star, dtype=np.float64) for r in references])
    return np.linalg.norm(U - u, axis=1) / np.linalg.norm(u, axis=1)


def latency(agent, env_id: str, tasks) -> tuple[float, float]:
    """Median wall times [ms] of ``reset`` (one task) and of one ``predict`` (one observation)."""
    env = gym.make(env_id)
    resets, acts = [], []
    for task in tasks:
        obs, _ = env.reset(options={"task": task})
        t0 = time.perf_counter()
        agent.reset([task])
        resets.append(time.perf_counter() - t0)
        done = False
        while not done:
            t0 = time.perf_counter()
            action, _ = agent.predict(obs[None], deterministic=True)
            acts.append(time.perf_counter() - t0)
            obs, _, term, trunc, _ = env.step(action[0])
            done = term or trunc
    env.close()
    return 1e3 * float(np.median(resets)), 1e3 * float(np.median(acts))


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _f(x, fmt: str = ".4f") -> str:
    return "-" if x is None else format(x, fmt)


@benchmark_command
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_command(NeuralPlanCommand, argv, __file__, __doc__)
    try:
        meta = read_agent_json(args.agent)
        env_id = meta["env_id"]
        suite_name = args.suite or default_suite(env_id)
        suite = load_suite(suite_name)
        if suite.env_id != env_id:
            raise ValueError(f"--suite {suite_name} is of {suite.env_id}, the agent of {env_id}")
        atlas = Atlas.load(args.atlas)
        atlas.require_env(env_spec(env_id), what=f"the atlas {args.atlas}", other_what="the suite's env")
        agents = {"neural-plan": load_agent(args.agent, env_id)}
        for item in args.compare:
            name, _, path = item.partition("=")
            agents[name] = load_agent(path, env_id)
    except (ValueError, KeyError, OSError) as exc:
        return fail(exc)
    torch.set_num_threads(1)
    hist_path = Path(args.agent) / "history.json"
    hist = json.loads(hist_path.read_text()) if hist_path.exists() else {}

    cov = coverage(atlas, suite.tasks, [r.J_star for r in suite.references], workers=args.workers)
    covered = cov.ratio <= 1.0 + REACH
    evals = {name: evaluate(a, env_id, suite.tasks, suite.references) for name, a in agents.items()}
    success = np.array([bool(t["success"]) for t in evals["neural-plan"].tasks])

    am, summary = atlas.meta, atlas.summary()
    rounds = am.get("rounds", [])
    unexplained = f"{rounds[-1]['unexplained']} of {rounds[-1]['checked']}" if rounds else "-"
    s = cov.summary()
    q = s["ratio_quantiles"]
    h = evaluate_on_points(agents["neural-plan"].model, atlas)  # with this code's statistics, not the fit's
    bpe, ppe, mis = (
        h.get("branch_plan_error") or {},
        h.get("policy_plan_error") or {},
        h.get("gate_mistakes_energy") or {},
    )
    n = len(suite.tasks)
    lines = [
        f"Neural plan `{args.agent}` on {env_id}: {suite.name} ({n} tasks), the env's tolerances; atlas `{args.atlas}`.",
        "",
        "**The atlas**",
        "",
        "| rounds | branches | checked library tasks unexplained | nodes kept / grown | grid | held-out points | "
        "build wall [s] |",
        "|---|---|---|---|---|---|---|",
        f"| {len(rounds)} | {len(atlas.branches)} | {unexplained} | {summary['kept_nodes']} / {summary['grown_nodes']} | "
        f"{' x '.join(str(g) for g in summary['grid'])} | {summary['heldout_points']} | {_f(am.get('build_s'), '.1f')} |",
        "",
        "**Its coverage of the suite** (covered: the atlas's lowest branch reaches the task's J* to "
        f"{REACH:g} relative)",
        "",
        "| reached | covered | within 0.1 % | within 1 % | J_atlas/J* median / p90 / p99 (reached) |",
        "|---|---|---|---|---|",
        f"| {s['reached']}/{n} | {_pct(s['covered'])} | {_pct(s['within_0.1%'])} | {_pct(s['within_1%'])} | "
        f"{_f(q[0.5])} / {_f(q[0.9], '.3f')} / {_f(q[0.99], '.3g')} |",
        "",
        "**The model** (plan error: relative L2 of the canonical controls on the atlas's held-out points)",
        "",
        "| pieces | parameters | bytes | plan error of each branch's network, median / q90 | "
        "policy's plan error, median / q90 | gate accuracy | J(chosen)/J(lowest) of the gate's mistakes, median "
        "(mistakes onto a branch the atlas did not solve there) | fit wall [s] |",
        "|---|---|---|---|---|---|---|---|",
        f"| {len(hist.get('pieces', []))} | {hist.get('parameters', '-')} | {hist.get('bytes', '-')} | "
        f"{_pct(bpe.get('median'))} / {_pct(bpe.get('q90'))} | {_pct(ppe.get('median'))} / {_pct(ppe.get('q90'))} | "
        f"{_pct(h.get('gate_accuracy'))} | {_f(mis.get('median'), '.2f')} ({mis.get('unknown', '-')} of "
        f"{mis.get('mistakes', '-')}) | {_f(hist.get('wall_s'), '.0f')} |",
        "",
        "**What limits it**: the suite's tasks by coverage and success",
        "",
        "| | success | failure |",
        "|---|---|---|",
        f"| covered | {int(np.sum(covered & success))} | {int(np.sum(covered & ~success))} |",
        f"| not covered | {int(np.sum(~covered & success))} | {int(np.sum(~covered & ~success))} |",
        "",
        "**The agents on the suite** (plan error: the planned torques against the exact target's optimum; speed: "
        f"median of the suite's first {LATENCY_TASKS} tasks, one env, one thread)",
        "",
        "| agent | success | 95 % CI | 3x tol | 10x tol | median J/J* | median J/J*_tol | below J*_tol | "
        "plan error vs the optimum, median / q90 | reset [ms] | predict [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    first = suite.tasks[:LATENCY_TASKS]
    for name, agent in agents.items():
        a = evals[name].aggregate
        ci = a["success_rate_ci95"]
        err = "-"
        if hasattr(agent, "plans"):
            e = plan_error(agent, suite.tasks, suite.references)
            err = f"{100 * np.median(e):.2f} % / {100 * np.quantile(e, 0.9):.1f} %"
        reset_ms, act_ms = latency(agent, env_id, first)
        lines.append(
            f"| {name} | {_pct(a['success_rate'])} | [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] | {_pct(a['success_rate_3x'])} | {_pct(a['success_rate_10x'])} | "
            f"{_f((a.get('J_ratio_exact') or {}).get('median'))} | {_f((a.get('J_ratio') or {}).get('median'))} | "
            f"{a.get('below_optimum', '-')} | {err} | {reset_ms:.2f} | {act_ms:.3f} |"
        )
    with markdown(args.markdown, __file__, argv):
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
