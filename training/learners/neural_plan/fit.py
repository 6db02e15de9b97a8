"""Fitting the neural plan's networks (torch, float64): a branch's plan network with a Sobolev term, and the gate.

**A branch's plan network** (:func:`fit_branch`) regresses the atlas's optima of one branch -- torques ``U``,
states ``X`` and gains ``K`` from the feedback step on -- on the half key, with the loss

    L = mean |U^ - U|^2 / |U|^2  +  w_x mean |X^ - X|^2 / mean |X|^2  +  w_k mean |K^ - K|^2 / mean |K|^2
        + sobolev ( mean |dU^/dz - dU/dz|^2 / (m |U|^2)  +  w_x mean |dX^/dz - dX/dz|^2 / (m mean |X|^2) )

(the torques' error relative to each plan, which is the precision a plan needs; ``z`` the normalised key, the
atlas's sensitivities ``dU/dp``, ``dX/dp`` the Sobolev targets).  The network's derivatives in its inputs are
propagated forward with its values (exact, two extra products per layer and input).  It is minimised in
float64, first by Adam (full batch, cosine learning rate) and then by L-BFGS with a strong-Wolfe line search.  The
weights of the lowest validation plan error (the atlas's held-out points of the branch) are kept.

**The gate** (:func:`fit_gate`) is a classifier of the lowest branch at the atlas's grid nodes (cross-entropy,
Adam) over the branches it is given to choose from (the neural plan's: those with plan networks; a branch that is
lowest nowhere has none, so it is no choice of the gate).
"""

from __future__ import annotations

from training.common.extras import require

require("torch", by="training.learners.neural_plan")

import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from training.learners.neural_plan.model import MLP, BranchNet, Gate  # noqa: E402

__all__ = ["FitSettings", "GateSettings", "fit_branch", "fit_gate", "plan_errors", "BranchData"]


@dataclass
class FitSettings:
    """How a branch's plan network is fitted (module docstring)."""

    hidden: list[int] = field(default_factory=lambda: [256, 256, 256])
    """Hidden layer widths (tanh)."""
    adam_steps: int = 2000
    """Full-batch Adam steps."""
    lr: float = 3e-3
    """Adam's first learning rate (cosine decay to a hundredth of it)."""
    lbfgs_steps: int = 1000
    """L-BFGS iterations after Adam."""
    sobolev: float = 0.1
    """Weight of the derivatives' loss."""
    state_weight: float = 1.0
    """Weight ``w_x`` of the states' loss."""
    gain_weight: float = 0.1
    """Weight ``w_k`` of the gains' loss."""
    checks: int = 20
    """Validation checks over the run (the best weights kept)."""
    method: str = "plain"
    """``"plain"``: every layer by Adam and L-BFGS; ``"varpro"``: the output layer is the exact (ridge) least-squares
    solution of the loss for the hidden layers at every step (variable projection), Adam and L-BFGS move the hidden
    layers only."""
    ridge: float = 1e-10
    """Relative ridge of variable projection's least squares."""
    skip: bool = True
    """A linear skip connection beside the MLP, fitted first by least squares (:class:`BranchNet`); the outputs it
    gives exactly (affine in the key, e.g. the final state's fixed components) are left out of the MLP's output."""
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in ("varpro", "plain"):
            raise ValueError(f"FitSettings.method must be 'varpro' or 'plain', got {self.method!r}")


@dataclass
class GateSettings:
    """How the gate is fitted: Adam (cosine decay) on the cross-entropy of the grid nodes' lowest branch."""

    hidden: list[int] = field(default_factory=lambda: [128, 128, 128])
    steps: int = 3000
    lr: float = 3e-3
    seed: int = 0
    dtype: str = "float64"
    """Precision of the fit (the weights are stored in the model's own precision either way)."""
    batch: int | None = None
    """Nodes per step, drawn with replacement by the seeded generator; None: all of them (full batch)."""

    def __post_init__(self) -> None:
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"GateSettings.dtype must be 'float32' or 'float64', got {self.dtype!r}")
        if self.batch is not None and (
            isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 1
        ):
            raise ValueError(f"GateSettings.batch must be a positive integer or None, got {self.batch!r}")


@dataclass
class BranchData:
    """One branch's rows: half keys ``(n, m)``, ``U (n, N)``, ``X (n, t + 1, 4)``, ``K (n, t, 4)`` (or None: not
    fitted), sensitivities ``gU (n, N, m)``, ``gX (n, t + 1, 4, m)``."""

    key: np.ndarray
    U: np.ndarray
    X: np.ndarray
    K: np.ndarray | None
    gU: np.ndarray
    gX: np.ndarray

    def __len__(self) -> int:
        return int(self.key.shape[0])


