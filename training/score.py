"""An evaluation as a row of the benchmark's table: success rates with bootstrap intervals, J/J*, provenance.

```bash
python -m training.evaluate --agent runs/sac --suite shoulder-heldout --out sac.json    # a saved agent's directory
python -m training.score sac.json --name sac                                   # the row, as the benchmark's table
python -m training.score sac-s0.json sac-s1.json sac-s2.json --name sac --benchmark out/benchmark   # beside its rows
```

```python
from training.score import benchmark_row
s = benchmark_row(["sac-s0.json", "sac-s1.json"], name="sac")  # one evaluation file per training seed
s.row["success_rate"]["ci95"], s.markdown                 # the row (as results.json's), its table line
```

:func:`benchmark_row` reads evaluation files of :func:`training.evaluate.evaluate_suite` (``python -m training.evaluate``,
or the benchmark's ``OUT/eval/<env>/<agent>.json``): one per training seed of the same agent, all on the same
suite (name, version, sha256, tasks) and env, of one agent (one name and kind), each a distinct seed (the same
file or evaluation twice, two of one recorded seed or of the same agent files, two of the same agent without a
seed, an evaluation allowed a mismatch or a partial one: ``ValueError``).  The row is :func:`summarise`'s, the
benchmark's own statistics (the same function makes the benchmark's rows): success rate at 1x, 3x and 10x the
env's tolerances with 95 % intervals of a two-level bootstrap (seeds, then tasks), J/J*_tol over the successful
tasks (median, quartiles, IQM, min, an interval of the median), J - J*_tol, J/J* (the exact target's optimum),
``below_optimum`` (successful tasks below J*_tol: a wrong reference, never expected), the final errors, the
training seed and budget where the file records them (a benchmark job's; else the agent's own record: an SB3 zip's
``seed``, ``num_timesteps`` and wall time, a saved agent's ``seed``, ``samples`` and ``wall_s``), and
``provenance``: the suite's identity and each evaluation's versions, git commit, time, the agent's files (sha256)
and, for an agent saved by an earlier release, what was assumed of its spec.  ``--benchmark OUT`` adds the row to
the table of a benchmark run (``OUT/results.json``), refusing an evaluation on another suite than the benchmark's.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rr_env.cli import check_output_file, fail, interruptible, parse
from training.common.io import atomic_write_text, read_json
from training.common.provenance import settings_hash
from training.common.references import BELOW_OPTIMUM
from training.common.stats import bootstrap_ci, iqm, summary_stats

__all__ = ["Score", "benchmark_row", "summarise", "render_table", "read_evaluation", "ScoreCommand", "TABLE_HEAD"]

TABLE_HEAD = (
    "| env | agent | seeds | success | 95 % CI | 3x tol | 10x tol | median J/J*_tol [q25, q75] | IQM J/J*_tol "
    "| min J/J*_tol | median J - J*_tol [J] | median J/J* | median error / tol | train samples | train wall [s] |"
)
"""The columns (``docs/benchmark.md``): J*_tol is the optimum of the task the env scores (the least energy over its
tolerance box), J* the exact target's; the ratios are over the successful tasks."""


def read_evaluation(path: str | Path) -> dict:
    """An evaluation file's document; ``ValueError`` naming the file if it is missing, damaged or not one."""
    p = Path(path)
    doc = read_json(p)
    if not isinstance(doc, dict) or not isinstance(doc.get("tasks"), list) or "env" not in doc:
        raise ValueError(f"{p}: not an evaluation file of training.evaluate (no 'env' and 'tasks')")
    if not doc["tasks"]:
        raise ValueError(f"{p}: an evaluation of no tasks")
    return doc


def _final_error_median(docs: list[dict]) -> list[float | None]:
    out = []
    for i in range(4):
        v = [
            abs(t["final_error"][i])
            for d in docs
            for t in d["tasks"]
            if t["final_error"][i] is not None and not t["overspeed"] and not t["integration_failed"]
        ]
        out.append(float(np.median(v)) if v else None)
    return out


def _job(d: dict) -> dict:
    return d.get("job") or {}


def _agent_budget(d: dict) -> dict:
    """The training budget an evaluation's agent records (an SB3 zip's ``timesteps`` and ``wall_s``, a saved
    agent's ``samples``), where no benchmark job records one."""
    a = d.get("agent") or {}
    samples = a.get("samples", a.get("timesteps"))
    return {k: v for k, v in (("samples", samples), ("wall_s", a.get("wall_s"))) if v is not None}


