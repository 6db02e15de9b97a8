"""The benchmark run: datasets, BC, DAgger, PPO and the baselines, evaluated on the held-out suites.

```bash
python -m training.benchmark --config quick --out out/benchmark          # make run; under ~20 min on 2 cores
python -m training.benchmark --config full --out out/benchmark-full [--ray-address auto]
```

``--config`` is ``quick``, ``full`` (``training/configs/benchmark_<name>.yml``) or a YAML path; ``--set
key=value`` overrides single entries (e.g. ``--set seeds=[0,1]``).  Stages, each resumable (a finished piece
is found on disk and reused; rerun the same command after an interruption):

1. **datasets**: ``training.datasets.generate`` per env into ``OUT/datasets`` (process pool / Ray).
2. **training and evaluation jobs**: for every env, learned agent (``bc``, ``dagger``, ``ppo``) and seed, one
   job trains the agent into ``OUT/agents/<env id>/<agent>/`` (seed 0, or the first seed) or
   ``OUT/agents/<env id>/<agent>-seed<s>/`` and evaluates it on the env's held-out suite into
   ``OUT/eval/<env id>/<agent>[-seed<s>].json``; the baselines (zero, random, open-loop and closed-loop
   expert) are evaluated the same way.  Jobs run in parallel on ``training._parallel.run_tasks`` (the local
   process pool, ``workers`` processes, or the Ray cluster of ``--ray-address``).
3. **report**: ``OUT/results.json`` (per env and agent: success rates with a 95 % bootstrap interval over
   seeds and tasks, the IQM, median and quartiles of J/J*, final errors, the training budget in samples and
   wall time; versions, seeds, config, git commit), ``OUT/table.md`` (printed) and ``OUT/plots/``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

__all__ = ["BenchmarkConfig", "load_config", "run_benchmark", "bootstrap_ci", "render_table", "LEARNED", "BASELINES"]

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
LEARNED = ("bc", "dagger", "ppo")
BASELINES = ("zero", "random", "open-loop-expert", "closed-loop-expert", "resolving-expert")


@dataclass
class BenchmarkConfig:
    """A benchmark configuration (``training/configs/benchmark_*.yml``)."""

    name: str = "quick"
    """Name recorded in the results."""
    envs: list = field(default_factory=lambda: ["RRPassiveShoulder-v0", "RRPassiveElbow-v0"])
    """Env ids."""
    seeds: list = field(default_factory=lambda: [0])
    """Training seeds of every learned agent (>= 3 in the full configuration)."""
    agents: list = field(default_factory=lambda: list(LEARNED))
    """Learned agents to train."""
    baselines: list = field(default_factory=lambda: list(BASELINES))
    """Built-in agents to evaluate."""
    suite_tasks: int | None = None
    """Held-out tasks per env (None: the whole suite, 200)."""
    workers: int = 2
    """Parallel jobs (processes, or Ray tasks in flight)."""
    dataset_seed: int = 0
    """Seed of the demonstration task stream."""
    dataset_episodes: dict = field(default_factory=lambda: {"RRPassiveShoulder-v0": 300, "RRPassiveElbow-v0": 150})
    """Demonstration episodes per env."""
    bc: dict = field(default_factory=dict)
    """training.bc.BCConfig fields (env_id and seed are set per job)."""
    dagger: dict = field(default_factory=dict)
    """training.dagger.DAggerConfig fields except bc (the bc block above is used)."""
    ppo: dict = field(default_factory=dict)
    """``timesteps`` (per env id), ``hyperparams`` (YAML path), ``overrides``, ``eval_freq``, ``eval_tasks``."""
    per_env: dict = field(default_factory=dict)
    """Per env id: overrides of ``bc`` / ``dagger`` blocks, e.g. {RRPassiveElbow-v0: {dagger: {rounds: 2}}}."""
    example_tasks: int = 1
    """Suite tasks drawn as example trajectories per env."""
    stroboscopes: bool = True
    """Also draw each agent's example in the paper's stroboscope style (one PNG per agent and task)."""


def load_config(name_or_path: str, overrides: Iterable[str] = ()) -> BenchmarkConfig:
    """``quick`` / ``full`` or a YAML path, with ``key=value`` overrides (values parsed as YAML)."""
    import yaml

    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"benchmark_{name_or_path}.yml"
    if not path.is_file():
        raise ValueError(f"no benchmark config {name_or_path!r} (looked for {path})")
    doc = yaml.safe_load(path.read_text()) or {}
    for ov in overrides:
        if "=" not in ov:
            raise ValueError(f"--set needs key=value, got {ov!r}")
        k, v = ov.split("=", 1)
        doc[k.strip()] = yaml.safe_load(v)
    known = set(BenchmarkConfig.__dataclass_fields__)
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; known: {sorted(known)}")
    cfg = BenchmarkConfig(**doc)
    from training.suites import check_training_seed, passive_of

    for s in list(cfg.seeds) + [cfg.dataset_seed]:
        check_training_seed(s)
    for e in cfg.envs:
        passive_of(e)
    for a in cfg.agents:
        if a not in LEARNED:
            raise ValueError(f"unknown learned agent {a!r}; known: {LEARNED}")
    for a in cfg.baselines:
        if a not in BASELINES:
            raise ValueError(f"unknown baseline {a!r}; known: {BASELINES}")
    return cfg


# --------------------------------------------------------------------------------------------------------
# jobs (module-level functions: they run in worker processes)


def _agent_dir(out: Path, env: str, kind: str, seed: int | None, first_seed: int | None) -> Path:
    name = kind if seed is None or seed == first_seed else f"{kind}-seed{seed}"
    return out / "agents" / env / name


def _eval_path(out: Path, env: str, kind: str, seed: int | None, first_seed: int | None) -> Path:
    name = kind if seed is None or seed == first_seed else f"{kind}-seed{seed}"
    return out / "eval" / env / f"{name}.json"


def _merge(base: dict, over: dict | None) -> dict:
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _initial_bc(job: dict, demos, bc_cfg) -> str:
    """DAgger's round 0 is the BC agent of the same seed: the BC job's if it has finished, else fitted here and
    put where the BC job finds it (written to a temporary directory and renamed, so that a BC job running at
    the same time never reads a partial agent; if the rename loses the race, this job's copy is used)."""
    from training.bc import train_bc

    bc_dir = Path(job["bc_agent_dir"])
    if (bc_dir / "agent.json").exists():
        return str(bc_dir)
    tmp = bc_dir.with_name(f".{bc_dir.name}.dagger-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    train_bc(demos, bc_cfg, tmp)
    try:
        os.rename(tmp, bc_dir)
    except OSError:
        return str(tmp)
    return str(bc_dir)


def _job(job: dict) -> dict:
    """Train (learned) or build (baseline) one agent, evaluate it on the suite, write its eval JSON."""
    import torch

    torch.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from training.evaluate import evaluate_suite
    from training.suites import default_suite

    out, env, kind, seed = Path(job["out"]), job["env"], job["kind"], job.get("seed")
    eval_path = Path(job["eval_path"])
    if eval_path.exists():
        from training.suites import load_suite

        prev = json.loads(eval_path.read_text())
        if prev.get("suite") == {**load_suite(default_suite(env), job.get("suite_tasks")).identity,
                                 "seed": prev.get("suite", {}).get("seed")}:
            return prev["job"]
        # made on another suite (version, tasks or J*): evaluate again
    t0 = time.perf_counter()
    budget: dict[str, Any] = {}
    if kind in BASELINES:
        from training.agents import load_agent

        agent = load_agent(kind, env_id=env)
    else:
        agent_dir = Path(job["agent_dir"])
        if (agent_dir / "agent.json").exists() and kind != "ppo":
            from training.agents import load_agent

            agent = load_agent(agent_dir)
            budget = {k: agent.meta.get(k) for k in ("samples", "wall_s")}
        elif kind in ("bc", "dagger"):
            from training.bc import BCConfig, load_minari, references_from_minari, train_bc
            from training.dagger import DAggerConfig, train_dagger

            ds_path, ds_id = job["datasets_path"], job["dataset_id"]
            demos = load_minari(ds_id, ds_path)
            bc_cfg = BCConfig(**{**job["bc"], "env_id": env, "seed": seed})
            if kind == "bc":
                agent, hist = train_bc(demos, bc_cfg, agent_dir)
                budget = {"samples": len(demos), "episodes": demos.n_episodes, "wall_s": round(hist["wall_s"], 1),
                          "epochs_run": hist["epochs_run"]}
            else:
                refs = references_from_minari(ds_id, env, ds_path)
                dcfg = DAggerConfig(bc=bc_cfg, **{**job["dagger"], "initial": _initial_bc(job, demos, bc_cfg)})
                agent, hist = train_dagger(demos, dcfg, refs, agent_dir)
                budget = {"samples": hist["samples"], "demonstration_samples": len(demos),
                          "wall_s": round(hist["wall_s"], 1), "rounds": hist["rounds"]}
        else:
            from training.ppo import PPOConfig, train_ppo

            p = job["ppo"]
            done = (agent_dir / "agent.json").exists()
            if done:
                from training.ppo import PPOAgent

                agent = PPOAgent.load(agent_dir)
                budget = {"samples": agent.meta.get("timesteps"), "wall_s": agent.meta.get("wall_s")}
            else:
                resume = (agent_dir / "checkpoints").is_dir() and any((agent_dir / "checkpoints").glob("ppo_*_steps.zip"))
                res = train_ppo(PPOConfig(env_id=env, out=str(agent_dir), seed=seed, total_timesteps=p["timesteps"],
                                          hyperparams=p["hyperparams"], overrides=p.get("overrides", {}),
                                          eval_freq=p.get("eval_freq", 50_000), eval_tasks=p.get("eval_tasks", 64),
                                          checkpoint_freq=p.get("checkpoint_freq", 100_000), resume=resume,
                                          progress_bar=False))
                agent = res.agent
                budget = {"samples": res.timesteps, "wall_s": round(res.wall_s, 1)}
    train_s = time.perf_counter() - t0
    res = evaluate_suite(agent, default_suite(env), job.get("suite_tasks"))
    summary = {"env": env, "kind": kind, "seed": seed, "budget": budget, "job_wall_s": round(time.perf_counter() - t0, 1),
               "train_or_setup_s": round(train_s, 1), "eval_s": round(res.seconds, 1),
               "agent_dir": job.get("agent_dir"), "aggregate": res.aggregate}
    doc = {**res.to_dict(), "job": summary}
    eval_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = eval_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc) + "\n")
    os.replace(tmp, eval_path)
    return summary


