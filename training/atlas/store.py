"""The branch atlas as data: branches, their kept nodes, every grown node's energy, the boundary, held-out points.

| part | what |
|------|------|
| :attr:`Atlas.branches` | one :class:`BranchInfo` per branch: winding, swing class, seeds, grown / kept / lowest node counts, energy range, refused edges by reason |
| :attr:`Atlas.nodes` | the kept nodes, arrays over rows: ``branch``, ``node`` (flat grid index), ``key``, ``p``, ``J``, ``U`` (N,), ``gU`` (N, m), ``X`` (N + 1 - k0, 4), ``gX``, ``K`` (N - k0, 4), ``swing`` |
| :attr:`Atlas.grown` | every node a branch reached (``branch``, ``node``, ``J``): the branches' domains and energies |
| :attr:`Atlas.boundary` | ``(branch, node, neighbour, reason)`` of every edge a branch could not cross (reasons :data:`training.atlas.grow.REFUSALS`) |
| :attr:`Atlas.lowest`, :attr:`Atlas.best` | per grid node, the lowest branch there (-1: none) and its energy: which branch is lowest where |
| :attr:`Atlas.heldout` | a :class:`PointSet`: tasks of the sampler solved on every kept branch near them (plan errors, the gate) |

Energies are canonical (``T = 1``; a task of horizon ``T`` spends ``J / T**3``).  An atlas is of one arm
(:attr:`Atlas.params`), passive joint and number of control steps ``N``, and covers the tasks whose half keys lie
in its :attr:`Atlas.box` (the grid extends ``pad`` nodes beyond it).  Saved as one ``.npz`` (:meth:`Atlas.save`,
written atomically) with the arm, the box, the branch table and the build's record in its ``meta``.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rr_env.params import ArmParams
from training.atlas.family import Grid
from training.atlas.grow import REFUSALS, GrowSettings
from training.common.io import atomic_write_bytes, npz_bytes
from training.common.spec import EnvSpec

__all__ = ["Atlas", "BranchInfo", "PointSet", "ATLAS_FORMAT", "require_atlas_env"]

ATLAS_FORMAT = 2
"""Version of the saved atlas (2: it records its arm and box)."""


def require_atlas_env(
    passive: str, params: ArmParams, N: int, spec: EnvSpec, *, what: str, other_what: str = "the env"
) -> None:
    """``ValueError`` naming both unless the env ``spec`` has the passive joint, the arm and (when it fixes one) the
    number of control steps ``N`` of an atlas (or of what was made from one): its optima are optimal there only."""
    if spec.passive != passive:
        raise ValueError(
            f"{what} is of the passive {passive}, but {other_what} {spec.env_id} has the passive {spec.passive}"
        )
    made = dataclasses.replace(spec, params=params, N=N)
    made.require_compatible(spec, what=what, other_what=other_what)


@dataclass(frozen=True)
class BranchInfo:
    """One branch of the atlas (module docstring)."""

    index: int
    winding: tuple[int, int]
    swing: int
    """The majority swing class of its nodes (:func:`training.atlas.family.swing_class`)."""
    seeds: tuple[str, ...]
    """The seeds it was grown from (later ones merged into it)."""
    grown: int
    """Nodes it reached."""
    kept: int
    """Nodes the atlas keeps (within the keep margin of the lowest, dilated)."""
    lowest: int
    """Nodes where it is the lowest branch."""
    J_min: float
    J_max: float
    refused: dict
    """Edges it could not cross, by reason (:data:`training.atlas.grow.REFUSALS`)."""

    def label(self) -> str:
        return f"k=({self.winding[0]:+d},{self.winding[1]:+d}) s={self.swing:+d} #{self.index}"


_POINT_FIELDS = ("point", "branch", "J", "U", "X", "gU", "gX")


@dataclass
class PointSet:
    """Tasks (half keys) solved on the atlas's branches: per *row* one (point, branch) optimum."""

    keys: np.ndarray
    """(n, m) the points."""
    rows: dict
    """Arrays over rows: ``point`` (index into keys), ``branch``, ``J``, ``U``, ``X`` (from k0), ``gU``, ``gX``."""

    @classmethod
    def empty(cls, m: int, N: int, k0: int) -> PointSet:
        return cls(
            np.zeros((0, m)),
            {
                "point": np.zeros(0, np.int64),
                "branch": np.zeros(0, np.int64),
                "J": np.zeros(0),
                "U": np.zeros((0, N)),
                "X": np.zeros((0, N + 1 - k0, 4)),
                "gU": np.zeros((0, N, m), np.float32),
                "gX": np.zeros((0, N + 1 - k0, 4, m), np.float32),
            },
        )

    @classmethod
    def from_results(cls, keys: np.ndarray, owner: list[int], results: list, m: int, N: int, k0: int) -> PointSet:
        out = cls.empty(m, N, k0)
        out.keys = keys
        ok = [(i, r) for i, r in zip(owner, results) if r is not None]
        if ok:
            out.rows = {
                "point": np.array([i for i, _ in ok], dtype=np.int64),
                "branch": np.array([r["branch"] for _, r in ok], dtype=np.int64),
                "J": np.array([r["J"] for _, r in ok]),
                "U": np.array([r["U"] for _, r in ok]),
                "X": np.array([r["X"] for _, r in ok]),
                "gU": np.array([r["gU"] for _, r in ok], dtype=np.float32),
                "gX": np.array([r["gX"] for _, r in ok], dtype=np.float32),
            }
        return out

    def __len__(self) -> int:
        return int(self.keys.shape[0])

    def lowest(self) -> np.ndarray:
        """Per point the row of its lowest branch (-1 where no branch reached it)."""
        out = np.full(len(self), -1, dtype=np.int64)
        best = np.full(len(self), np.inf)
        for r, (i, J) in enumerate(zip(self.rows["point"], self.rows["J"])):
            if J < best[i]:
                best[i], out[i] = J, r
        return out


