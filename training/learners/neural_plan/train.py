"""Training a neural plan agent from a branch atlas: pieces, their plan networks, the gate.

```bash
python -m training.learners.neural_plan --atlas out/atlas/elbow.npz --env RRPassiveElbow-v0 --out out/neural-plan/elbow
```

1. **Pieces.**  Each branch's *region* is where it is the lowest branch (the atlas's grid nodes), grown by
   ``margin`` rad among the nodes the atlas keeps of it (so that its network is right where the gate may choose
   it by a small mistake).  The region is cut into ``ceil(volume / piece_volume)`` pieces by k-means (a fixed
   start: farthest points), each piece training on the region's nodes within ``margin`` of its Voronoi cell.
2. **Plan networks**, one per piece (:func:`training.learners.neural_plan.fit.fit_branch`: the torques and the final state,
   Sobolev term, float64, Adam then L-BFGS), one job each on the process pool or Ray.  The feedback's states and
   gains are not learned: the agent derives them from the plan (:func:`training.learners.neural_plan.agent.plan_tail`).
3. **The gate**: a classifier of the lowest branch at the grid nodes, choosing among the branches with pieces.

Measured on the atlas's held-out points (tasks of the sampler solved on every branch near them, never trained
on): the plan error of each branch's network, the gate's accuracy and the energy of its mistakes (J of the
chosen branch over J of the lowest), and the plan error of the whole policy (the gate's branch against the
lowest one's optimum).  Saved in ``--out``: ``model.npz``, ``history.json``, ``config.json``, ``agent.json``.
"""

from __future__ import annotations

from training.common.extras import require

require("torch", by="training.learners.neural_plan")

import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from training.atlas.store import Atlas  # noqa: E402
from training.common.io import atomic_write_text  # noqa: E402
from training.common.parallel import run_tasks  # noqa: E402
from training.common.provenance import settings_hash  # noqa: E402
from training.common.registry import read_agent_json  # noqa: E402
from training.common.spec import EnvSpec, bare_env_id  # noqa: E402
from training.learners.neural_plan.agent import KIND, NeuralPlanAgent, neural_plan_spec  # noqa: E402
from training.learners.neural_plan.fit import BranchData, FitSettings, GateSettings, fit_branch, fit_gate  # noqa: E402
from training.learners.neural_plan.model import NeuralPlan  # noqa: E402
from training.suites import check_training_seed  # noqa: E402

__all__ = [
    "NeuralPlanConfig",
    "train_neural_plan",
    "fit_neural_plan",
    "evaluate_on_points",
    "atlas_identity",
    "agent_env",
    "neural_plan_settings",
    "atlas_pieces",
    "gate_data",
    "piece_data",
]


