"""The discrete system (38)-(39) of the 9-component problem, compiled: its residual, its Jacobian in band
storage, and solves in the natural ordering of the unknowns.

These are the expert's hot loops, compiled with numba (``@njit(cache=True, nogil=True)``).  Every kernel is a
plain function of float64 arrays and scalars; the shapes are checked by the callers
(:class:`expert.core.discretization.Workspace`), never here, so no kernel is reachable with a wrong shape.
Non-finite inputs propagate to non-finite outputs (they never crash a kernel); the callers turn them into the
solver's ``SINGULAR`` status.  The kernels release the GIL (``nogil``), so a command line's main thread takes a
Ctrl-C at once while a worker thread is inside one of them (:func:`rr_env.cli.run_interruptibly`).

The formulas are those of :mod:`expert.core.formulation` (integrand G, its gradient and Hessian) and of the
direct NumPy assembly of ``tests/expert/discretization_reference.py``, written out per interval;
``tests/expert/test_kernels.py`` checks every kernel against those references.

## Conventions

| name | meaning |
|------|---------|
| ``U`` | ``(N, 9)`` unknown node values ``X_1 .. X_N`` |
| ``X0`` | ``(9,)`` node 0 |
| ``cf`` | ``(6,)`` float64: ``alpha, beta, delta, S1, S2, h`` (:func:`pack`) |
| ``fixed`` | ``(9,)`` int64 0/1: components imposed at node N (their rows are ``U_N,i - target_i``) |
| ``pos`` | ``(9,)`` int64: position of each component inside a node's block in the band ordering |
| ``perm`` | ``(9 N,)`` int64: band position of each natural unknown ``9 j + c`` |
| ``abT`` | ``(9 N, LDAB)``: the band storage of :mod:`expert.core.band` (:data:`BAND`, ``KL`` = ``KU`` = 12 in the band ordering) |

The assembly addresses the band storage through its flat view with unsigned indices, as the LU does
(:mod:`expert.core.band`: numba does not check them for wrap-around; the same operations, hence the same floats).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from expert.core.band import band_solver
from expert.core.formulation import HESSIAN_PATTERN

__all__ = [
    "NX",
    "KL",
    "KU",
    "KV",
    "LDAB",
    "BAND",
    "PAIR_R",
    "PAIR_C",
    "pack",
    "residual",
    "fixed_rows_and_max",
    "assemble",
    "residual_scale",
    "solve_natural",
]

NX = 9
"""Components of the extended vector X1..X9 per node."""
KL = KU = 12
"""Sub- and super-diagonals of the Jacobian in the band ordering."""
BAND = band_solver(KL, KU)
"""The band solver of the Jacobian (:func:`expert.core.band.band_solver`): every Newton loop on (38)-(39) uses it."""
KV = BAND.kv
"""Column of the band storage that holds the main diagonal."""
LDAB = BAND.ldab
"""Columns of the band storage."""
_band_solve = BAND.solve


def _block_pairs() -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns ``(r, c)`` of the 9 x 9 node blocks to which an interval's Hessian can contribute: where
    one of ``A[r, c]``, ``B[r, c]``, ``B[c, r]``, ``C[r, c]`` (:func:`assemble`) holds an entry of
    :data:`expert.core.formulation.HESSIAN_PATTERN` (or its mirror), in row-major order.  The other pairs would add
    exact zeros, so :func:`assemble` skips them (34 of 81 pairs are kept)."""
    keep = np.zeros((NX, NX), dtype=np.bool_)
    for i, j in HESSIAN_PATTERN:
        for a, b in ((i, j), (j, i)):
            if a < NX and b < NX:  # A
                keep[a, b] = True
            elif a < NX:  # B[a, b - NX], used as B[r, c] at (a, b - NX) and as B[c, r] at (b - NX, a)
                keep[a, b - NX] = True
                keep[b - NX, a] = True
            elif b >= NX:  # C
                keep[a - NX, b - NX] = True
    r, c = np.nonzero(keep)
    return r.astype(np.int64), c.astype(np.int64)