@dataclass
class Atlas:
    """A branch atlas of one family (module docstring)."""

    passive: str
    """The passive joint: ``"elbow"`` or ``"shoulder"``."""
    params: ArmParams
    """The arm its optima are of."""
    box: tuple[tuple[float, float], ...]
    """``(lo, hi)`` per key component: the half keys of the tasks it is built for."""
    grid: Grid
    N: int
    """Control steps of its optima."""
    k0: int
    branches: list[BranchInfo]
    nodes: dict
    grown: dict
    boundary: np.ndarray
    lowest: np.ndarray
    best: np.ndarray
    heldout: PointSet
    meta: dict

    @property
    def m(self) -> int:
        return len(self.grid.axes)

    def __len__(self) -> int:
        return int(self.nodes["J"].shape[0])

    def rows_of(self, branch: int) -> np.ndarray:
        return np.flatnonzero(self.nodes["branch"] == branch)

    def cell_candidates(self, key: np.ndarray) -> list[tuple[int, int]]:
        """``(branch, row)`` for every branch kept at a corner of the grid cell of ``key`` (a half key): the row of
        that branch's kept corner node nearest ``key``."""
        grid = self.grid
        lo = np.array([a[0] for a in grid.axes])
        f = (np.asarray(key, dtype=np.float64) - lo) / grid.spacing
        base = np.clip(np.floor(f).astype(int), 0, np.array(grid.shape) - 2)
        lookup = self._lookup()
        best: dict[int, tuple[float, int]] = {}
        for corner in range(2**self.m):
            idx = base + np.array([(corner >> d) & 1 for d in range(self.m)])
            dist = float(np.linalg.norm(idx - f))
            for b, row in lookup.get(grid.flat(idx), ()):
                if b not in best or dist < best[b][0]:
                    best[b] = (dist, row)
        return [(b, best[b][1]) for b in sorted(best)]

    def _lookup(self) -> dict:
        if getattr(self, "_by_node", None) is None:
            by: dict[int, list[tuple[int, int]]] = {}
            for row, (b, n) in enumerate(zip(self.nodes["branch"].tolist(), self.nodes["node"].tolist())):
                by.setdefault(n, []).append((b, row))
            self._by_node = by
        return self._by_node

    def require_env(self, spec: EnvSpec, *, what: str = "the atlas", other_what: str = "the env") -> None:
        """``ValueError`` naming both unless ``spec`` has this atlas's passive joint, arm and N
        (:func:`require_atlas_env`)."""
        require_atlas_env(self.passive, self.params, self.N, spec, what=what, other_what=other_what)

    def settings(self) -> GrowSettings:
        """The continuation settings the atlas was grown with (for solving further points on it)."""
        c = self.meta.get("config", {})
        kw = {k: c[k] for k in ("fd_step", "substeps", "jump_ratio", "prune") if k in c}
        if "seam_ratio" in c:
            kw["seam_ratio"] = tuple(c["seam_ratio"])
        return GrowSettings(N=self.N, k0=self.k0, params=self.params, **kw)

    def summary(self) -> dict:
        """Counts for reports: branches, kept and grown nodes, refused edges by reason."""
        return {
            "branches": len(self.branches),
            "kept_nodes": len(self),
            "grown_nodes": int(len(self.grown["J"])),
            "grid": list(self.grid.shape),
            "refused": {r: int(np.sum(self.boundary[:, 3] == i)) for i, r in enumerate(REFUSALS)},
            "heldout_points": len(self.heldout),
        }

    # ---- storage
    def save(self, path: str | Path) -> Path:
        path = Path(path)
        arrays = {f"nodes_{k}": v for k, v in self.nodes.items()}
        arrays.update({f"grown_{k}": v for k, v in self.grown.items()})
        arrays.update({f"heldout_{k}": v for k, v in self.heldout.rows.items()})
        arrays["heldout_keys"] = self.heldout.keys
        for d, a in enumerate(self.grid.axes):
            arrays[f"axis_{d}"] = a
        meta = {
            "format": ATLAS_FORMAT,
            "passive": self.passive,
            "params": self.params.to_dict(),
            "box": [list(b) for b in self.box],
            "N": self.N,
            "k0": self.k0,
            "branches": [asdict(b) for b in self.branches],
            **self.meta,
        }
        data = npz_bytes(
            boundary=self.boundary, lowest=self.lowest, best=self.best, meta=np.array(json.dumps(meta)), **arrays
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Atlas:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                if meta.get("format") != ATLAS_FORMAT:
                    raise ValueError(f"format {meta.get('format')!r}, this version reads {ATLAS_FORMAT}")
                axes = []
                while f"axis_{len(axes)}" in z:
                    axes.append(z[f"axis_{len(axes)}"])
                pick = lambda prefix: {k[len(prefix) :]: z[k] for k in z.files if k.startswith(prefix)}  # noqa: E731
                nodes, grown = pick("nodes_"), pick("grown_")
                rows = {k: v for k, v in pick("heldout_").items() if k != "keys"}
                heldout = PointSet(z["heldout_keys"], rows)
                branches = [
                    BranchInfo(**{**b, "winding": tuple(b["winding"]), "seeds": tuple(b["seeds"])})
                    for b in meta.pop("branches")
                ]
                atlas = cls(
                    passive=meta.pop("passive"),
                    params=ArmParams(**meta.pop("params")),
                    box=tuple((float(lo), float(hi)) for lo, hi in meta.pop("box")),
                    grid=Grid(tuple(axes)),
                    N=int(meta.pop("N")),
                    k0=int(meta.pop("k0")),
                    branches=branches,
                    nodes=nodes,
                    grown=grown,
                    boundary=z["boundary"],
                    lowest=z["lowest"],
                    best=z["best"],
                    heldout=heldout,
                    meta=meta,
                )
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise ValueError(f"{path}: not a readable atlas ({type(exc).__name__}: {exc})") from None
        atlas.meta.pop("format", None)
        return atlas
