"""The one evaluator: an agent on a task list, task by task against the optimal energy J*_tol of the task the env scores.

```bash
python -m training.evaluate --agent closed-loop-expert --env RRPassiveElbow-v0 --out r.json   # the env's suite
python -m training.evaluate --agent runs/sac --out sac.json          # training.save_sb3_agent(model, "runs/sac")
python -m training.evaluate --agent sac.zip --env RRPassiveShoulder-v0 --action-scale 0.05 --out sac.json  # a bare zip
python -m training.evaluate --agent logs/sac/RRPassiveShoulder-v0_1 --out sac.json               # an rl-zoo3 run
python -m training.evaluate --agent my_pkg.policies:policy --env RRPassiveShoulder-v0 --out mine.json  # obs -> action
python -m training.evaluate --agent out/benchmark/agents/RRPassiveShoulder-v0/dagger --env RRPassiveShoulder-v0 \
    --tasks my_tasks.json --out r.json     # a JSON list of {"x0", "xf", "T", "N"} (optionally "J_star", "J_star_tol")
```

Each task is one episode of the plain env (``gym.make_vec(env_id, vectorization_mode="vector_entry_point")``,
default settings unless ``env_kwargs`` are given, batched over tasks: :func:`training.common.rollout.rollout`);
the agent is reset with the tasks and acts on the raw observations.  An agent made for another env (passive
joint, ``max_torque``, arm ``ArmParams``, the other env settings) or for other tasks (another N, a T outside its
range: :attr:`training.common.agent.Agent.spec`) is refused with a ``ValueError`` naming the setting before
anything runs, unless ``allow_mismatch`` (``--allow-mismatch``): then the differences are the file's
``"mismatch"`` and :func:`training.score.benchmark_row` refuses the file.  The agent's actions must be ``(n, 1)`` or
``(n,)`` finite real numbers: anything else stops the run with one
:class:`training.common.agent.AgentOutputError` naming the agent, the task and the step, whose ``partial`` holds
the tasks finished before (the command line saves them as ``OUT.partial.json``, :func:`partial_path`, and says
so).  Actions beyond [-1, 1] are clipped, and counted.

## Per task (``tasks[i]``)

| key | meaning |
|-----|---------|
| ``task`` | the task dict |
| ``J`` | the energy the agent spent, the env's ``info["energy"]`` at the end of the episode [J] |
| ``J_star_tol`` | the optimum of the task the env scores: the least energy of any motion ending within the env's tolerances of the target (:mod:`training.common.references`) [J] |
| ``J_ratio``, ``J_regret`` | J / J*_tol, J - J*_tol [J]: how far the agent is from optimal (reported for every task, aggregated over successful ones only; ``J_ratio`` is None where J*_tol = 0) |
| ``J_star`` | the optimum of reaching the target exactly, on the env's discretisation [J] |
| ``J_ratio_exact``, ``J_regret_exact`` | J / J*, J - J*: against the exact target's optimum (an agent landing short of the target can be far below 1) |
| ``success`` | the env's ``info["success"]`` (every fixed component within its tolerance, no overspeed or failure) |
| ``success_3x``, ``success_10x`` | the same test at 3 and 10 times the tolerances |
| ``final_error`` | x(T) - xf per component (angles wrapped), None for free components |
| ``scaled_error`` | max_i abs(e_i) / tol_i: the tolerance multiple the task would need (inf after overspeed/failure) |
| ``overspeed``, ``integration_failed``, ``steps`` | how the episode ended |
| ``clipped_steps`` | control steps at which the agent's action lay beyond [-1, 1] and was clipped |

## Aggregate

``n_tasks``; ``success_rate`` (with ``success_rate_ci95``, a 95 % bootstrap interval over the tasks) and
``success_rate_3x`` / ``_10x``; over the tasks that succeed at the env's
tolerances: ``J_ratio``, ``J_regret`` and ``J_ratio_exact`` as ``{median, q25, q75, mean, iqm, min, max}`` (None
when nothing succeeds); ``below_optimum``: the successful tasks with J / J*_tol below ``1 - BELOW_OPTIMUM`` (an agent
beating the optimum of the task the env scores: a wrong J*_tol, never expected; the box's margin is 1e-8);
``J_ratio_10x`` the same over the tasks that succeed at 10x; ``scaled_error`` ``{median, q25, q75}`` over all
tasks; ``success_vs_tolerance`` (success rate at tolerance multiples 0.1 ... 1000).  A failed task is a failure,
never a low energy: it does not enter the J/J*_tol statistics, and the success rate stands beside them.
``J_ratio_median_ci95`` is a 95 % bootstrap interval of the median J/J*_tol.  Where J*_tol is small (a task the
box makes almost free) the ratio is extreme; the regret J - J*_tol [J] beside it says how much energy that is.
``clipped_steps`` (the tasks' total) and ``clipped_task_rate`` (the fraction of tasks with a clipped step).

## The file

``{"format": 2, "agent": describe(), "env", "tasks": [per task, with its "index" in the suite or file],
"aggregate", "seconds", "provenance": {"versions", "git"}, "created", "suite": {"name", "version", "sha256",
"n", "seed"} (a suite) or "tasks_file": {"path", "sha256", "n"} (a task file)}``, with ``"mismatch"`` (a list of
what differed) only if the run was allowed one, and ``"partial": {"error", "finished", "of"}`` only in a partial
file.  ``agent`` holds the agent's ``spec`` (what it is made for), ``files`` (``{"path", "sha256", "n_files"}``
of what it was loaded from: the sha256 of a single file such as a ``.zip``; for a directory, the sha256 of its
manifest, one line ``"<sha256 of the file>  <relative path>\n"`` per file in path order, hidden files left out)
and, for an ``agent.json`` of an earlier release, ``spec_assumed``.  :func:`training.score.benchmark_row` turns one or
more of them (one per training seed) into a row of the benchmark's table.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rr_env import Task
from rr_env.cli import check_output_file, fail, interruptible, parse
from training.common.agent import Agent, AgentOutputError, as_task_list, check_actions
from training.common.io import atomic_write_text
from training.common.provenance import provenance, settings_hash
from training.common.references import BELOW_OPTIMUM, DEFAULT_CACHE, OptimalReference, optimal_references
from training.common.registry import entry_point_like, load_agent, resolve_entry_point
from training.common.rollout import EpisodeEnd, rollout
from training.common.spec import EnvSpec, bare_env_id, env_config, env_spec
from training.common.stats import bootstrap_ci, iqm, summary_stats
from training.suites import SUITES, default_suite, load_suite

__all__ = [
    "EvalResult",
    "evaluate",
    "evaluate_suite",
    "aggregate",
    "TOLERANCE_MULTIPLES",
    "summary_stats",
    "iqm",
    "check_agent",
    "EvaluateCommand",
    "RESULT_FORMAT",
    "AgentOutputError",
    "partial_path",
    "optimum_fields",
    "episode_fields",
]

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
        return {
            "format": RESULT_FORMAT,
            "agent": self.agent,
            "env": self.env,
            "tasks": self.tasks,
            "aggregate": self.aggregate,
            "seconds": self.seconds,
            "provenance": self.provenance,
            "created": self.created,
            **self.extra,
        }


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
        "J_ratio_exact": summary_stats([r.get("J_ratio_exact") for r in succ]),
        "below_optimum": sum(1 for r in succ if r.get("J_ratio") is not None and r["J_ratio"] < 1.0 - BELOW_OPTIMUM),
        "J_ratio_10x": summary_stats([r["J_ratio"] for r in succ10]),
        "scaled_error": summary_stats(list(scaled))
        if np.all(np.isfinite(scaled))
        else ({**(summary_stats(list(fin_scaled)) or {}), "n_nonfinite": int(np.sum(~np.isfinite(scaled)))}),
        "overspeed_rate": sum(r["overspeed"] for r in rows) / n if n else 0.0,
        "J_median_all": summary_stats([r["J"] for r in rows])["median"] if n else None,
        "success_vs_tolerance": {"multiples": list(TOLERANCE_MULTIPLES), "success": curve},
        "clipped_steps": int(sum(r.get("clipped_steps") or 0 for r in rows)),
        "clipped_task_rate": sum(bool(r.get("clipped_steps")) for r in rows) / n if n else 0.0,
    }


def optimum_fields(J: float, ref: Any) -> dict:
    """A task row's fields of its optima (``ref``: an :class:`OptimalReference` or anything with ``J_star``,
    ``J_star_tol`` and ``success``): J*, J*_tol, the ratios and regrets (module docstring)."""
    js = float(ref.J_star)
    jt = None if ref.J_star_tol is None else float(ref.J_star_tol)
    ok = bool(ref.success) and math.isfinite(js) and js > 0
    ok_tol = ok and jt is not None and math.isfinite(jt) and jt >= 0
    out = {
        "J_star": js if ok else None,
        "J_star_tol": jt if ok_tol else None,
        "J_ratio": (J / jt if jt > 0 else None) if ok_tol else None,
        "J_regret": J - jt if ok_tol else None,
        "J_ratio_exact": J / js if ok else None,
        "J_regret_exact": J - js if ok else None,
    }
    if not ok:
        out["note"] = "no optimal reference (the cold expert solve failed)"
    elif not ok_tol:
        out["note"] = "no tolerance optimum J*_tol (its box solve failed): J_ratio is None"
    elif jt == 0:
        out["note"] = "J*_tol = 0 (the zero-torque motion ends in the box): J_ratio is None, J_regret = J"
    return out


def episode_fields(end: EpisodeEnd, tolerances: Sequence[float], clipped_steps: int) -> dict:
    """A task row's fields of how its episode ended (module docstring): J, success at 1x / 3x / 10x the
    ``tolerances``, the final and scaled errors, overspeed, failure, steps and clipped steps."""
    bad = end.overspeed or end.integration_failed
    scaled = end.scaled_error(np.asarray(tolerances, dtype=np.float64))
    return {
        "J": end.energy,
        "success": end.success,
        "success_3x": (not bad) and scaled <= 3.0,
        "success_10x": (not bad) and scaled <= 10.0,
        "final_error": [None if math.isnan(v) else float(v) for v in end.final_error],
        "scaled_error": None if bad else scaled,
        "overspeed": end.overspeed,
        "integration_failed": end.integration_failed,
        "steps": end.steps,
        "clipped_steps": int(clipped_steps),
    }


_ALLOW = "allow_mismatch=True (--allow-mismatch) evaluates it anyway, recorded in the result"


def check_agent(agent: Any, spec: EnvSpec, tasks: Sequence[Task], *, allow_mismatch: bool = False) -> list[str]:
    """``ValueError`` if ``agent`` (its ``spec``, when it has one) is made for another env than ``spec`` (passive
    joint, ``max_torque``, arm, other env settings) or for other tasks than ``tasks`` (their N, a T outside its
    range), naming the settings.  With ``allow_mismatch``, the differences are returned instead (empty: none)."""
    own = getattr(agent, "spec", None)
    if not isinstance(own, EnvSpec):
        return []
    what = f"agent {getattr(agent, 'name', type(agent).__name__)!r}"
    env, diff = spec.env_only(), own.env_only().mismatch(spec.env_only())
    if diff and not allow_mismatch:
        raise ValueError(
            f"{what} is for {own.describe()} but the env it is evaluated on is {env.describe()}: "
            f"{'; '.join(diff)} differ ({_ALLOW})"
        )
    tdiff = own.tasks_mismatch(tasks)
    if tdiff and not allow_mismatch:
        raise ValueError(f"{what} is made for {own.describe()}, not for {'; '.join(tdiff)} ({_ALLOW})")
    return diff + tdiff


def _run_batch(agent, env_id: str, tasks: list[Task], refs: list, env_kwargs: dict, record: bool):
    agent.provide_references(refs)
    agent.reset(tasks)
    n = len(tasks)
    state = {"step": 0, "clipped": np.zeros(n, dtype=bool)}
    clipped_steps = np.zeros(n, dtype=np.int64)
    what = f"{type(agent).__name__}.predict"

    def act(o: np.ndarray) -> np.ndarray:
        try:
            a = check_actions(agent.predict(o, deterministic=True)[0], n, what=what)
        except AgentOutputError as exc:
            exc.step = state["step"]
            raise
        state["step"] += 1
        c = getattr(agent, "last_clipped", None)
        state["clipped"] = c if isinstance(c, np.ndarray) and c.shape == (n,) else np.abs(a[:, 0]) > 1.0
        return np.clip(a, -1.0, 1.0)

    def on_step(_o: np.ndarray, _a: np.ndarray, active: np.ndarray) -> None:
        clipped_steps[active & state["clipped"]] += 1

    run = rollout(env_id, tasks, act, env_kwargs=env_kwargs, record=record, on_step=on_step)
    out = [
        episode_fields(end, run.config.tolerances, clipped) for end, clipped in zip(run.ends, clipped_steps.tolist())
    ]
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
    J_star_tol: Sequence[float | None] | None = None,
    cache_dir: Path | str | None = None,
    env_kwargs: dict | None = None,
    batch_size: int = 256,
    record: bool = False,
    progress: bool = False,
    allow_mismatch: bool = False,
) -> EvalResult:
    """Run ``agent`` on every task (one episode each) and compare with J* (module docstring).

    ``references`` (:class:`training.common.references.OptimalReference`, e.g. a suite's) give J*, J*_tol and u*;
    otherwise J* and J*_tol are taken from ``J_star`` / ``J_star_tol`` where given and else from
    :func:`training.common.references.optimal_references` (cold solves of the registered env's default arm and
    discretisation for the env's tolerances, cached in ``cache_dir``, default
    :data:`training.common.references.DEFAULT_CACHE`; an env of other dynamics needs ``J_star`` and ``J_star_tol``).
    References whose J*_tol is of another tolerance box than the env's are a ``ValueError``.  ``env_kwargs`` are
    ``gym.make`` settings of the env; the agent must be made for it and for the tasks (:func:`check_agent`),
    unless ``allow_mismatch``: then the differences are recorded in ``extra["mismatch"]`` (and
    :func:`training.score.benchmark_row` refuses the result).

    An agent's output that is not ``(n, 1)`` / ``(n,)`` finite real numbers stops the run with an
    :class:`AgentOutputError` naming the agent, the task and the step; its ``partial`` is the result of the tasks
    finished before (``extra["partial"]`` says so).
    """
    t0 = time.perf_counter()
    env_id = bare_env_id(env_id)
    tl = as_task_list(list(tasks))
    env = env_spec(env_id, **dict(env_kwargs or {}))
    mismatch = check_agent(agent, env, tl, allow_mismatch=allow_mismatch)
    tolerances = tuple(float(v) for v in env_config(env_id, **dict(env_kwargs or {})).tolerances)
    if references is None:
        given = list(J_star) if J_star is not None else [None] * len(tl)
        given_tol = list(J_star_tol) if J_star_tol is not None else [None] * len(tl)
        for what, v in (("J_star", given), ("J_star_tol", given_tol)):
            if len(v) != len(tl):
                raise ValueError(f"{what} has {len(v)} entries for {len(tl)} tasks")
        need = [t for t, j, jt in zip(tl, given, given_tol) if j is None or jt is None]
        other = env.reference_mismatch() if need else []
        if other:
            raise ValueError(
                f"the expert's optima J* and J*_tol are of {env.env_id}'s default arm and "
                f"discretisation, the env asked for differs ({'; '.join(other)}): give J_star and "
                "J_star_tol for every task"
            )
        solved = iter(
            optimal_references(
                need,
                env_id,
                DEFAULT_CACHE if cache_dir is None else cache_dir,
                progress=progress,
                env_kwargs=env_kwargs,
            )
        )
        refs = []
        for t, j, jt in zip(tl, given, given_tol):
            ref = (
                next(solved)
                if j is None or jt is None
                else OptimalReference(
                    t, float(j), np.zeros(0), True, math.nan, J_star_tol=float(jt), tolerances=tolerances
                )
            )
            if j is not None or jt is not None:  # the task file's own optima replace the solved ones
                ref = dataclasses.replace(
                    ref,
                    J_star=ref.J_star if j is None else float(j),
                    J_star_tol=ref.J_star_tol if jt is None else float(jt),
                )
            refs.append(ref)
    else:
        refs = list(references)
        if len(refs) != len(tl):
            raise ValueError(f"{len(refs)} references for {len(tl)} tasks")
    for r in refs:
        if r.tolerances is not None and tuple(r.tolerances) != tolerances:
            raise ValueError(
                f"the optimal references' J*_tol is the optimum of the tolerance box +-{r.tolerances}, "
                f"the env's tolerances are +-{tolerances}: evaluate on the env the references are of "
                "(a suite is of its env's default settings)"
            )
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
    error: AgentOutputError | None = None
    for g in groups:
        try:
            out, traj = _run_batch(
                agent, env_id, [tl[i] for i in g], [refs[i] for i in g], dict(env_kwargs or {}), record
            )
        except AgentOutputError as exc:
            error = _located(exc, agent, g, len(results))
            break
        for j, i in enumerate(g):
            results[i] = (out[j], None if traj is None else traj[j])
        bar.update(len(g))
    bar.close()
    for i, t in enumerate(tl):
        if i not in results:  # not run: an agent's output stopped the run before
            continue
        row, traj = results[i]
        rows.append(
            {
                "index": i,
                "task": t.to_dict(),
                "J": row["J"],
                **optimum_fields(row["J"], refs[i]),
                **{k: v for k, v in row.items() if k != "J"},
            }
        )
        if traj is not None:
            trajs.append(traj)
    res = EvalResult(
        agent=agent.describe(),
        env=env_id,
        tasks=rows,
        aggregate=aggregate(rows),
        trajectories=trajs if record else None,
        seconds=time.perf_counter() - t0,
    )
    if mismatch:
        res.extra["mismatch"] = mismatch
    if error is not None:
        res.extra["partial"] = {"error": str(error), "finished": len(rows), "of": len(tl)}
        error.partial = res
        raise error
    return res


def _located(exc: AgentOutputError, agent: Any, batch: list[int], finished: int) -> AgentOutputError:
    """``exc`` (of a batch of the tasks ``batch``) as one error naming the agent, the task and the step."""
    name = str(getattr(agent, "name", type(agent).__name__))
    rows = exc.rows or []
    task = batch[rows[0]] if rows and rows[0] < len(batch) else batch[0]
    where = f"task {task}" if rows or len(batch) == 1 else f"task {task} (the first of a batch of {len(batch)})"
    msg = (
        f"agent {name!r} on {where} at step {exc.step}: {exc}; the run stopped, the {finished} tasks finished "
        f"before are the error's partial result"
    )
    return AgentOutputError(msg, rows=exc.rows, agent=name, task=task, step=exc.step)


def partial_path(out: str | Path) -> Path:
    """Where ``python -m training.evaluate --out OUT`` saves the tasks finished before an agent's output stopped
    the run: ``OUT`` with ``.partial`` before its suffix (``r.json`` -> ``r.partial.json``)."""
    p = Path(out)
    return p.with_name(f"{p.stem}.partial{p.suffix or '.json'}")


def evaluate_suite(
    agent,
    suite: str,
    n: int | None = None,
    *,
    cache_dir: Path | str | None = None,
    env_kwargs: dict | None = None,
    batch_size: int = 256,
    record: bool = False,
    progress: bool = False,
    allow_mismatch: bool = False,
) -> EvalResult:
    """Evaluate ``agent`` on the stored held-out suite ``suite`` (its first ``n`` tasks if given), on the suite's env.

    ``agent`` is an :class:`training.Agent` (``training.load_agent`` makes one of a saved agent, an SB3 model of
    any algorithm, an rl-zoo3 run or any function ``obs -> action``), made for the suite's env: another passive
    joint, ``max_torque``, arm, other env settings, N or a T outside its range is a ``ValueError`` before anything
    runs (unless ``allow_mismatch``: recorded in ``extra["mismatch"]``); an env whose arm, discretisation or
    tolerances are not those of the suite's stored optima is refused too.  Each task is one episode of the plain
    env, batched over tasks (``batch_size`` at a time), with deterministic actions; J* and u* are the suite's
    stored optima (``cache_dir`` only matters for an agent that solves tasks itself).  ``env_kwargs``: other
    ``gym.make`` settings of the env; ``record``: also return the states and torques of every episode;
    ``progress``: a progress bar over the tasks (stderr).

    Returns an :class:`EvalResult`: per task J, J*_tol, J/J*_tol, J - J*_tol, J* and J/J*, success at 1x / 3x /
    10x the env's tolerances, the final errors, how the episode ended; the aggregate (success rates with a bootstrap interval,
    J/J*_tol statistics over the successful tasks, success against the tolerance multiple); ``extra["suite"]``: the
    suite's identity (name, version, sha256, n) and seed; the provenance (versions, git commit).
    ``res.to_dict()`` is the JSON of ``python -m training.evaluate``, and :func:`training.score.benchmark_row` makes a
    benchmark row of it.  The module docstring defines every key.
    """
    s = load_suite(suite, n)
    other = env_spec(s.env_id, **dict(env_kwargs or {})).reference_mismatch(tolerances=True)
    if other:
        raise ValueError(
            f"suite {suite}'s stored optima are of {s.env_id}'s default arm, discretisation and "
            f"tolerances; the env asked for differs: {'; '.join(other)}"
        )
    try:
        res = evaluate(
            agent,
            s.env_id,
            list(s.tasks),
            list(s.references),
            cache_dir=cache_dir,
            env_kwargs=env_kwargs,
            batch_size=batch_size,
            record=record,
            progress=progress,
            allow_mismatch=allow_mismatch,
        )
    except AgentOutputError as exc:
        exc.partial.extra["suite"] = {**s.identity, "seed": s.seed}
        raise
    res.extra["suite"] = {**s.identity, "seed": s.seed}
    return res


def _load_tasks_file(path: str) -> tuple[list[Task], list[float | None], list[float | None]]:
    """The tasks (and J*, J*_tol where given) of a task file; ``ValueError`` naming the file (and the entry)
    otherwise."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"task file {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"task file {path}: not JSON ({exc})") from None
    if not isinstance(doc, list):
        raise ValueError(f"task file {path}: a task file holds a JSON list of {{'x0', 'xf', 'T', 'N'}} dicts")
    tasks, js, jts = [], [], []
    for k, d in enumerate(doc):
        if not isinstance(d, dict):
            raise ValueError(f"task file {path}: entry {k} is not a task dict: {d!r}")
        d = dict(d)
        j = d.pop("J_star", None)
        jt = d.pop("J_star_tol", None)
        try:
            tasks.append(Task.from_dict(d))
            js.append(None if j is None else float(j))
            jts.append(None if jt is None else float(jt))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"task file {path}: entry {k}: {exc}") from None
    return tasks, js, jts


