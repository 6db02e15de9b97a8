"""The one evaluator: an agent on a task list, task by task against the optimal energy J*.

```bash
python -m training.evaluate --agent closed-loop-expert --env RRPassiveElbow-v0 --out r.json   # the env's suite
python -m training.evaluate --agent runs/sac/model.zip --env RRPassiveShoulder-v0 --out sac.json   # any SB3 algorithm
python -m training.evaluate --agent logs/sac/RRPassiveShoulder-v0_1 --out sac.json               # an rl-zoo3 run
python -m training.evaluate --agent my_pkg.policies:policy --env RRPassiveShoulder-v0 --out mine.json  # obs -> action
python -m training.evaluate --agent out/benchmark/agents/RRPassiveShoulder-v0/dagger --env RRPassiveShoulder-v0 \
    --tasks my_tasks.json --out r.json     # a JSON list of {"x0", "xf", "T", "N"} (optionally "J_star")
```

Each task is one episode of the plain env (``gym.make_vec(env_id, vectorization_mode="vector_entry_point")``,
default settings unless ``env_kwargs`` are given, batched over tasks: :func:`training.common.rollout.rollout`);
the agent is reset with the tasks and acts on the raw observations.  An agent made for another env (passive
joint, ``max_torque``) or for tasks of another N (:attr:`training.common.agent.Agent.spec`) is refused with a
``ValueError`` before anything runs.

## Per task (``tasks[i]``)

| key | meaning |
|-----|---------|
| ``task`` | the task dict |
| ``J`` | the energy the agent spent, the env's ``info["energy"]`` at the end of the episode [J] |
| ``J_star`` | the optimum of a cold expert solve on the env's discretisation [J] |
| ``J_ratio``, ``J_regret`` | J / J*, J - J* (reported for every task, aggregated over successful ones only) |
| ``success`` | the env's ``info["success"]`` (every fixed component within its tolerance, no overspeed or failure) |
| ``success_3x``, ``success_10x`` | the same test at 3 and 10 times the tolerances |
| ``final_error`` | x(T) - xf per component (angles wrapped), None for free components |
| ``scaled_error`` | max_i abs(e_i) / tol_i: the tolerance multiple the task would need (inf after overspeed/failure) |
| ``overspeed``, ``integration_failed``, ``steps`` | how the episode ended |

## Aggregate

``n_tasks``; ``success_rate`` (with ``success_rate_ci95``, a 95 % bootstrap interval over the tasks) and
``success_rate_3x`` / ``_10x``; over the tasks that succeed at the env's
tolerances: ``J_ratio`` and ``J_regret`` as ``{median, q25, q75, mean, iqm, min, max}`` (None when nothing succeeds;
a ``J_ratio`` ``min`` below ~0.99 would be an agent beating the optimum: a bug of J*, which is the optimum over
the target's windings of the task the env scores);
``J_ratio_10x`` the same over the tasks that succeed at 10x; ``scaled_error`` ``{median, q25, q75}`` over all
tasks; ``success_vs_tolerance`` (success rate at tolerance multiples 0.1 ... 1000).  A failed task is a failure,
never a low energy: it does not enter the J/J* statistics, and the success rate stands beside them.
``J_ratio_median_ci95`` is a 95 % bootstrap interval of the median J/J*.

## The file

``{"format": 2, "agent": describe(), "env", "tasks": [per task, with its "index" in the suite or file],
"aggregate", "seconds", "provenance": {"versions", "git"}, "created", "suite": {"name", "version", "sha256",
"n", "seed"} (a suite) or "tasks_file": {"path", "sha256", "n"} (a task file)}``; :func:`training.score.score`
turns one or more of them (one per training seed) into a row of the benchmark's table.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from tqdm import tqdm

from rr_env import Task
from training.common.agent import as_task_list
from training.common.cli import check_output_file, fail, interruptible, parse
from training.common.io import atomic_write_text
from training.common.provenance import provenance, settings_hash
from training.common.references import DEFAULT_CACHE, OptimalReference, optimal_references
from training.common.registry import load_agent
from training.common.rollout import rollout
from training.common.spec import EnvSpec, bare_env_id, env_spec
from training.common.stats import bootstrap_ci, iqm, summary_stats
from training.suites import SUITES, default_suite, load_suite

__all__ = ["EvalResult", "evaluate", "evaluate_suite", "aggregate", "TOLERANCE_MULTIPLES", "summary_stats", "iqm",
           "check_agent", "EvaluateCommand", "RESULT_FORMAT"]

RESULT_FORMAT = 2
"""Version of the result file: 2 adds ``index`` per task, the intervals, ``provenance``, ``created``, ``format``."""

TOLERANCE_MULTIPLES = tuple(float(v) for v in np.round(np.logspace(-1, 3, 25), 6))


@dataclass
class EvalResult:
    """What :func:`evaluate` returns; :meth:`to_dict` is the JSON of ``python -m training.evaluate``."""

    agent: dict
    env: str
    tasks: list[dict]
    aggregate: dict
    trajectories: list[dict] | None = None
    """With ``record=True``: per task ``{"x": (N+1, 4), "u": (N,)}`` (states and torques [N m])."""
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    provenance: dict = field(default_factory=provenance)
    """Versions of the packages and the git commit of the code that computed it."""
    created: str = field(default_factory=lambda: time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))

    def to_dict(self) -> dict:
        return {"format": RESULT_FORMAT, "agent": self.agent, "env": self.env, "tasks": self.tasks,
                "aggregate": self.aggregate, "seconds": self.seconds, "provenance": self.provenance,
                "created": self.created, **self.extra}


def _none_if_nan(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def aggregate(rows: Sequence[dict]) -> dict:
    """The aggregate block of a result from its per-task rows (module docstring)."""
    n = len(rows)
    succ = [r for r in rows if r["success"]]
    succ10 = [r for r in rows if r["success_10x"]]
    scaled = np.array([r["scaled_error"] if r["scaled_error"] is not None else math.inf for r in rows])
    curve = [float(np.mean(scaled <= m)) if n else 0.0 for m in TOLERANCE_MULTIPLES]
    fin_scaled = scaled[np.isfinite(scaled)]
    ratios = [r["J_ratio"] for r in succ if r["J_ratio"] is not None]
    return {
        "n_tasks": n,
        "success_rate": len(succ) / n if n else 0.0,
        "success_rate_ci95": list(bootstrap_ci(np.array([r["success"] for r in rows], dtype=float))) if n else None,
        "J_ratio_median_ci95": (list(bootstrap_ci(np.array(ratios), stat=np.median)) if len(ratios) > 1 else None),
        "success_rate_3x": sum(r["success_3x"] for r in rows) / n if n else 0.0,
        "success_rate_10x": len(succ10) / n if n else 0.0,
        "J_ratio": summary_stats([r["J_ratio"] for r in succ]),
        "J_regret": summary_stats([r["J_regret"] for r in succ]),
        "J_ratio_10x": summary_stats([r["J_ratio"] for r in succ10]),
        "scaled_error": summary_stats(list(scaled)) if np.all(np.isfinite(scaled)) else (
            {**(summary_stats(list(fin_scaled)) or {}), "n_nonfinite": int(np.sum(~np.isfinite(scaled)))}),
        "overspeed_rate": sum(r["overspeed"] for r in rows) / n if n else 0.0,
        "J_median_all": summary_stats([r["J"] for r in rows])["median"] if n else None,
        "success_vs_tolerance": {"multiples": list(TOLERANCE_MULTIPLES), "success": curve},
    }


def check_agent(agent: Any, spec: EnvSpec, tasks: Sequence[Task]) -> None:
    """``ValueError`` if ``agent`` (its ``spec``, when it has one) is made for another env than ``spec`` or for
    tasks of another N than ``tasks``'."""
    own = getattr(agent, "spec", None)
    if not isinstance(own, EnvSpec):
        return
    what = f"agent {getattr(agent, 'name', type(agent).__name__)!r}"
    own.require_compatible(spec, what=what, other_what="the env it is evaluated on")
    own.require_tasks([t.N for t in tasks], what=what)