def _provenance(docs: list[dict]) -> dict:
    suite = docs[0].get("suite")
    runs = [
        {
            "git": (d.get("provenance") or {}).get("git"),
            "versions": (d.get("provenance") or {}).get("versions"),
            "created": d.get("created"),
            **{k: (d.get("agent") or {})[k] for k in ("files", "spec_assumed") if k in (d.get("agent") or {})},
        }
        for d in docs
    ]
    return {"suite": suite, "evaluations": runs}


def summarise(env: str, kind: str, docs: list[dict]) -> dict:
    """The row of ``kind`` on ``env`` from its evaluation files' documents (one per seed, the same tasks)."""
    succ = np.array([[t["success"] for t in d["tasks"]] for d in docs], dtype=float)
    s3 = np.array([[t["success_3x"] for t in d["tasks"]] for d in docs], dtype=float)
    s10 = np.array([[t["success_10x"] for t in d["tasks"]] for d in docs], dtype=float)
    ratios = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"] is not None]
    ratios10 = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success_10x"] and t["J_ratio"] is not None]
    scaled = [t["scaled_error"] if t["scaled_error"] is not None else math.inf for d in docs for t in d["tasks"]]
    per_seed = succ.mean(axis=1)
    lo, hi = bootstrap_ci(succ)
    jr = summary_stats(ratios)
    budgets = [_job(d).get("budget") or _agent_budget(d) for d in docs]
    samples = [b.get("samples") for b in budgets if b.get("samples") is not None]
    walls = [b.get("wall_s") for b in budgets if b.get("wall_s") is not None]
    sc = np.array(scaled)
    seeds = [_job(d).get("seed", (d.get("agent") or {}).get("seed")) for d in docs]
    return {
        "env": env,
        "agent": kind,
        "seeds": seeds,
        "n_tasks": int(succ.shape[1]),
        "success_rate": {
            "mean": float(succ.mean()),
            "ci95": [lo, hi],
            "iqm_over_seeds": iqm(per_seed),
            "per_seed": per_seed.tolist(),
        },
        "success_rate_3x": {"mean": float(s3.mean()), "ci95": list(bootstrap_ci(s3))},
        "success_rate_10x": {"mean": float(s10.mean()), "ci95": list(bootstrap_ci(s10))},
        "J_ratio": jr,
        "J_ratio_ci95_median": (
            list(bootstrap_ci(np.array(ratios)[None], stat=np.median)) if len(ratios) > 1 else None
        ),
        "J_ratio_10x": summary_stats(ratios10),
        "J_regret": summary_stats(
            [t["J_regret"] for d in docs for t in d["tasks"] if t["success"] and t["J_regret"] is not None]
        ),
        "J_ratio_exact": summary_stats([t.get("J_ratio_exact") for d in docs for t in d["tasks"] if t["success"]]),
        "below_optimum": sum(
            1
            for d in docs
            for t in d["tasks"]
            if t["success"] and t["J_ratio"] is not None and t["J_ratio"] < 1.0 - BELOW_OPTIMUM
        ),
        "scaled_error": {
            k: float(np.percentile(sc, q, method="nearest")) for k, q in (("median", 50), ("q25", 25), ("q75", 75))
        },
        "final_error_abs_median": _final_error_median(docs),
        "overspeed_rate": float(np.mean([t["overspeed"] for d in docs for t in d["tasks"]])),
        "budget": {"samples_per_seed": samples, "wall_s_per_seed": walls, "detail": budgets},
        "eval_s": [_job(d).get("eval_s", d.get("seconds")) for d in docs],
        "provenance": _provenance(docs),
    }


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def table_line(r: dict) -> str:
    """One row's line of the Markdown table (:data:`TABLE_HEAD`)."""
    sr = r["success_rate"]
    jr = r["J_ratio"]
    jg = r.get("J_regret")
    je = r.get("J_ratio_exact")
    b = r["budget"]
    samples = b["samples_per_seed"]
    walls = b["wall_s_per_seed"]
    seeds = "-" if all(s is None for s in r["seeds"]) else str(len(r["seeds"]))
    return (
        f"| {r['env']} | {r['agent']} | {seeds} "
        f"| {100 * sr['mean']:.1f} % | [{100 * sr['ci95'][0]:.1f}, {100 * sr['ci95'][1]:.1f}] "
        f"| {100 * r['success_rate_3x']['mean']:.1f} % | {100 * r['success_rate_10x']['mean']:.1f} % "
        f"| {_fmt(jr and jr['median'])} [{_fmt(jr and jr['q25'])}, {_fmt(jr and jr['q75'])}] "
        f"| {_fmt(jr and jr['iqm'])} | {_fmt(jr and jr.get('min'))} | {_fmt(jg and jg['median'], '.3g')} "
        f"| {_fmt(je and je['median'])} | {_fmt(r['scaled_error']['median'], '.3g')} "
        f"| {_fmt(float(np.mean(samples)) if samples else None, '.3g')} "
        f"| {_fmt(float(np.mean(walls)) if walls else None, '.0f')} |"
    )


