"""DAgger on top of behaviour cloning, with the re-solving expert as the oracle.

```bash
python -m training.learners.dagger --env RRPassiveShoulder-v0 --dataset rr/passive-shoulder/expert-v1 --datasets-path out/datasets \
    --out out/dagger/shoulder --rounds 4 --episodes-per-round 200 --seed 0
```

Round 0 is behaviour cloning on the expert demonstrations (:func:`training.learners.bc.fit_bc`).  Round ``r >= 1``
rolls out the mixture policy ``beta_r * expert + (1 - beta_r) * learner`` (per step: the expert's action with
probability ``beta_r``) on ``episodes_per_round`` training tasks, labels *every visited state* with the
oracle's action there, aggregates the labelled states with all earlier data, and refits (fine-tuning the
previous network by default).  ``beta_r = beta0 * beta_decay^(r - 1)``.

The oracle (``oracle``) is by default :class:`training.agents.ResolvingExpertAgent`: from every state the
mixture reaches it re-solves the rest of the task (warm-started from its previous plan) and labels the state
with the first optimal control, so every label is the optimum of the problem posed at that state, the same
function of the state as the demonstrations.  The closed-loop expert (``"closed-loop-expert"``: TVLQR with
running tracking weights around the plan, re-solving only outside a trusted region) keeps the arm on the plan
but its labels off the plan are not the optimum's, and one round of them made the agent worse (README,
benchmark section); it is kept for ablations, as is the time-indexed ``"open-loop-expert"``.  Training tasks
come from the demonstrations (``task_source="dataset"``, their optimal solutions known) or fresh draws of the
env's sampler.

Saved like BC (``agent.json`` with kind ``"dagger"``, ``model.pt``, ``config.json``, ``history.json`` with one
entry per round: beta, aggregated samples, validation loss, the rollouts' success rate).  While it trains,
``checkpoints/`` holds its state after every finished round (and the round-0 fit's, as BC's): an interrupted run
started again continues after the last finished round and ends with the same agent.
"""

from __future__ import annotations

from training.common.extras import require

require("torch", "minari", by="training.learners.dagger")

import dataclasses  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterable, Sequence  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Literal  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from rr_env import TaskSampler  # noqa: E402
from rr_env.cli import check_output_dir, fail, interruptible, parse  # noqa: E402
from training.common.checkpoint import StateFile  # noqa: E402
from training.common.demonstrations import Demonstrations  # noqa: E402
from training.common.io import OutputLock  # noqa: E402
from training.common.provenance import settings_hash  # noqa: E402
from training.common.references import OptimalReference, optimal_references  # noqa: E402
from training.common.registry import (  # noqa: E402
    make_agent,  # noqa: E402
    read_agent_json,  # noqa: E402
)
from training.common.rollout import collect  # noqa: E402
from training.datasets.reader import load_demonstrations, load_references  # noqa: E402
from training.learners.bc import (  # noqa: E402
    BC_ALIASES,
    RESUME_EPILOG,
    BCConfig,
    MLPAgent,
    MLPPolicy,
    agent_spec,
    bc_settings,
    config_dict,
    finished_agent,
    fit_bc,
    resolved,
    rollout_score,
    validation_tasks,
)
from training.suites import check_training_seed  # noqa: E402

__all__ = [
    "DAggerConfig",
    "train_dagger",
    "beta_schedule",
    "ORACLES",
    "DAggerCommand",
    "dagger_settings",
    "settings_of",
    "load_initial",
]


Oracle = Literal["resolving-expert", "closed-loop-expert", "open-loop-expert"]
ORACLES: tuple[str, ...] = ("resolving-expert", "closed-loop-expert", "open-loop-expert")
"""DAgger's oracles (built-in agents of :mod:`training.agents`)."""


