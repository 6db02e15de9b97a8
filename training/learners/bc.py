"""Behaviour cloning: an MLP policy fitted to expert demonstrations (own torch code), and the saved :class:`MLPAgent`.

```bash
python -m training.learners.bc --env RRPassiveShoulder-v0 --dataset rr/passive-shoulder/expert-v1 --datasets-path out/datasets \
    --out out/bc/shoulder --seed 0
```

The policy maps the features of the observation (:mod:`training.features`, default ``"terminal"``) to the
normalised torque; the training split is doubled by the arm's mirror symmetry (``mirror``).  Inputs and targets
are standardised with the training split's mean and standard deviation, stored in the model (buffers of
:class:`MLPPolicy`), so a saved agent is self-contained.  Episodes (not steps) are split into training and
validation sets (``val_fraction``); training stops when the validation loss has not improved for ``patience``
epochs and the best epoch's weights are kept.  With ``select_tasks = n`` the weights are chosen by what matters
instead of the loss: every ``select_every`` epochs (and at the best-loss epoch) the policy is rolled out on ``n``
validation tasks of the env's sampler (:func:`validation_tasks`: neither training nor held-out tasks) and the
weights with the highest success, then the lowest median final error, are kept (a loss a little lower can lose
the last step's precision).

The agent acts for the env of its demonstrations (a dataset's recorded env spec: ``max_torque``, N); a dataset of
the other passive joint than ``env_id`` is refused.

Saved in ``--out``: ``agent.json`` (kind, env, max_torque, N, feature set, ``config_hash``), ``model.pt`` (weights
and normalisation), ``config.json`` (the :class:`BCConfig` and the data it saw) and ``history.json`` (losses per
epoch); ``agent.json`` is written last, so a directory that has it is a finished agent.  While it trains,
``checkpoints/bc.pt`` holds the fit's whole state (every :data:`CHECKPOINT_SECONDS`): an interrupted run started
again continues from it to the same agent (removed once the agent is saved).
"""

from __future__ import annotations

from training.common.extras import require

require("torch", "minari", by="training.learners.bc")

import io  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterable, Sequence  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Literal  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402
from tqdm import tqdm  # noqa: E402

from rr_env.cli import check_output_dir, fail, interruptible, parse  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.checkpoint import CHECKPOINT_DIR, StateFile  # noqa: E402
from training.common.demonstrations import Demonstrations  # noqa: E402
from training.common.io import OutputLock, atomic_write_bytes, atomic_write_text  # noqa: E402
from training.common.observation import TIME_LEFT_FRACTION, steps_left  # noqa: E402
from training.common.provenance import settings_hash  # noqa: E402
from training.common.registry import read_agent_json  # noqa: E402
from training.common.rollout import rollout  # noqa: E402
from training.common.spec import EnvSpec, env_spec, saved_spec  # noqa: E402
from training.common.validation import validation_tasks  # noqa: E402
from training.datasets.reader import load_demonstrations  # noqa: E402
from training.features import FeatureSet, features, mirror_observations  # noqa: E402
from training.suites import check_training_seed  # noqa: E402

__all__ = [
    "BCConfig",
    "MLPPolicy",
    "MLPAgent",
    "fit_bc",
    "train_bc",
    "step_weights",
    "BCCommand",
    "bc_settings",
    "agent_spec",
    "resolved",
    "CHECKPOINT_SECONDS",
    "checkpoint_path",
    "settings_of",
    "config_dict",
    "finished_agent",
    "rollout_score",
]