def render_table(rows: list[dict]) -> str:
    """The Markdown table of rows (the benchmark's ``table.md``)."""
    return "\n".join([TABLE_HEAD, "|" + "---|" * TABLE_HEAD.count(" |")] + [table_line(r) for r in rows]) + "\n"


@dataclass(frozen=True)
class Score:
    """What :func:`benchmark_row` returns."""

    row: dict
    """The row, as the benchmark's ``results.json`` rows (:func:`summarise`)."""
    markdown: str
    """Its line of the table (:func:`render_table`)."""


def _suite_key(doc: dict) -> Any:
    s = doc.get("suite")
    if s is not None:
        return {k: s.get(k) for k in ("name", "version", "sha256", "n")}
    return [t["task"] for t in doc["tasks"]]


def _evaluation_key(doc: dict) -> str:
    """What makes an evaluation the same as another: its agent, tasks and time of creation."""
    return settings_hash(
        {k: doc.get(k) for k in ("agent", "env", "tasks", "created", "seconds", "suite", "tasks_file")}
    )


def _check_distinct(docs: list[dict], what: list[str]) -> None:
    """``ValueError`` unless ``docs`` are evaluations of one agent (one name and kind), each a distinct training
    seed: not the same evaluation twice, not two of one recorded seed or of the same agent files, nor (without a
    recorded seed) two of the same agent; none run outside what the agent was made for, none partial."""
    for w, d in zip(what, docs):
        if d.get("mismatch"):
            raise ValueError(
                f"{w} evaluated the agent outside what it was made for ({'; '.join(d['mismatch'])}; "
                f"--allow-mismatch): not a benchmark evaluation"
            )
        if d.get("partial"):
            raise ValueError(f"{w} is a partial evaluation ({d['partial'].get('error')})")
    agents = [d.get("agent") or {} for d in docs]
    names = {(a.get("name"), a.get("kind")) for a in agents}
    if len(names) > 1:
        listed = ", ".join(f"{a.get('name')!r} ({w})" for a, w in zip(agents, what))
        raise ValueError(
            f"the evaluations are of different agents: {listed}; a row is one agent, one evaluation per training seed"
        )
    seen: dict[str, str] = {}
    for w, d in zip(what, docs):
        key = _evaluation_key(d)
        if key in seen:
            raise ValueError(f"{w} and {seen[key]} are the same evaluation: one evaluation per training seed")
        seen[key] = w
    seeds: dict[Any, str] = {}
    files: dict[str, str] = {}
    unseeded: dict[str, str] = {}
    for w, d, a in zip(what, docs, agents):
        seed = _job(d).get("seed", a.get("seed"))
        if seed is not None:
            if seed in seeds:
                raise ValueError(f"{w} and {seeds[seed]} are both of seed {seed}: one evaluation per training seed")
            seeds[seed] = w
        digest = (a.get("files") or {}).get("sha256")
        if digest is not None:
            if digest in files:
                raise ValueError(
                    f"{w} and {files[digest]} evaluate the same agent files (sha256 {digest[:12]}...): "
                    f"one evaluation per training seed"
                )
            files[digest] = w
        if seed is None:  # nothing tells two of them apart but the agent itself
            same = settings_hash(a)
            if same in unseeded:
                raise ValueError(
                    f"{w} and {unseeded[same]} evaluate the same agent (no seed and no other files "
                    f"recorded): one evaluation per training seed"
                )
            unseeded[same] = w