@dataclass
class DAggerConfig:
    """DAgger settings (the per-round fit uses ``bc``; ``finetune_epochs`` replaces its epochs after round 0)."""

    bc: BCConfig = field(default_factory=BCConfig)
    """Behaviour-cloning settings of every fit (env id and seed included)."""
    rounds: int = 4
    """DAgger rounds after the initial behaviour cloning."""
    episodes_per_round: int = 200
    """Episodes rolled out (and labelled) per round."""
    beta0: float = 0.5
    """Expert probability of round 1."""
    beta_decay: float = 0.5
    """beta_r = beta0 * beta_decay^(r - 1)."""
    oracle: Oracle = "resolving-expert"
    """``"resolving-expert"`` (default: the optimum re-solved from every visited state), ``"closed-loop-expert"``
    (TVLQR with tracking weights near the plan: inconsistent labels, for ablations) or ``"open-loop-expert"``
    (time-indexed u*, for ablations)."""
    task_source: Literal["dataset", "sampler"] = "dataset"
    """``"dataset"``: the demonstrations' tasks (their references known); ``"sampler"``: fresh tasks (cold solves)."""
    finetune: bool = True
    """Refit from the previous round's weights (else from scratch)."""
    finetune_epochs: int = 100
    """Epochs of each refit after round 0."""
    trusted_labels_only: bool = True
    """Keep only the labels the oracle marks as trusted (``last_trusted``): for the re-solving expert, successful
    re-solves (and TVLQR close to the plan in the last steps); for the closed-loop expert, states inside its
    trusted region (after its re-solve).  Elsewhere the action is a saturated extrapolation of TVLQR."""
    select_tasks: int = 0
    """Model selection by rollouts: after round 0 and every round, the agent is rolled out on this many
    validation tasks (fresh draws of the env's sampler, seed 5_000_000 + seed: neither training
    nor held-out tasks) and the round with the highest success rate (then the lowest median final error in
    tolerances; the later round on a tie) is the one saved.  So DAgger is never worse on them than its BC start.
    0: the last round is saved."""
    action_noise: float = 0.0
    """Standard deviation of Gaussian noise added to the executed actions of the rollouts (a fraction of
    ``max_torque``), the labels staying the oracle's.  With ``beta0 = beta_decay = 1`` (the expert always acts)
    this is DART (Laskey et al. 2017): noise-injected expert rollouts that show the learner the states its own
    errors lead to, labelled by the oracle (the benchmark's ``dart`` learner)."""
    class_consistent_labels: bool = False
    """Keep only the labels whose motion (the states visited so far, then the oracle's plan from there) is in the
    homotopy class ``(k, s)`` of the task's optimum, the demonstration's (:mod:`training.common.homotopy`): on the
    passive elbow the re-solving oracle keeps the winding k of every label but the passive link's swing flips on
    about 13 % of them (results/dagger_label_classes.md).  Needs ``oracle="resolving-expert"``; no effect on
    the passive shoulder."""
    initial: str | None = None
    """Directory of a trained BC agent to start from (round 0), instead of fitting one (the benchmark passes the
    BC agent of the same seed, which is what round 0 would fit)."""

    def __post_init__(self) -> None:
        if isinstance(self.bc, dict):
            self.bc = BCConfig(**self.bc)
        if self.oracle not in ORACLES:
            raise ValueError(f"DAggerConfig.oracle must be one of {', '.join(ORACLES)}, got {self.oracle!r}")
        if self.task_source not in ("dataset", "sampler"):
            raise ValueError(f"DAggerConfig.task_source must be dataset or sampler, got {self.task_source!r}")
        for k in ("beta0", "beta_decay", "action_noise"):
            v = getattr(self, k)
            if (
                isinstance(v, (bool, np.bool_))
                or not isinstance(v, (int, float, np.integer, np.floating))
                or not 0.0 <= v <= 1.0
            ):
                raise ValueError(f"DAggerConfig.{k} must lie in [0, 1], got {v!r}")
        for k, least in (("rounds", 0), ("episodes_per_round", 1), ("finetune_epochs", 1)):
            v = getattr(self, k)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < least:
                raise ValueError(f"DAggerConfig.{k} must be an integer >= {least}, got {v!r}")
        if self.class_consistent_labels and self.oracle != "resolving-expert":
            raise ValueError(
                "DAggerConfig.class_consistent_labels needs oracle='resolving-expert' (the oracle that "
                f"reports its labels' class), got oracle={self.oracle!r}"
            )
        if isinstance(self.select_tasks, bool) or int(self.select_tasks) < 0:
            raise ValueError(f"DAggerConfig.select_tasks must be an integer >= 0, got {self.select_tasks!r}")


def load_initial(path: str | Path, spec) -> MLPAgent:
    """The BC agent saved in ``path`` that DAgger starts from, checked to act in ``spec`` (the demonstrations'
    env); ``ValueError`` naming ``path`` for a missing or damaged agent, another kind, or another env."""
    try:
        agent = MLPAgent.load(path)
    except ValueError as exc:
        raise ValueError(f"the initial agent {path}: {exc}") from None
    agent.spec.require_compatible(spec, what=f"the initial agent {path}", other_what="the demonstrations' env")
    return agent