def _run_batch(agent, env_id: str, tasks: list[Task], refs: list, env_kwargs: dict, record: bool):
    agent.provide_references(refs)
    agent.reset(tasks)
    run = rollout(env_id, tasks, lambda o: agent.predict(o, deterministic=True)[0], env_kwargs=env_kwargs,
                  record=record)
    tol = np.array(run.config.tolerances)
    out = []
    for end in run.ends:
        err = end.final_error
        bad = end.overspeed or end.integration_failed
        scaled = end.scaled_error(tol)
        out.append({"J": end.energy, "success": end.success,
                    "success_3x": (not bad) and scaled <= 3.0, "success_10x": (not bad) and scaled <= 10.0,
                    "final_error": [None if math.isnan(v) else float(v) for v in err],
                    "scaled_error": None if bad else scaled, "overspeed": end.overspeed,
                    "integration_failed": end.integration_failed, "steps": end.steps})
    traj = None
    if record:
        traj = [{"x": x, "u": u} for x, u in zip(run.states, run.torques)]
    return out, traj


def evaluate(
    agent,
    env_id: str,
    tasks: Sequence[Task | dict],
    references: Sequence[Any] | None = None,
    *,
    J_star: Sequence[float | None] | None = None,
    cache_dir: Path | str | None = None,
    env_kwargs: dict | None = None,
    batch_size: int = 256,
    record: bool = False,
    progress: bool = False,
) -> EvalResult:
    """Run ``agent`` on every task (one episode each) and compare with J* (module docstring).

    ``references`` (:class:`training.common.references.OptimalReference`, e.g. a suite's) give J* and u*;
    otherwise J* is taken from ``J_star`` where given and else from
    :func:`training.common.references.optimal_references` (cold solves, cached in ``cache_dir``, default
    :data:`training.common.references.DEFAULT_CACHE`).  ``env_kwargs`` are ``gym.make`` settings of the env;
    the agent must be made for it (:func:`check_agent`).
    """
    t0 = time.perf_counter()
    env_id = bare_env_id(env_id)
    tl = as_task_list(list(tasks))
    check_agent(agent, env_spec(env_id, **dict(env_kwargs or {})), tl)
    if references is None:
        given = list(J_star) if J_star is not None else [None] * len(tl)
        if len(given) != len(tl):
            raise ValueError(f"J_star has {len(given)} entries for {len(tl)} tasks")
        need = [t for t, j in zip(tl, given) if j is None]
        solved = iter(optimal_references(need, env_id, DEFAULT_CACHE if cache_dir is None else cache_dir,
                                         progress=progress))
        refs = []
        for t, j in zip(tl, given):
            refs.append(next(solved) if j is None else OptimalReference(t, float(j), np.zeros(0), True, math.nan))
    else:
        refs = list(references)
        if len(refs) != len(tl):
            raise ValueError(f"{len(refs)} references for {len(tl)} tasks")
    rows: list[dict] = []
    trajs: list[dict] = []
    order = sorted(range(len(tl)), key=lambda i: tl[i].N)
    results: dict[int, tuple[dict, dict | None]] = {}
    groups: list[list[int]] = []
    for i in order:
        if groups and tl[groups[-1][0]].N == tl[i].N and len(groups[-1]) < batch_size:
            groups[-1].append(i)
        else:
            groups.append([i])
    bar = tqdm(total=len(tl), unit="task", desc=f"evaluate {getattr(agent, 'name', 'agent')}", disable=not progress)
    for g in groups:
        out, traj = _run_batch(agent, env_id, [tl[i] for i in g], [refs[i] for i in g], dict(env_kwargs or {}), record)
        for j, i in enumerate(g):
            results[i] = (out[j], None if traj is None else traj[j])
        bar.update(len(g))
    bar.close()
    for i, t in enumerate(tl):
        row, traj = results[i]
        js = refs[i].J_star
        ok_ref = bool(refs[i].success) and math.isfinite(js) and js > 0
        row = {"index": i, "task": t.to_dict(), "J": row["J"], "J_star": _none_if_nan(js) if ok_ref else None,
               "J_ratio": row["J"] / js if ok_ref else None, "J_regret": row["J"] - js if ok_ref else None,
               **{k: v for k, v in row.items() if k != "J"}}
        if not ok_ref:
            row["note"] = "no optimal reference (the cold expert solve failed)"
        rows.append(row)
        if traj is not None:
            trajs.append(traj)
    return EvalResult(agent=agent.describe(), env=env_id, tasks=rows, aggregate=aggregate(rows),
                      trajectories=trajs if record else None, seconds=time.perf_counter() - t0)


