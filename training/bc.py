"""Behaviour cloning: an MLP policy fitted to expert demonstrations (own torch code), and the saved :class:`MLPAgent`.

```bash
python -m training.bc --env RRPassiveShoulder-v0 --dataset rr/passive-shoulder/expert-v1 --datasets-path out/datasets \
    --out out/bc/shoulder --seed 0
```

The policy maps the features of the observation (:mod:`training.features`, default ``"terminal"``) to the
normalised torque; the training split is doubled by the arm's mirror symmetry (``mirror``).  Inputs and targets
are standardised with the training split's mean and standard deviation, stored in the model (buffers of
:class:`MLPPolicy`), so a saved agent is self-contained.  Episodes (not steps) are split into training and
validation sets (``val_fraction``); training stops when the validation loss has not improved for ``patience``
epochs and the best epoch's weights are kept.

Saved in ``--out``: ``agent.json`` (kind, env, feature set), ``model.pt`` (weights and normalisation),
``config.json`` (the :class:`BCConfig` and the data it saw) and ``history.json`` (losses per epoch).
"""

from __future__ import annotations

from training._extras import require

require("torch", "minari", by="training.bc")

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from training.agents import Agent

__all__ = ["BCConfig", "MLPPolicy", "MLPAgent", "Demonstrations", "fit_bc", "train_bc", "load_minari",
           "demonstrations_from_references"]


@dataclass
class BCConfig:
    """Behaviour-cloning settings."""

    env_id: str = "RRPassiveShoulder-v0"
    """Environment id."""
    hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden layer widths of the MLP."""
    activation: str = "silu"
    """``"silu"``, ``"tanh"`` or ``"relu"``."""
    feature_kind: str = "terminal"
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

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.activation not in ("silu", "tanh", "relu"):
            raise ValueError(f"BCConfig.activation must be silu, tanh or relu, got {self.activation!r}")
        if isinstance(self.final_steps_weight, bool) or not (math.isfinite(self.final_steps_weight)
                                                             and self.final_steps_weight > 0):
            raise ValueError(f"BCConfig.final_steps_weight must be a positive number, got {self.final_steps_weight!r}")
        if int(self.final_steps) < 1:
            raise ValueError(f"BCConfig.final_steps must be >= 1, got {self.final_steps!r}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"BCConfig.val_fraction must be in (0, 1), got {self.val_fraction!r}")
        for k in ("epochs", "batch_size", "patience"):
            if int(getattr(self, k)) < 1:
                raise ValueError(f"BCConfig.{k} must be a positive integer, got {getattr(self, k)!r}")


@dataclass
class Demonstrations:
    """Observations ``(M, 18)``, expert actions ``(M, 1)`` and the episode of each step ``(M,)``."""

    obs: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    source: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.obs = np.asarray(self.obs, dtype=np.float32).reshape(-1, 18)
        self.actions = np.asarray(self.actions, dtype=np.float32).reshape(-1, 1)
        self.episode = np.asarray(self.episode, dtype=np.int64).reshape(-1)
        if not (len(self.obs) == len(self.actions) == len(self.episode)):
            raise ValueError(f"obs, actions and episode must have the same length, got {len(self.obs)}, "
                             f"{len(self.actions)}, {len(self.episode)}")

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def n_episodes(self) -> int:
        return int(len(np.unique(self.episode)))

    def concat(self, other: "Demonstrations") -> "Demonstrations":
        """Both sets, ``other``'s episodes renumbered after this one's."""
        off = int(self.episode.max()) + 1 if len(self) else 0
        return Demonstrations(np.concatenate([self.obs, other.obs]), np.concatenate([self.actions, other.actions]),
                              np.concatenate([self.episode, other.episode + off]),
                              {**self.source, "aggregated": self.source.get("aggregated", 0) + 1})


def load_minari(dataset_id: str, datasets_path: str | Path | None = None) -> Demonstrations:
    """All steps of a Minari dataset (observations without the final one, actions, episode index)."""
    import os

    if datasets_path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(datasets_path).resolve())
    import minari

    ds = minari.load_dataset(dataset_id)
    obs, act, ep = [], [], []
    for k, e in enumerate(ds.iterate_episodes()):
        o = np.asarray(e.observations, dtype=np.float32)
        a = np.asarray(e.actions, dtype=np.float32).reshape(-1, 1)
        obs.append(o[: len(a)])
        act.append(a)
        ep.append(np.full(len(a), k))
    if not obs:
        raise ValueError(f"dataset {dataset_id!r} has no episodes")
    return Demonstrations(np.concatenate(obs), np.concatenate(act), np.concatenate(ep),
                          {"minari": dataset_id, "episodes": len(obs)})


def demonstrations_from_references(env_id: str, references: Sequence[Any]) -> Demonstrations:
    """Expert demonstrations by stepping the env with each reference's u* (what a generated dataset holds)."""
    from training.agents import OpenLoopExpertAgent
    from training.dagger import collect

    agent = OpenLoopExpertAgent(env_id)
    return collect(env_id, [r.task for r in references], agent, agent, beta=1.0, references=references)


