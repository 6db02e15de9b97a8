"""Plan network: plan-and-gain imitation by a neural network, the parametric counterpart of the plan library.

```bash
python -m training.learners.plan_network --library out/benchmark/agents/RRPassiveElbow-v0/plan-library \
    --out out/plan-network/elbow --epochs 300
```

**What it learns.**  One network maps a task to its whole optimal plan: the nominal torques ``U`` (N,), the
states ``X`` and the TVLQR gains ``K`` from the feedback step on, in the plan library's canonical frame
(``theta1(0) = 0``, ``T = 1``, :mod:`training.learners.plan_library`).  The labels are a plan library's entries (the expert's
optima of the dataset's demonstrations and of the library's continued tasks, their gains on the env's own
midpoint map); the loss is the mean squared error of the standardised outputs plus, with ``sobolev > 0``, that of
the torques' derivatives in the task parameters (the entries' first-order sensitivities ``dU/dp``: a Sobolev loss).

**Modes.**  Neighbouring tasks' optima lie in different homotopy classes (docs/experiments/elbow-learning.md),
which one regression averages.  The network is class-conditioned: its classes are the windings the entries'
optima take (elbow: the extra turns of both links, shoulder: of the elbow), a gate (a classifier of the class
from the task) picks one class per episode, and the plan is the network's for that class.  The task is also
looked up in its mirror image (the arm's mirror symmetry; the training data holds every entry mirrored) and the
frame whose gate is the more confident is kept.

**Acting.**  As the plan library: ``u_k = U_k - K_k (x - X_k)``, the feedback from step ``feedback_from * N`` on
(no later than the library stores states and gains for).  No solver runs while it acts; the network is evaluated
once per episode, at ``reset``.

Saved in ``--out``: ``model.pt`` (weights, standardisation, classes), ``history.json``, ``config.json`` and
``agent.json`` (written last).  Rerunning the same command on a finished directory loads it.
"""

from __future__ import annotations

from training.common.extras import require

require("torch", by="training.learners.plan_network")

import hashlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterable, Sequence  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402
from tqdm import tqdm  # noqa: E402

from rr_env.cli import check_output_dir, fail, interruptible, parse  # noqa: E402
from rr_env.tasks import wrap_angle  # noqa: E402
from training.common.agent import Agent  # noqa: E402
from training.common.io import OutputLock, atomic_write_bytes, atomic_write_text  # noqa: E402
from training.common.provenance import settings_hash  # noqa: E402
from training.common.registry import read_agent_json  # noqa: E402
from training.common.spec import env_spec, saved_spec  # noqa: E402
from training.learners.plan_library import (  # noqa: E402
    PlanLibrary,
    Prediction,
    TaskPlan,
    canonical_key,
    check_feedback,
    family_error,
    library_file,
    library_spec,
    load_library,
)

__all__ = [
    "PlanNetworkConfig",
    "PlanNetwork",
    "PlanNetworkAgent",
    "fit_plan_network",
    "train_plan_network",
    "plan_error",
    "library_identity",
    "network_hash",
    "PlanNetworkCommand",
    "KIND",
]

KIND = "plan-network"
"""The ``kind`` of a saved plan-network agent (``agent.json``)."""
TWO_PI = 2.0 * math.pi
_FORMAT = 1