@dataclass(frozen=True)
class EvaluateCommand:
    """``python -m training.evaluate``: an agent on a held-out suite or a task file, against the optimum J*_tol."""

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
    """The rl-zoo3 YAML a bare SB3 .zip was trained with (its env_wrapper and env_kwargs are replayed)."""
    plain_env: bool = False
    """Your word that a bare SB3 .zip was trained on gym.make(ENV) itself: no wrappers (raw observations, action
    scale 1), the env's default settings and tasks (a bare .zip records no pipeline, so one of --plain-env,
    --action-scale, --hyperparams is needed)."""
    action_scale: float | None = None
    """A bare SB3 .zip was trained behind training.wrappers.ActionScale(scale=S) on the raw observations."""
    vecnormalize: str | None = None
    """The VecNormalize.save file of a bare SB3 .zip (default: vec_normalize.pkl, vecnormalize.pkl or
    <stem>_vecnormalize.pkl beside it)."""
    unbatched: bool = False
    """A module:function agent takes one observation (18,) per call and returns one action (default: a batch
    (n, 18) -> (n, 1))."""
    allow_mismatch: bool = False
    """Evaluate an agent on an env or tasks it was not made for (another arm, torque limit, N, T range): the
    differences are recorded in the result, and training.score refuses it."""
    cache_dir: str | None = None
    """J* cache (default ~/.cache/rr-underactuated/jstar, or RR_JSTAR_CACHE)."""

    def __post_init__(self) -> None:
        if self.suite is not None and self.tasks is not None:
            raise ValueError("give one of --suite and --tasks, not both")
        if self.suite is not None and self.suite not in SUITES:
            raise ValueError(f"--suite: unknown suite {self.suite!r}; known suites: {', '.join(SUITES)}")
        if self.n is not None and self.n < 1:
            raise ValueError(f"--n must be a positive integer, got {self.n}")
        if self.action_scale is not None and not (math.isfinite(self.action_scale) and 0 < self.action_scale <= 1):
            raise ValueError(f"--action-scale must be in (0, 1], got {self.action_scale}")