def beta_schedule(cfg: DAggerConfig) -> list[float]:
    """The expert probability of rounds 1..rounds."""
    return [cfg.beta0 * cfg.beta_decay ** (r - 1) for r in range(1, cfg.rounds + 1)]


def train_dagger(
    demos: Demonstrations,
    cfg: DAggerConfig,
    references: Sequence[OptimalReference] | None = None,
    out: str | Path | None = None,
    progress: bool = False,
    kind: str = "dagger",
) -> tuple[MLPAgent, dict]:
    """DAgger from the demonstrations (module docstring); ``references`` are the training tasks' optimal solves;
    ``kind`` the saved agent's (``"dart"`` for the benchmark's DART learner).

    With ``task_source="dataset"`` the round tasks are drawn (without replacement within a round) from
    ``references``; with ``"sampler"`` fresh tasks of the demonstrations' N are drawn with
    ``np.random.default_rng([seed, round])`` and solved cold.  The agent, the oracle and the rollouts act for
    the demonstrations' env (``max_torque``, N: :func:`training.learners.bc.agent_spec`; ``ValueError`` for another
    passive joint than ``cfg.bc.env_id``).
    """
    cfg = _resolved(cfg, demos)
    bc = cfg.bc
    spec = agent_spec(bc, demos)
    env_id = spec.env_id
    check_training_seed(bc.seed)
    t0 = time.perf_counter()
    if cfg.task_source == "dataset" and not references:
        raise ValueError("task_source='dataset' needs the references (tasks and optimal solves) of the demonstrations")
    config_hash = settings_hash(dagger_settings(cfg, demos))
    ck = None if out is None else StateFile(round_checkpoint_path(out), config_hash)
    saved = None if ck is None else ck.read()
    val_tasks = validation_tasks(spec, int(cfg.select_tasks), bc.seed) if cfg.select_tasks else []
    best = None  # (key, round, state of the network) of the selected round
    rng = np.random.default_rng([bc.seed, 1])
    data, done = demos, 0
    if saved is not None:  # continue after the last round the interrupted run finished
        bc = BCConfig(**saved["bc"])
        net = MLPPolicy.build(int(saved["n_in"]), saved["hidden"], saved["activation"])
        net.load_state_dict(saved["net"])
        net.eval()
        agent = MLPAgent(
            spec, net, bc.feature_kind, saved["hidden"], saved["activation"], kind, json.loads(saved["meta"])
        )
        history = json.loads(saved["history"])
        best = None if saved["best"] is None else (tuple(saved["best"][0]), *saved["best"][1:])
        rng.bit_generator.state = json.loads(saved["rng"])
        if saved["extra"] is not None:
            data = demos.concat(
                Demonstrations(
                    saved["extra"]["obs"].numpy(),
                    saved["extra"]["actions"].numpy(),
                    saved["extra"]["episode"].numpy(),
                    {},
                    spec,
                )
            )
            data.source = json.loads(saved["extra_source"])
        done = int(saved["round"])
        t0 -= float(saved["seconds"])
    else:
        if cfg.initial is not None:
            agent = load_initial(cfg.initial, spec)
            agent.kind = agent.name = kind
            if agent.feature_kind != bc.feature_kind:  # the refits continue the initial network: its features
                bc = BCConfig(**{**asdict(bc), "feature_kind": agent.feature_kind})
            t0 -= float(agent.meta.get("wall_s") or 0.0)  # the initial BC fit is part of DAgger's training time
            bc_hist = Path(cfg.initial, "history.json")
            h0 = json.loads(bc_hist.read_text()) if bc_hist.is_file() else {"best_val_loss": None, "epochs_run": None}
        else:
            fit0 = None if out is None else StateFile(fit_checkpoint_path(out), config_hash)
            agent, h0 = fit_bc(demos, bc, kind=kind, progress=progress, checkpoint=fit0)
        history = [
            {
                "round": 0,
                "beta": None,
                "samples": len(demos),
                "best_val_loss": h0["best_val_loss"],
                "epochs_run": h0["epochs_run"],
                "initial": cfg.initial,
                "wall_s": round(time.perf_counter() - t0, 2),
            }
        ]

    def consider(r: int, a: MLPAgent) -> None:
        nonlocal best
        if not val_tasks:
            return
        succ, err = rollout_score(a, env_id, val_tasks)
        history[-1].update({"validation_success": succ, "validation_error": err})
        key = (succ, -err)
        if best is None or key >= best[0]:
            best = (key, r, {k: v.detach().clone() for k, v in a.net.state_dict().items()})

    def save(r: int) -> None:
        if ck is None:
            return
        extra = None
        if len(data) > len(demos):
            extra = {
                k: torch.from_numpy(np.ascontiguousarray(getattr(data, k)[len(demos) :]))
                for k in ("obs", "actions", "episode")
            }
            extra["episode"] = extra["episode"] - int(demos.episode.max()) - 1
        ck.write(
            {
                "round": r,
                "bc": asdict(bc),
                "n_in": int(agent.net.x_mean.shape[0]),
                "hidden": list(agent.hidden),
                "activation": agent.activation,
                "net": agent.net.state_dict(),
                "meta": json.dumps(agent.meta),
                "history": json.dumps(history),
                "best": None if best is None else list(best),
                "rng": json.dumps(rng.bit_generator.state),
                "extra": extra,
                "extra_source": json.dumps(data.source),
                "seconds": time.perf_counter() - t0,
            }
        )

    if saved is None:
        consider(0, agent)
        save(0)
    oracle = make_agent(cfg.oracle, spec.with_N(None))
    refit = BCConfig(**{**asdict(bc), "epochs": cfg.finetune_epochs, "select_tasks": 0}) if cfg.finetune else bc
    rounds = tqdm(beta_schedule(cfg), desc="DAgger rounds", disable=not progress, initial=done)
    for r, beta in enumerate(rounds, start=1):
        if r <= done:
            continue  # finished before the interruption (its draws are in the restored generator)
        if cfg.task_source == "dataset":
            k = min(cfg.episodes_per_round, len(references))
            idx = rng.choice(len(references), k, replace=False)
            refs = [references[i] for i in idx]
            if k < cfg.episodes_per_round:
                refs += [references[i] for i in rng.choice(len(references), cfg.episodes_per_round - k)]
        else:
            sampler = TaskSampler(spec.passive) if spec.N is None else TaskSampler(spec.passive, N=spec.N)
            tasks = sampler.sample_many(cfg.episodes_per_round, seed=bc.seed * 1000 + r)
            refs = optimal_references(tasks, env_id)
        new = collect(
            spec,
            [x.task for x in refs],
            agent,
            oracle,
            beta,
            refs,
            rng,
            trusted_only=cfg.trusted_labels_only and cfg.oracle != "open-loop-expert",
            action_noise=float(cfg.action_noise),
            in_class_only=bool(cfg.class_consistent_labels),
        )
        data = data.concat(new)
        rcfg = BCConfig(**{**asdict(refit), "seed": bc.seed + r})
        agent, h = fit_bc(data, rcfg, init=agent if cfg.finetune else None, kind=kind)
        history.append(
            {
                "round": r,
                "beta": beta,
                "samples": len(data),
                "new_samples": len(new),
                "rollout_success": new.source["rollout_success"],
                "expert_step_fraction": new.source["expert_step_fraction"],
                "label_fraction": new.source["label_fraction"],
                "best_val_loss": h["best_val_loss"],
                "epochs_run": h["epochs_run"],
                "wall_s": round(time.perf_counter() - t0, 2),
            }
        )
        consider(r, agent)
        save(r)
    selected = cfg.rounds
    if best is not None:
        selected = best[1]
        agent.net.load_state_dict(best[2])
    wall = time.perf_counter() - t0
    agent.meta.update(
        {
            "seed": bc.seed,
            "samples": int(len(data)),
            "wall_s": round(wall, 2),
            "rounds": cfg.rounds,
            "oracle": cfg.oracle,
            "selected_round": selected,
        }
    )
    agent.meta["config_hash"] = config_hash
    if out is not None:
        agent.save(
            out,
            {
                "config.json": json.dumps({"dagger": asdict(cfg), "data": demos.source}, indent=1) + "\n",
                "history.json": json.dumps({"rounds": history, "selected_round": selected}, indent=1) + "\n",
            },
        )
        shutil.rmtree(Path(out) / "checkpoints", ignore_errors=True)  # the agent is finished
    return agent, {"rounds": history, "wall_s": wall, "samples": len(data), "selected_round": selected}


