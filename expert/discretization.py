"""Hat-function discretisation of the variational problem: the nonlinear system (38)-(39) and its Jacobian.

## Discrete functional

On the grid ``t_k = k h`` (``h = T / N``) the extended vector is piecewise linear with node values
``X_k`` (eq. 36).  On interval ``k`` (nodes ``k, k+1``) the midpoint rule gives

    L_k(X_k, X_{k+1}) = h G((X_k + X_{k+1}) / 2, (X_{k+1} - X_k) / h),      I_h = sum_k L_k

and the integral-form Euler-Lagrange condition tested with the hat functions (eq. 37-38) is exactly
``dI_h / dX_k = 0``:

| node | rows | equation |
|------|------|----------|
| ``k = 1 .. N-1`` | all 9 | ``G_X'(k-1) + h/2 G_X(k-1) - G_X'(k) + h/2 G_X(k) = 0`` (eq. 38) |
| ``N`` | free components (X5..X9 always, states when free or implied) | ``G_X'(N-1) + h/2 G_X(N-1) = 0`` (transversality, eq. 39 / 53) |
| ``N`` | fixed state components | ``X_N,i - xf_i = 0`` |

Node 0 is known (``x0`` and ``X5..X9 = 0``, eq. 51).  The unknowns are ``X_1 .. X_N`` (``9 N`` numbers, node
by node).  The rows for X6..X9 say that every interval's constraints ``c(k)`` hold: the states obey the
implicit midpoint rule with ``u_k = (X5_{k+1} - X5_k) / h`` constant on the interval, which is
:func:`rr_env.integrators.midpoint_step`.

## Jacobian

``dR/dX`` is block tridiagonal with 9x9 blocks (the Hessian of ``I_h``, with the fixed rows replaced by unit
rows).  Each interval contributes ``h P^T (d^2 G) P`` with ``P = [[I/2, I/2], [-I/h, I/h]]``.  It is assembled
vectorised over the intervals into LAPACK band storage and solved by banded LU (``gbsv``) in O(N) work.
Inside each node the 9 components are reordered so that the band has 12 sub- and super-diagonals
(instead of the 17 of a generic block-tridiagonal matrix with 9x9 blocks).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dgbsv as _gbsv

from expert import formulation as fm
from expert.problem import Problem

__all__ = [
    "Discretization",
    "Banded",
    "KL",
    "KU",
    "nodes_from_trajectory",
    "trajectory_from_nodes",
    "residual",
    "objective",
    "objective_gradient",
    "constraint_values",
    "Blocks",
    "blocks",
    "jacobian_banded",
    "jacobian_dense",
    "newton_direction",
]

NX = fm.NX


@dataclass(frozen=True, eq=False)
class Discretization:
    """The discrete system of one :class:`~expert.problem.Problem` (constants only; no state)."""

    cf: fm.Coefficients
    N: int
    h: float
    X0: np.ndarray
    """Node 0, ``(9,)``: x0 and zeros."""
    fixed: np.ndarray
    """``(9,)`` bool: components imposed at node N (fixed and not implied state components)."""
    target: np.ndarray
    """``(9,)``: their values (0 where free)."""

    @classmethod
    def from_problem(cls, problem: Problem) -> "Discretization":
        X0 = np.zeros(NX)
        X0[:4] = problem.x0
        fixed = np.zeros(NX, dtype=bool)
        fixed[:4] = problem.solver_fixed
        target = np.zeros(NX)
        target[:4] = [v if f else 0.0 for v, f in zip(problem.xf, fixed[:4])]
        return cls(fm.coefficients(problem.params, problem.passive), problem.N, problem.h, X0, fixed, target)

    def full(self, U: np.ndarray) -> np.ndarray:
        """All node values ``(N + 1, 9)`` from the unknowns ``U`` (``(N, 9)`` or flat)."""
        return np.vstack([self.X0[None, :], np.asarray(U, dtype=np.float64).reshape(self.N, NX)])

    def points(self, U: np.ndarray) -> np.ndarray:
        """The interval midpoints ``z = (X_mid, X')``, shape ``(N, 18)``."""
        X = self.full(U)
        return np.hstack([0.5 * (X[:-1] + X[1:]), (X[1:] - X[:-1]) / self.h])


def nodes_from_trajectory(x: np.ndarray, u: np.ndarray, lam: np.ndarray, h: float) -> np.ndarray:
    """Node values ``(N + 1, 9)`` of X from states ``(N+1, 4)``, torques ``(N,)`` and multipliers ``(N, 4)``."""
    x = np.asarray(x, dtype=np.float64)
    N = x.shape[0] - 1
    X = np.zeros((N + 1, NX))
    X[:, :4] = x
    X[1:, 4] = np.cumsum(h * np.asarray(u, dtype=np.float64))
    X[1:, 5:] = np.cumsum(h * np.asarray(lam, dtype=np.float64).reshape(N, 4), axis=0)
    return X


def trajectory_from_nodes(X: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`nodes_from_trajectory`: states ``(N+1, 4)``, torques ``(N,)``, multipliers ``(N, 4)``."""
    d = np.diff(X, axis=0) / h
    return X[:, :4].copy(), d[:, 4].copy(), d[:, 5:].copy()


def residual(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """Residual ``(N, 9)`` of the system (38)-(39) at the unknowns ``U`` (rows: nodes 1..N)."""
    U = np.asarray(U, dtype=np.float64).reshape(disc.N, NX)
    g = fm.gradient(disc.cf, disc.points(U))
    half = 0.5 * disc.h * g[:, :NX]
    dLa = half - g[:, NX:]
    dLb = half + g[:, NX:]
    R = dLb.copy()
    R[:-1] += dLa[1:]
    R[-1, disc.fixed] = U[-1, disc.fixed] - disc.target[disc.fixed]
    return R


def objective(disc: Discretization, U: np.ndarray) -> float:
    """J = sum_k h u_k^2 with ``u_k = (X5_{k+1} - X5_k) / h``."""
    X5 = np.concatenate([[disc.X0[4]], np.asarray(U).reshape(disc.N, NX)[:, 4]])
    return float(np.sum(np.diff(X5) ** 2) / disc.h)


def objective_gradient(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """dJ/dU, shape ``(N, 9)`` (only the X5 column is non-zero)."""
    X5 = np.concatenate([[disc.X0[4]], np.asarray(U).reshape(disc.N, NX)[:, 4]])
    u = np.diff(X5) / disc.h
    g = np.zeros((disc.N, NX))
    g[:, 4] = 2.0 * u
    g[:-1, 4] -= 2.0 * u[1:]
    return g


def constraint_values(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """The constraints c1..c4 at the interval midpoints, ``(N, 4)`` (all zero on a discrete trajectory)."""
    return fm.constraints(disc.cf, disc.points(U))


# Order of the 9 components inside a node's block in the band matrix.  The Jacobian's structural pattern
# (x1 couples only with X8, X5 only with the actuated row's multiplier, ...) then fits in 12 sub- and
# super-diagonals instead of 17, which halves the cost of the banded LU.
_ORDER = {
    "elbow": (0, 4, 7, 5, 2, 1, 3, 6, 8),
    "shoulder": (0, 4, 7, 6, 2, 1, 3, 5, 8),
}
KL = KU = 12
"""Sub- and super-diagonals of the Jacobian in the band ordering."""
_DIAG_ROW = KL + KU
"""Row of the main diagonal in LAPACK ``gbsv`` band storage ``(2 KL + KU + 1, n)``."""


def _variant(cf: fm.Coefficients) -> str:
    return "elbow" if cf.S1 == 1.0 else "shoulder"


@lru_cache(maxsize=64)
def _band_index(N: int, variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Band-storage (row, column) indices for the blocks [diag (N), lower (N-1), upper (N-1)] (each 9x9
    row-major) and the permuted position of every natural unknown index ``9 j + c``."""
    pos = np.empty(NX, dtype=np.int64)
    pos[list(_ORDER[variant])] = np.arange(NX)
    r, c = np.meshgrid(pos, pos, indexing="ij")
    r, c = r.ravel(), c.ravel()
    j = np.arange(N)[:, None] * NX
    rows = [j + r, j[1:] + r, j[:-1] + r]
    cols = [j + c, j[:-1] + c, j[1:] + c]
    R = np.concatenate([a.ravel() for a in rows])
    C = np.concatenate([a.ravel() for a in cols])
    keep = np.abs(R - C) <= KL  # structurally zero outside (checked by the tests)
    perm = (j + pos[None, :]).ravel()
    return np.where(keep, _DIAG_ROW + R - C, -1), np.where(keep, C, -1), perm


class Blocks(NamedTuple):
    """The block-tridiagonal Jacobian dR/dU."""

    diag: np.ndarray
    """``(N, 9, 9)``: dR_j / dU_j."""
    lower: np.ndarray
    """``(N-1, 9, 9)``: dR_j / dU_{j-1} (``lower[i]`` is row block ``i + 1``)."""
    upper: np.ndarray
    """``(N-1, 9, 9)``: dR_j / dU_{j+1} (``upper[i]`` is row block ``i``)."""

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``J v`` for ``v`` of shape ``(N, 9)`` (or flat) -> ``(N, 9)``."""
        v = np.asarray(v).reshape(self.diag.shape[0], NX)
        out = np.einsum("nij,nj->ni", self.diag, v)
        out[1:] += np.einsum("nij,nj->ni", self.lower, v[:-1])
        out[:-1] += np.einsum("nij,nj->ni", self.upper, v[1:])
        return out

    def banded(self, variant: str) -> "Banded":
        """The matrix in LAPACK ``gbsv`` band storage, unknowns in the band ordering of ``variant``."""
        N = self.diag.shape[0]
        rows, cols, perm = _band_index(N, variant)
        vals = np.concatenate([self.diag.ravel(), self.lower.ravel(), self.upper.ravel()])
        keep = rows >= 0
        ab = np.zeros((2 * KL + KU + 1, NX * N), order="F")
        ab[rows[keep], cols[keep]] = vals[keep]
        return Banded(ab, perm)


class Banded(NamedTuple):
    """dR/dU in LAPACK band storage (``KL`` = ``KU`` = 12 after reordering the components of each node)."""

    ab: np.ndarray
    """``(2 KL + KU + 1, 9 N)`` band storage for ``gbsv``."""
    perm: np.ndarray
    """Band position of each natural unknown index ``9 j + c``."""

    def add_diagonal(self, natural_index: np.ndarray, value: float) -> "Banded":
        """A copy with ``value`` added to the diagonal entries of the given natural unknowns."""
        ab = self.ab.copy(order="F")
        ab[_DIAG_ROW, self.perm[natural_index]] += value
        return Banded(ab, self.perm)

    def diagonal(self, natural_index: np.ndarray) -> np.ndarray:
        """Diagonal entries of the given natural unknowns."""
        return self.ab[_DIAG_ROW, self.perm[natural_index]]

    def solve(self, rhs: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """``x`` with ``A x = rhs`` (natural ordering, flat); raises ``numpy.linalg.LinAlgError`` if singular."""
        b = np.empty(rhs.size)
        b[self.perm] = np.asarray(rhs).ravel()
        _, _, x, info = _gbsv(KL, KU, self.ab if overwrite else self.ab.copy(order="F"), b, overwrite_ab=1, overwrite_b=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded LU: singular Jacobian (gbsv info = {info})")
        return x[self.perm]


def blocks(disc: Discretization, U: np.ndarray) -> Blocks:
    """The blocks of dR/dU at ``U`` (assembled vectorised over the intervals)."""
    H = fm.hessian(disc.cf, disc.points(U))
    h = disc.h
    A = 0.25 * h * H[:, :NX, :NX]
    B = 0.5 * H[:, :NX, NX:]
    Bt = np.swapaxes(B, 1, 2)
    C = H[:, NX:, NX:] / h
    Laa = A - B - Bt + C
    Lab = A + B - Bt - C
    Lbb = A + B + Bt + C
    diag = Lbb.copy()
    diag[:-1] += Laa[1:]
    lower = np.swapaxes(Lab, 1, 2)[1:].copy()  # row node j, column node j-1:  d^2 L_{j-1} / db da
    upper = Lab[1:]  # row node j, column node j+1: d^2 L_j / da db
    fixed = disc.fixed
    if fixed.any():
        diag[-1, fixed, :] = 0.0
        diag[-1, fixed, fixed] = 1.0
        lower[-1, fixed, :] = 0.0
    return Blocks(diag, lower, upper)


@lru_cache(maxsize=256)
def _assembly(N: int, variant: str, fixed: tuple[bool, ...]):
    """Sparse map from the scaled Hessian entries of all intervals to the band storage of dR/dU.

    Interval k contributes ``h P^T H_k P``; with ``A = h/4 H_xx``, ``B = 1/2 H_xX'``, ``C = 1/h H_X'X'``
    its blocks are ``Laa = A - B - B^T + C``, ``Lab = A + B - B^T - C``, ``Lbb = A + B + B^T + C``, so every
    entry of :data:`expert.formulation.HESSIAN_PATTERN`, scaled by h/4, 1/2 or 1/h, adds with coefficients
    +-1 to fixed band positions.  Returns ``(S, const, scale_class)``: ``ab.ravel() = S @ w + const``.
    """
    from scipy.sparse import coo_matrix

    _, _, perm = _band_index(N, variant)
    nrow = 2 * KL + KU + 1
    n = NX * N
    fixed_rows = {NX * (N - 1) + c for c in range(NX) if fixed[c]}
    ne = len(fm.HESSIAN_PATTERN)
    k = np.arange(N)
    rows_out, cols_out, vals = [], [], []
    scale_class = np.zeros(ne, dtype=np.int64)  # 0: h/4 (xx), 1: 1/2 (xX'), 2: 1/h (X'X')
    # d^2 G / d lam du = -S: the entry of the unactuated row is identically zero (and outside the band)
    zero = (fm.IX_LAM + 1, fm.IX_U) if variant == "elbow" else (fm.IX_LAM, fm.IX_U)
    for e, (i, j) in enumerate(fm.HESSIAN_PATTERN):
        if (i, j) == zero:
            continue
        if i < NX and j < NX:
            cls, terms = 0, [((i, j), (1, 1, 1)), ((j, i), (1, 1, 1))]
        elif i >= NX and j >= NX:
            cls, terms = 2, [((i - NX, j - NX), (1, -1, 1)), ((j - NX, i - NX), (1, -1, 1))]
        else:
            a, b = (i, j - NX) if i < NX else (j, i - NX)
            cls, terms = 1, [((a, b), (-1, 1, 1)), ((b, a), (-1, -1, 1))]
        if i == j:
            terms = terms[:1]
        scale_class[e] = cls
        for (r, c), (saa, sab, sbb) in terms:
            # (row block, column block, sign, valid intervals) for Laa, Lbb, Lab and Lba = Lab^T
            for rb, cb, sign, rr, cc, valid in (
                (k - 1, k - 1, saa, r, c, k >= 1),
                (k, k, sbb, r, c, np.ones(N, dtype=bool)),
                (k - 1, k, sab, r, c, k >= 1),
                (k, k - 1, sab, c, r, k >= 1),
            ):
                row = NX * rb + rr
                col = NX * cb + cc
                ok = valid & ~np.isin(row, list(fixed_rows))
                pr, pc = perm[row[ok]], perm[col[ok]]
                if np.any(np.abs(pr - pc) > KL):
                    raise AssertionError("Jacobian entry outside the band")  # pragma: no cover
                rows_out.append(pc * nrow + (_DIAG_ROW + pr - pc))  # column-major (Fortran) band storage
                cols_out.append(k[ok] * ne + e)
                vals.append(np.full(pr.size, float(sign)))
    S = coo_matrix((np.concatenate(vals), (np.concatenate(rows_out), np.concatenate(cols_out))),
                   shape=(nrow * n, N * ne)).tocsr()
    const = np.zeros(nrow * n)
    for r in fixed_rows:
        const[perm[r] * nrow + _DIAG_ROW] = 1.0
    return S, const, scale_class


def jacobian_banded(disc: Discretization, U: np.ndarray) -> Banded:
    """dR/dU in LAPACK band storage (:class:`Banded`), assembled by one sparse product (:func:`_assembly`)."""
    variant = _variant(disc.cf)
    S, const, cls = _assembly(disc.N, variant, tuple(bool(f) for f in disc.fixed))
    E = fm.hessian_entries(disc.cf, disc.points(U))
    E *= np.array([0.25 * disc.h, 0.5, 1.0 / disc.h])[cls]
    ab = (S @ E.ravel() + const).reshape(NX * disc.N, 2 * KL + KU + 1).T  # Fortran-ordered for LAPACK
    return Banded(ab, _band_index(disc.N, variant)[2])


def jacobian_dense(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """dR/dU as a dense ``(9N, 9N)`` matrix (for tests and small diagnostics)."""
    diag, lower, upper = blocks(disc, U)
    n = NX * disc.N
    J = np.zeros((n, n))
    for j in range(disc.N):
        s = slice(NX * j, NX * (j + 1))
        J[s, s] = diag[j]
        if j > 0:
            J[s, NX * (j - 1):NX * j] = lower[j - 1]
        if j < disc.N - 1:
            J[s, NX * (j + 1):NX * (j + 2)] = upper[j]
    return J


def newton_direction(disc: Discretization, U: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Solve ``J(U) dU = -R`` in O(N) (banded LU); raises ``numpy.linalg.LinAlgError`` when J is singular."""
    return jacobian_banded(disc, U).solve(-np.asarray(R).ravel(), overwrite=True)
