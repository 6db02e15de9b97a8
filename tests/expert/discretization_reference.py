"""Readable NumPy reference formulas of the discrete system (38)-(39) and its Jacobian: **test references only**
(moved here from ``expert/reference.py``).

The solver never calls these; it uses the compiled kernels of :mod:`expert.core.system` through
:class:`expert.core.discretization.Workspace`.  They are written directly from :mod:`expert.core.formulation`
(vectorised over the intervals, no hand-fused arithmetic) and therefore serve as the independent reference
that ``test_kernels.py`` and ``test_formulation.py`` check the kernels against (and as a baseline in
``benchmarks/expert_profile.py``).

| function | what |
|----------|------|
| :func:`residual_reference` | R of eq. (38)-(39) from :func:`expert.core.formulation.gradient` |
| :func:`banded` | the blocks of :func:`expert.core.discretization.blocks` in LAPACK band storage |
| :func:`jacobian_banded_reference` | the same in LAPACK band storage by one sparse product (:func:`_assembly`) |
| :func:`jacobian_dense` | dense ``(9N, 9N)`` Jacobian (tests and small diagnostics) |

The band solves here go through SciPy's LAPACK ``gbsv`` (:meth:`expert.core.discretization.Banded.solve`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.sparse import coo_matrix

from expert.core import formulation as fm
from expert.core.discretization import _ORDER, KL, KU, NX, Banded, Blocks, Discretization, _variant, blocks

__all__ = ["residual_reference", "banded", "jacobian_banded_reference", "jacobian_dense"]

_DIAG_ROW = KL + KU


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


def residual_reference(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """R ``(N, 9)`` of eq. (38)-(39), written directly from :func:`expert.core.formulation.gradient` (reference)."""
    U = np.asarray(U, dtype=np.float64).reshape(disc.N, NX)
    g = fm.gradient(disc.cf, disc.points(U))
    half = 0.5 * disc.h * g[:, :NX]
    dLa = half - g[:, NX:]
    dLb = half + g[:, NX:]
    R = dLb.copy()
    R[:-1] += dLa[1:]
    R[-1, disc.fixed] = U[-1, disc.fixed] - disc.target[disc.fixed]
    return R


def banded(b: Blocks, variant: str) -> Banded:
    """The block-tridiagonal matrix ``b`` in LAPACK ``gbsv`` band storage, unknowns in the band ordering of ``variant``."""
    N = b.diag.shape[0]
    rows, cols, perm = _band_index(N, variant)
    vals = np.concatenate([b.diag.ravel(), b.lower.ravel(), b.upper.ravel()])
    keep = rows >= 0
    ab = np.zeros((2 * KL + KU + 1, NX * N), order="F")
    ab[rows[keep], cols[keep]] = vals[keep]
    return Banded(ab, perm)


@lru_cache(maxsize=256)
def _assembly(N: int, variant: str, fixed: tuple[bool, ...]):
    """Sparse map from the scaled Hessian entries of all intervals to the band storage of dR/dU.

    Interval k contributes ``h P^T H_k P``; with ``A = h/4 H_xx``, ``B = 1/2 H_xX'``, ``C = 1/h H_X'X'``
    its blocks are ``Laa = A - B - B^T + C``, ``Lab = A + B - B^T - C``, ``Lbb = A + B + B^T + C``, so every
    entry of :data:`expert.core.formulation.HESSIAN_PATTERN`, scaled by h/4, 1/2 or 1/h, adds with coefficients
    +-1 to fixed band positions.  Returns ``(S, const, scale_class)``: ``ab.ravel() = S @ w + const``.
    """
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
    S = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows_out), np.concatenate(cols_out))), shape=(nrow * n, N * ne)
    ).tocsr()
    const = np.zeros(nrow * n)
    for r in fixed_rows:
        const[perm[r] * nrow + _DIAG_ROW] = 1.0
    return S, const, scale_class


def jacobian_banded_reference(disc: Discretization, U: np.ndarray) -> Banded:
    """dR/dU in band storage by one sparse product (:func:`_assembly`) of
    :func:`expert.core.formulation.hessian_entries` (reference)."""
    variant = _variant(disc.cf)
    S, const, cls = _assembly(disc.N, variant, tuple(bool(f) for f in disc.fixed))
    U = np.asarray(U, dtype=np.float64).reshape(disc.N, NX)
    E = fm.hessian_entries(disc.cf, disc.points(U))
    E *= np.array([0.25 * disc.h, 0.5, 1.0 / disc.h])[cls]
    ab = (S @ E.ravel() + const).reshape(NX * disc.N, 2 * KL + KU + 1).T  # Fortran-ordered for LAPACK
    return Banded(ab, _band_index(disc.N, variant)[2])


def jacobian_dense(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """dR/dU as a dense ``(9N, 9N)`` matrix from :func:`expert.core.discretization.blocks` (tests and small diagnostics)."""
    diag, lower, upper = blocks(disc, np.asarray(U, dtype=np.float64).reshape(disc.N, NX))
    n = NX * disc.N
    J = np.zeros((n, n))
    for j in range(disc.N):
        s = slice(NX * j, NX * (j + 1))
        J[s, s] = diag[j]
        if j > 0:
            J[s, NX * (j - 1) : NX * j] = lower[j - 1]
        if j < disc.N - 1:
            J[s, NX * (j + 1) : NX * (j + 2)] = upper[j]
    return J