def round_checkpoint_path(out: str | Path) -> Path:
    """Where :func:`train_dagger` keeps its state after each finished round: ``out/checkpoints/dagger.pt``."""
    return Path(out) / "checkpoints" / "dagger.pt"


def fit_checkpoint_path(out: str | Path) -> Path:
    """Where :func:`train_dagger` keeps the state of its round-0 fit (without ``initial``)."""
    return Path(out) / "checkpoints" / "round0-fit.pt"


def _resolved(cfg: DAggerConfig, demos: Demonstrations) -> DAggerConfig:
    """``cfg`` with ``bc.env_id`` the demonstrations' env if it was None (:func:`training.learners.bc.resolved`)."""
    bc = resolved(cfg.bc, demos)
    return cfg if bc is cfg.bc else dataclasses.replace(cfg, bc=bc)


def dagger_settings(cfg: DAggerConfig, demos: Demonstrations) -> dict:
    """What a DAgger agent depends on (its ``config_hash``): the settings (the initial agent by its own
    ``config_hash``, not its path; ``bc.env_id`` resolved) and the demonstrations' identity."""
    initial = None
    if cfg.initial is not None:
        initial = read_agent_json(Path(cfg.initial)).get("config_hash")
    return settings_of(_resolved(cfg, demos), initial, bc_settings(cfg.bc, demos)["data"])