@dataclass
class PlanNetworkConfig:
    """Settings of a plan network (module docstring)."""

    env_id: str = "RRPassiveElbow-v0"
    """Env the agent acts in (its library's env)."""
    seed: int = 0
    """Seed of the weights' initialisation, the validation split and the batches."""
    hidden: list[int] = field(default_factory=lambda: [512, 512, 512])
    """Hidden layer widths of the plan network (SiLU activations)."""
    gate_hidden: list[int] = field(default_factory=lambda: [256, 256])
    """Hidden layer widths of the gate (the class classifier)."""
    epochs: int = 200
    """Training epochs."""
    batch_size: int = 256
    """Entries per gradient step."""
    lr: float = 2e-3
    """Peak learning rate of the one-cycle schedule (Adam)."""
    sobolev: float = 0.0
    """Weight of the loss on the torques' derivatives in the task parameters (0: plain regression; it costs about
    4x the training time, results/plan_network_elbow.md measures what it buys)."""
    validation: float = 0.1
    """Share of the library's entries held out to report the plan error on (and to choose the weights by)."""
    select: bool = True
    """Keep the weights of the lowest validation plan error (checked every epochs / 30 epochs); False: the last."""
    feedback_from: float = 0.75
    """Fraction of the horizon after which the TVLQR feedback acts (not before the library's stored states)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "seed" else 1):
                raise ValueError(
                    f"PlanNetworkConfig.{name} must be an integer >= {0 if name == 'seed' else 1}, got {v!r}"
                )
        for name in ("hidden", "gate_hidden"):
            v = getattr(self, name)
            if (
                not isinstance(v, (list, tuple))
                or not v
                or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in v)
            ):
                raise ValueError(f"PlanNetworkConfig.{name} must be a non-empty list of positive integers, got {v!r}")
        if not float(self.lr) > 0.0:
            raise ValueError(f"PlanNetworkConfig.lr must be > 0, got {self.lr!r}")
        if not float(self.sobolev) >= 0.0:
            raise ValueError(f"PlanNetworkConfig.sobolev must be >= 0, got {self.sobolev!r}")
        if not 0.0 < float(self.validation) < 0.5:
            raise ValueError(f"PlanNetworkConfig.validation must lie in (0, 0.5), got {self.validation!r}")
        if not 0.0 <= float(self.feedback_from) <= 1.0:
            raise ValueError(f"PlanNetworkConfig.feedback_from must lie in [0, 1], got {self.feedback_from!r}")


# --------------------------------------------------------------------------------------------------------
# Data: a plan library's entries, mirrored, with their classes
# --------------------------------------------------------------------------------------------------------
def _windings(library: PlanLibrary, key: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The class of entries (rows of ``key``, ``p``): the extra turns of the fixed target angles, ``(p - key) / 2 pi``
    (elbow: both links; shoulder: the elbow)."""
    cols = [1, 2] if library.passive == "elbow" else [3]
    return np.rint((p[:, cols] - key[:, cols]) / TWO_PI).astype(np.int64)


@dataclass(frozen=True)
class _Data:
    key: np.ndarray
    """(n, m) search keys (module docstring of :mod:`training.learners.plan_library`)."""
    cls: np.ndarray
    """(n,) class index."""
    Y: np.ndarray
    """(n, d) outputs: U, X (flattened), K (flattened)."""
    gU: np.ndarray
    """(n, N, m) dU/dkey."""


def _library_data(library: PlanLibrary) -> tuple[_Data, np.ndarray]:
    """Every entry and its mirror image as training data, and the classes' windings (C, w)."""
    n, a = library.n, library.arrays
    key = library.key[:n]
    p = library.p[:n]
    U, X, K, gU = (a[f][:n].astype(np.float64) for f in ("U", "X", "K", "gU"))
    mkey = -key
    mkey[:, 0] = wrap_angle(mkey[:, 0])
    keys = np.concatenate([key, mkey])
    wind = np.concatenate([_windings(library, key, p), _windings(library, mkey, -p)])
    Y = np.concatenate(
        [
            np.column_stack([U, X.reshape(n, -1), K.reshape(n, -1)]),
            np.column_stack([-U, -X.reshape(n, -1), K.reshape(n, -1)]),
        ]
    )
    classes, cls = np.unique(wind, axis=0, return_inverse=True)
    return _Data(keys, cls.reshape(-1), Y, np.concatenate([gU, gU])), classes