# --------------------------------------------------------------------------------------------------------
# statistics


def bootstrap_ci(values: np.ndarray, n_boot: int = 2000, seed: int = 0, stat=np.mean) -> tuple[float, float]:
    """95 % interval of ``stat`` by a two-level bootstrap of ``values (n_seeds, n_tasks)``: seeds, then tasks."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    rng = np.random.default_rng(seed)
    S, T = v.shape
    out = np.empty(n_boot)
    for b in range(n_boot):
        rows = v[rng.integers(0, S, S)]
        cols = rng.integers(0, T, (S, T))
        out[b] = stat(np.take_along_axis(rows, cols, axis=1))
    lo, hi = np.percentile(out, [2.5, 97.5])
    return float(lo), float(hi)


def _summarise(env: str, kind: str, docs: list[dict]) -> dict:
    from training.evaluate import iqm, summary_stats

    succ = np.array([[t["success"] for t in d["tasks"]] for d in docs], dtype=float)
    s3 = np.array([[t["success_3x"] for t in d["tasks"]] for d in docs], dtype=float)
    s10 = np.array([[t["success_10x"] for t in d["tasks"]] for d in docs], dtype=float)
    ratios = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"] is not None]
    ratios10 = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success_10x"] and t["J_ratio"] is not None]
    scaled = [t["scaled_error"] if t["scaled_error"] is not None else math.inf for d in docs for t in d["tasks"]]
    per_seed = succ.mean(axis=1)
    lo, hi = bootstrap_ci(succ)
    jr = summary_stats(ratios)
    budgets = [d["job"]["budget"] for d in docs]
    samples = [b.get("samples") for b in budgets if b.get("samples") is not None]
    walls = [b.get("wall_s") for b in budgets if b.get("wall_s") is not None]
    sc = np.array(scaled)
    return {
        "env": env, "agent": kind, "seeds": [d["job"]["seed"] for d in docs], "n_tasks": int(succ.shape[1]),
        "success_rate": {"mean": float(succ.mean()), "ci95": [lo, hi], "iqm_over_seeds": iqm(per_seed),
                         "per_seed": per_seed.tolist()},
        "success_rate_3x": {"mean": float(s3.mean()), "ci95": list(bootstrap_ci(s3))},
        "success_rate_10x": {"mean": float(s10.mean()), "ci95": list(bootstrap_ci(s10))},
        "J_ratio": jr, "J_ratio_ci95_median": (list(bootstrap_ci(np.array(ratios)[None], stat=np.median))
                                               if len(ratios) > 1 else None),
        "J_ratio_10x": summary_stats(ratios10),
        "J_regret": summary_stats([t["J_regret"] for d in docs for t in d["tasks"] if t["success"]
                                   and t["J_regret"] is not None]),
        "scaled_error": {k: float(np.percentile(sc, q, method="nearest")) for k, q in (("median", 50), ("q25", 25), ("q75", 75))},
        "final_error_abs_median": _final_error_median(docs),
        "overspeed_rate": float(np.mean([t["overspeed"] for d in docs for t in d["tasks"]])),
        "budget": {"samples_per_seed": samples, "wall_s_per_seed": walls,
                   "detail": budgets},
        "eval_s": [d["job"]["eval_s"] for d in docs],
    }


def _final_error_median(docs: list[dict]) -> list[float | None]:
    out = []
    for i in range(4):
        v = [abs(t["final_error"][i]) for d in docs for t in d["tasks"] if t["final_error"][i] is not None
             and not t["overspeed"] and not t["integration_failed"]]
        out.append(float(np.median(v)) if v else None)
    return out


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def render_table(rows: list[dict]) -> str:
    """The Markdown table of the results' rows."""
    head = ("| env | agent | seeds | success | 95 % CI | 3x tol | 10x tol | median J/J* [q25, q75] | IQM J/J* "
            "| min J/J* | median error / tol | train samples | train wall [s] |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        sr = r["success_rate"]
        jr = r["J_ratio"]
        b = r["budget"]
        samples = b["samples_per_seed"]
        walls = b["wall_s_per_seed"]
        lines.append(
            f"| {r['env']} | {r['agent']} | {len(r['seeds']) if r['seeds'][0] is not None else '-'} "
            f"| {100 * sr['mean']:.1f} % | [{100 * sr['ci95'][0]:.1f}, {100 * sr['ci95'][1]:.1f}] "
            f"| {100 * r['success_rate_3x']['mean']:.1f} % | {100 * r['success_rate_10x']['mean']:.1f} % "
            f"| {_fmt(jr and jr['median'])} [{_fmt(jr and jr['q25'])}, {_fmt(jr and jr['q75'])}] "
            f"| {_fmt(jr and jr['iqm'])} | {_fmt(jr and jr.get('min'))} | {_fmt(r['scaled_error']['median'], '.3g')} "
            f"| {_fmt(float(np.mean(samples)) if samples else None, '.3g')} "
            f"| {_fmt(float(np.mean(walls)) if walls else None, '.0f')} |"
        )
    return "\n".join(lines) + "\n"


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for p in ("rr-underactuated", "numpy", "scipy", "gymnasium", "torch", "stable-baselines3", "minari", "numba"):
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = None
    return out


def _git() -> dict:
    """The commit of the code (``RR_GIT_COMMIT`` if set, e.g. for a run from ``git archive``)."""
    if os.environ.get("RR_GIT_COMMIT"):
        return {"commit": os.environ["RR_GIT_COMMIT"], "dirty": False, "from": "RR_GIT_COMMIT"}
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                    capture_output=True, text=True, timeout=10).stdout.strip())
        return {"commit": commit or None, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


# --------------------------------------------------------------------------------------------------------


def _jobs(cfg: BenchmarkConfig, out: Path, datasets: dict) -> list[dict]:
    first = cfg.seeds[0] if cfg.seeds else None
    jobs = []
    ppo = {"hyperparams": str(CONFIG_DIR / "ppo.yml"), "eval_freq": 50_000, "eval_tasks": 64, **cfg.ppo}
    hp = Path(ppo["hyperparams"])
    if not hp.is_absolute() and not hp.exists() and (CONFIG_DIR.parents[1] / hp).exists():
        ppo["hyperparams"] = str(CONFIG_DIR.parents[1] / hp)  # relative to the repository
    for env in cfg.envs:
        per = cfg.per_env.get(env, {})
        bc = _merge(cfg.bc, per.get("bc"))
        dagger = _merge(cfg.dagger, per.get("dagger"))
        ppo_env = _merge({k: v for k, v in ppo.items() if k != "timesteps"}, per.get("ppo"))
        ts = ppo.get("timesteps", 200_000)
        ppo_env["timesteps"] = int(float(ts.get(env, 200_000) if isinstance(ts, dict) else ts))
        for kind in cfg.agents:
            for seed in cfg.seeds:
                jobs.append({"out": str(out), "env": env, "kind": kind, "seed": int(seed),
                             "agent_dir": str(_agent_dir(out, env, kind, seed, first)),
                             "bc_agent_dir": str(_agent_dir(out, env, "bc", seed, first)),
                             "eval_path": str(_eval_path(out, env, kind, seed, first)),
                             "suite_tasks": cfg.suite_tasks, "bc": bc, "dagger": dagger, "ppo": ppo_env,
                             "datasets_path": str(out / "datasets"), "dataset_id": datasets.get(env)})
        for kind in cfg.baselines:
            jobs.append({"out": str(out), "env": env, "kind": kind, "seed": None,
                         "eval_path": str(_eval_path(out, env, kind, None, None)), "suite_tasks": cfg.suite_tasks})
    cost = {"ppo": 3, "dagger": 2, "bc": 1}
    jobs.sort(key=lambda j: -cost.get(j["kind"], 0) - (1 if "Elbow" in j["env"] else 0))
    return jobs


def _examples(cfg: BenchmarkConfig, out: Path, kinds: list[str]) -> list[str]:
    """Example trajectories of each agent against the optimal one (recorded runs on the first suite tasks)."""
    from rr_env import ArmParams
    from rr_env.rendering import plot_stroboscope

    from training.agents import load_agent
    from training.evaluate import evaluate
    from training.plots import plot_example
    from training.suites import default_suite, load_suite

    import rr_env.integrators as integ

    written = []
    first = cfg.seeds[0] if cfg.seeds else None
    for env in cfg.envs:
        suite = load_suite(default_suite(env), cfg.example_tasks)
        from training.suites import passive_of

        passive = passive_of(env)
        for j, (task, ref) in enumerate(zip(suite.tasks, suite.references)):
            runs = {}
            for kind in kinds:
                try:
                    agent = (load_agent(kind, env_id=env) if kind in BASELINES
                             else load_agent(_agent_dir(out, env, kind, first, first)))
                except ValueError:
                    continue
                r = evaluate(agent, env, [task], [ref], record=True)
                tr = r.trajectories[0]
                runs[kind] = (tr["x"], tr["u"])
                ok = r.tasks[0]["success"]
                if not cfg.stroboscopes:
                    continue
                p = plot_stroboscope(tr["x"], ArmParams(), out / "plots" / f"example_{env}_{j}_{kind}_stroboscope.png",
                                     every=4, panels=2, title=f"{kind} on {env} task {j}: success {ok}, "
                                     f"J/J* {r.tasks[0]['J_ratio']:.3f}", target=list(task.xf))
                written.append(str(p))
            x_opt = integ.rollout(ArmParams(), passive, np.array(task.x0), ref.u_star, task.dt)
            p = plot_example(ArmParams(), task, x_opt, ref.u_star, runs, out / "plots" / f"example_{env}_{j}.png",
                             title=f"{env}, held-out task {j}: T = {task.T:.2f} s, J* = {ref.J_star:.4g} J")
            written.append(str(p))
    return written


def run_benchmark(cfg: BenchmarkConfig, out: str | Path, ray_address: str | None = None, progress: bool = True,
                  log=None) -> dict:
    """Run the whole benchmark (module docstring); returns the results dict also written to ``OUT/results.json``."""
    from tqdm import tqdm

    from training._parallel import run_tasks
    from training.datasets import GenerateConfig, generate

    log = log or (lambda *_: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    git = _git()  # at the start: the code that ran
    stage_s: dict[str, float] = {}
    datasets, ds_summaries = {}, {}
    if any(a in ("bc", "dagger") for a in cfg.agents):
        for env in cfg.envs:
            t = time.perf_counter()
            n = int(cfg.dataset_episodes.get(env, 200)) if isinstance(cfg.dataset_episodes, dict) else int(cfg.dataset_episodes)
            s = generate(GenerateConfig(env_id=env, episodes=n, seed=cfg.dataset_seed), out / "datasets",
                         workers=cfg.workers, ray_address=ray_address, progress=progress)
            datasets[env] = s.dataset_id
            ds_summaries[env] = {**asdict(s), "stage_s": round(time.perf_counter() - t, 1)}
            log(f"dataset {s.dataset_id}: {s.kept} episodes kept, left out {s.left_out}, {s.wall_s:.0f} s")
        stage_s["datasets"] = round(time.perf_counter() - t0, 1)
    jobs = _jobs(cfg, out, datasets)
    t1 = time.perf_counter()
    summaries, errors = [], []
    bar = tqdm(total=len(jobs), desc="train + evaluate jobs", disable=not progress)
    for i, oc in run_tasks(_job, jobs, workers=cfg.workers, ray_address=ray_address, timeout=None):
        j = jobs[i]
        if oc.ok:
            summaries.append(oc.value)
            ag = oc.value["aggregate"]
            tag = "" if j["seed"] is None else f" seed {j['seed']}"
            log(f"{j['env']} {j['kind']}{tag}: "
                f"success {ag['success_rate']:.3f}, 10x {ag['success_rate_10x']:.3f}, {oc.value['job_wall_s']:.0f} s")
        else:
            errors.append({"job": {k: j[k] for k in ("env", "kind", "seed")}, "error": oc.error, "kind": oc.kind})
            log(f"FAILED {j['env']} {j['kind']} {j['seed']}: {oc.error}")
        bar.update(1)
    bar.close()
    stage_s["jobs"] = round(time.perf_counter() - t1, 1)
    # collate
    rows, ratios, succ, curves, lcurves = [], {}, {}, {}, {}
    order = list(cfg.baselines) + list(cfg.agents)
    first = cfg.seeds[0] if cfg.seeds else None
    for env in cfg.envs:
        ratios[env], succ[env], curves[env], lcurves[env] = {}, {}, {}, {}
        for kind in order:
            seeds = [None] if kind in BASELINES else list(cfg.seeds)
            docs = []
            for s in seeds:
                p = _eval_path(out, env, kind, s, first)
                if p.exists():
                    docs.append(json.loads(p.read_text()))
            if not docs:
                continue
            row = _summarise(env, kind, docs)
            rows.append(row)
            ratios[env][kind] = [t["J_ratio"] for d in docs for t in d["tasks"] if t["success"] and t["J_ratio"]]
            succ[env][kind] = row["success_rate"]["mean"]
            curve = np.mean([d["aggregate"]["success_vs_tolerance"]["success"] for d in docs], axis=0)
            curves[env][kind] = (docs[0]["aggregate"]["success_vs_tolerance"]["multiples"], curve.tolist())
            if kind == "ppo":
                for s in seeds:
                    f = _agent_dir(out, env, "ppo", s, first) / "eval_curve.jsonl"
                    if f.exists():
                        lcurves[env][s] = [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
    table = render_table(rows)
    (out / "table.md").write_text(table)
    plots = []
    t2 = time.perf_counter()
    if rows:
        from training.plots import plot_learning_curves, plot_ratio_distributions, plot_success_vs_tolerance

        plots.append(str(plot_ratio_distributions(ratios, succ, out / "plots" / "J_ratio_distributions.png")))
        plots.append(str(plot_success_vs_tolerance(curves, out / "plots" / "success_vs_tolerance.png")))
        if any(lcurves[e] for e in lcurves):
            plots.append(str(plot_learning_curves({e: c for e, c in lcurves.items() if c},
                                                  out / "plots" / "ppo_learning_curves.png")))
        if cfg.example_tasks > 0:
            plots += _examples(cfg, out, [k for k in order if k not in ("zero", "random")])
    stage_s["report"] = round(time.perf_counter() - t2, 1)
    results = {
        "config": asdict(cfg), "rows": rows, "datasets": ds_summaries, "jobs": summaries, "errors": errors,
        "versions": _versions(), "git": git, "seeds": list(cfg.seeds), "dataset_seed": cfg.dataset_seed,
        "suites": {env: {"name": f"{env}", "tasks": rows[0]["n_tasks"] if rows else None} for env in cfg.envs},
        "wall_s": round(time.perf_counter() - t0, 1), "stage_s": stage_s, "plots": plots,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    return results


def _main(argv: Iterable[str] | None = None) -> int:
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m training.benchmark", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="quick", help="quick, full, or a YAML path")
    p.add_argument("--out", default="out/benchmark")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config entry (YAML value)")
    p.add_argument("--ray-address", default=None, help="run the jobs on this Ray cluster (e.g. auto)")
    p.add_argument("--workers", type=int, default=None, help="override the config's workers")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(None if argv is None else list(argv))
    try:
        cfg = load_config(a.config, a.set)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    if a.workers is not None:
        cfg.workers = a.workers
    res = run_benchmark(cfg, a.out, a.ray_address, progress=not a.no_progress,
                        log=lambda m: print(m, file=sys.stderr, flush=True))
    print(Path(a.out, "table.md").read_text())
    print(f"wall time {res['wall_s']:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in res['stage_s'].items())}); "
          f"results in {Path(a.out) / 'results.json'}; {len(res['errors'])} failed jobs")
    return 0 if not res["errors"] else 1


if __name__ == "__main__":
    raise SystemExit(_main())