def settings_of(cfg: DAggerConfig, initial_hash: str | None, data: dict) -> dict:
    """The settings a DAgger agent's ``config_hash`` is taken of, from the initial agent's hash and the data's
    identity (:func:`dagger_settings`; the benchmark computes it before the initial agent exists)."""
    d = asdict(cfg)
    d["bc"] = config_dict(cfg.bc)
    d.pop("initial")
    if not d["select_tasks"]:
        d.pop("select_tasks")  # off: the hash of the agents made before the option existed
    if not d["action_noise"]:
        d.pop("action_noise")  # likewise
    if not d["class_consistent_labels"]:
        d.pop("class_consistent_labels")  # likewise
    return {"dagger": d, "initial": initial_hash, "data": data}


@dataclass
class DAggerCommand:
    """``python -m training.learners.dagger``: DAgger from a dataset of :mod:`training.datasets` (its demonstrations and tasks)."""

    dataset: str
    """Minari dataset id: the initial demonstrations and the rounds' tasks (the agent acts in its env; --env, if
    given, must be it)."""
    out: str
    """Output directory of the agent."""
    datasets_path: str | None = None
    """Directory of the dataset (the --out of python -m training.datasets generate; None: Minari's default)."""
    dagger: DAggerConfig = field(default_factory=DAggerConfig)
    """The DAgger settings (and the behaviour-cloning settings of every fit)."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.dagger`` (:class:`DAggerCommand`); bad input, a dataset that is missing, damaged or for
    another env, an ``--out`` with an agent of other settings or one another run is writing: one ``error:`` line,
    exit status 2, before training.  An ``--out`` with this agent already trained is reported as it is."""
    cmd = parse(
        DAggerCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.dagger",
        description=__doc__.split("\n\n")[0],
        aliases=BC_ALIASES,
        epilog=RESUME_EPILOG,
    )
    try:
        check_training_seed(cmd.dagger.bc.seed)
        check_output_dir(cmd.out)
        if cmd.dagger.initial is not None:
            read_agent_json(Path(cmd.dagger.initial))
        demos = load_demonstrations(cmd.dataset, cmd.datasets_path)
        spec = agent_spec(cmd.dagger.bc, demos)
        if cmd.dagger.initial is not None:
            load_initial(cmd.dagger.initial, spec)
        refs = load_references(cmd.dataset, cmd.datasets_path, env_id=cmd.dagger.bc.env_id)
        config_hash = settings_hash(dagger_settings(cmd.dagger, demos))
        done = finished_agent(cmd.out, config_hash, "DAgger agent")
        if done is None:
            for path in (round_checkpoint_path(cmd.out), fit_checkpoint_path(cmd.out)):
                StateFile(path, config_hash).require_resumable("DAgger run")
        lock = OutputLock(cmd.out, "training").acquire() if done is None else None
    except ValueError as exc:
        return fail(exc)
    if done is not None:
        rounds = json.loads(Path(cmd.out, "history.json").read_text())["rounds"]
        print(json.dumps({"out": cmd.out, "samples": done.get("samples"), "rounds": rounds[-1], "reused": True}))
        return 0
    torch.set_num_threads(1)
    try:
        agent, hist = train_dagger(demos, cmd.dagger, refs, cmd.out, progress=True)
    finally:
        lock.release()
    print(json.dumps({"out": cmd.out, "samples": hist["samples"], "rounds": hist["rounds"][-1]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