PAIR_R, PAIR_C = _block_pairs()
"""The node-block entries :func:`assemble` scatters (:func:`_block_pairs`)."""


def pack(alpha: float, beta: float, delta: float, S1: float, S2: float, h: float) -> np.ndarray:
    """The constants of the kernels as one ``(6,)`` float64 array."""
    return np.array([alpha, beta, delta, S1, S2, h], dtype=np.float64)


@njit(cache=True, nogil=True)
def residual(U, X0, cf, fixed, target, R):
    """R ``(N, 9)`` of eq. (38)-(39) at ``U`` into ``R``; returns ``(max |R|, theta, J)``: the residual's max
    norm, the constraint violation ``theta = sum_k |c_k|_1`` and the energy ``J = sum_k h u_k^2``.

    Interval ``k`` (nodes ``k, k+1``) contributes ``dL/da = h/2 G_X - G_X'`` to the row of node ``k`` and
    ``dL/db = h/2 G_X + G_X'`` to the row of node ``k + 1``; rows of fixed components are ``U_N,i - target_i``.
    """
    a, b, d, S1, S2, h = cf[0], cf[1], cf[2], cf[3], cf[4], cf[5]
    N = U.shape[0]
    invh = 1.0 / h
    hh = 0.5 * h
    theta = 0.0
    du2 = 0.0
    for j in range(N):
        for c in range(NX):
            R[j, c] = 0.0
    gx = np.empty(NX)
    gv = np.empty(NX)
    for k in range(N):
        P = X0 if k == 0 else U[k - 1]  # node k (node 0 is known)
        x2 = 0.5 * (P[1] + U[k, 1])
        x3 = 0.5 * (P[2] + U[k, 2])
        x4 = 0.5 * (P[3] + U[k, 3])
        v1 = (U[k, 0] - P[0]) * invh
        v2 = (U[k, 1] - P[1]) * invh
        v3 = (U[k, 2] - P[2]) * invh
        v4 = (U[k, 3] - P[3]) * invh
        du = U[k, 4] - P[4]
        du2 += du * du
        u = du * invh
        l1 = (U[k, 5] - P[5]) * invh
        l2 = (U[k, 6] - P[6]) * invh
        l3 = (U[k, 7] - P[7]) * invh
        l4 = (U[k, 8] - P[8]) * invh
        co = math.cos(x2)
        s = math.sin(x2)
        bs = b * s
        bc = b * co
        q = 2.0 * x3 * x4 + x4 * x4
        b11 = a + 2.0 * bc
        b12 = d + bc
        c1 = b11 * v3 + b12 * v4 - bs * q - S1 * u
        c2 = b12 * v3 + d * v4 + bs * x3 * x3 - S2 * u
        c3 = v1 - x3
        c4 = v2 - x4
        theta += abs(c1) + abs(c2) + abs(c3) + abs(c4)
        # G_X (only x2, x3, x4) and G_X' (expert.core.formulation.gradient)
        gx[0] = 0.0
        gx[1] = l1 * (-2.0 * bs * v3 - bs * v4 - bc * q) + l2 * (-bs * v3 + bc * x3 * x3)
        gx[2] = l1 * (-2.0 * bs * x4) + l2 * (2.0 * bs * x3) - l3
        gx[3] = l1 * (-2.0 * bs * (x3 + x4)) - l4
        for c in range(4, NX):
            gx[c] = 0.0
        gv[0] = l3
        gv[1] = l4
        gv[2] = l1 * b11 + l2 * b12
        gv[3] = l1 * b12 + l2 * d
        gv[4] = 2.0 * u - S1 * l1 - S2 * l2
        gv[5] = c1
        gv[6] = c2
        gv[7] = c3
        gv[8] = c4
        for c in range(NX):
            half = hh * gx[c]
            R[k, c] += half + gv[c]
            if k > 0:
                R[k - 1, c] += half - gv[c]
    return fixed_rows_and_max(U, fixed, target, R), theta, du2 * invh