_ACT = {"silu": "SiLU", "tanh": "Tanh", "relu": "ReLU"}


def _torch():
    import torch

    return torch


class MLPPolicy:  # a thin factory; the module is a torch.nn.Module built in build()
    """``build(n_in, hidden, activation)``: an ``nn.Module`` with buffers ``x_mean, x_std, y_mean, y_std``."""

    @staticmethod
    def build(n_in: int, hidden: Sequence[int], activation: str):
        torch = _torch()
        nn = torch.nn

        class _Net(nn.Module):
            def __init__(self):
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

        return _Net()


class MLPAgent(Agent):
    """A BC or DAgger policy: features -> standardise -> MLP -> action (clipped to [-1, 1])."""

    def __init__(self, env_id: str, net, feature_kind: str, hidden: Sequence[int], activation: str,
                 kind: str = "bc", meta: dict | None = None) -> None:
        super().__init__(env_id)
        self.net, self.feature_kind, self.hidden, self.activation = net, feature_kind, tuple(hidden), activation
        self.kind = kind
        self.name = kind
        self.meta = meta or {}

    def _act(self, obs, deterministic):
        torch = _torch()
        from training.features import features

        with torch.no_grad():
            x = torch.as_tensor(features(obs, self.feature_kind), dtype=torch.float32)
            return self.net.act(x).numpy().astype(np.float64)

    def describe(self):
        return {**super().describe(), "kind": self.kind, **{k: self.meta[k] for k in ("seed",) if k in self.meta}}

    def save(self, path: str | Path) -> Path:
        torch = _torch()
        d = Path(path)
        d.mkdir(parents=True, exist_ok=True)
        torch.save({"state_dict": self.net.state_dict(), "n_in": int(self.net.x_mean.shape[0]),
                    "hidden": list(self.hidden), "activation": self.activation}, d / "model.pt")
        (d / "agent.json").write_text(json.dumps({"kind": self.kind, "env_id": self.env_id,
                                                  "feature_kind": self.feature_kind, **self.meta}, indent=1) + "\n")
        return d

    @classmethod
    def load(cls, path: str | Path) -> "MLPAgent":
        torch = _torch()
        d = Path(path)
        meta = json.loads((d / "agent.json").read_text())
        ck = torch.load(d / "model.pt", map_location="cpu", weights_only=True)
        net = MLPPolicy.build(ck["n_in"], ck["hidden"], ck["activation"])
        net.load_state_dict(ck["state_dict"])
        net.eval()
        extra = {k: v for k, v in meta.items() if k not in ("kind", "env_id", "feature_kind")}
        return cls(meta["env_id"], net, meta["feature_kind"], ck["hidden"], ck["activation"], meta["kind"], extra)


def step_weights(obs: np.ndarray, final_steps: int, weight: float) -> np.ndarray:
    """Per-sample loss weights ``(M, 1)``: ``weight`` where at most ``final_steps`` control steps are left, else 1.

    The steps left are ``obs[:, 16] * N`` (time-left fraction times the env's N); N is read from the data as
    ``1 / (smallest positive time-left fraction)``, the last step of an episode, so ``obs`` must come from
    whole episodes of one env (as demonstrations and DAgger rollouts do).
    """
    o = np.asarray(obs, dtype=np.float64)
    w = np.ones((len(o), 1), dtype=np.float32)
    frac = o[:, 16]
    if weight == 1.0 or not np.any(frac > 0):
        return w
    n_steps = round(1.0 / frac[frac > 0].min())
    w[np.rint(frac * n_steps) <= final_steps, 0] = weight
    return w


