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

## Fast kernels

:class:`Workspace` evaluates R and dR/dU with few numpy calls (this is what the Newton loop uses):
the terms of G_X, G_X' and the z-dependent Hessian entries are linear maps of one feature matrix
(products of ``beta sin x2``, ``beta cos x2``, the multipliers and low-order monomials; :func:`_feature_maps`),
the 14 varying Hessian values per interval go into the band storage through a two-interval stencil
extracted once per (N, variant, fixed components) from the generic sparse map :func:`_assembly` and checked
against it at every node (:func:`_stencil`, about 20 ms, cached), and the LU is LAPACK ``dgbtrf`` in a
preallocated buffer with ``dgbtrs`` for the solves (reused by chord steps, :func:`expert.newton.damped_newton`).
:func:`residual_reference` and :func:`jacobian_banded_reference` are the direct (slower) versions; the
globalised Newton of :mod:`expert.globalization` keeps using them, because its path from far-away starts is
sensitive to rounding (a different rounding of R changed the local optimum found for 2 of 50 suite tasks).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dgbsv as _gbsv
from scipy.linalg.lapack import dgbtrf as _gbtrf
from scipy.linalg.lapack import dgbtrs as _gbtrs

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
    "residual_reference",
    "objective",
    "objective_gradient",
    "constraint_values",
    "Blocks",
    "blocks",
    "jacobian_banded",
    "jacobian_banded_reference",
    "Workspace",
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
    return Workspace(disc).residual(np.asarray(U, dtype=np.float64).reshape(disc.N, NX))


