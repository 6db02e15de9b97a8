"""DAgger on top of behaviour cloning, with the re-solving expert as the oracle.

```bash
python -m training.dagger --env RRPassiveShoulder-v0 --dataset rr/passive-shoulder/expert-v1 --datasets-path out/datasets \
    --out out/dagger/shoulder --rounds 4 --episodes-per-round 200 --seed 0
```

Round 0 is behaviour cloning on the expert demonstrations (:func:`training.bc.fit_bc`).  Round ``r >= 1``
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
entry per round: beta, aggregated samples, validation loss, the rollouts' success rate).
"""

from __future__ import annotations

from training._extras import require

require("torch", "minari", by="training.dagger")

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from rr_env import Task
from training.bc import BCConfig, Demonstrations, MLPAgent, fit_bc

__all__ = ["DAggerConfig", "collect", "train_dagger", "beta_schedule"]


ORACLES = ("resolving-expert", "closed-loop-expert", "open-loop-expert")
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
    oracle: str = "resolving-expert"
    """``"resolving-expert"`` (default: the optimum re-solved from every visited state), ``"closed-loop-expert"``
    (TVLQR with tracking weights near the plan: inconsistent labels, for ablations) or ``"open-loop-expert"``
    (time-indexed u*, for ablations)."""
    task_source: str = "dataset"
    """``"dataset"``: the demonstrations' tasks (their references known); ``"sampler"``: fresh tasks (cold solves)."""
    finetune: bool = True
    """Refit from the previous round's weights (else from scratch)."""
    finetune_epochs: int = 100
    """Epochs of each refit after round 0."""
    trusted_labels_only: bool = True
    """Keep only the labels the oracle marks as trusted (``last_trusted``): for the re-solving expert, successful
    re-solves (and TVLQR close to the plan in the last steps); for the closed-loop expert, states inside its
    trusted region (after its re-solve).  Elsewhere the action is a saturated extrapolation of TVLQR."""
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
        if not (0.0 <= self.beta0 <= 1.0 and 0.0 <= self.beta_decay <= 1.0):
            raise ValueError(f"beta0 and beta_decay must be in [0, 1], got {self.beta0!r}, {self.beta_decay!r}")
        if int(self.rounds) < 0 or int(self.episodes_per_round) < 1:
            raise ValueError("rounds must be >= 0 and episodes_per_round >= 1")


def beta_schedule(cfg: DAggerConfig) -> list[float]:
    """The expert probability of rounds 1..rounds."""
    return [cfg.beta0 * cfg.beta_decay ** (r - 1) for r in range(1, cfg.rounds + 1)]