def evaluate_suite(agent, suite: str, n: int | None = None, *, cache_dir: Path | str | None = None,
                   env_kwargs: dict | None = None, batch_size: int = 256, record: bool = False,
                   progress: bool = False) -> EvalResult:
    """Evaluate ``agent`` on the stored held-out suite ``suite`` (its first ``n`` tasks if given), on the suite's env.

    ``agent`` is an :class:`training.Agent` (``training.load_agent`` makes one of a saved agent, an SB3 model of
    any algorithm, an rl-zoo3 run or any function ``obs -> action``), made for the suite's env: another passive
    joint, ``max_torque`` or N is a ``ValueError`` before anything runs.  Each task is one episode of the plain
    env, batched over tasks (``batch_size`` at a time), with deterministic actions; J* and u* are the suite's
    stored optima (``cache_dir`` only matters for an agent that solves tasks itself).  ``env_kwargs``: other
    ``gym.make`` settings of the env; ``record``: also return the states and torques of every episode;
    ``progress``: a progress bar over the tasks (stderr).

    Returns an :class:`EvalResult`: per task J, J*, J/J*, J - J*, success at 1x / 3x / 10x the env's
    tolerances, the final errors, how the episode ended; the aggregate (success rates with a bootstrap interval,
    J/J* statistics over the successful tasks, success against the tolerance multiple); ``extra["suite"]``: the
    suite's identity (name, version, sha256, n) and seed; the provenance (versions, git commit).
    ``res.to_dict()`` is the JSON of ``python -m training.evaluate``, and :func:`training.score.score` makes a
    benchmark row of it.  The module docstring defines every key.
    """
    s = load_suite(suite, n)
    res = evaluate(agent, s.env_id, list(s.tasks), list(s.references), cache_dir=cache_dir, env_kwargs=env_kwargs,
                   batch_size=batch_size, record=record, progress=progress)
    res.extra["suite"] = {**s.identity, "seed": s.seed}
    return res