# --------------------------------------------------------------------------------------------------------
# The network
# --------------------------------------------------------------------------------------------------------
def _mlp(sizes: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.SiLU()]
    return nn.Sequential(*layers[:-1])


class PlanNetwork(nn.Module):
    """``key -> plan`` per class (standardised outputs), and the gate ``key -> class logits``."""

    def __init__(self, m: int, d: int, n_classes: int, hidden: Sequence[int], gate_hidden: Sequence[int]) -> None:
        super().__init__()
        self.m, self.d, self.n_classes = m, d, n_classes
        self.plan = _mlp([m + 1 + n_classes, *hidden, d])
        self.gate = _mlp([m + 1, *gate_hidden, n_classes])
        self.register_buffer("y_mean", torch.zeros(d))
        self.register_buffer("y_std", torch.ones(d))
        self.register_buffer("k_std", torch.ones(m))

    def features(self, key):
        """sin and cos of theta2(0) (periodic), the other key components over their spread."""
        return torch.cat([torch.sin(key[..., :1]), torch.cos(key[..., :1]), key[..., 1:] / self.k_std[1:]], dim=-1)

    def forward(self, key, onehot):
        return self.plan(torch.cat([self.features(key), onehot], dim=-1))

    def logits(self, key):
        return self.gate(self.features(key))


def _loss(net: PlanNetwork, key, onehot, Y, gU, cls, N: int, sobolev: float, gU_scale):
    out = net(key, onehot)
    loss = ((out - Y) ** 2).mean() + 0.1 * nn.functional.cross_entropy(net.logits(key), cls)
    if sobolev > 0.0:
        jac = torch.func.vmap(torch.func.jacfwd(lambda k, o: net(k, o)[:N]))(key, onehot)  # (b, N, m) standardised
        loss = loss + sobolev * (((jac * net.y_std[:N, None] - gU) / gU_scale) ** 2).mean()
    return loss


def plan_error(net: PlanNetwork, data: _Data, rows: np.ndarray, N: int) -> np.ndarray:
    """Per row: the relative error of the predicted torques of the row's own class, ||U^ - U|| / ||U||."""
    with torch.no_grad():
        key = torch.as_tensor(data.key[rows], dtype=torch.float32)
        onehot = nn.functional.one_hot(torch.as_tensor(data.cls[rows]), net.n_classes).float()
        out = (net(key, onehot) * net.y_std + net.y_mean).numpy()[:, :N]
    U = data.Y[rows, :N]
    return np.linalg.norm(out - U, axis=1) / np.maximum(np.linalg.norm(U, axis=1), 1e-12)


def _f32(a: np.ndarray):
    return torch.as_tensor(a, dtype=torch.float32)