def collect(env_id: str, tasks: Sequence[Task], actor, oracle, beta: float, references: Sequence[Any] | None = None,
            rng: np.random.Generator | None = None, trusted_only: bool = False) -> Demonstrations:
    """Roll out ``beta * oracle + (1 - beta) * actor`` on ``tasks`` (batched) and label every state with the oracle.

    Returns the visited observations with the oracle's actions (with ``trusted_only``, only those where the
    oracle's ``last_trusted`` flag is set); ``source`` holds the rollouts' success rate, the fraction of steps
    the oracle acted and the fraction of labels kept.
    """
    import gymnasium as gym

    import rr_env  # noqa: F401

    rng = np.random.default_rng(0) if rng is None else rng
    tasks = list(tasks)
    n = len(tasks)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(options={"tasks": tasks})
    for ag in {id(actor): actor, id(oracle): oracle}.values():
        if references is not None:
            ag.provide_references(list(references))
        ag.reset(tasks)
    done = np.zeros(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    O, A, E = [], [], []
    frozen = obs.copy()
    expert_steps = total_steps = n_labels = 0
    for _ in range(max(t.N for t in tasks) + 1):
        if done.all():
            break
        o_in = np.where(done[:, None], frozen, obs)
        a_o, _ = oracle.predict(o_in)
        use = rng.random(n) < beta
        if actor is oracle or use.all():
            a = a_o
        else:
            a_l, _ = actor.predict(o_in)
            a = np.where(use[:, None], a_o, a_l)
        act = np.flatnonzero(~done)
        labelled = act
        if trusted_only and getattr(oracle, "last_trusted", None) is not None and len(oracle.last_trusted) == n:
            labelled = act[oracle.last_trusted[act]]
        n_labels += len(labelled)
        O.append(obs[labelled])
        A.append(a_o[labelled])
        E.append(labelled)
        expert_steps += int(use[act].sum())
        total_steps += len(act)
        a = np.where(done[:, None], 0.0, a)
        obs, _, term, trunc, info = venv.step(a)
        ended = (term | trunc) & ~done
        for i in np.flatnonzero(ended).tolist():
            success[i] = bool(info["success"][i])
            frozen[i] = obs[i]
        done |= ended
    venv.close()
    E = np.concatenate(E)
    order = np.argsort(E, kind="stable")  # episode by episode, in time order
    return Demonstrations(np.concatenate(O)[order], np.concatenate(A)[order], E[order],
                          {"rollout_success": float(success.mean()), "beta": beta,
                           "expert_step_fraction": expert_steps / max(1, total_steps), "episodes": n,
                           "label_fraction": n_labels / max(1, total_steps)})


def _oracle(cfg: DAggerConfig, env_id: str):
    from training.agents import BUILTIN_AGENTS

    return BUILTIN_AGENTS[cfg.oracle](env_id)


def train_dagger(demos: Demonstrations, cfg: DAggerConfig, references: Sequence[Any] | None = None,
                 out: str | Path | None = None, progress: bool = False) -> tuple[MLPAgent, dict]:
    """DAgger from the demonstrations (module docstring); ``references`` are the training tasks' optimal solves.

    With ``task_source="dataset"`` the round tasks are drawn (without replacement within a round) from
    ``references``; with ``"sampler"`` fresh tasks are drawn with ``np.random.default_rng([seed, round])`` and solved cold.
    """
    from tqdm import tqdm

    from training.suites import check_training_seed, optimal_references, passive_of

    bc = cfg.bc
    env_id = bc.env_id.split(":", 1)[-1]
    check_training_seed(bc.seed)
    t0 = time.perf_counter()
    if cfg.task_source == "dataset" and not references:
        raise ValueError("task_source='dataset' needs the references (tasks and optimal solves) of the demonstrations")
    if cfg.initial is not None:
        agent = MLPAgent.load(cfg.initial)
        if agent.env_id != env_id:
            raise ValueError(f"DAggerConfig.initial {cfg.initial!r} was trained on {agent.env_id!r}, not {env_id!r}")
        agent.kind = agent.name = "dagger"
        if agent.feature_kind != bc.feature_kind:  # the refits continue the initial network: its features
            bc = BCConfig(**{**asdict(bc), "feature_kind": agent.feature_kind})
        t0 -= float(agent.meta.get("wall_s") or 0.0)  # the initial BC fit is part of DAgger's training time
        bc_hist = Path(cfg.initial, "history.json")
        h0 = json.loads(bc_hist.read_text()) if bc_hist.is_file() else {"best_val_loss": None, "epochs_run": None}
    else:
        agent, h0 = fit_bc(demos, bc, kind="dagger", progress=progress)
    history = [{"round": 0, "beta": None, "samples": len(demos), "best_val_loss": h0["best_val_loss"],
                "epochs_run": h0["epochs_run"], "initial": cfg.initial, "wall_s": round(time.perf_counter() - t0, 2)}]
    oracle = _oracle(cfg, env_id)
    rng = np.random.default_rng([bc.seed, 1])
    data = demos
    refit = BCConfig(**{**asdict(bc), "epochs": cfg.finetune_epochs}) if cfg.finetune else bc
    for r, beta in enumerate(tqdm(beta_schedule(cfg), desc="DAgger rounds", disable=not progress), start=1):
        if cfg.task_source == "dataset":
            k = min(cfg.episodes_per_round, len(references))
            idx = rng.choice(len(references), k, replace=False)
            refs = [references[i] for i in idx]
            if k < cfg.episodes_per_round:
                refs += [references[i] for i in rng.choice(len(references), cfg.episodes_per_round - k)]
        else:
            from rr_env import TaskSampler

            tasks = TaskSampler(passive_of(env_id)).sample_many(cfg.episodes_per_round, seed=bc.seed * 1000 + r)
            refs = optimal_references(tasks, env_id)
        new = collect(env_id, [x.task for x in refs], agent, oracle, beta, refs, rng,
                      trusted_only=cfg.trusted_labels_only and cfg.oracle != "open-loop-expert")
        data = data.concat(new)
        rcfg = BCConfig(**{**asdict(refit), "seed": bc.seed + r})
        agent, h = fit_bc(data, rcfg, init=agent if cfg.finetune else None, kind="dagger")
        history.append({"round": r, "beta": beta, "samples": len(data), "new_samples": len(new),
                        "rollout_success": new.source["rollout_success"],
                        "expert_step_fraction": new.source["expert_step_fraction"],
                        "label_fraction": new.source["label_fraction"],
                        "best_val_loss": h["best_val_loss"], "epochs_run": h["epochs_run"],
                        "wall_s": round(time.perf_counter() - t0, 2)})
    wall = time.perf_counter() - t0
    agent.meta.update({"seed": bc.seed, "samples": int(len(data)), "wall_s": round(wall, 2), "rounds": cfg.rounds,
                       "oracle": cfg.oracle})
    if out is not None:
        agent.save(out)
        Path(out, "config.json").write_text(json.dumps({"dagger": asdict(cfg), "data": demos.source}, indent=1) + "\n")
        Path(out, "history.json").write_text(json.dumps({"rounds": history}, indent=1) + "\n")
    return agent, {"rounds": history, "wall_s": wall, "samples": len(data)}


def _main(argv: Iterable[str] | None = None) -> int:
    import argparse

    import torch

    from training.bc import load_minari

    p = argparse.ArgumentParser(prog="python -m training.dagger", description="DAgger with the closed-loop expert.")
    p.add_argument("--env", default="RRPassiveShoulder-v0")
    p.add_argument("--dataset", required=True, help="Minari dataset id (the initial demonstrations)")
    p.add_argument("--datasets-path", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, default=DAggerConfig.rounds)
    p.add_argument("--episodes-per-round", type=int, default=DAggerConfig.episodes_per_round)
    p.add_argument("--beta0", type=float, default=DAggerConfig.beta0)
    p.add_argument("--beta-decay", type=float, default=DAggerConfig.beta_decay)
    p.add_argument("--oracle", default=DAggerConfig.oracle, choices=ORACLES)
    p.add_argument("--initial", default=None, help="directory of a trained BC agent to start from (round 0)")
    p.add_argument("--finetune-epochs", type=int, default=DAggerConfig.finetune_epochs)
    p.add_argument("--features", default=BCConfig.feature_kind, help="feature set of the fits (if no --initial)")
    p.add_argument("--no-mirror", action="store_true", help="do not add the reflected training steps")
    a = p.parse_args(None if argv is None else list(argv))
    torch.set_num_threads(1)
    from training.bc import references_from_minari

    demos = load_minari(a.dataset, a.datasets_path)
    refs = references_from_minari(a.dataset, a.env, a.datasets_path)
    bc = BCConfig(env_id=a.env, seed=a.seed, feature_kind=a.features, mirror=not a.no_mirror)
    cfg = DAggerConfig(bc=bc, rounds=a.rounds, episodes_per_round=a.episodes_per_round, beta0=a.beta0,
                       beta_decay=a.beta_decay, oracle=a.oracle, initial=a.initial, finetune_epochs=a.finetune_epochs)
    agent, hist = train_dagger(demos, cfg, refs, a.out, progress=True)
    print(json.dumps({"out": a.out, "samples": hist["samples"], "rounds": hist["rounds"][-1]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