@dataclass
class BCConfig:
    """Behaviour-cloning settings."""

    env_id: str | None = None
    """Environment id; None (the default): the demonstrations' env (a dataset records it); an id given must be
    the dataset's env."""
    hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden layer widths of the MLP."""
    activation: Literal["silu", "tanh", "relu"] = "silu"
    """``"silu"``, ``"tanh"`` or ``"relu"``."""
    feature_kind: FeatureSet = "terminal"
    """Feature set of :mod:`training.features` (``"terminal"``: the invariant features and the last steps' gains)."""
    epochs: int = 300
    """Maximum number of epochs."""
    batch_size: int = 512
    """Minibatch size."""
    lr: float = 1e-3
    """Adam learning rate (cosine-decayed to lr / 20 over ``epochs``)."""
    weight_decay: float = 0.0
    """AdamW weight decay."""
    val_fraction: float = 0.1
    """Fraction of episodes held out for validation (at least one episode)."""
    patience: int = 30
    """Early stopping: epochs without a better validation loss."""
    seed: int = 0
    """Seed of the split, the initialisation and the minibatches."""
    final_steps: int = 4
    """The last control steps of an episode whose samples get ``final_steps_weight`` in the loss."""
    final_steps_weight: float = 1.0
    """Loss weight of the last ``final_steps`` steps (others 1).  The final state is decided there: with two
    steps left the two remaining controls must cancel the deviation accumulated so far (a high-gain, deadbeat
    correction), and a uniform loss spends ~3 % of its weight on them."""
    mirror: bool = True
    """Add the reflection of every training step (:func:`training.features.mirror_observations`: optimal for the
    reflected task); the validation episodes stay as they are."""
    select_tasks: int = 0
    """Choose the weights by rollout success on this many validation tasks (module docstring; 0: by the
    validation loss)."""
    select_every: int = 10
    """Epochs between the rollouts of ``select_tasks``."""

    def __post_init__(self) -> None:
        if self.env_id is not None and not isinstance(self.env_id, str):
            raise ValueError(
                f"BCConfig.env_id must be an env id or None (the demonstrations' env), got {self.env_id!r}"
            )
        hidden = self.hidden if isinstance(self.hidden, (list, tuple)) else None
        if hidden is None or any(not _is_int(h) or h < 1 for h in hidden):
            raise ValueError(f"BCConfig.hidden must be a list of positive layer widths, got {self.hidden!r}")
        self.hidden = tuple(int(h) for h in hidden)
        if self.activation not in ("silu", "tanh", "relu"):
            raise ValueError(f"BCConfig.activation must be silu, tanh or relu, got {self.activation!r}")
        for k, positive in (("lr", True), ("final_steps_weight", True), ("weight_decay", False)):
            v = getattr(self, k)
            if not _is_real(v) or not math.isfinite(v) or (v <= 0 if positive else v < 0):
                raise ValueError(
                    f"BCConfig.{k} must be a {'positive' if positive else 'non-negative'} finite number, got {v!r}"
                )
        if not _is_real(self.val_fraction) or not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"BCConfig.val_fraction must be in (0, 1), got {self.val_fraction!r}")
        for k in ("epochs", "batch_size", "patience", "select_every", "final_steps"):
            if not _is_int(getattr(self, k)) or getattr(self, k) < 1:
                raise ValueError(f"BCConfig.{k} must be a positive integer, got {getattr(self, k)!r}")
        for k in ("select_tasks", "seed"):
            if not _is_int(getattr(self, k)) or getattr(self, k) < 0:
                raise ValueError(f"BCConfig.{k} must be an integer >= 0, got {getattr(self, k)!r}")
        if not isinstance(self.mirror, bool):
            raise ValueError(f"BCConfig.mirror must be true or false, got {self.mirror!r}")