def _tasks_hash(tasks: Sequence[Task]) -> str:
    return settings_hash([t.to_dict() for t in tasks])


_ZIP_FLAGS = ("algo", "hyperparams", "plain_env", "action_scale", "vecnormalize")
"""The flags of a bare SB3 .zip (:func:`training.agents.sb3.load_sb3_zip`'s keyword arguments)."""


def _agent_of(cmd: EvaluateCommand, env: str | None):
    kwargs: dict[str, Any] = {}
    if cmd.agent == "open-loop-expert" and cmd.cache_dir:
        kwargs["cache_dir"] = cmd.cache_dir
    given = {k: getattr(cmd, k) for k in _ZIP_FLAGS if getattr(cmd, k) not in (None, False)}
    if given:
        if not cmd.agent.endswith(".zip"):
            flags = ", ".join("--" + k.replace("_", "-") for k in given)
            raise ValueError(
                f"{flags}: for a bare SB3 .zip, not {cmd.agent!r} (a saved agent's directory and an "
                f"rl-zoo3 run record their pipeline)"
            )
        kwargs.update(given)
    if cmd.unbatched:
        obj = None
        if entry_point_like(cmd.agent):
            try:
                obj = resolve_entry_point(cmd.agent)
            except (ImportError, AttributeError) as exc:
                raise ValueError(f"cannot import the agent {cmd.agent!r}: {type(exc).__name__}: {exc}") from None
        if obj is None or isinstance(obj, (type, Agent)) or hasattr(obj, "predict") or not callable(obj):
            raise ValueError(
                f"--unbatched is for a module:function agent (a function of one observation), not {cmd.agent!r}"
            )
        kwargs["batched"] = False
    return load_agent(cmd.agent, env_id=env, **kwargs)


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.evaluate`` (:class:`EvaluateCommand`); bad input (an agent, suite, env or task file
    that is wrong, missing or damaged, an unwritable --out): one ``error:`` line, exit status 2, before the run."""
    cmd = parse(
        EvaluateCommand,
        None if argv is None else list(argv),
        prog="python -m training.evaluate",
        description=__doc__.split("\n\n")[0],
    )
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
            tasks, js, jts = list(suite.tasks), None, None
        else:
            tasks, js, jts = _load_tasks_file(cmd.tasks)
            if cmd.n is not None:
                tasks, js, jts = tasks[: cmd.n], js[: cmd.n], jts[: cmd.n]
            if not tasks:
                raise ValueError(f"--tasks {cmd.tasks} holds no tasks")
        check_agent(agent, spec, tasks, allow_mismatch=cmd.allow_mismatch)
        check_output_file(partial_path(out))
    except (ValueError, OSError) as exc:
        return fail(exc)
    where = (
        {"tasks_file": {"path": str(cmd.tasks), "sha256": _tasks_hash(tasks), "n": len(tasks)}}
        if not suite_name
        else {}
    )
    try:
        if suite_name:
            res = evaluate_suite(
                agent, suite_name, cmd.n, cache_dir=cmd.cache_dir, progress=True, allow_mismatch=cmd.allow_mismatch
            )
        else:
            res = evaluate(
                agent,
                env,
                tasks,
                J_star=js,
                J_star_tol=jts,
                cache_dir=cmd.cache_dir,
                progress=True,
                allow_mismatch=cmd.allow_mismatch,
            )
    except AgentOutputError as exc:  # the agent's output stopped the run: keep what finished, say where
        part = exc.partial
        part.extra.update(where)
        path = partial_path(out)
        atomic_write_text(path, json.dumps(part.to_dict(), indent=1) + "\n", durable=False)
        return fail(f"{exc}, saved in {path}")
    res.extra.update(where)
    atomic_write_text(out, json.dumps(res.to_dict(), indent=1) + "\n", durable=False)
    partial_path(out).unlink(missing_ok=True)  # an earlier run's partial result is not this one's
    ag = res.aggregate
    jr = ag["J_ratio"]
    print(
        json.dumps(
            {
                "agent": cmd.agent,
                "env": res.env,
                "suite": suite_name or cmd.tasks,
                "n_tasks": ag["n_tasks"],
                "success_rate": ag["success_rate"],
                "success_rate_ci95": ag["success_rate_ci95"],
                "success_rate_10x": ag["success_rate_10x"],
                "J_ratio_median": None if jr is None else jr["median"],
                "below_optimum": ag["below_optimum"],
                "out": str(out),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