_STATE_SCALE = np.array([1.0, 1.0, 5.0, 5.0])
"""Typical sizes of the canonical states' components [rad, rad, rad/s, rad/s]: the states' error is measured in them."""
_EXACT = 1e-9
"""An output whose spread left by the skip connection (or, without it, by its mean) is below this fraction of the
largest target is exact in them (an affine function of the key, e.g. the final state's fixed components)."""


def _forward(Ws, bs, z, tangents: bool, linear_last: bool = True):
    """Values ``(n, d)`` and, with ``tangents``, derivatives in the inputs ``(n, d, m)`` of the tanh MLP (its
    last layer linear, or tanh too: the hidden features)."""
    h, dh = z, None
    if tangents:
        n, m = z.shape
        dh = torch.eye(m, dtype=z.dtype).expand(n, m, m)
    last = len(Ws) - 1 if linear_last else len(Ws)
    for i, (W, b) in enumerate(zip(Ws, bs)):
        a = h @ W.T + b
        da = torch.einsum("nim,oi->nom", dh, W) if tangents else None
        if i < last:
            h = torch.tanh(a)
            if tangents:
                dh = (1.0 - h * h).unsqueeze(-1) * da
        else:
            h, dh = a, da
    return h, dh


def _init(sizes: list[int], gen: torch.Generator, dtype) -> tuple[list, list]:
    Ws, bs = [], []
    for a, b in zip(sizes[:-1], sizes[1:]):
        std = math.sqrt(2.0 / (a + b))  # Glorot (tanh)
        Ws.append((torch.randn(b, a, generator=gen, dtype=dtype) * std).requires_grad_())
        bs.append(torch.zeros(b, dtype=dtype).requires_grad_())
    return Ws, bs