def _is_int(v) -> bool:
    """An integer (numpy's too), not a bool."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v) -> bool:
    """A real number (an int or a float, numpy's too), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def rollout_score(agent: Agent, env_id: str, tasks: Sequence) -> tuple[float, float]:
    """``(success rate, median final error in tolerances)`` of ``agent`` on ``tasks`` (one episode each)."""
    agent.reset(list(tasks))
    run = rollout(env_id, tasks, lambda o: agent.predict(o, deterministic=True)[0])
    scaled = [e.scaled_error(run.config.tolerances) for e in run.ends]
    return float(np.mean([e.success for e in run.ends])), float(np.median(scaled))


_ACT = {"silu": "SiLU", "tanh": "Tanh", "relu": "ReLU"}


class MLPNet(nn.Module):
    """An MLP ``n_in -> hidden... -> 1`` on standardised inputs, with the standardisation in its buffers
    ``x_mean, x_std`` (inputs) and ``y_mean, y_std`` (targets), so that a saved network is self-contained."""

    def __init__(self, n_in: int, hidden: Sequence[int], activation: str) -> None:
        super().__init__()
        layers, d = [], n_in
        for h in hidden:
            layers += [nn.Linear(d, h), getattr(nn, _ACT[activation])()]
            d = h
        layers.append(nn.Linear(d, 1))
        self.body = nn.Sequential(*layers)
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("y_mean", torch.zeros(1))
        self.register_buffer("y_std", torch.ones(1))

    def forward(self, x):  # normalised output
        return self.body((x - self.x_mean) / self.x_std)

    def act(self, x):
        return self.forward(x) * self.y_std + self.y_mean


class MLPPolicy:
    """``build(n_in, hidden, activation)``: the :class:`MLPNet` of a BC or DAgger agent."""

    @staticmethod
    def build(n_in: int, hidden: Sequence[int], activation: str) -> MLPNet:
        return MLPNet(n_in, hidden, activation)


class MLPAgent(Agent):
    """A BC or DAgger policy: features -> standardise -> MLP -> action (clipped to [-1, 1]).

    ``env`` is the env the actions are for (an :class:`EnvSpec`: the demonstrations'), saved in ``agent.json``
    (``"spec"``: the arm, ``max_torque``, the N and T range of the demonstrations' tasks).
    """

    def __init__(
        self,
        env: str | EnvSpec,
        net: MLPNet,
        feature_kind: str,
        hidden: Sequence[int],
        activation: str,
        kind: str = "bc",
        meta: dict | None = None,
    ) -> None:
        super().__init__(env)
        self.net, self.feature_kind, self.hidden, self.activation = net, feature_kind, tuple(hidden), activation
        self.kind = kind
        self.name = kind
        self.meta = meta or {}

    def act(self, obs, deterministic):
        with torch.no_grad():
            x = torch.as_tensor(features(obs, self.feature_kind), dtype=torch.float32)
            return self.net.act(x).numpy().astype(np.float64)

    def describe(self):
        return {**super().describe(), "kind": self.kind, **{k: self.meta[k] for k in ("seed",) if k in self.meta}}

    def save(self, path: str | Path, extra_files: dict[str, str] | None = None) -> Path:
        """``model.pt``, the ``extra_files`` (name -> text) and last ``agent.json`` into the directory ``path``, each
        written atomically: a directory with ``agent.json`` is a finished agent (a kill before leaves none)."""
        d = Path(path)
        buf = io.BytesIO()
        torch.save(
            {
                "state_dict": self.net.state_dict(),
                "n_in": int(self.net.x_mean.shape[0]),
                "hidden": list(self.hidden),
                "activation": self.activation,
            },
            buf,
        )
        atomic_write_bytes(d / "model.pt", buf.getvalue())
        for name, text in (extra_files or {}).items():
            atomic_write_text(d / name, text)
        meta = {k: v for k, v in self.meta.items() if k != "spec"}
        atomic_write_text(
            d / "agent.json",
            json.dumps(
                {
                    "kind": self.kind,
                    "env_id": self.env_id,
                    "max_torque": self.spec.max_torque,
                    "N": self.spec.N,
                    "spec": self.spec.to_dict(),
                    "feature_kind": self.feature_kind,
                    **meta,
                },
                indent=1,
            )
            + "\n",
        )
        return d

    @classmethod
    def load(cls, path: str | Path) -> MLPAgent:
        """The agent saved by :meth:`save`; ``ValueError`` naming the file that is missing or damaged."""
        d = Path(path)
        meta = read_agent_json(d)
        for key in ("env_id", "feature_kind"):
            if key not in meta:
                raise ValueError(f"{d / 'agent.json'}: no {key!r} entry")
        model = d / "model.pt"
        if not model.is_file():
            raise ValueError(f"{model} is missing (a partial agent directory)")
        try:
            ck = torch.load(model, map_location="cpu", weights_only=True)
            net = MLPPolicy.build(ck["n_in"], ck["hidden"], ck["activation"])
            net.load_state_dict(ck["state_dict"])
        except Exception as exc:  # noqa: BLE001 - truncated zip, wrong keys, shapes
            raise ValueError(
                f"{model}: damaged ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
            ) from None
        net.eval()
        spec, assumed = saved_spec(meta, str(d / "agent.json"))
        extra = {
            k: v for k, v in meta.items() if k not in ("kind", "env_id", "feature_kind", "max_torque", "N", "spec")
        }
        agent = cls(spec, net, meta["feature_kind"], ck["hidden"], ck["activation"], meta["kind"], extra)
        agent.spec_assumed = assumed
        return agent


def step_weights(obs: np.ndarray, final_steps: int, weight: float, N: int | None = None) -> np.ndarray:
    """Per-sample loss weights ``(M, 1)``: ``weight`` where at most ``final_steps`` control steps are left, else 1.

    The steps left are ``round(time_left_fraction * N)`` for tasks of ``N`` steps (the demonstrations' spec);
    with ``N=None`` it is read from the data as ``1 / (smallest positive time-left fraction)``, the last step of
    an episode, so ``obs`` must then come from whole episodes of one N (as demonstrations and DAgger rollouts do).
    """
    o = np.asarray(obs, dtype=np.float64)
    w = np.ones((len(o), 1), dtype=np.float32)
    frac = o[:, TIME_LEFT_FRACTION]
    if weight == 1.0 or not np.any(frac > 0):
        return w
    n_steps = round(1.0 / frac[frac > 0].min()) if N is None else int(N)
    w[steps_left(o, n_steps) <= final_steps, 0] = weight
    return w


def agent_spec(cfg: BCConfig, demos: Demonstrations) -> EnvSpec:
    """The env of an agent fitted to ``demos``: the demonstrations' (their ``max_torque`` and N; ``cfg.env_id``
    without a recorded spec).  ``ValueError`` if ``cfg.env_id`` is another env (the other passive joint), or is
    None for demonstrations that record no env."""
    if demos.spec is None:
        if cfg.env_id is None:
            raise ValueError("the demonstrations record no env: give BCConfig.env_id (--env)")
        return env_spec(cfg.env_id)
    if cfg.env_id is None:
        return demos.spec
    source = demos.source.get("minari")
    mine = env_spec(cfg.env_id, max_torque=demos.spec.max_torque)
    diff = mine.mismatch(demos.spec)
    if diff:
        held = f"dataset {source!r} holds" if source else "the demonstrations are"
        raise ValueError(
            f"{held} demonstrations of {demos.spec.describe()}, not of {cfg.env_id} "
            f"({'; '.join(diff)} differ): leave out --env (env_id) to train for the dataset's env"
        )
    return demos.spec


def resolved(cfg: BCConfig, demos: Demonstrations) -> BCConfig:
    """``cfg`` with ``env_id`` the env the agent acts in (:func:`agent_spec`): what the agent's settings record, so
    an agent made with ``env_id=None`` and one made with the dataset's id are the same agent (the same hash)."""
    env = agent_spec(cfg, demos).env_id
    return cfg if cfg.env_id == env else BCConfig(**{**asdict(cfg), "env_id": env})


CHECKPOINT_SECONDS = 10.0
"""A fit with a checkpoint file saves its state at the end of an epoch once this long has passed since the last
save (and after the first epoch): what a Ctrl-C or a kill loses at most."""


def _copy_state(net: nn.Module) -> dict:
    return {k: v.clone() for k, v in net.state_dict().items()}


def fit_bc(
    demos: Demonstrations,
    cfg: BCConfig,
    init: MLPAgent | None = None,
    kind: str = "bc",
    progress: bool = False,
    checkpoint: StateFile | None = None,
) -> tuple[MLPAgent, dict]:
    """Fit the MLP to ``demos`` (episode-wise validation split, early stopping); returns the agent and the history.

    With ``init`` the network starts from ``init``'s weights and keeps its normalisation (DAgger rounds).  The
    agent acts for the demonstrations' env (:func:`agent_spec`).  With ``checkpoint`` the fit saves its whole
    state (weights, optimiser, schedule, generators, the best weights so far, the history) at the end of an epoch
    every :data:`CHECKPOINT_SECONDS`, and a fit started with a checkpoint of the same key continues from it: an
    interrupted fit, started again, ends with the same weights and history as an uninterrupted one.
    """
    spec = agent_spec(cfg, demos)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    eps = np.unique(demos.episode)
    if len(eps) < 2:
        raise ValueError(f"behaviour cloning needs at least 2 episodes (one for validation), got {len(eps)}")
    n_val = max(1, int(round(cfg.val_fraction * len(eps))))
    val_eps = set(rng.choice(eps, n_val, replace=False).tolist())
    is_val = np.array([e in val_eps for e in demos.episode])
    X = features(demos.obs, cfg.feature_kind)
    Y = demos.actions.astype(np.float32)
    W = step_weights(demos.obs, cfg.final_steps, cfg.final_steps_weight, spec.N)
    Xtr, Ytr, Wtr = X[~is_val], Y[~is_val], W[~is_val]
    if cfg.mirror:
        mo, ma = mirror_observations(demos.obs[~is_val], Ytr)
        Xtr, Ytr = np.concatenate([Xtr, features(mo, cfg.feature_kind)]), np.concatenate([Ytr, ma])
        Wtr = np.concatenate([Wtr, Wtr])
    Xt, Yt, Wt = torch.as_tensor(Xtr), torch.as_tensor(Ytr), torch.as_tensor(Wtr / Wtr.mean())
    Xv, Yv, Wv = torch.as_tensor(X[is_val]), torch.as_tensor(Y[is_val]), torch.as_tensor(W[is_val] / W[is_val].mean())
    if init is not None:
        net = MLPPolicy.build(X.shape[1], init.hidden, init.activation)
        net.load_state_dict(init.net.state_dict())
        hidden, activation = init.hidden, init.activation
    else:
        net = MLPPolicy.build(X.shape[1], cfg.hidden, cfg.activation)
        hidden, activation = cfg.hidden, cfg.activation
        net.x_mean.copy_(Xt.mean(0))
        net.x_std.copy_(Xt.std(0).clamp_min(1e-6))
        net.y_mean.copy_(Yt.mean(0))
        net.y_std.copy_(Yt.std(0).clamp_min(1e-6))
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.epochs, eta_min=cfg.lr / 20)
    ynorm = lambda y: (y - net.y_mean) / net.y_std  # noqa: E731
    best, best_state, best_epoch, bad = math.inf, None, 0, 0
    hist: dict[str, list] = {"train_loss": [], "val_loss": []}
    sel_tasks = validation_tasks(spec, int(cfg.select_tasks), cfg.seed) if cfg.select_tasks else []
    probe = MLPAgent(spec, net, cfg.feature_kind, hidden, activation, kind, {})  # acts with the current weights
    chosen = None  # (key, epoch, state) of the best rollout

    def consider(epoch: int) -> None:
        nonlocal chosen
        succ, err = rollout_score(probe, spec.env_id, sel_tasks)
        hist.setdefault("selection", []).append({"epoch": epoch, "success": succ, "median_error": err})
        if chosen is None or (succ, -err) > chosen[0]:
            chosen = ((succ, -err), epoch, _copy_state(net))

    t0 = time.perf_counter()
    n = len(Xt)
    g = torch.Generator().manual_seed(cfg.seed)
    start, stopped, resumed = 0, False, {}
    saved = checkpoint.read() if checkpoint is not None else None
    if saved is not None:  # continue where the interrupted fit saved its state
        net.load_state_dict(saved["net"])
        opt.load_state_dict(saved["opt"])
        sched.load_state_dict(saved["sched"])
        g.set_state(saved["generator"])
        torch.set_rng_state(saved["torch_rng"])
        best, best_epoch, bad, stopped = saved["best"], saved["best_epoch"], saved["bad"], saved["stopped"]
        best_state, hist = saved["best_state"], saved["hist"]
        chosen = None if saved["chosen"] is None else (tuple(saved["chosen"][0]), *saved["chosen"][1:])
        start = saved["epoch"]
        t0 -= saved["seconds"]
        resumed = {"resumed_from_epoch": start, "seconds_before_resume": saved["seconds"]}
    last_save = time.perf_counter()

    def save(next_epoch: int, stop: bool) -> None:
        checkpoint.write(
            {
                "epoch": next_epoch,
                "stopped": stop,
                "net": net.state_dict(),
                "opt": opt.state_dict(),
                "sched": sched.state_dict(),
                "generator": g.get_state(),
                "torch_rng": torch.get_rng_state(),
                "best": best,
                "best_epoch": best_epoch,
                "bad": bad,
                "best_state": best_state,
                "hist": hist,
                "chosen": None if chosen is None else list(chosen),
                "seconds": time.perf_counter() - t0,
            }
        )

    bar = tqdm(
        range(start, cfg.epochs if not stopped else start),
        desc=f"{kind} fit",
        disable=not progress,
        initial=start,
        total=cfg.epochs,
    )
    for epoch in bar:
        net.train()
        perm = torch.randperm(n, generator=g)
        tot = 0.0
        for s in range(0, n, cfg.batch_size):
            idx = perm[s : s + cfg.batch_size]
            loss = torch.mean(Wt[idx] * (net(Xt[idx]) - ynorm(Yt[idx])) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += loss.item() * len(idx)
        sched.step()
        net.eval()
        with torch.no_grad():
            vl = float(torch.mean(Wv * (net(Xv) - ynorm(Yv)) ** 2))
        hist["train_loss"].append(tot / n)
        hist["val_loss"].append(vl)
        bar.set_postfix(train=f"{tot / n:.2e}", val=f"{vl:.2e}")
        if vl < best - 1e-12:
            best, bad = vl, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
            best_epoch = epoch
        else:
            bad += 1
        if sel_tasks and (epoch + 1) % cfg.select_every == 0:
            consider(epoch)
        stop = bad >= cfg.patience
        if checkpoint is not None and (epoch == start or time.perf_counter() - last_save >= CHECKPOINT_SECONDS):
            save(epoch + 1, stop)
            last_save = time.perf_counter()
        if stop:
            break
    bar.close()
    if sel_tasks:
        net.load_state_dict(best_state)
        consider(best_epoch)  # the best loss competes too
        best_state = chosen[2]
        hist["selected_epoch"] = chosen[1]
    net.load_state_dict(best_state)
    net.eval()
    hist.update(resumed)
    hist.update(
        {
            "best_val_loss": best,
            "epochs_run": len(hist["val_loss"]),
            "seconds": time.perf_counter() - t0,
            "train_steps": int(n),
            "val_steps": int(len(Xv)),
            "episodes": int(len(eps)),
        }
    )
    agent = MLPAgent(spec, net, cfg.feature_kind, hidden, activation, kind, {"seed": cfg.seed})
    return agent, hist


def bc_settings(cfg: BCConfig, demos: Demonstrations) -> dict:
    """What a BC agent depends on (its ``config_hash``): the settings (``env_id`` resolved: :func:`resolved`) and
    the demonstrations' identity."""
    return settings_of(resolved(cfg, demos), {k: demos.source.get(k) for k in ("minari", "episodes", "dataset_hash")})


def config_dict(cfg: BCConfig) -> dict:
    """``cfg`` as the hashes see it: without the rollout selection when it is off (the hash of the agents made
    before it existed)."""
    d = asdict(cfg)
    if not d["select_tasks"]:
        d.pop("select_tasks")
        d.pop("select_every")
    return d


def settings_of(cfg: BCConfig, data: dict) -> dict:
    """The settings a BC agent's ``config_hash`` is taken of, from the data's identity (:func:`bc_settings`; the
    benchmark computes it before the data is loaded)."""
    return {"bc": config_dict(cfg), "data": data}


def train_bc(
    demos: Demonstrations, cfg: BCConfig, out: str | Path | None = None, progress: bool = False
) -> tuple[MLPAgent, dict]:
    """:func:`fit_bc` and, with ``out``, save the agent, its config and its history there (``agent.json`` last,
    with the ``config_hash`` of :func:`bc_settings`)."""
    check_training_seed(cfg.seed)
    cfg = resolved(cfg, demos)
    config_hash = settings_hash(bc_settings(cfg, demos))
    ck = None if out is None else StateFile(checkpoint_path(out), config_hash)
    t0 = time.perf_counter()
    agent, hist = fit_bc(demos, cfg, progress=progress, checkpoint=ck)
    hist["wall_s"] = time.perf_counter() - t0 + hist.get("seconds_before_resume", 0.0)
    agent.meta.update(
        {
            "samples": int(len(demos)),
            "episodes": demos.n_episodes,
            "wall_s": round(hist["wall_s"], 2),
            "config_hash": config_hash,
        }
    )
    if out is not None:
        agent.save(
            out,
            {
                "config.json": json.dumps({"bc": asdict(cfg), "data": demos.source}, indent=1) + "\n",
                "history.json": json.dumps(hist) + "\n",
            },
        )
        shutil.rmtree(Path(out) / CHECKPOINT_DIR, ignore_errors=True)  # the agent is finished
    return agent, hist


def checkpoint_path(out: str | Path) -> Path:
    """Where :func:`train_bc` keeps the state of an unfinished fit: ``out/checkpoints/bc.pt``."""
    return Path(out) / CHECKPOINT_DIR / "bc.pt"


def finished_agent(out: str | Path, config_hash: str, what: str = "agent") -> dict | None:
    """``agent.json`` of the finished agent in ``out`` if it was made with ``config_hash``; None if there is none;
    ``ValueError`` if there is one of other settings (or a damaged one)."""
    d = Path(out)
    if not (d / "agent.json").exists():
        return None
    meta = read_agent_json(d)
    if meta.get("config_hash") != config_hash:
        raise ValueError(
            f"{d} holds a {what} trained with other settings (config hash {meta.get('config_hash')}, "
            f"this one {config_hash}); use another --out or remove it"
        )
    return meta


@dataclass
class BCCommand:
    """``python -m training.learners.bc``: behaviour cloning on a dataset of :mod:`training.datasets`."""

    dataset: str
    """Minari dataset id, e.g. rr/passive-shoulder/expert-v1 (the agent acts in its env; --env, if given, must be it)."""
    out: str
    """Output directory of the agent."""
    datasets_path: str | None = None
    """Directory of the dataset (the --out of python -m training.datasets generate; None: Minari's default)."""
    bc: BCConfig = field(default_factory=BCConfig)
    """The behaviour-cloning settings."""


BC_ALIASES = {"env_id": ["--env"], "feature_kind": ["--features"]}
"""Short flags of the learners' command lines (``--env`` for ``--env-id``, ``--features`` for ``--feature-kind``)."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.bc`` (:class:`BCCommand`); bad input, a dataset that is missing, damaged or for another
    env, an ``--out`` with an agent of other settings or one another run is writing: one ``error:`` line, exit
    status 2, before training.  An ``--out`` with this agent already trained is reported as it is."""
    cmd = parse(
        BCCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.bc",
        description=__doc__.split("\n\n")[0],
        aliases=BC_ALIASES,
        epilog=RESUME_EPILOG,
    )
    try:
        check_training_seed(cmd.bc.seed)
        check_output_dir(cmd.out)
        demos = load_demonstrations(cmd.dataset, cmd.datasets_path)
        agent_spec(cmd.bc, demos)
        config_hash = settings_hash(bc_settings(cmd.bc, demos))
        done = finished_agent(cmd.out, config_hash, "BC agent")
        if done is None:
            StateFile(checkpoint_path(cmd.out), config_hash).require_resumable("BC fit")
        lock = OutputLock(cmd.out, "training").acquire() if done is None else None
    except ValueError as exc:
        return fail(exc)
    if done is not None:
        hist = json.loads(Path(cmd.out, "history.json").read_text())
        print(
            json.dumps(
                {
                    "out": cmd.out,
                    "best_val_loss": hist["best_val_loss"],
                    "epochs_run": hist["epochs_run"],
                    "samples": len(demos),
                    "reused": True,
                }
            )
        )
        return 0
    torch.set_num_threads(1)
    try:
        agent, hist = train_bc(demos, cmd.bc, cmd.out, progress=True)
    finally:
        lock.release()
    print(
        json.dumps(
            {
                "out": cmd.out,
                "best_val_loss": hist["best_val_loss"],
                "epochs_run": hist["epochs_run"],
                "samples": len(demos),
            }
        )
    )
    return 0


RESUME_EPILOG = """Rerunning: a finished agent in --out made with the same settings and data (its config_hash) is reported
and kept.  A run interrupted before it finished (Ctrl-C, a kill) leaves no agent (agent.json is written last)
but the state of its fit (OUT/checkpoints/, saved every 10 s of training); the same command continues from
it and ends with the same weights and history as an uninterrupted run (training is deterministic on one
thread).  An --out holding an agent or an unfinished fit of other settings is refused."""


if __name__ == "__main__":
    raise SystemExit(main())