def _load_tasks_file(path: str) -> tuple[list[Task], list[float | None]]:
    """The tasks (and J* where given) of a task file; ``ValueError`` naming the file (and the entry) otherwise."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"task file {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"task file {path}: not JSON ({exc})") from None
    if not isinstance(doc, list):
        raise ValueError(f"task file {path}: a task file holds a JSON list of {{'x0', 'xf', 'T', 'N'}} dicts")
    tasks, js = [], []
    for k, d in enumerate(doc):
        if not isinstance(d, dict):
            raise ValueError(f"task file {path}: entry {k} is not a task dict: {d!r}")
        d = dict(d)
        j = d.pop("J_star", None)
        try:
            tasks.append(Task.from_dict(d))
            js.append(None if j is None else float(j))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"task file {path}: entry {k}: {exc}") from None
    return tasks, js


@dataclass(frozen=True)
class EvaluateCommand:
    """``python -m training.evaluate``: an agent on a held-out suite or a task file, against J*."""

    agent: str
    """What to evaluate: a built-in (zero, random, open-loop-expert, closed-loop-expert, resolving-expert), a saved
    agent's directory, a Stable-Baselines3 .zip of any algorithm, an rl-zoo3 run directory
    (logs/ALGO/ENV_N), or module:function (any function obs -> action, or an Agent)."""
    out: str
    """Result JSON (checked writable before the run)."""
    env: str | None = None
    """The env id, RRPassiveElbow-v0 or RRPassiveShoulder-v0 (default: the suite's, else the agent's)."""
    suite: str | None = None
    """A held-out suite, elbow-heldout or shoulder-heldout (default: the env's, unless --tasks)."""
    tasks: str | None = None
    """JSON list of task dicts {x0, xf, T, N} (optionally J_star) instead of a suite."""
    n: int | None = None
    """Only the first n tasks (default: all)."""
    algo: str | None = None
    """The algorithm of an SB3 .zip, e.g. sac (default: read from the zip)."""
    hyperparams: str | None = None
    """The rl-zoo3 YAML an SB3 .zip was trained with (its env_wrapper is replayed; default: none recorded)."""
    cache_dir: str | None = None
    """J* cache (default ~/.cache/rr-underactuated/jstar, or RR_JSTAR_CACHE)."""

    def __post_init__(self) -> None:
        if self.suite is not None and self.tasks is not None:
            raise ValueError("give one of --suite and --tasks, not both")
        if self.suite is not None and self.suite not in SUITES:
            raise ValueError(f"--suite: unknown suite {self.suite!r}; known suites: {', '.join(SUITES)}")
        if self.n is not None and self.n < 1:
            raise ValueError(f"--n must be a positive integer, got {self.n}")


def _tasks_hash(tasks: Sequence[Task]) -> str:
    return settings_hash([t.to_dict() for t in tasks])


def _agent_of(cmd: EvaluateCommand, env: str | None):
    kwargs: dict[str, Any] = {}
    if cmd.agent == "open-loop-expert" and cmd.cache_dir:
        kwargs["cache_dir"] = cmd.cache_dir
    if cmd.algo is not None or cmd.hyperparams is not None:
        if not cmd.agent.endswith(".zip"):
            raise ValueError("--algo and --hyperparams are for an SB3 .zip")
        kwargs.update({k: v for k, v in (("algo", cmd.algo), ("hyperparams", cmd.hyperparams)) if v is not None})
    return load_agent(cmd.agent, env_id=env, **kwargs)


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.evaluate`` (:class:`EvaluateCommand`); bad input (an agent, suite, env or task file
    that is wrong, missing or damaged, an unwritable --out): one ``error:`` line, exit status 2, before the run."""
    cmd = parse(EvaluateCommand, None if argv is None else list(argv), prog="python -m training.evaluate",
                description=__doc__.split("\n\n")[0])
    try:  # everything the run needs, checked before it starts
        out = Path(cmd.out)
        check_output_file(out)
        env = cmd.env if cmd.env is not None else (SUITES[cmd.suite].env_id if cmd.suite else None)
        if env is not None:
            env_spec(env)
        agent = _agent_of(cmd, env)
        env = env or agent.env_id
        spec = env_spec(env)
        suite_name = cmd.suite if cmd.suite is not None or cmd.tasks is not None else default_suite(env)
        if suite_name:
            suite = load_suite(suite_name, cmd.n)
            if suite.env_id != spec.env_id:
                raise ValueError(f"suite {suite_name} is for {suite.env_id}, not {spec.env_id}")
            tasks, js = list(suite.tasks), None
        else:
            tasks, js = _load_tasks_file(cmd.tasks)
            if cmd.n is not None:
                tasks, js = tasks[: cmd.n], js[: cmd.n]
            if not tasks:
                raise ValueError(f"--tasks {cmd.tasks} holds no tasks")
        check_agent(agent, spec, tasks)
    except (ValueError, OSError) as exc:
        return fail(exc)
    if suite_name:
        res = evaluate_suite(agent, suite_name, cmd.n, cache_dir=cmd.cache_dir, progress=True)
    else:
        res = evaluate(agent, env, tasks, J_star=js, cache_dir=cmd.cache_dir, progress=True)
        res.extra["tasks_file"] = {"path": str(cmd.tasks), "sha256": _tasks_hash(tasks), "n": len(tasks)}
    atomic_write_text(out, json.dumps(res.to_dict(), indent=1) + "\n", durable=False)
    ag = res.aggregate
    jr = ag["J_ratio"]
    print(json.dumps({"agent": cmd.agent, "env": res.env, "suite": suite_name or cmd.tasks, "n_tasks": ag["n_tasks"],
                      "success_rate": ag["success_rate"], "success_rate_ci95": ag["success_rate_ci95"],
                      "success_rate_10x": ag["success_rate_10x"],
                      "J_ratio_median": None if jr is None else jr["median"], "out": str(out)}))
    return 0


_main = main  # the old name, kept for one release

if __name__ == "__main__":
    raise SystemExit(main())