def fit_bc(demos: Demonstrations, cfg: BCConfig, init: MLPAgent | None = None, kind: str = "bc",
           progress: bool = False) -> tuple[MLPAgent, dict]:
    """Fit the MLP to ``demos`` (episode-wise validation split, early stopping); returns the agent and the history.

    With ``init`` the network starts from ``init``'s weights and keeps its normalisation (DAgger rounds).
    """
    torch = _torch()
    from tqdm import tqdm

    from training.features import features, mirror_observations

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
    W = step_weights(demos.obs, cfg.final_steps, cfg.final_steps_weight)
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
    best, best_state, bad = math.inf, None, 0
    hist: dict[str, list] = {"train_loss": [], "val_loss": []}
    t0 = time.perf_counter()
    n = len(Xt)
    g = torch.Generator().manual_seed(cfg.seed)
    bar = tqdm(range(cfg.epochs), desc=f"{kind} fit", disable=not progress)
    for epoch in bar:
        net.train()
        perm = torch.randperm(n, generator=g)
        tot = 0.0
        for s in range(0, n, cfg.batch_size):
            idx = perm[s: s + cfg.batch_size]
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
        else:
            bad += 1
            if bad >= cfg.patience:
                break
    net.load_state_dict(best_state)
    net.eval()
    hist.update({"best_val_loss": best, "epochs_run": len(hist["val_loss"]), "seconds": time.perf_counter() - t0,
                 "train_steps": int(n), "val_steps": int(len(Xv)), "episodes": int(len(eps))})
    agent = MLPAgent(cfg.env_id.split(":", 1)[-1], net, cfg.feature_kind, hidden, activation, kind, {"seed": cfg.seed})
    return agent, hist


def train_bc(demos: Demonstrations, cfg: BCConfig, out: str | Path | None = None,
             progress: bool = False) -> tuple[MLPAgent, dict]:
    """:func:`fit_bc` and, with ``out``, save the agent, its config and its history there."""
    from training.suites import check_training_seed

    check_training_seed(cfg.seed)
    t0 = time.perf_counter()
    agent, hist = fit_bc(demos, cfg, progress=progress)
    hist["wall_s"] = time.perf_counter() - t0
    agent.meta.update({"samples": int(len(demos)), "episodes": demos.n_episodes, "wall_s": round(hist["wall_s"], 2)})
    if out is not None:
        agent.save(out)
        Path(out, "config.json").write_text(json.dumps({"bc": asdict(cfg), "data": demos.source}, indent=1) + "\n")
        Path(out, "history.json").write_text(json.dumps(hist) + "\n")
    return agent, hist


def _main(argv: Iterable[str] | None = None) -> int:
    import argparse

    import torch

    from training.features import FEATURE_SETS

    p = argparse.ArgumentParser(prog="python -m training.bc", description="Behaviour cloning on a Minari dataset.")
    p.add_argument("--env", default="RRPassiveShoulder-v0")
    p.add_argument("--dataset", required=True, help="Minari dataset id")
    p.add_argument("--datasets-path", default=None, help="MINARI_DATASETS_PATH (directory of the dataset)")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int, default=BCConfig.epochs)
    p.add_argument("--hidden", type=int, nargs="+", default=list(BCConfig.hidden))
    p.add_argument("--features", default=BCConfig.feature_kind, choices=FEATURE_SETS)
    p.add_argument("--no-mirror", action="store_true", help="do not add the reflected training steps")
    p.add_argument("--final-steps-weight", type=float, default=BCConfig.final_steps_weight,
                   help="loss weight of the last 4 steps of each episode")
    a = p.parse_args(None if argv is None else list(argv))
    torch.set_num_threads(1)
    demos = load_minari(a.dataset, a.datasets_path)
    cfg = BCConfig(env_id=a.env, seed=a.seed, epochs=a.epochs, hidden=tuple(a.hidden), feature_kind=a.features,
                   mirror=not a.no_mirror, final_steps_weight=a.final_steps_weight)
    agent, hist = train_bc(demos, cfg, a.out, progress=True)
    print(json.dumps({"out": a.out, "best_val_loss": hist["best_val_loss"], "epochs_run": hist["epochs_run"],
                      "samples": len(demos)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())



def references_from_minari(dataset_id: str, env_id: str, datasets_path: str | Path | None = None) -> list:
    """The optimal references (task, J*, u* = action * max_torque) of a dataset's episodes, in episode order."""
    import os

    if datasets_path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(datasets_path).resolve())
    import minari

    from rr_env import Task
    from training.datasets import episode_metadata
    from training.experts import env_settings
    from training.suites import OptimalReference

    _, max_torque = env_settings(env_id)
    ds = minari.load_dataset(dataset_id)
    metas = episode_metadata(ds)
    refs = []
    for m, e in zip(metas, ds.iterate_episodes()):
        u = np.asarray(e.actions, dtype=np.float64).reshape(-1) * max_torque
        refs.append(OptimalReference(Task.from_dict(m["task"]), float(m["J_star"]), u, True, float(np.max(np.abs(u)))))
    return refs