def residual_reference(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """:func:`residual` written directly from :func:`expert.formulation.gradient` (slow; for checks)."""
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
    """dR/dU in LAPACK band storage (:class:`Banded`), assembled by :class:`Workspace`."""
    ws = Workspace(disc)
    return Banded(ws.jacobian(np.asarray(U, dtype=np.float64).reshape(disc.N, NX)), ws.st.perm)


def jacobian_banded_reference(disc: Discretization, U: np.ndarray) -> Banded:
    """dR/dU in band storage by one sparse product (:func:`_assembly`) of :func:`expert.formulation.hessian_entries`
    (slower; for checks)."""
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
    ws = Workspace(disc)
    return ws.direction(np.asarray(U, dtype=np.float64).reshape(disc.N, NX), np.asarray(R)).ravel()


# ------------------------------------------------------------------------------------------------------
# Fused kernels for the Newton loop (same math as residual / jacobian_banded above, fewer numpy calls)
# ------------------------------------------------------------------------------------------------------

_P = {pair: e for e, pair in enumerate(fm.HESSIAN_PATTERN)}
_X2, _X3, _X4 = 1, 2, 3
_V3, _V4 = NX + 2, NX + 3
_L1, _L2 = fm.IX_LAM, fm.IX_LAM + 1
_KERNEL_ROWS: tuple[tuple[int, ...], ...] = (
    (_P[(_X2, _X2)],),
    (_P[(_X2, _X3)],),
    (_P[(_X2, _X4)],),
    (_P[(_X2, _V3)],),
    (_P[(_X2, _V4)],),
    (_P[(_X3, _X3)],),
    (_P[(_X3, _X4)], _P[(_X4, _X4)]),  # both -2 beta sin(x2) lam1
    (_P[(_L1, _X2)],),
    (_P[(_L1, _X3)],),
    (_P[(_L1, _X4)],),
    (_P[(_L1, _V3)],),  # B11
    (_P[(_L1, _V4)], _P[(_L2, _V3)]),  # both B12
    (_P[(_L2, _X2)],),
    (_P[(_L2, _X3)],),
)
"""Entries of :data:`expert.formulation.HESSIAN_PATTERN` that depend on z, grouped by equal value; the row
order is the one :meth:`Workspace.jacobian` computes them in.  All other entries are constants."""


class _Stencil(NamedTuple):
    """Structure of dR/dU in band storage as a two-interval stencil (depends on N, variant, fixed only)."""

    Mv: np.ndarray
    """``(n_cells, 2 K)``: band cell ``c`` of column node ``j`` gets ``Mv[c] @ [E(j); E(j + 1)]`` from the
    ``K = len(_KERNEL_ROWS)`` varying Hessian values ``E`` of an interval (unscaled; ``E(N) = 0``)."""
    Mc: np.ndarray
    """``(n_cells, 2 C)``: the same for the ``C`` constant Hessian entries :data:`_CONST_ENTRIES` (value 1)."""
    idx: np.ndarray
    """``(n_cells, N)``: flat (column-major) band-storage position of every cell of every column node."""
    fix_idx: np.ndarray
    """Positions where the stencil does not apply (rows of fixed components, cells outside the matrix)."""
    fix_val: np.ndarray
    """Their values (0, or 1 on the diagonal of a fixed row)."""
    perm: np.ndarray
    """Band position of each natural unknown index."""
    iperm: np.ndarray
    """Natural index at each band position (``rhs[iperm]`` is the right-hand side in band order)."""


_CONST_ENTRIES: tuple[int, ...] = tuple(e for e in range(len(fm.HESSIAN_PATTERN))
                                        if e not in {e for row in _KERNEL_ROWS for e in row})
"""Entries of :data:`expert.formulation.HESSIAN_PATTERN` that do not depend on z."""


@lru_cache(maxsize=64)
def _stencil(N: int, variant: str, fixed: tuple[bool, ...]) -> _Stencil:
    """Extract the stencil from the generic sparse map :func:`_assembly` and check it against that map at
    every column node (cells where it does not apply are listed in ``fix_idx``)."""
    from scipy.sparse import coo_matrix, csc_matrix, hstack as sp_hstack

    S, const, _ = _assembly(N, variant, fixed)
    Sc = csc_matrix(S)
    ne = len(fm.HESSIAN_PATTERN)
    nrow = 2 * KL + KU + 1
    K, C = len(_KERNEL_ROWS), len(_CONST_ENTRIES)
    groups = list(_KERNEL_ROWS) + [(e,) for e in _CONST_ENTRIES]
    G = len(groups)
    k = np.arange(N)
    cols = []
    for row in groups:
        col = Sc[:, k * ne + row[0]]
        for e in row[1:]:
            col = col + Sc[:, k * ne + e]
        cols.append(col)
    Sa = sp_hstack(cols).tocsr()  # (band flat, G N), column g N + k
    Sa.sum_duplicates()
    Sa.eliminate_zeros()
    j0 = N // 2
    cells, stencil = [], []
    for pcol in range(NX):
        for br in range(nrow):
            f = (NX * j0 + pcol) * nrow + br
            a, b = Sa.indptr[f], Sa.indptr[f + 1]
            if a == b:
                continue
            g, kk = np.divmod(Sa.indices[a:b], N)
            if np.any((kk != j0) & (kk != j0 + 1)):
                raise AssertionError("band cell outside the two-interval stencil")  # pragma: no cover
            coef = np.zeros(2 * G)
            coef[g + G * (kk - j0)] = Sa.data[a:b]
            cells.append((pcol, br))
            stencil.append(coef)
    M = np.array(stencil)
    nc = len(cells)
    pc = np.array([c[0] for c in cells])
    br = np.array([c[1] for c in cells])
    idx = (NX * k[None, :] + pc[:, None]) * nrow + br[:, None]
    # the matrix the stencil implies, compared with the generic map
    ci, gg, off, jj = np.meshgrid(np.arange(nc), np.arange(G), (0, 1), k, indexing="ij")
    val = M[ci, gg + G * off]
    ok = (val != 0.0) & (jj + off < N)
    St = coo_matrix((val[ok], (idx[ci[ok], jj[ok]], gg[ok] * N + jj[ok] + off[ok])), shape=Sa.shape).tocsr()
    diff = (St - Sa).tocsr()
    diff.eliminate_zeros()
    bad = np.flatnonzero(np.diff(diff.indptr) > 0)
    if np.any(np.diff(Sa.indptr)[bad] > 0):
        raise AssertionError("band cell neither stencil nor constant")  # pragma: no cover
    covered = np.zeros(Sa.shape[0], dtype=bool)
    covered[idx.ravel()] = True
    if np.any(~covered[np.diff(Sa.indptr) > 0]):
        raise AssertionError("varying band entry not covered by the stencil")  # pragma: no cover
    fix_idx = np.union1d(bad, np.flatnonzero(const))
    perm = _band_index(N, variant)[2]
    iperm = np.empty_like(perm)
    iperm[perm] = np.arange(perm.size)
    Mv = np.hstack([M[:, :K], M[:, G:G + K]])
    Mc = np.hstack([M[:, K:G], M[:, G + K:]])
    out = _Stencil(Mv, Mc, idx, fix_idx, const[fix_idx].copy(), perm, iperm)
    for a in out:
        a.setflags(write=False)
    return out


@lru_cache(maxsize=32)
def _const_values(cf: fm.Coefficients) -> np.ndarray:
    """Values of the constant Hessian entries :data:`_CONST_ENTRIES` (from :func:`expert.formulation.hessian_entries`)."""
    E0 = fm.hessian_entries(cf, np.zeros((1, 2 * NX)))[0]
    return np.array([E0[e] for e in _CONST_ENTRIES])


@lru_cache(maxsize=256)
def _scaled_stencil(N: int, variant: str, fixed: tuple[bool, ...], h: float, cf: fm.Coefficients):
    """``(stencil, M)``: ``M`` ``(n_cells, 2 K + 2)`` acts on ``[E(j); 1; E(j + 1); 1 (0 for j = N - 1)]`` with the
    scaling h/4, 1/2, 1/h of each entry and the values of the constant entries folded in."""
    st = _stencil(N, variant, fixed)
    _, _, cls = _assembly(N, variant, fixed)
    sc = np.array([0.25 * h, 0.5, 1.0 / h])
    rs = sc[[cls[row[0]] for row in _KERNEL_ROWS]]
    cv = _const_values(cf) * sc[[cls[e] for e in _CONST_ENTRIES]]
    K, C = len(_KERNEL_ROWS), len(_CONST_ENTRIES)
    M = np.empty((st.Mv.shape[0], 2 * K + 2))
    M[:, :K] = st.Mv[:, :K] * rs
    M[:, K] = st.Mc[:, :C] @ cv
    M[:, K + 1:2 * K + 1] = st.Mv[:, K:] * rs
    M[:, 2 * K + 1] = st.Mc[:, C:] @ cv
    M.setflags(write=False)
    return st, M


_T = {name: i for i, name in enumerate(("1", "bs", "bc", "bs l1", "bs l2", "bc l1", "bc l2"))}
_PL = {name: i for i, name in enumerate(("1", "x3", "x4", "x3^2", "q", "v3", "v4", "l1", "l2"))}
_D = {name: i for i, name in enumerate(("v1", "v2", "v3", "v4", "u", "l1", "l2", "l3", "l4"))}


def _f(t: str, p: str) -> int:
    """Column of the product feature ``t * p`` in :meth:`Workspace._features`."""
    return 12 + 9 * _T[t] + _PL[p]


@lru_cache(maxsize=256)
def _feature_maps(h: float, cf: fm.Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """``(W, WE)`` of :func:`_feature_maps_unscaled` with the G_x columns of ``W`` scaled by h/2."""
    W0, WE = _feature_maps_unscaled(cf)
    W = W0.copy()
    W[:, 9:] *= 0.5 * h
    W.setflags(write=False)
    return W, WE


@lru_cache(maxsize=32)
def _feature_maps_unscaled(cf: fm.Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """``(W, WE)``: ``F @ W`` = (G_X' (9), G_x2, G_x3, G_x4) and ``F @ WE`` = the varying Hessian
    entries in the order of :data:`_KERNEL_ROWS`, for the features ``F`` of :meth:`Workspace._features`.

    Written from :func:`expert.formulation.gradient` / :func:`~expert.formulation.hessian_entries` with
    ``B11 = alpha + 2 bc``, ``B12 = delta + bc``; the tests check R against finite differences of the block
    Jacobian and the band storage against :func:`blocks`."""
    a, d, S1, S2 = cf.alpha, cf.delta, cf.S1, cf.S2
    W = np.zeros((75, 12))
    D = _D
    # G_X' = (l3, l4, B11 l1 + B12 l2, B12 l1 + d l2, 2u - S.l, c1, c2, c3, c4)
    W[D["l3"], 0] = 1.0
    W[D["l4"], 1] = 1.0
    W[D["l1"], 2], W[D["l2"], 2], W[_f("bc", "l1"), 2], W[_f("bc", "l2"), 2] = a, d, 2.0, 1.0
    W[D["l1"], 3], W[D["l2"], 3], W[_f("bc", "l1"), 3] = d, d, 1.0
    W[D["u"], 4], W[D["l1"], 4], W[D["l2"], 4] = 2.0, -S1, -S2
    # c1 = B11 v3 + B12 v4 - bs q - S1 u ;  c2 = B12 v3 + d v4 + bs x3^2 - S2 u
    W[D["v3"], 5], W[D["v4"], 5], W[D["u"], 5] = a, d, -S1
    W[_f("bc", "v3"), 5], W[_f("bc", "v4"), 5], W[_f("bs", "q"), 5] = 2.0, 1.0, -1.0
    W[D["v3"], 6], W[D["v4"], 6], W[D["u"], 6] = d, d, -S2
    W[_f("bc", "v3"), 6], W[_f("bs", "x3^2"), 6] = 1.0, 1.0
    # c3 = v1 - x3, c4 = v2 - x4  (the midpoints x2, x3, x4 are columns 9, 10, 11)
    W[D["v1"], 7], W[10, 7] = 1.0, -1.0
    W[D["v2"], 8], W[11, 8] = 1.0, -1.0
    # G_x2 = bc l2 x3^2 - bc l1 q - bs l1 (2 v3 + v4) - bs l2 v3
    W[_f("bc l2", "x3^2"), 9], W[_f("bc l1", "q"), 9] = 1.0, -1.0
    W[_f("bs l1", "v3"), 9], W[_f("bs l1", "v4"), 9], W[_f("bs l2", "v3"), 9] = -2.0, -1.0, -1.0
    # G_x3 = 2 bs l2 x3 - 2 bs l1 x4 - l3 ;  G_x4 = -2 bs l1 (x3 + x4) - l4
    W[_f("bs l2", "x3"), 10], W[_f("bs l1", "x4"), 10], W[D["l3"], 10] = 2.0, -2.0, -1.0
    W[_f("bs l1", "x3"), 11], W[_f("bs l1", "x4"), 11], W[D["l4"], 11] = -2.0, -2.0, -1.0
    WE = np.zeros((75, len(_KERNEL_ROWS)))
    # (x2, x2) = -bc (l1 (2 v3 + v4) + l2 v3) - bs (l2 x3^2 - l1 q)
    WE[_f("bc l1", "v3"), 0], WE[_f("bc l1", "v4"), 0], WE[_f("bc l2", "v3"), 0] = -2.0, -1.0, -1.0
    WE[_f("bs l2", "x3^2"), 0], WE[_f("bs l1", "q"), 0] = -1.0, 1.0
    # (x2, x3) = 2 bc (l2 x3 - l1 x4) ;  (x2, x4) = -2 bc l1 (x3 + x4)
    WE[_f("bc l2", "x3"), 1], WE[_f("bc l1", "x4"), 1] = 2.0, -2.0
    WE[_f("bc l1", "x3"), 2], WE[_f("bc l1", "x4"), 2] = -2.0, -2.0
    # (x2, v3) = -bs (2 l1 + l2) ; (x2, v4) = -bs l1 ; (x3, x3) = 2 bs l2 ; (x3, x4) = (x4, x4) = -2 bs l1
    WE[_f("bs l1", "1"), 3], WE[_f("bs l2", "1"), 3] = -2.0, -1.0
    WE[_f("bs l1", "1"), 4] = -1.0
    WE[_f("bs l2", "1"), 5] = 2.0
    WE[_f("bs l1", "1"), 6] = -2.0
    # (lam1, x2) = -bs (2 v3 + v4) - bc q ; (lam1, x3) = -2 bs x4 ; (lam1, x4) = -2 bs (x3 + x4)
    WE[_f("bs", "v3"), 7], WE[_f("bs", "v4"), 7], WE[_f("bc", "q"), 7] = -2.0, -1.0, -1.0
    WE[_f("bs", "x4"), 8] = -2.0
    WE[_f("bs", "x3"), 9], WE[_f("bs", "x4"), 9] = -2.0, -2.0
    # (lam1, v3) = B11 ; (lam1, v4) = (lam2, v3) = B12
    WE[_f("1", "1"), 10], WE[_f("bc", "1"), 10] = a, 2.0
    WE[_f("1", "1"), 11], WE[_f("bc", "1"), 11] = d, 1.0
    # (lam2, x2) = -bs v3 + bc x3^2 ; (lam2, x3) = 2 bs x3
    WE[_f("bs", "v3"), 12], WE[_f("bc", "x3^2"), 12] = -1.0, 1.0
    WE[_f("bs", "x3"), 13] = 2.0
    W.setflags(write=False)
    WE.setflags(write=False)
    return W, WE


class Workspace:

    """Buffers and cached index maps for fast repeated evaluation of R, dR/dU and the banded LU.

    Same math as :func:`residual` and :func:`jacobian_banded` (which use it), with fewer numpy calls: only
    the z-dependent entries of the Hessian (:data:`_KERNEL_ROWS`) are computed, and they are placed in the
    band storage by a precomputed two-interval stencil.  One workspace per solve; it owns scratch buffers
    (not thread-safe).  ``U`` is always ``(N, 9)`` float64.
    """

    def __init__(self, disc: Discretization):
        self.disc = disc
        self.N = N = disc.N
        cf = disc.cf
        self.h = disc.h
        self.invh = 1.0 / disc.h
        self.a, self.b, self.d, self.S1, self.S2 = cf.alpha, cf.beta, cf.delta, cf.S1, cf.S2
        self.st, self.M = _scaled_stencil(N, _variant(cf), tuple(bool(f) for f in disc.fixed), float(disc.h), cf)
        self._X = np.zeros((N + 1, NX))
        self._X[0] = disc.X0
        self._u0 = float(disc.X0[4])
        K = len(_KERNEL_ROWS)
        self.K = K
        self.W, self.WE = _feature_maps(float(disc.h), cf)
        self._F = np.zeros((N, 75))
        self._F3 = self._F[:, 12:].reshape(N, 7, 9)
        if not np.shares_memory(self._F3, self._F):  # pragma: no cover
            raise AssertionError("feature view is a copy")
        self._TL = np.ones((N, 7))
        self._Pl = np.ones((N, 9))
        self._G = np.zeros((N + 1, 12))
        self._Ec = np.zeros((2 * K + 2, N))  # [E(j); 1; E(j + 1); 1], E(N) = 0
        self._Ec[K] = 1.0
        self._Ec[2 * K + 1, :-1] = 1.0
        self._ab = np.zeros((2 * KL + KU + 1, NX * N), order="F")  # band storage, overwritten by the LU
        self._abflat = self._ab.ravel(order="F")  # a view (Fortran order)
        self.fixed_idx = np.flatnonzero(disc.fixed)
        self.target_fixed = disc.target[disc.fixed]
        self.lu = None
        self.piv = None

    def scale(self, U: np.ndarray) -> float:
        """``1 + max_k |u_k|`` (the residual scale of the convergence test)."""
        c = U[:, 4]
        m = float(np.max(np.abs(c[1:] - c[:-1]))) if self.N > 1 else 0.0
        return 1.0 + max(m, abs(float(c[0]) - self._u0)) * self.invh

    # -- features ------------------------------------------------------------------------------------
    def _features(self, U: np.ndarray) -> np.ndarray:
        """The feature matrix ``F`` ``(N, 75)`` of ``U``: R's G-terms and the varying Hessian entries are
        ``F @ W`` for constant ``W`` (:func:`_feature_maps`).  Columns: ``X'`` (9), the midpoints of x2..x4 (3),
        then all products ``t * p`` with ``t`` in (1, bs, bc, bs l1, bs l2, bc l1, bc l2) and ``p`` in
        (1, x3, x4, x3^2, q, v3, v4, l1, l2), where ``bs = beta sin x2``, ``bc = beta cos x2``,
        ``q = 2 x3 x4 + x4^2``."""
        X, F, TL, Pl = self._X, self._F, self._TL, self._Pl
        X[1:] = U
        D = F[:, 0:9]
        np.subtract(X[1:], X[:-1], out=D)
        D *= self.invh
        m = F[:, 9:12]
        np.add(X[:-1, 1:4], X[1:, 1:4], out=m)
        m *= 0.5
        x3, x4 = m[:, 1], m[:, 2]
        Pl[:, 1:3] = m[:, 1:3]
        np.multiply(x3, x3, out=Pl[:, 3])
        q = Pl[:, 4]
        np.add(x3, x3, out=q)
        q += x4
        q *= x4
        Pl[:, 5:7] = D[:, 2:4]
        Pl[:, 7:9] = D[:, 5:7]
        bs, bc = TL[:, 1], TL[:, 2]
        np.sin(m[:, 0], out=bs)
        bs *= self.b
        np.cos(m[:, 0], out=bc)
        bc *= self.b
        np.multiply(TL[:, 1:2], D[:, 5:7], out=TL[:, 3:5])
        np.multiply(TL[:, 2:3], D[:, 5:7], out=TL[:, 5:7])
        np.multiply(TL[:, :, None], Pl[:, None, :], out=self._F3)
        return F

    # -- residual ------------------------------------------------------------------------------------
    def residual(self, U: np.ndarray) -> np.ndarray:
        """R ``(N, 9)`` at ``U`` ``(N, 9)`` (eq. 38-39; fixed rows ``U_N,i - xf_i``)."""
        F = self._features(U)
        G = self._G
        np.matmul(F, self.W, out=G[:-1])  # (G_X', h/2 (G_x2, G_x3, G_x4)) per interval; row N is 0
        R = G[:-1, :9] - G[1:, :9]
        R[:, 1:4] += G[:-1, 9:]
        R[:, 1:4] += G[1:, 9:]
        fi = self.fixed_idx
        if fi.size:
            R[-1, fi] = U[-1, fi] - self.target_fixed
        return R

    def constraints(self, U: np.ndarray) -> np.ndarray:
        """c1..c4 at the interval midpoints ``(N, 4)`` (reuses the last residual evaluation when at ``U``)."""
        if not np.array_equal(self._X[1:], U):
            np.matmul(self._features(U), self.W, out=self._G[:-1])
        return self._G[:-1, 5:9].copy()

    # -- Jacobian ------------------------------------------------------------------------------------
    def jacobian(self, U: np.ndarray) -> np.ndarray:
        """dR/dU at ``U`` in LAPACK band storage ``(2 KL + KU + 1, 9 N)``, Fortran-ordered, band ordering
        (a new array)."""
        ab = np.empty((2 * KL + KU + 1, NX * self.N), order="F")
        self._features(U)
        self._assemble(ab.ravel(order="F"))
        return ab

    def _assemble(self, out: np.ndarray | None = None) -> None:
        """dR/dU at the point of the last :meth:`_features` call into ``out`` (flat column-major band storage;
        default: the workspace's LU buffer)."""
        K = self.K
        Ec = self._Ec
        np.matmul(self.WE.T, self._F.T, out=Ec[:K])  # the varying Hessian entries, (K, N)
        Ec[K + 1:2 * K + 1, :-1] = Ec[:K, 1:]
        V = self.M @ Ec
        st = self.st
        ab = self._abflat if out is None else out
        ab.fill(0.0)
        ab[st.idx] = V
        ab[st.fix_idx] = st.fix_val

    # -- linear algebra ------------------------------------------------------------------------------
    def factorise(self, U: np.ndarray) -> None:
        """LU-factorise dR/dU at ``U`` in place (kept for :meth:`solve_factored`); raises LinAlgError if singular."""
        self.lu = None
        if not np.array_equal(self._X[1:], U):  # features of the last residual call are reused otherwise
            self._features(U)
        self._assemble()
        lu, piv, info = _gbtrf(self._ab, KL, KU, overwrite_ab=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded LU: singular Jacobian (gbtrf info = {info})")
        self.lu, self.piv = lu, piv

    def solve_factored(self, rhs: np.ndarray) -> np.ndarray:
        """``x`` with ``J x = rhs`` (flat, natural ordering) for the last factorised J."""
        if self.lu is None:
            raise np.linalg.LinAlgError("no factorisation available")
        b = rhs[self.st.iperm]
        x, info = _gbtrs(self.lu, KL, KU, b, self.piv, overwrite_b=1)
        if info != 0:  # pragma: no cover - gbtrs only fails on bad arguments
            raise np.linalg.LinAlgError(f"banded solve failed (gbtrs info = {info})")
        return x[self.st.perm]

    def direction(self, U: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The Newton direction ``-J(U)^{-1} R`` ``(N, 9)``; keeps the factorisation for chord steps."""
        self.factorise(U)
        return self.solve_factored(-R.ravel()).reshape(self.N, NX)