@dataclass
class NeuralPlanConfig:
    """Settings of a neural plan agent (module docstring)."""

    env_id: str = "RRPassiveElbow-v0"
    """Env the agent acts in (the atlas's family)."""
    seed: int = 0
    """Seed of the networks' initialisation."""
    piece_volume: float = 0.9
    """Target volume of a piece in the family's key space [rad^d, d the key's size: 3 on the passive elbow, 4 on
    the passive shoulder, :mod:`training.atlas.family`]: a branch's region is cut into
    ``ceil(volume / piece_volume)`` pieces, one plan network each (module docstring)."""
    min_rows: int = 10
    """A piece with fewer atlas nodes than this gets no network (the branch's other pieces cover its cell; a branch
    left with none is not the gate's to choose)."""
    margin: float = 0.3
    """How far beyond its lowest region a branch, and beyond its Voronoi cell a piece, trains [rad]."""
    hidden: list[int] = field(default_factory=lambda: [96, 96, 96])
    """Hidden layer widths of each piece's plan network (tanh)."""
    adam_steps: int = 500
    """Full-batch Adam steps of a piece's plan network ..."""
    lbfgs_steps: int = 1500
    """... then L-BFGS iterations."""
    lr: float = 3e-3
    """Adam's first learning rate (cosine decay)."""
    sobolev: float = 0.1
    """Weight of the loss on the plan's derivatives in the key (the atlas's sensitivities)."""
    state_weight: float = 1.0
    """Weight of the final state's loss beside the torques' (its fixed components are the target's anyway)."""
    gate_hidden: list[int] = field(default_factory=lambda: [128, 128, 128])
    """Hidden layer widths of the gate."""
    gate_steps: int = 3000
    """Adam steps of the gate."""
    gate_dtype: str = "float64"
    """Precision of the gate's fit: float64 or float32 (about 3x faster; its weights are stored in ``dtype``)."""
    gate_batch: int | None = None
    """Grid nodes per step of the gate's fit (drawn with replacement); None: all of them
    (``benchmarks/neural_plan_gate.py`` measures both)."""
    dtype: str = "float32"
    """Precision the weights are stored (and act) in: float32 (each weight rounded to 2**-24 relative) or
    float64."""
    feedback_from: float = 0.75
    """Fraction of the horizon after which the TVLQR feedback acts."""

    def __post_init__(self) -> None:
        check_training_seed(self.seed)
        if not float(self.piece_volume) > 0.0:
            raise ValueError(f"NeuralPlanConfig.piece_volume must be > 0, got {self.piece_volume!r}")
        if not float(self.margin) >= 0.0:
            raise ValueError(f"NeuralPlanConfig.margin must be >= 0, got {self.margin!r}")
        for name in ("dtype", "gate_dtype"):
            if getattr(self, name) not in ("float32", "float64"):
                raise ValueError(f"NeuralPlanConfig.{name} must be 'float32' or 'float64', got {getattr(self, name)!r}")
        b = self.gate_batch
        if b is not None and (isinstance(b, bool) or not isinstance(b, int) or b < 1):
            raise ValueError(f"NeuralPlanConfig.gate_batch must be a positive integer or None, got {b!r}")
        if not 0.0 <= float(self.feedback_from) <= 1.0:
            raise ValueError(f"NeuralPlanConfig.feedback_from must lie in [0, 1], got {self.feedback_from!r}")
        for name in ("hidden", "gate_hidden"):
            v = getattr(self, name)
            if (
                not isinstance(v, (list, tuple))
                or not v
                or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in v)
            ):
                raise ValueError(f"NeuralPlanConfig.{name} must be a non-empty list of positive integers, got {v!r}")
        if isinstance(self.min_rows, bool) or not isinstance(self.min_rows, int) or self.min_rows < 2:
            raise ValueError(f"NeuralPlanConfig.min_rows must be an integer >= 2, got {self.min_rows!r}")
        for name in ("adam_steps", "lbfgs_steps", "gate_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"NeuralPlanConfig.{name} must be an integer >= 0, got {v!r}")
        if self.adam_steps + self.lbfgs_steps < 1:
            raise ValueError("NeuralPlanConfig: adam_steps + lbfgs_steps must be >= 1")
        if not float(self.lr) > 0.0 or not float(self.sobolev) >= 0.0 or not float(self.state_weight) >= 0.0:
            raise ValueError(
                f"NeuralPlanConfig: lr must be > 0 and sobolev, state_weight >= 0, got {self.lr!r}, "
                f"{self.sobolev!r}, {self.state_weight!r}"
            )

    def plan_settings(self, seed: int) -> FitSettings:
        return FitSettings(
            hidden=list(self.hidden),
            adam_steps=self.adam_steps,
            lbfgs_steps=self.lbfgs_steps,
            lr=self.lr,
            sobolev=self.sobolev,
            state_weight=self.state_weight,
            gain_weight=0.0,
            seed=seed,
        )

    def gate_settings(self, seed: int) -> GateSettings:
        return GateSettings(
            hidden=list(self.gate_hidden),
            steps=self.gate_steps,
            lr=self.lr,
            seed=seed,
            dtype=self.gate_dtype,
            batch=self.gate_batch,
        )


# --------------------------------------------------------------------------------------------------------
# Pieces
# --------------------------------------------------------------------------------------------------------
def _kmeans(keys: np.ndarray, k: int, iters: int = 50) -> np.ndarray:
    """``k`` centres of ``keys`` by Lloyd's iterations from farthest-point starts (deterministic)."""
    centers = [keys[0]]
    d = np.linalg.norm(keys - keys[0], axis=1)
    while len(centers) < min(k, len(keys)):
        j = int(np.argmax(d))
        centers.append(keys[j])
        d = np.minimum(d, np.linalg.norm(keys - keys[j], axis=1))
    C = np.array(centers)
    for _ in range(iters):
        lab = np.argmin(np.linalg.norm(keys[:, None] - C[None], axis=2), axis=1)
        new = np.array([keys[lab == i].mean(0) if np.any(lab == i) else C[i] for i in range(len(C))])
        if np.allclose(new, C):
            break
        C = new
    return C


def _pieces(atlas: Atlas, config: NeuralPlanConfig) -> tuple[list[tuple[int, np.ndarray, np.ndarray]], dict]:
    """``[(branch, centre, rows of atlas.nodes)]`` per piece, and per branch its region's rows (module docstring)."""
    grid = atlas.grid
    cell = float(np.prod(grid.spacing))
    keys_all = grid.keys()
    out, regions = [], {}
    for b in range(len(atlas.branches)):
        low = np.flatnonzero(atlas.lowest == b)
        rows = atlas.rows_of(b)
        if not len(low) or not len(rows):
            continue
        lk = keys_all[low]
        rk = atlas.nodes["key"][rows]
        near = np.array([np.min(np.linalg.norm(lk - k, axis=1)) for k in rk]) <= config.margin + 1e-9
        region = rows[near]
        regions[b] = region
        k = max(1, int(math.ceil(len(low) * cell / float(config.piece_volume))))
        C = _kmeans(lk, k)
        rk = atlas.nodes["key"][region]
        dist = np.linalg.norm(rk[:, None] - C[None], axis=2)
        nearest = dist.min(1)
        for i, c in enumerate(C):
            mine = region[dist[:, i] <= nearest + 2.0 * config.margin]
            if len(mine) >= config.min_rows:
                out.append((b, c, mine))
    return out, regions


def _data(atlas: Atlas, rows: np.ndarray) -> BranchData:
    """The rows' torques and final state (the plan networks' outputs) with their sensitivities."""
    nd = atlas.nodes
    return BranchData(
        nd["key"][rows],
        nd["U"][rows],
        nd["X"][rows][:, -1:],
        None,
        nd["gU"][rows].astype(np.float64),
        nd["gX"][rows][:, -1:].astype(np.float64),
    )


def _heldout_rows(atlas: Atlas, branch: int) -> BranchData | None:
    h = atlas.heldout
    r = np.flatnonzero(h.rows["branch"] == branch)
    if not len(r):
        return None
    return BranchData(
        h.keys[h.rows["point"][r]],
        h.rows["U"][r],
        h.rows["X"][r][:, -1:],
        None,
        h.rows["gU"][r].astype(np.float64),
        h.rows["gX"][r][:, -1:].astype(np.float64),
    )


def _subset(d: BranchData | None, keep: np.ndarray) -> BranchData | None:
    if d is None or not keep.any():
        return None
    return BranchData(d.key[keep], d.U[keep], d.X[keep], None if d.K is None else d.K[keep], d.gU[keep], d.gX[keep])


def atlas_pieces(atlas: Atlas, config: NeuralPlanConfig) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """``[(branch, centre, rows of atlas.nodes)]``: the pieces ``config`` cuts the atlas's branches into (module
    docstring)."""
    return _pieces(atlas, config)[0]


def gate_data(atlas: Atlas, pieces: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the gate learns: ``(keys, labels, choices)``, the lowest branch at every grid node that has one among
    the branches with plan networks (``choices``; ``pieces``: those of :func:`_pieces`)."""
    choices = np.unique([p[0] for p in pieces])
    nodes = np.flatnonzero(np.isin(atlas.lowest, choices))
    return atlas.grid.keys()[nodes], atlas.lowest[nodes], choices


@dataclass(frozen=True)
class _FitJob:
    index: int
    """The piece."""
    train: BranchData
    val: BranchData | None
    settings: FitSettings


def piece_data(
    atlas: Atlas, config: NeuralPlanConfig, pieces: list | None = None
) -> list[tuple[int, BranchData, BranchData | None]]:
    """Per piece of ``atlas`` (``pieces``: those of :func:`_pieces`): ``(index, training rows, held-out rows)``, the
    held-out rows the atlas's held-out points of the piece's branch inside the piece's Voronoi cell (None: none)."""
    pieces = atlas_pieces(atlas, config) if pieces is None else pieces
    out = []
    for i, (b, _, rows) in enumerate(pieces):
        val = _heldout_rows(atlas, b)
        if val is not None:
            mine = np.array(
                [
                    int(np.argmin([np.linalg.norm(k - cc) if bb == b else np.inf for bb, cc, _ in pieces])) == i
                    for k in val.key
                ]
            )
            val = _subset(val, mine)
        out.append((i, _data(atlas, rows), val))
    return out


def _fit_job(job: _FitJob):
    """One piece's fit on one thread (two pieces on two workers are faster than one on two threads); the thread
    count is restored after, so an inline fit (``workers=0``) leaves the caller's alone."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return fit_branch(job.train, job.val, job.settings)
    finally:
        torch.set_num_threads(threads)


# --------------------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------------------
def agent_env(atlas: Atlas, config: NeuralPlanConfig, spec: EnvSpec | None = None) -> EnvSpec:
    """The env the agent of ``atlas`` acts in, what its ``agent.json`` records: ``spec`` (an env of
    ``config.env_id``), by default the registered env with its default arm and settings and its default sampler's
    tasks of the atlas's N.  ``ValueError`` naming both if its passive joint, arm or N is not the atlas's (an agent
    of another arm is refused, never trained on optima that are not its own)."""
    if spec is None:
        spec = neural_plan_spec(config.env_id, atlas.N)
    elif spec.env_id != bare_env_id(config.env_id):
        raise ValueError(f"the env spec is of {spec.env_id}, the neural plan's config of {config.env_id}")
    if spec.passive != atlas.passive:
        raise ValueError(f"an atlas of the passive {atlas.passive} cannot train an agent of {spec.env_id}")
    atlas.require_env(spec, what="the atlas", other_what="the env of the agent")
    return spec if spec.N is not None else spec.with_N(atlas.N)


def fit_neural_plan(
    atlas: Atlas,
    config: NeuralPlanConfig,
    *,
    spec: EnvSpec | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[NeuralPlan, dict]:
    """The neural plan of ``atlas`` (module docstring) and its history, for the env ``spec`` (:func:`agent_env`:
    ``ValueError`` if its arm is not the atlas's); the fits run as jobs on ``workers`` local processes (0: inline)
    or the Ray cluster at ``ray_address``."""
    t0 = time.perf_counter()
    say = progress or (lambda m: None)
    agent_env(atlas, config, spec)
    pieces, regions = _pieces(atlas, config)
    if not pieces:
        raise ValueError("the atlas has no branch that is lowest anywhere")
    jobs = [
        _FitJob(i, train, val, config.plan_settings(config.seed * 1000 + i))
        for i, train, val in piece_data(atlas, config, pieces)
    ]
    say(f"{len(pieces)} pieces of {len(regions)} branches")
    fitted: dict = {}
    for i, out in run_tasks(_fit_job, jobs, workers=workers, ray_address=ray_address):
        if not out.ok:
            raise RuntimeError(f"fitting piece {i} failed: {out.error}")
        fitted[i] = out.value
        say(
            f"fitted piece {i} (branch {pieces[i][0]}): held-out plan error {out.value[1]['val_plan_error_median']:.4%} "
            f"({len(fitted)}/{len(jobs)})"
        )
    plan_nets, piece_hist = [], []
    for i in range(len(jobs)):
        net, h = fitted[i]
        plan_nets.append(net)
        piece_hist.append(
            {
                "branch": pieces[i][0],
                "rows": h["rows"],
                "val_rows": h["val_rows"],
                "val_plan_error_median": h["val_plan_error_median"],
                "wall_s": h["wall_s"],
            }
        )
    gate_keys, gate_labels, choices = gate_data(atlas, pieces)
    gate, gate_hist = fit_gate(gate_keys, gate_labels, choices, config.gate_settings(config.seed))
    model = NeuralPlan(
        passive=atlas.passive,
        params=atlas.params,
        N=atlas.N,
        box=atlas.box,
        windings=[b.winding for b in atlas.branches],
        labels=[b.label() for b in atlas.branches],
        gate=gate,
        piece_branch=np.array([p[0] for p in pieces], dtype=np.int64),
        piece_center=np.array([p[1] for p in pieces]),
        plan_nets=plan_nets,
        dtype=config.dtype,
    )
    model = _stored(model)
    hist = {
        "pieces": piece_hist,
        "gate": gate_hist,
        "parameters": model.parameters,
        "bytes": model.nbytes,
        "heldout": evaluate_on_points(model, atlas),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    return model, hist


def _stored(model: NeuralPlan) -> NeuralPlan:
    """The model as it acts once saved: its weights rounded to the stored precision."""
    if model.dtype == "float64":
        return model
    for net in [model.gate, *model.plan_nets]:
        net.mlp.weights = [W.astype(model.dtype) for W in net.mlp.weights]
        net.mlp.biases = [b.astype(model.dtype) for b in net.mlp.biases]
        if getattr(net, "linear", None) is not None:
            net.linear = net.linear.astype(model.dtype)
    return model


def evaluate_on_points(model: NeuralPlan, atlas: Atlas) -> dict:
    """The model on the atlas's held-out points (module docstring): plan errors, gate accuracy, mistakes' energy."""
    h = atlas.heldout
    if not len(h):
        return {}
    low = h.lowest()
    own, policy, ratio, right = [], [], [], []
    for r in range(len(h.rows["J"])):  # every branch's network at the points where the atlas solved the branch
        key, b = h.keys[h.rows["point"][r]], int(h.rows["branch"][r])
        if not np.any(model.piece_branch == b):
            continue
        _, U, _ = model.plan(key, b)
        own.append(np.linalg.norm(U - h.rows["U"][r]) / np.linalg.norm(h.rows["U"][r]))
    for i, r in enumerate(low):
        if r < 0:
            continue
        key = h.keys[i]
        b, U, _ = model.plan(key)
        right.append(b == int(h.rows["branch"][r]))
        policy.append(np.linalg.norm(U - h.rows["U"][r]) / np.linalg.norm(h.rows["U"][r]))
        mine = np.flatnonzero((h.rows["point"] == i) & (h.rows["branch"] == b))
        ratio.append(h.rows["J"][mine[0]] / h.rows["J"][r] if len(mine) else math.inf)
    q = lambda a, p: float(np.quantile(a, p)) if len(a) else None  # noqa: E731
    ratio, wrong = np.array(ratio), ~np.array(right, dtype=bool)
    known = ratio[wrong & np.isfinite(ratio)]  # a mistake onto a branch the atlas did not solve there: unknown J
    return {
        "points": int(np.sum(low >= 0)),
        "branch_plan_error": {"median": q(own, 0.5), "q90": q(own, 0.9), "n": len(own)},
        "policy_plan_error": {"median": q(policy, 0.5), "q90": q(policy, 0.9)},
        "gate_accuracy": float(np.mean(right)) if right else None,
        "gate_mistakes_energy": {
            "median": q(known, 0.5),
            "max": float(np.max(known)) if len(known) else None,
            "mistakes": int(np.sum(wrong)),
            "unknown": int(np.sum(wrong & ~np.isfinite(ratio))),
        },
    }


def atlas_identity(path: str | Path) -> str:
    """What identifies an atlas's data: the sha256 of its file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def neural_plan_settings(config: NeuralPlanConfig, atlas_id: str, spec: EnvSpec | None = None) -> dict:
    """What an agent's ``config_hash`` is made of (``config.json``): its config, its atlas's identity and, when one
    is given, the env spec it is trained for (none: the default of :func:`agent_env`)."""
    out = {"neural_plan": asdict(config), "atlas": atlas_id}
    if spec is not None:
        out["env"] = spec.to_dict()
    return out


def train_neural_plan(
    atlas_path: str | Path,
    config: NeuralPlanConfig,
    out: str | Path,
    *,
    atlas_hash: str | None = None,
    spec: EnvSpec | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[NeuralPlanAgent, dict]:
    """Fit the neural plan of the atlas in ``atlas_path`` and save the agent in ``out``; an ``out`` holding the
    agent of these settings is loaded (``hist["reused"]`` True).  ``atlas_hash``: what identifies the atlas (default:
    :func:`atlas_identity`, its file's sha256; the benchmark gives its :func:`training.atlas.build.atlas_hash`).
    ``spec``: the env the agent acts in (:func:`agent_env`; ``ValueError`` if its passive joint, arm or N is not the
    atlas's).  ``config.json`` records the settings the agent's ``config_hash`` is made of
    (:func:`neural_plan_settings`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = neural_plan_settings(config, atlas_hash or atlas_identity(atlas_path), spec)
    config_hash = settings_hash(settings)
    if (out / "agent.json").exists() and read_agent_json(out).get("config_hash") == config_hash:
        return NeuralPlanAgent.load(out), {**json.loads((out / "history.json").read_text()), "reused": True}
    atlas = Atlas.load(atlas_path)
    env = agent_env(atlas, config, spec)
    model, hist = fit_neural_plan(atlas, config, spec=env, workers=workers, ray_address=ray_address, progress=progress)
    meta = {
        "kind": KIND,
        "env_id": config.env_id,
        "passive": model.passive,
        "N": model.N,
        "spec": env.to_dict(),
        "config": asdict(config),
        "config_hash": config_hash,
        "feedback_from": config.feedback_from,
        "samples": int(len(atlas)),
        "wall_s": hist["wall_s"],
        "atlas": str(atlas_path),
        "parameters": model.parameters,
        "bytes": model.nbytes,
    }
    agent = NeuralPlanAgent(model, env, config.feedback_from, meta)
    agent.save(out)
    atomic_write_text(out / "history.json", json.dumps(hist, indent=1))
    atomic_write_text(out / "config.json", json.dumps(settings, indent=1))
    atomic_write_text(out / "agent.json", json.dumps(meta, indent=1))
    return agent, hist