def benchmark_row(evaluations: str | Path | dict | Sequence[str | Path | dict], *, name: str | None = None) -> Score:
    """The benchmark row of an agent from its evaluation files (module docstring): one file (or a loaded
    document) per training seed; ``name`` is the row's agent name (default: the files' agent name)."""
    items = [evaluations] if isinstance(evaluations, (str, Path, dict)) else list(evaluations)
    if not items:
        raise ValueError("score needs at least one evaluation")
    what = [str(it) if not isinstance(it, dict) else f"evaluation {i}" for i, it in enumerate(items)]
    paths = [Path(it).resolve() for it in items if not isinstance(it, dict)]
    if len(set(paths)) < len(paths):
        twice = next(str(p) for p in paths if paths.count(p) > 1)
        raise ValueError(f"{twice} is given twice: the same evaluation, one evaluation per training seed")
    docs = [it if isinstance(it, dict) else read_evaluation(it) for it in items]
    envs = {d["env"] for d in docs}
    if len(envs) > 1:
        raise ValueError(f"the evaluations are of different envs: {sorted(envs)}")
    key = _suite_key(docs[0])
    for w, d in zip(what[1:], docs[1:]):
        if _suite_key(d) != key:
            raise ValueError(f"{w} is on other tasks than {what[0]} (suite {d.get('suite')} vs {docs[0].get('suite')})")
    _check_distinct(docs, what)
    label = name or (docs[0].get("agent") or {}).get("name") or "agent"
    row = summarise(docs[0]["env"], label, docs)
    if len(docs) > 1 and all(s is None for s in row["seeds"]):
        row["seeds"] = list(range(len(docs)))  # files without a recorded seed: one per training seed
    return Score(row, table_line(row))


def benchmark_table(out: str | Path, extra: Sequence[dict] = ()) -> str:
    """The table of the benchmark run in ``out`` (``OUT/results.json``) with the ``extra`` rows after each env's
    own; ``ValueError`` if a row is on another suite than the benchmark's evaluations of its env."""
    path = Path(out) / "results.json"
    try:
        results = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(
            f"{path} is missing: not a finished benchmark run (python -m training.benchmark --out {out})"
        ) from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    rows = list(results.get("rows", []))
    for r in extra:
        theirs = [x for x in rows if x["env"] == r["env"]]
        suite = (r.get("provenance") or {}).get("suite")
        for x in theirs:
            other = (x.get("provenance") or {}).get("suite")
            if other is not None and suite is not None and other != suite:
                raise ValueError(
                    f"the {r['agent']} row is on suite {suite}, the benchmark's {r['env']} rows on "
                    f"{other}: not comparable"
                )
        if not theirs:
            raise ValueError(f"the benchmark in {out} has no rows of {r['env']}")
        rows.insert(max(i for i, x in enumerate(rows) if x["env"] == r["env"]) + 1, r)
    return render_table(rows)


@dataclass(frozen=True)
class ScoreCommand:
    """``python -m training.score``: evaluation files (one per training seed) as a row of the benchmark table."""

    evaluations: list[str] = field(metadata={"cli": {"positional": True}})
    """Evaluation files of python -m training.evaluate (one per seed of the same agent, the same suite)."""
    name: str | None = None
    """The row's agent name (default: the one in the files)."""
    benchmark: str | None = None
    """A benchmark run's --out: print its table with this row added."""
    out: str | None = None
    """Also write the row (JSON) here."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.score`` (:class:`ScoreCommand`); a file that is missing, damaged or of other tasks:
    one ``error:`` line, exit status 2."""
    cmd = parse(
        ScoreCommand,
        None if argv is None else list(argv),
        prog="python -m training.score",
        description=__doc__.split("\n\n")[0],
    )
    try:
        if cmd.out is not None:
            check_output_file(cmd.out)
        s = benchmark_row(cmd.evaluations, name=cmd.name)
        text = benchmark_table(cmd.benchmark, [s.row]) if cmd.benchmark else render_table([s.row])
    except ValueError as exc:
        return fail(exc)
    if cmd.out is not None:
        atomic_write_text(cmd.out, json.dumps(s.row, indent=1) + "\n", durable=False)
    print(text, end="")
    sr = s.row["success_rate"]
    print(
        f"{s.row['agent']} on {s.row['env']}: success {100 * sr['mean']:.1f} % (95 % CI {100 * sr['ci95'][0]:.1f}"
        f"-{100 * sr['ci95'][1]:.1f}) over {len(s.row['seeds'])} evaluation(s) of {s.row['n_tasks']} tasks"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