def _domain(key: np.ndarray, margin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = key.min(0), key.max(0)
    c = 0.5 * (lo + hi)
    s = 0.5 * (hi - lo) * (1.0 + margin) + 1e-6
    return c, s


def _targets(d: BranchData) -> tuple[np.ndarray, int, int]:
    n = len(d)
    parts = [d.U, (d.X / _STATE_SCALE).reshape(n, d.X.shape[1] * 4)]
    if d.K is not None:
        parts.append(d.K.reshape(n, -1))
    Y = np.concatenate(parts, axis=1)
    return Y, d.U.shape[1], parts[1].shape[1]


def _unit_scale(N: int, nx: int, d: int) -> np.ndarray:
    """Per output: the factor from the fitted (states over :data:`_STATE_SCALE`) to the physical units."""
    unit = np.ones(d)
    unit[N : N + nx] = np.tile(_STATE_SCALE, nx // 4)
    return unit


def plan_errors(net: BranchNet, d: BranchData) -> dict:
    """Per row of ``d``: the torques' relative error ``|U^ - U| / |U|``, the states' largest error [rad or rad/s,
    canonical], the gains' relative error."""
    out = net.outputs(d.key)
    N = d.U.shape[1]
    t1 = d.X.shape[1]
    U = out[:, :N]
    X = out[:, N : N + 4 * t1].reshape(len(out), t1, 4)
    res = {
        "U": np.linalg.norm(U - d.U, axis=1) / np.maximum(np.linalg.norm(d.U, axis=1), 1e-12),
        "X": np.max(np.abs(X - d.X), axis=(1, 2)) if t1 else np.zeros(len(d)),
    }
    if d.K is not None and out.shape[1] > N + 4 * t1:
        K = out[:, N + 4 * t1 :].reshape(d.K.shape)
        res["K"] = np.linalg.norm((K - d.K).reshape(len(d), -1), axis=1) / np.maximum(
            np.linalg.norm(d.K.reshape(len(d), -1), axis=1), 1e-12
        )
    return res


def fit_branch(
    train: BranchData, val: BranchData | None, s: FitSettings, progress: Callable[[int, float], None] | None = None
) -> tuple[BranchNet, dict]:
    """The plan network of one branch (module docstring) and its history (validation plan error over the steps,
    wall time)."""
    if len(train) < 2:
        raise ValueError(f"a branch network needs at least 2 training rows, got {len(train)}")
    t0 = time.perf_counter()
    dt = torch.float64
    gen = torch.Generator().manual_seed(int(s.seed))
    c, sc = _domain(train.key)
    Y, N, nx = _targets(train)
    m = train.key.shape[1]
    zn = (train.key - c) / sc
    # the linear skip connection: least squares of Y on (z, 1) (with the derivatives as rows when Sobolev)
    lin = np.linalg.lstsq(np.column_stack([zn, np.ones(len(zn))]), Y, rcond=None)[0]  # (m + 1, d)
    L = lin[:m].T if s.skip else np.zeros((Y.shape[1], m))  # (d, m)
    Y = Y - zn @ L.T
    mean, std = Y.mean(0), Y.std(0)
    # the outputs the skip connection (or the mean) gives exactly, e.g. the final state's fixed components: the
    # network's output is scaled by 0 there (nothing it learns can move them) and its loss there is 0
    exact = std <= _EXACT * (np.abs(Y).max() + 1e-12)
    std = np.where(exact, 1.0, std)  # the standardisation of the targets
    scale = np.where(exact, 0.0, std)  # the network's output scale
    z = torch.as_tensor(zn, dtype=dt)
    Yt = torch.as_tensor((Y - mean) / std, dtype=dt)
    stdt = torch.as_tensor(std, dtype=dt)
    scalet = torch.as_tensor(scale, dtype=dt)
    u2 = torch.as_tensor(np.sum(train.U * train.U, axis=1), dtype=dt)  # |U|^2 per row
    Xs = _targets(train)[0][:, N : N + nx]
    x2 = max(float(np.mean(np.sum(Xs * Xs, axis=1))), 1e-300)
    has_k = train.K is not None
    k2 = float(np.mean(np.sum(_targets(train)[0][:, N + nx :] ** 2, axis=1))) if has_k else 1.0
    # Sobolev targets: d/dz = d/dkey * in_scale
    gU = torch.as_tensor(train.gU * sc - L[None, :N, :], dtype=dt)  # (n, N, m), less the skip connection's part
    gX = torch.as_tensor(
        (train.gX / _STATE_SCALE[None, None, :, None]).reshape(len(train), nx, m) * sc - L[None, N : N + nx, :],
        dtype=dt,
    )
    sizes = [m, *s.hidden, Y.shape[1]]
    Ws, bs = _init(sizes, gen, dt)
    sob = float(s.sobolev)
    varpro = s.method == "varpro"
    params = (Ws[:-1] + bs[:-1]) if varpro else (Ws + bs)
    d_out = Y.shape[1]
    # standardised derivative targets (n, d_U + d_X, m)
    dYt = torch.cat([gU / stdt[:N, None], gX / stdt[N : N + nx, None]], dim=1) if sob > 0.0 else None
    w_u = 1.0 / u2
    groups = [(slice(0, N), w_u, sob)] + ([(slice(N, N + nx), None, sob)] if nx else [])
    if has_k:
        groups.append((slice(N + nx, d_out), None, 0.0))

    def solve_output_layer():
        """The output layer minimising the loss for the current hidden layers (exact least squares per group)."""
        with torch.no_grad():
            phi, dphi = _forward(Ws[:-1], bs[:-1], z, sob > 0.0, linear_last=False)
            n_rows, H = phi.shape
            ones = torch.ones(n_rows, 1, dtype=dt)
            pa = torch.cat([phi, ones], 1)
            dpa = torch.cat([dphi, torch.zeros(n_rows, 1, m, dtype=dt)], 1) if sob > 0.0 else None
            W = torch.empty(d_out, H + 1, dtype=dt)
            for cols, w, lam in groups:
                sw = torch.ones(n_rows, dtype=dt) if w is None else torch.sqrt(w)
                rows_A, rows_B = [pa * sw[:, None]], [Yt[:, cols] * sw[:, None]]
                if lam > 0.0:
                    dp = dpa.permute(0, 2, 1).reshape(n_rows * m, H + 1)
                    sd = sw.repeat_interleave(m) * math.sqrt(lam / m)
                    rows_A.append(dp * sd[:, None])
                    rows_B.append(dYt[:, cols].permute(0, 2, 1).reshape(n_rows * m, -1) * sd[:, None])
                A, B = torch.cat(rows_A), torch.cat(rows_B)
                ridge = math.sqrt(s.ridge) * float(torch.linalg.norm(A)) / math.sqrt(H + 1)
                A = torch.cat([A, ridge * torch.eye(H + 1, dtype=dt)])
                B = torch.cat([B, torch.zeros(H + 1, B.shape[1], dtype=dt)])
                W[cols] = torch.linalg.lstsq(A, B, driver="gelsd").solution.T
            Ws[-1].data.copy_(W[:, :H])
            bs[-1].data.copy_(W[:, H])

    def loss_fn():
        if varpro:
            solve_output_layer()
        out, dout = _forward(Ws, bs, z, sob > 0.0)
        err = (out - Yt) * scalet
        lu = ((err[:, :N] ** 2).sum(1) / u2).mean()
        loss = lu
        if s.state_weight:
            loss = loss + s.state_weight * (err[:, N : N + nx] ** 2).sum(1).mean() / x2
        if has_k:
            loss = loss + s.gain_weight * (err[:, N + nx :] ** 2).sum(1).mean() / k2
        if sob > 0.0:
            dU = dout[:, :N] * scalet[:N, None]
            dX = dout[:, N : N + nx] * scalet[N : N + nx, None]
            ls = (((dU - gU) ** 2).sum((1, 2)) / (m * u2)).mean()
            if s.state_weight:
                ls = ls + s.state_weight * ((dX - gX) ** 2).sum((1, 2)).mean() / (m * x2)
            loss = loss + sob * ls
        return loss

    unit = _unit_scale(N, nx, Y.shape[1])

    def snapshot() -> BranchNet:
        return BranchNet(
            c,
            sc,
            MLP([W.detach().numpy().copy() for W in Ws], [b.detach().numpy().copy() for b in bs]),
            mean * unit,
            scale * unit,
            L * unit[:, None],
        )

    best, best_err, curve = None, math.inf, []
    total = s.adam_steps + s.lbfgs_steps
    every = max(1, total // max(1, s.checks))

    def check(step: int, loss: float) -> None:
        nonlocal best, best_err
        net = snapshot()
        err = float(np.median(plan_errors(net, val if val is not None and len(val) else train)["U"]))
        curve.append({"step": step, "loss": loss, "val_plan_error_median": err})
        if err < best_err:
            best, best_err = net, err
        if progress is not None:
            progress(step, err)

    if s.adam_steps:
        opt = torch.optim.Adam(params, lr=s.lr)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, s.adam_steps, eta_min=s.lr * 0.01)
        for step in range(1, s.adam_steps + 1):
            opt.zero_grad()
            loss = loss_fn()
            loss.backward()
            opt.step()
            sched.step()
            if step % every == 0:
                check(step, float(loss.detach()))
    if s.lbfgs_steps:
        opt = torch.optim.LBFGS(
            params,
            lr=1.0,
            max_iter=every,
            history_size=50,
            line_search_fn="strong_wolfe",
            tolerance_grad=1e-14,
            tolerance_change=1e-16,
        )
        done = 0

        def closure():
            opt.zero_grad()
            loss = loss_fn()
            loss.backward()
            return loss

        while done < s.lbfgs_steps:
            loss = opt.step(closure)
            done += every
            check(s.adam_steps + done, float(loss.detach()))
            if len(curve) > 2 and curve[-1]["loss"] == curve[-2]["loss"]:
                break  # converged (no change over a whole check)
    if best is None:
        check(total, float(loss_fn()))
    hist = {
        "rows": len(train),
        "val_rows": 0 if val is None else len(val),
        "parameters": best.parameters,
        "val_plan_error_median": best_err,
        "curve": curve,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    return best, hist


def fit_gate(
    keys: np.ndarray,
    labels: np.ndarray,
    branches: Sequence[int],
    s: GateSettings,
    val: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[Gate, dict]:
    """The gate: a classifier ``key -> branch`` of ``labels`` (branches) choosing among ``branches`` only (module
    docstring), and its history; ``ValueError`` if a label is not one of ``branches``."""
    t0 = time.perf_counter()
    choices = np.unique(np.asarray(branches, dtype=np.int64))
    labels = np.asarray(labels, dtype=np.int64)
    if not len(choices):
        raise ValueError("the gate needs at least one branch to choose from")
    other = sorted(set(labels.tolist()) - set(choices.tolist()))
    if other:
        raise ValueError(f"the gate's labels name branches {other}, which are not among its choices {choices.tolist()}")
    dt = torch.float64 if s.dtype == "float64" else torch.float32
    gen = torch.Generator().manual_seed(int(s.seed))
    c, sc = _domain(keys)
    z = torch.as_tensor((keys - c) / sc, dtype=dt)
    y = torch.as_tensor(np.searchsorted(choices, labels), dtype=torch.long)
    Ws, bs = _init([keys.shape[1], *s.hidden, len(choices)], gen, dt)
    opt = torch.optim.Adam(Ws + bs, lr=s.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, s.steps, eta_min=s.lr * 0.01)
    full = s.batch is None or s.batch >= len(z)
    for _ in range(s.steps):
        opt.zero_grad()
        if full:
            zb, yb = z, y
        else:
            idx = torch.randint(0, len(z), (s.batch,), generator=gen)
            zb, yb = z[idx], y[idx]
        out, _ = _forward(Ws, bs, zb, False)
        loss = torch.nn.functional.cross_entropy(out, yb)
        loss.backward()
        opt.step()
        sched.step()
    gate = Gate(c, sc, MLP([W.detach().numpy().copy() for W in Ws], [b.detach().numpy().copy() for b in bs]), choices)
    acc = float(np.mean(choices[np.argmax(gate.logits(keys), 1)] == labels))
    hist = {"rows": int(len(keys)), "train_accuracy": acc, "wall_s": round(time.perf_counter() - t0, 1)}
    if val is not None and len(val[0]):
        hist["val_accuracy"] = float(np.mean(choices[np.argmax(gate.logits(val[0]), 1)] == np.asarray(val[1])))
    return gate, hist
