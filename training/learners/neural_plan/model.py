"""The neural plan policy's model: a gate and one plan network per branch, as plain arrays (numpy inference).

| part | maps | to |
|------|------|----|
| :class:`Gate` | a half key (:meth:`training.atlas.family.TaskFamily.half`) | logits over its choices (the branches with a plan network): the branch to follow |
| :class:`BranchNet` | a half key | a piece of a branch's canonical plan: torques ``U`` (N,) and the final state |

Both are tanh multilayer perceptrons of fixed size (:class:`MLP`) with an affine input map (the key over its
training domain to about [-1, 1]) and an affine output map (standardised outputs back to units).  Nothing is
looked up while acting: a plan is two small matrix chains.  Saved as one ``.npz`` of the weights (float64 or
float32, :attr:`NeuralPlan.dtype`) with a JSON header.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rr_env.params import ArmParams
from training.common.io import atomic_write_bytes, npz_bytes

__all__ = ["MLP", "BranchNet", "Gate", "NeuralPlan", "MODEL_FORMAT"]

MODEL_FORMAT = 2
"""Version of the saved model (2: the gate records its choices, the model its atlas's arm and box)."""


@dataclass
class MLP:
    """``x -> W_L tanh(... tanh(W_1 x + b_1) ...) + b_L``: ``weights[i]`` is ``(out, in)``."""

    weights: list[np.ndarray]
    biases: list[np.ndarray]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, dtype=np.float64)
        last = len(self.weights) - 1
        for i, (W, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ W.T.astype(np.float64) + b.astype(np.float64)
            if i < last:
                h = np.tanh(h)
        return h

    @property
    def parameters(self) -> int:
        return int(sum(W.size + b.size for W, b in zip(self.weights, self.biases)))

    def sizes(self) -> list[int]:
        return [int(self.weights[0].shape[1])] + [int(W.shape[0]) for W in self.weights]


@dataclass
class BranchNet:
    """A plan (or gains) network: ``y = out_mean + linear z + out_scale * mlp(z)`` of the normalised key
    ``z = (key - in_center) / in_scale`` (a linear skip connection beside the tanh MLP: the part of a plan that
    moves with the target, e.g. the states near the end, is exact in it and the MLP fits the rest)."""

    in_center: np.ndarray
    in_scale: np.ndarray
    mlp: MLP
    out_mean: np.ndarray
    out_scale: np.ndarray
    """Per output the MLP's scale: 0 where the skip connection (or the mean) is exact, which the MLP leaves alone."""
    linear: np.ndarray | None = None
    """``(d, m)`` the skip connection (None: none)."""

    def outputs(self, keys: np.ndarray) -> np.ndarray:
        z = (np.atleast_2d(keys) - self.in_center) / self.in_scale
        y = self.out_mean + self.out_scale * self.mlp(z)
        return y if self.linear is None else y + z @ self.linear.T.astype(np.float64)

    @property
    def parameters(self) -> int:
        return self.mlp.parameters + (0 if self.linear is None else int(self.linear.size))


@dataclass
class Gate:
    """The gate: ``key -> logits`` over its choices, output ``i`` for the branch ``branches[i]``."""

    in_center: np.ndarray
    in_scale: np.ndarray
    mlp: MLP
    branches: np.ndarray
    """(C,) the branch of each output: the branches it may choose."""

    def __post_init__(self) -> None:
        self.branches = np.asarray(self.branches, dtype=np.int64).reshape(-1)
        if self.mlp.sizes()[-1] != len(self.branches):
            raise ValueError(
                f"the gate has {self.mlp.sizes()[-1]} outputs but {len(self.branches)} branches to choose from"
            )

    def logits(self, keys: np.ndarray) -> np.ndarray:
        return self.mlp((np.atleast_2d(keys) - self.in_center) / self.in_scale)

    @property
    def parameters(self) -> int:
        return self.mlp.parameters


@dataclass
class NeuralPlan:
    """The gate and the branches' plan networks.

    Each branch's plan network is *piecewise*: the branch's domain is cut into pieces (the Voronoi cells of their
    centres, :attr:`piece_center`), each with its own small MLP (:attr:`plan_nets`) of the canonical torques ``U``
    (N,) and the final state ``x(T)`` (4,; the target's fixed components are replaced by the target).  A key is
    mapped to the gate's branch (its choices are branches with plan networks: checked here), then to that branch's
    nearest piece centre."""

    passive: str
    """The passive joint of its atlas."""
    params: ArmParams
    """The arm of its atlas: the arm its plans are optimal for (its agent acts only in an env of this arm)."""
    N: int
    """Control steps of its plans (its atlas's)."""
    box: tuple[tuple[float, float], ...]
    """``(lo, hi)`` per key component: the half keys of the tasks its atlas was built on (its agent refuses others,
    where it would extrapolate)."""
    windings: list[tuple[int, int]]
    """Per branch its winding (the canonical parameters are ``key + 2 pi winding``)."""
    labels: list[str]
    gate: Gate
    piece_branch: np.ndarray
    """(P,) the branch of each piece."""
    piece_center: np.ndarray
    """(P, m) the centre of each piece (half keys)."""
    plan_nets: list[BranchNet]
    """Per piece: key -> torques U (N,) and final state (4,), concatenated."""
    dtype: str = "float64"
    """How the weights are stored (and so how they act): ``float64`` or ``float32``."""

    @property
    def parameters(self) -> int:
        return self.gate.parameters + sum(n.parameters for n in self.plan_nets) + int(self.piece_center.size)

    @property
    def nbytes(self) -> int:
        """The weights' size in the stored precision [bytes]."""
        return self.parameters * np.dtype(self.dtype).itemsize

    def __post_init__(self) -> None:
        missing = sorted(set(self.gate.branches.tolist()) - set(np.asarray(self.piece_branch).tolist()))
        if missing:
            raise ValueError(f"the gate chooses branches {missing}, which have no plan network")

    def branch_of(self, key: np.ndarray) -> tuple[int, float]:
        """The gate's branch for a half key (one with a plan network) and its probability."""
        z = self.gate.logits(key)[0]
        z = z - z.max()
        p = np.exp(z) / np.sum(np.exp(z))
        i = int(np.argmax(p))
        return int(self.gate.branches[i]), float(p[i])

    def piece_of(self, key: np.ndarray, branch: int) -> int:
        """The piece of ``branch`` whose centre is nearest the half key (ValueError if the branch has none)."""
        rows = np.flatnonzero(self.piece_branch == branch)
        if not len(rows):
            raise ValueError(f"branch {branch} has no plan network")
        d = np.linalg.norm(self.piece_center[rows] - np.asarray(key, dtype=np.float64), axis=1)
        return int(rows[np.argmin(d)])

    def plan(self, key: np.ndarray, branch: int | None = None) -> tuple[int, np.ndarray, np.ndarray]:
        """``(branch, U (N,), x(T) (4,))`` of a half key: the gate's branch (or ``branch``) and its network's plan."""
        b = self.branch_of(key)[0] if branch is None else int(branch)
        out = self.plan_nets[self.piece_of(key, b)].outputs(key)[0]
        return b, out[: self.N], out[self.N : self.N + 4]

    # ---- storage
    def save(self, path: str | Path) -> Path:
        path = Path(path)
        dt = np.dtype(self.dtype)
        arrays: dict[str, np.ndarray] = {
            "piece_branch": self.piece_branch.astype(np.int64),
            "piece_center": self.piece_center.astype(np.float64),
            "gate_branches": self.gate.branches.astype(np.int64),
        }

        def put(prefix: str, net) -> None:
            for i, (W, b) in enumerate(zip(net.mlp.weights, net.mlp.biases)):
                arrays[f"{prefix}_W{i}"] = W.astype(dt)
                arrays[f"{prefix}_b{i}"] = b.astype(dt)
            arrays[f"{prefix}_in_center"], arrays[f"{prefix}_in_scale"] = net.in_center, net.in_scale
            if isinstance(net, BranchNet):
                arrays[f"{prefix}_out_mean"], arrays[f"{prefix}_out_scale"] = net.out_mean, net.out_scale
                if net.linear is not None:
                    arrays[f"{prefix}_linear"] = net.linear.astype(dt)

        put("gate", self.gate)
        for j, n in enumerate(self.plan_nets):
            put(f"plan{j}", n)
        head = {
            "format": MODEL_FORMAT,
            "passive": self.passive,
            "params": self.params.to_dict(),
            "N": self.N,
            "box": [list(b) for b in self.box],
            "windings": [list(w) for w in self.windings],
            "labels": self.labels,
            "dtype": self.dtype,
            "layers": {"gate": len(self.gate.mlp.weights), "plan": [len(n.mlp.weights) for n in self.plan_nets]},
        }
        atomic_write_bytes(path, npz_bytes(head=np.array(json.dumps(head)), **arrays))
        return path

    @classmethod
    def load(cls, path: str | Path) -> NeuralPlan:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(str(z["head"]))
                if head.get("format") != MODEL_FORMAT:
                    raise ValueError(f"format {head.get('format')!r}, this version reads {MODEL_FORMAT}")

                def mlp(prefix: str, layers: int) -> MLP:
                    return MLP(
                        [z[f"{prefix}_W{i}"] for i in range(layers)], [z[f"{prefix}_b{i}"] for i in range(layers)]
                    )

                def net(prefix: str, layers: int) -> BranchNet:
                    return BranchNet(
                        z[f"{prefix}_in_center"],
                        z[f"{prefix}_in_scale"],
                        mlp(prefix, layers),
                        z[f"{prefix}_out_mean"],
                        z[f"{prefix}_out_scale"],
                        z[f"{prefix}_linear"] if f"{prefix}_linear" in z else None,
                    )

                L = head["layers"]
                gate = Gate(z["gate_in_center"], z["gate_in_scale"], mlp("gate", L["gate"]), z["gate_branches"])
                plan_nets = [net(f"plan{j}", n) for j, n in enumerate(L["plan"])]
                piece_branch, piece_center = z["piece_branch"], z["piece_center"]
                params = ArmParams(**head["params"])
                box = tuple((float(lo), float(hi)) for lo, hi in head["box"])
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ValueError(f"{path}: not a readable neural plan model ({type(exc).__name__}: {exc})") from None
        return cls(
            passive=head["passive"],
            params=params,
            N=int(head["N"]),
            box=box,
            windings=[tuple(w) for w in head["windings"]],
            labels=list(head["labels"]),
            gate=gate,
            piece_branch=piece_branch,
            piece_center=piece_center,
            plan_nets=plan_nets,
            dtype=head["dtype"],
        )