@njit(cache=True, nogil=True)
def fixed_rows_and_max(U, fixed, target, R):
    """The last step of a residual kernel (this one's and the torque limits', ``expert.variants.limits_kernels``):
    the rows of the fixed components of node N become ``U_N,i - target_i``; returns ``max |R|`` (NaN propagates)."""
    N, n = R.shape
    for c in range(n):
        if fixed[c]:
            R[N - 1, c] = U[N - 1, c] - target[c]
    rmax = 0.0
    for j in range(N):
        for c in range(n):
            v = abs(R[j, c])
            if not v <= rmax:  # also propagates NaN
                rmax = v
    return rmax


@njit(cache=True, nogil=True)
def assemble(U, X0, cf, fixed, pos, abT):
    """dR/dU at ``U`` into the band storage ``abT`` (band ordering ``pos``; see the module docstring).

    Interval ``k`` contributes ``h P^T H_k P`` (``P = [[I/2, I/2], [-I/h, I/h]]``) to the blocks of nodes
    ``k, k+1``: with ``A = h/4 H_xx``, ``B = 1/2 H_xX'``, ``C = 1/h H_X'X'`` these are ``Laa = A - B - B^T + C``,
    ``Lab = A + B - B^T - C`` and ``Lbb = A + B + B^T + C``.  Rows of fixed components become unit rows.
    The band entries are addressed through the flat view with unsigned indices (module docstring).
    """
    a, b, d, S1, S2, h = cf[0], cf[1], cf[2], cf[3], cf[4], cf[5]
    N = U.shape[0]
    n = NX * N
    invh = 1.0 / h
    flat = abT.reshape(-1)
    for q in range(np.uint64(n * LDAB)):
        flat[q] = 0.0
    H = np.zeros((2 * NX, 2 * NX))
    hf = H.reshape(-1)  # H[i, j] is hf[2 NX i + j]
    npairs = PAIR_R.shape[0]
    step = LDAB - 1  # entry (i, c) of the band matrix is flat[c * step + KV + i]
    for k in range(N):
        P = X0 if k == 0 else U[k - 1]  # node k (node 0 is known)
        x2 = 0.5 * (P[1] + U[k, 1])
        x3 = 0.5 * (P[2] + U[k, 2])
        x4 = 0.5 * (P[3] + U[k, 3])
        v3 = (U[k, 2] - P[2]) * invh
        v4 = (U[k, 3] - P[3]) * invh
        l1 = (U[k, 5] - P[5]) * invh
        l2 = (U[k, 6] - P[6]) * invh
        co = math.cos(x2)
        s = math.sin(x2)
        bs = b * s
        bc = b * co
        q = 2.0 * x3 * x4 + x4 * x4
        # the entries of expert.core.formulation.HESSIAN_PATTERN (z = (X, X'): x2..x4 = 1..3, v1..v4 = 9..12,
        # u = 13, lam1..lam4 = 14..17)
        e_x2x2 = l1 * (-2.0 * bc * v3 - bc * v4 + bs * q) + l2 * (-bc * v3 - bs * x3 * x3)
        e_x2x3 = l1 * (-2.0 * bc * x4) + l2 * (2.0 * bc * x3)
        e_x2x4 = l1 * (-2.0 * bc * (x3 + x4))
        e_x2v3 = l1 * (-2.0 * bs) + l2 * (-bs)
        e_x2v4 = l1 * (-bs)
        e_x3x3 = l2 * (2.0 * bs)
        e_x3x4 = l1 * (-2.0 * bs)
        e_x4x4 = l1 * (-2.0 * bs)
        entries = (
            (1, 1, e_x2x2),
            (1, 2, e_x2x3),
            (1, 3, e_x2x4),
            (1, 11, e_x2v3),
            (1, 12, e_x2v4),
            (2, 2, e_x3x3),
            (2, 3, e_x3x4),
            (3, 3, e_x4x4),
            (13, 13, 2.0),
            (14, 1, -2.0 * bs * v3 - bs * v4 - bc * q),
            (14, 2, -2.0 * bs * x4),
            (14, 3, -2.0 * bs * (x3 + x4)),
            (14, 11, a + 2.0 * bc),
            (14, 12, d + bc),
            (14, 13, -S1),
            (15, 1, -bs * v3 + bc * x3 * x3),
            (15, 2, 2.0 * bs * x3),
            (15, 11, d + bc),
            (15, 12, d),
            (15, 13, -S2),
            (16, 9, 1.0),
            (16, 2, -1.0),
            (17, 10, 1.0),
            (17, 3, -1.0),
        )
        for i0, j0, val in entries:
            H[i0, j0] = val
            H[j0, i0] = val
        # scatter: rows/columns of node k are unknown block k - 1 (node 0 is known), of node k + 1 block k; only
        # the pairs (r, c) that the pattern can make non-zero (PAIR_R, PAIR_C: the others would add exact zeros)
        ra = NX * (k - 1)
        rb = NX * k
        for t in range(npairs):
            r = PAIR_R[t]
            c = PAIR_C[t]
            pr = pos[r]
            pc = pos[c]
            Ac = 0.25 * h * hf[np.uint64(r * 2 * NX + c)]
            Brc = 0.5 * hf[np.uint64(r * 2 * NX + NX + c)]
            Bcr = 0.5 * hf[np.uint64(c * 2 * NX + NX + r)]
            Cc = invh * hf[np.uint64((NX + r) * 2 * NX + NX + c)]
            # Lbb -> (block k, block k)
            flat[np.uint64((rb + pc) * step + KV + rb + pr)] += Ac + Brc + Bcr + Cc
            if k > 0:
                # Laa -> (block k-1, block k-1); Lab -> (row block k-1, col block k); Lab^T -> (k, k-1)
                flat[np.uint64((ra + pc) * step + KV + ra + pr)] += Ac - Brc - Bcr + Cc
                lab = Ac + Brc - Bcr - Cc  # Lab[r, c]: row in node k, column in node k+1
                if -KU <= (ra + pr) - (rb + pc):
                    flat[np.uint64((rb + pc) * step + KV + ra + pr)] += lab
                if (rb + pc) - (ra + pr) <= KL:  # Lab^T: row (block k, c), column (block k-1, r)
                    flat[np.uint64((ra + pr) * step + KV + rb + pc)] += lab
        for i0, j0, _ in entries:
            H[i0, j0] = 0.0
            H[j0, i0] = 0.0
    # unit rows for the fixed components of node N
    last = NX * (N - 1)
    for c in range(NX):
        if fixed[c]:
            row = last + pos[c]
            lo = max(0, row - KU)
            hi = min(n - 1, row + KL)
            for col in range(lo, hi + 1):
                abT[col, KV + row - col] = 0.0
            abT[row, KV] = 1.0


@njit(cache=True, nogil=True)
def residual_scale(U, X0, invh):
    """``1 + max_k |u_k|`` (the residual scale of the convergence test)."""
    N = U.shape[0]
    m = abs(U[0, 4] - X0[4])
    for k in range(1, N):
        v = abs(U[k, 4] - U[k - 1, 4])
        if v > m:
            m = v
    return 1.0 + m * invh


@njit(cache=True, nogil=True)
def solve_natural(lu, piv, perm, R, d):
    """``d = -J^{-1} R`` in natural ordering with the band LU (band position of unknown i is ``perm[i]``)."""
    n = lu.shape[0]
    b = np.empty(n)
    Rf = R.ravel()
    for i in range(n):
        b[perm[i]] = -Rf[i]
    _band_solve(lu, piv, b)
    df = d.ravel()
    for i in range(n):
        df[i] = b[perm[i]]