def fit_plan_network(
    library: PlanLibrary, config: PlanNetworkConfig, progress: Callable[[int, int, float], None] | None = None
) -> tuple[PlanNetwork, np.ndarray, dict]:
    """The network fitted to ``library`` (module docstring), its classes' windings (``(C, w)``), and its history
    (the validation entries, their plan error, the gate's accuracy against the epochs)."""
    if library.n < 2:
        raise ValueError(f"a plan network needs a library of at least 2 entries, got {library.n}")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng([config.seed, 0x504E])
    data, classes = _library_data(library)
    N, m = library.N, library.m
    n = data.key.shape[0]
    order = rng.permutation(library.n)
    n_val = max(1, int(round(config.validation * library.n)))
    val_entries = order[:n_val]
    val = np.concatenate([val_entries, val_entries + library.n])  # an entry and its mirror image on the same side
    train = np.setdiff1d(np.arange(n), val)
    net = PlanNetwork(m, data.Y.shape[1], len(classes), config.hidden, config.gate_hidden)
    mean, std = data.Y[train].mean(0), data.Y[train].std(0) + 1e-6 * (np.abs(data.Y[train]).max() + 1e-12)
    net.y_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
    net.y_std.copy_(torch.as_tensor(std, dtype=torch.float32))
    net.k_std.copy_(torch.as_tensor(data.key[train].std(0) + 1e-6, dtype=torch.float32))
    key, Y, gU, cls = _f32(data.key), _f32((data.Y - mean) / std), _f32(data.gU), torch.as_tensor(data.cls)
    onehot = nn.functional.one_hot(cls, len(classes)).float()
    gU_scale = _f32(np.sqrt(np.mean(data.gU[train] ** 2, axis=(0, 1))) + 1e-9)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    steps = config.epochs * math.ceil(len(train) / config.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=steps)
    best, best_state, curve = math.inf, None, []
    t0 = time.perf_counter()
    every = max(1, config.epochs // 30)
    for epoch in range(config.epochs):
        perm = rng.permutation(train)
        for i in range(0, len(perm), config.batch_size):
            b = torch.as_tensor(perm[i : i + config.batch_size])
            loss = _loss(net, key[b], onehot[b], Y[b], gU[b], cls[b], N, float(config.sobolev), gU_scale)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        if (epoch + 1) % every == 0 or epoch + 1 == config.epochs:
            err = float(np.median(plan_error(net, data, val, N)))
            with torch.no_grad():
                acc = float((net.logits(key[val]).argmax(1) == cls[val]).float().mean())
            curve.append({"epoch": epoch + 1, "val_plan_error_median": err, "val_gate_accuracy": acc})
            if err < best or not config.select:
                best, best_state = err, {k: v.clone() for k, v in net.state_dict().items()}
            if progress is not None:
                progress(epoch + 1, config.epochs, err)
    net.load_state_dict(best_state)
    errs = plan_error(net, data, val, N)
    hist = {
        "entries": library.n,
        "classes": len(classes),
        "train_rows": int(len(train)),
        "val_rows": int(len(val)),
        "val_entries": sorted(int(i) for i in val_entries),
        "val_plan_error": {"median": float(np.median(errs)), "q90": float(np.quantile(errs, 0.9))},
        "curve": curve,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    return net.eval(), classes, hist


# --------------------------------------------------------------------------------------------------------
# The agent
# --------------------------------------------------------------------------------------------------------
class PlanNetworkAgent(Agent):
    """The plan-network policy (module docstring): a plan per task at ``reset``, TVLQR feedback along it."""

    name = KIND

    def __init__(
        self,
        net: PlanNetwork,
        classes: np.ndarray,
        passive: str,
        N: int,
        k0: int,
        config: PlanNetworkConfig,
        meta: dict | None = None,
    ) -> None:
        spec = env_spec(config.env_id)
        if spec.passive != passive:
            raise ValueError(f"a plan network of the passive {passive} cannot act in {config.env_id}")
        super().__init__(library_spec(config.env_id, N, meta))
        self.net, self.classes, self.N, self.k0, self.config = net, np.asarray(classes), int(N), int(k0), config
        self.meta = dict(meta or {})
        self.feedback_step = check_feedback(config, self.k0, self.N)
        self.plans: list[TaskPlan] = []

    def predictions(self, key: np.ndarray) -> list[Prediction]:
        """The plan of ``key`` in each frame (as it is, mirrored), the most confident gate first."""
        keys = np.stack([key, -key])
        keys[1, 0] = wrap_angle(keys[1, 0])
        with torch.no_grad():
            k = torch.as_tensor(keys, dtype=torch.float32)
            prob = torch.softmax(self.net.logits(k), dim=1)
            conf, c = prob.max(1)
            out = self.net(k, nn.functional.one_hot(c, self.net.n_classes).float()) * self.net.y_std + self.net.y_mean
        out = out.numpy().astype(np.float64)
        N, t = self.N, self.N - self.k0
        preds = []
        for j, sign in enumerate((1.0, -1.0)):
            U, X, K = out[j, :N], out[j, N : N + 4 * (t + 1)].reshape(t + 1, 4), out[j, N + 4 * (t + 1) :].reshape(t, 4)
            preds.append(
                Prediction(
                    entry=int(c[j]),
                    sign=sign,
                    p=keys[j],
                    U=U,
                    X=X,
                    K=K,
                    trust=1.0 - float(conf[j]),
                    energy=float(np.sum(U * U) / N),
                    distance=0.0,
                )
            )
        return sorted(preds, key=lambda q: q.trust)

    def reset(self, task) -> None:
        super().reset(task)
        plans = []
        for t in self.tasks:
            why = family_error(t, self.passive)
            if why is not None:
                raise ValueError(f"task {t.to_dict()} is outside the plan network's family: {why}")
            if t.N != self.N:
                raise ValueError(f"the plan network is made for N = {self.N}, the task has N = {t.N}")
            key, _ = canonical_key(t, self.passive)
            plans.append(TaskPlan(t, self.predictions(key)[0]))
        self.plans = plans

    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        k = self.step_index(obs)
        out = np.array(
            [plan.torque(obs[i], int(k[i]), self.N, self.k0, self.feedback_step) for i, plan in enumerate(self.plans)]
        )
        return self.actions_from_torques(out)

    def describe(self) -> dict:
        return {
            **super().describe(),
            "kind": KIND,
            "classes": len(self.classes),
            "feedback_from": self.config.feedback_from,
        }

    def save(self, path: Path) -> None:
        """Write ``model.pt`` (weights, standardisation, classes) into directory ``path``."""
        bio = io.BytesIO()
        torch.save(
            {
                "format": _FORMAT,
                "state": self.net.state_dict(),
                "classes": self.classes.tolist(),
                "passive": self.passive,
                "N": self.N,
                "k0": self.k0,
                "m": self.net.m,
                "d": self.net.d,
            },
            bio,
        )
        atomic_write_bytes(Path(path) / "model.pt", bio.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> PlanNetworkAgent:
        """The agent saved in directory ``path``."""
        path = Path(path)
        meta = read_agent_json(path)
        if meta.get("kind") != KIND:
            raise ValueError(f"{path / 'agent.json'}: kind {meta.get('kind')!r}, not {KIND!r}")
        try:
            blob = torch.load(path / "model.pt", weights_only=True)
        except (OSError, RuntimeError, ValueError) as exc:
            raise ValueError(
                f"{path / 'model.pt'}: not a readable plan network ({type(exc).__name__}: {exc})"
            ) from None
        if blob.get("format") != _FORMAT:
            raise ValueError(f"{path / 'model.pt'}: format {blob.get('format')!r}, this version reads {_FORMAT}")
        config = PlanNetworkConfig(**meta["config"])
        net = PlanNetwork(blob["m"], blob["d"], len(blob["classes"]), config.hidden, config.gate_hidden)
        net.load_state_dict(blob["state"])
        agent = cls(net.eval(), np.array(blob["classes"]), blob["passive"], blob["N"], blob["k0"], config, meta)
        agent.spec_assumed = saved_spec(meta, str(path / "agent.json"))[1]
        return agent


def _settings(config: PlanNetworkConfig, library_hash: str) -> dict:
    return {"plan_network": asdict(config), "library": library_hash}


def library_identity(library_dir: str | Path) -> str:
    """What identifies a plan library's data: its agent's ``config_hash`` (a plan-library agent's directory), or
    the SHA-256 of the ``library.npz`` given."""
    path = Path(library_dir)
    if path.is_dir() and (path / "agent.json").exists():
        return str(read_agent_json(path).get("config_hash", ""))
    f = library_file(path)
    if not f.is_file():
        raise ValueError(f"{library_dir}: no plan library there (no {f})")
    return hashlib.sha256(f.read_bytes()).hexdigest()


def network_hash(config: PlanNetworkConfig, library: str) -> str:
    """The ``config_hash`` a plan network of ``config`` fitted to the library of hash ``library`` records."""
    return settings_hash(_settings(config, library))


def train_plan_network(
    library_dir: str | Path,
    config: PlanNetworkConfig,
    out: str | Path,
    *,
    library_hash: str | None = None,
    library: PlanLibrary | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> tuple[PlanNetworkAgent, dict]:
    """Fit the plan network of the plan library in ``library_dir`` (a plan-library agent's directory or its
    ``library.npz``; ``library_hash`` what identifies it, default :func:`library_identity`; ``library`` the
    library already loaded from it, when the caller has it) and save the agent in ``out``; an ``out`` holding the
    agent of these settings is loaded (``hist["reused"]`` True).  ``progress(epoch, epochs, val_plan_error)`` is
    called every few epochs."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lib_hash = library_identity(library_dir) if library_hash is None else library_hash
    config_hash = network_hash(config, lib_hash)
    if (out / "agent.json").exists() and read_agent_json(out).get("config_hash") == config_hash:
        return PlanNetworkAgent.load(out), {**json.loads((out / "history.json").read_text()), "reused": True}
    library = load_library(library_dir, config.env_id) if library is None else library
    check_feedback(config, library.k0, library.N)  # before the training, not when the agent is made after it
    torch.set_num_threads(1)
    net, classes, hist = fit_plan_network(library, config, progress)
    meta = {
        "kind": KIND,
        "env_id": config.env_id,
        "passive": library.passive,
        "N": library.N,
        "spec": library_spec(config.env_id, library.N).to_dict(),
        "config": asdict(config),
        "config_hash": config_hash,
        "samples": library.n,
        "wall_s": hist["wall_s"],
        "library": str(library_dir),
    }
    agent = PlanNetworkAgent(net, classes, library.passive, library.N, library.k0, config, meta)
    agent.save(out)
    atomic_write_text(out / "history.json", json.dumps(hist, indent=1))
    atomic_write_text(out / "config.json", json.dumps(_settings(config, lib_hash), indent=1))
    atomic_write_text(out / "agent.json", json.dumps(meta, indent=1))
    return agent, hist


# --------------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------------
@dataclass
class PlanNetworkCommand:
    """``python -m training.learners.plan_network``: fit a plan-network agent to a plan library."""

    library: str
    """A plan-library agent's directory (python -m training.learners.plan_library --out) or its library.npz."""
    out: str
    """Output directory of the agent."""
    network: PlanNetworkConfig = field(default_factory=PlanNetworkConfig)
    """The network's settings."""


@interruptible
def main(argv: Iterable[str] | None = None) -> int:
    """``python -m training.learners.plan_network`` (:class:`PlanNetworkCommand`); bad input or a library that is missing or
    of another env: one ``error:`` line, exit status 2, before any training."""
    cmd = parse(
        PlanNetworkCommand,
        None if argv is None else list(argv),
        prog="python -m training.learners.plan_network",
        description=__doc__.split("\n\n")[0],
        aliases={"env_id": ["--env"]},
    )
    try:
        check_output_dir(cmd.out)
        library = load_library(cmd.library, cmd.network.env_id)
        check_feedback(cmd.network, library.k0, library.N)
        lock = OutputLock(cmd.out, "training").acquire()
    except ValueError as exc:
        return fail(exc)
    try:
        bar = tqdm(total=cmd.network.epochs, desc="epochs", unit="epoch")
        agent, hist = train_plan_network(
            cmd.library,
            cmd.network,
            cmd.out,
            library=library,
            progress=lambda e, n, err: (bar.update(e - bar.n), bar.set_postfix(val_plan_error=f"{err:.4f}")),
        )
        bar.close()
    finally:
        lock.release()
    print(
        json.dumps(
            {
                "out": cmd.out,
                "entries": hist["entries"],
                "classes": hist["classes"],
                "val_plan_error": hist["val_plan_error"],
                "wall_s": hist["wall_s"],
                "reused": hist.get("reused", False),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
