"""The band solver of the expert: LU with partial pivoting of a band matrix, its solves and products (compiled).

Every Newton loop of the expert solves its linear systems here: the damped Newton of :mod:`expert.core.newton`
and the globalised Newton of :mod:`expert.core.globalization` on the 9-component system (38)-(39) (12 sub- and
super-diagonals in the band ordering of :mod:`expert.core.system`), and the Newton loop of the torque-limits
variant (:mod:`expert.variants.limits`) on its 11-component system (21 in the natural ordering).
:func:`band_solver` gives the compiled functions for one band width; each width is compiled once (its widths
are compile-time constants of the generated code, as LAPACK's are loop bounds).

    solver = band_solver(12, 12)
    abT = np.zeros((n, solver.ldab))              # abT[j, kv + i - j] = A[i, j]
    info = solver.lu(abT, piv)                     # in place; piv (n,) int64
    solver.solve(abT, piv, b)                      # b <- A^{-1} b, in place

## Storage

| name | meaning |
|------|---------|
| ``kl``, ``ku`` | sub- and super-diagonals of the matrix |
| ``kv`` | ``kl + ku``: the column of ``abT`` that holds the main diagonal |
| ``ldab`` | ``2 kl + ku + 1``: columns of ``abT`` |
| ``abT`` | ``(n, ldab)`` C-contiguous: the transpose of LAPACK's ``gbtrf`` band storage, ``abT[j, kv + i - j] = A[i, j]``; the first ``kl`` columns hold the LU's fill-in |

The LU is LAPACK's unblocked ``dgbtf2`` (partial pivoting by rows inside the band), the solve ``dgbtrs``
without transposition, both written for this storage, with the arithmetic of the reference Fortran in its
order (one multiply and one subtraction per update, no fused multiply-add): ``tests/expert/test_kernels.py``
checks the factors against a dense transcription of ``dgbtf2`` bit for bit.  (SciPy's LAPACK, through an
optimised BLAS, rounds the same operations differently in the last bits.)  Partial pivoting is needed: the
Jacobians are Hessians of Lagrangians (saddle-point matrices) whose diagonal blocks may be singular, so a
block-tridiagonal LU without pivoting across blocks is not safe.

Numba checks every signed array index for wrap-around (a negative index counts from the end); the hot loops
address the storage through its flat view with unsigned indices, which it does not check (the same
operations, hence the same floats).  Numba also leaves LLVM's SLP vectoriser off, so a loop of 12 elements
runs one element at a time; a full-column update of 12 entries is written as vector operations
(:func:`_sub_scaled`, an intrinsic that emits LLVM ``<4 x double>`` multiplies and subtractions: the same
floats as the scalar loop).  Non-finite entries propagate (``lu`` returns -1 for a non-finite pivot column);
the shapes are the callers' to check.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload

__all__ = ["BandSolver", "band_solver", "VECTOR_WIDTH"]

VECTOR_WIDTH = 12
"""Length of the column updates that run in vector registers (:func:`_sub_scaled`): the sub-diagonals of the
9-component system (38)-(39)."""


def _sub_scaled(width: int):
    """A compiled-code intrinsic ``sub_scaled(a, i, b, j, f)``: ``a[i:i + width] -= b[j:j + width] * f`` for
    C-contiguous float64 arrays, written as LLVM ``<4 x double>`` multiplies and subtractions (``width`` a
    multiple of 4).  The floats are those of the scalar loop (a multiply, then a subtraction, lane by lane: no
    fused multiply-add); numba leaves LLVM's SLP vectoriser off, so the scalar loop itself runs one element at a
    time.  The caller guarantees that both ranges lie inside their arrays (nothing is checked)."""
    if width % 4:
        raise ValueError(f"width must be a multiple of 4, got {width}")

    @intrinsic
    def sub_scaled(typingctx, a, i, b, j, f):
        if not (
            isinstance(a, types.Array)
            and isinstance(b, types.Array)
            and isinstance(i, types.Integer)
            and isinstance(j, types.Integer)
        ):
            return None

        def codegen(context, builder, signature, args):
            a_v, i_v, b_v, j_v, f_v = args
            pa0 = builder.gep(context.make_array(signature.args[0])(context, builder, a_v).data, [i_v])
            pb0 = builder.gep(context.make_array(signature.args[2])(context, builder, b_v).data, [j_v])
            vec = ir.VectorType(ir.DoubleType(), 4)
            fv = ir.Constant(vec, ir.Undefined)
            for k in range(4):
                fv = builder.insert_element(fv, f_v, ir.Constant(ir.IntType(32), k))
            for k in range(0, width, 4):
                off = ir.Constant(ir.IntType(64), k)
                pa = builder.bitcast(builder.gep(pa0, [off]), vec.as_pointer())
                pb = builder.bitcast(builder.gep(pb0, [off]), vec.as_pointer())
                va = builder.load(pa, align=8)
                builder.store(builder.fsub(va, builder.fmul(builder.load(pb, align=8), fv)), pa, align=8)
            return context.get_dummy_value()

        return types.void(a, i, b, j, types.float64), codegen

    return sub_scaled


_vector_update = _sub_scaled(VECTOR_WIDTH)


def sub_scaled_column(a, i, b, j, f):
    """``a[i:i + 12] -= b[j:j + 12] * f``: a column's rank-1 update of :data:`VECTOR_WIDTH` entries.  Compiled code
    runs it in vector registers (:func:`_sub_scaled`, through the overload below); this loop is what runs with
    ``NUMBA_DISABLE_JIT=1``."""
    for k in range(VECTOR_WIDTH):
        a[i + k] -= b[j + k] * f


@overload(sub_scaled_column)
def _sub_scaled_column_compiled(a, i, b, j, f):
    return lambda a, i, b, j, f: _vector_update(a, i, b, j, f)


class BandSolver(NamedTuple):
    """The compiled band functions of one band width (:func:`band_solver`; storage in the module docstring).

    | function | what |
    |----------|------|
    | ``lu(abT, piv) -> info`` | LU in place (``dgbtf2``); 0, ``j + 1`` when ``U[j, j]`` is exactly zero (singular, as LAPACK's ``info``), ``-1`` when a non-finite pivot appeared |
    | ``solve(lu, piv, b)`` | ``b <- A^{-1} b`` in place with the factors of ``lu`` (``dgbtrs``, no transpose) |
    | ``matvec(abT, x, y)`` | ``y = A x`` with the unfactorised storage |
    | ``add_diagonal(abT, src, idx, value)`` | ``abT = src`` with ``value`` added to the diagonal entries ``idx`` |
    | ``blocks(abT, perm, diag, lower)`` | the node blocks of the unfactorised matrix (block size ``diag.shape[1]``; ``perm[i]`` the band position of natural unknown ``i``): ``diag[j] = A[node j, node j]``, ``lower[j - 1] = A[node j, node j - 1]`` |
    """

    kl: int
    ku: int
    lu: Callable
    solve: Callable
    matvec: Callable
    add_diagonal: Callable
    blocks: Callable

    @property
    def kv(self) -> int:
        """Column of the main diagonal in the storage."""
        return self.kl + self.ku

    @property
    def ldab(self) -> int:
        """Columns of the storage."""
        return 2 * self.kl + self.ku + 1

    def storage(self, n: int) -> np.ndarray:
        """A zero band storage ``(n, ldab)`` for an ``n x n`` matrix."""
        return np.zeros((n, self.ldab))


@functools.cache
def band_solver(kl: int, ku: int) -> BandSolver:
    """The band functions for ``kl`` sub- and ``ku`` super-diagonals (compiled on first use, cached by numba)."""
    if (
        isinstance(kl, bool)
        or isinstance(ku, bool)
        or not (isinstance(kl, int) and isinstance(ku, int))
        or kl < 0
        or ku < 0
    ):
        raise ValueError(f"band widths must be integers >= 0, got kl = {kl!r}, ku = {ku!r}")
    KL, KU = kl, ku
    KV = KL + KU
    LDAB = 2 * KL + KU + 1
    LV = max(KL, VECTOR_WIDTH)

    def jit(f):
        # One numba cache index per width: every width's functions would otherwise share one index file (its name
        # is the qualified name and line), and two processes compiling two widths at once (pytest-xdist, a pool)
        # can both number their data file 1, leaving an index whose entry for one width loads the other's code.
        f.__qualname__ = f"{f.__qualname__}_kl{KL}_ku{KU}"
        return njit(cache=True, nogil=True)(f)

    @jit
    def band_lu(abT, piv):
        """LU factorisation with partial pivoting of the band matrix in ``abT``, in place (LAPACK ``dgbtf2``).

        Returns 0, or ``j + 1`` when ``U[j, j]`` is exactly zero (the matrix is singular; as LAPACK's
        ``info``), or ``-1`` when a non-finite pivot appeared.  Entry ``(i, c)`` of the band matrix is
        ``flat[c (LDAB - 1) + KV + i]``, and the ``KL`` entries below it in column ``c`` follow it (unsigned
        indices: module docstring)."""
        n = abT.shape[0]
        flat = abT.reshape(-1)
        step = np.uint64(LDAB - 1)  # from entry (i, c) to (i, c + 1)
        ju = 0
        info = 0
        lv = np.empty(LV)
        for j in range(n):
            if j + KV < n:
                for i in range(KL):
                    abT[j + KV, i] = 0.0
            km = min(KL, n - 1 - j)
            d = np.uint64(j * LDAB + KV)  # the diagonal entry (j, j); (j + i, j) is d + i
            p = 0
            amax = abs(flat[d])
            for i in range(1, km + 1):
                v = abs(flat[d + np.uint64(i)])
                if v > amax:
                    amax = v
                    p = i
            piv[j] = j + p
            if not math.isfinite(amax):
                return -1
            if flat[d + np.uint64(p)] != 0.0:
                ju = max(ju, min(j + KU + p, n - 1))
                if p != 0:
                    up = np.uint64(p)
                    q = d
                    for _c in range(j, ju + 1):
                        t = flat[q + up]
                        flat[q + up] = flat[q]
                        flat[q] = t
                        q += step
                if km > 0:
                    r = 1.0 / flat[d]
                    nz = False
                    for i in range(km):
                        v = flat[d + np.uint64(1 + i)] * r
                        flat[d + np.uint64(1 + i)] = v
                        lv[i] = v
                        nz = nz or v != 0.0
                    if nz:
                        q = d + step  # (j, j + 1)
                        if km == VECTOR_WIDTH:
                            for _c in range(j + 1, ju + 1):
                                f = flat[q]
                                if f != 0.0:
                                    sub_scaled_column(flat, q + np.uint64(1), lv, 0, f)
                                q += step
                        else:
                            for _c in range(j + 1, ju + 1):
                                f = flat[q]
                                if f != 0.0:
                                    for i in range(km):
                                        flat[q + np.uint64(1 + i)] -= lv[i] * f
                                q += step
            elif info == 0:
                info = j + 1
        return info

    @jit
    def band_solve(lu, piv, b):
        """Solve ``A x = b`` in place with the factorisation of ``band_lu`` (LAPACK ``dgbtrs``, no transpose).

        The arithmetic of ``dgbtrs`` in its order (the same floats); each substitution carries the entry it
        needs next in a local variable instead of reading it back from the vector update that just wrote it,
        which shortens the chain of dependent operations from one entry to the next.  (Vector registers do not
        make it faster: each substitution waits for the one before.)"""
        n = lu.shape[0]
        if n == 0:
            return
        flat = lu.reshape(-1)
        one = np.uint64(1)
        # forward: L with the row interchanges applied as they come; cur is b[j] (its slot in b is stale)
        cur = b[0]
        for j in range(n - 1):
            ju = np.uint64(j)
            l = np.uint64(piv[j])
            if l != ju:
                t = b[l]
                b[l] = cur
                cur = t
            b[ju] = cur
            nxt = b[ju + one]
            if cur != 0.0:
                d = np.uint64(j * LDAB + KV)  # (j, j); the multipliers of column j follow it
                nxt -= flat[d + one] * cur
                if n - 1 - j >= KL:  # constant-length loops unroll
                    for i in range(1, KL):
                        b[ju + one + np.uint64(i)] -= flat[d + one + np.uint64(i)] * cur
                else:
                    for i in range(1, n - 1 - j):
                        b[ju + one + np.uint64(i)] -= flat[d + one + np.uint64(i)] * cur
            cur = nxt
        b[np.uint64(n - 1)] = cur
        # backward: U; cur is b[j] (its slot in b is stale); row j of U is lu[j, KV - k] = U[j - k, j]
        for j in range(n - 1, -1, -1):
            ju = np.uint64(j)
            if cur != 0.0:
                d = np.uint64(j * LDAB + KV)
                t = cur / flat[d]
                b[ju] = t
                if j >= 1:
                    cur = b[ju - one] - t * flat[d - one]
                if j >= KV:  # entries U[j - k, j] for k = 2..min(KV, j)
                    for k in range(2, KV + 1):
                        b[ju - np.uint64(k)] -= t * flat[d - np.uint64(k)]
                else:
                    for k in range(2, j + 1):
                        b[ju - np.uint64(k)] -= t * flat[d - np.uint64(k)]
            else:
                b[ju] = cur
                if j >= 1:
                    cur = b[ju - one]

    @jit
    def band_matvec(abT, x, y):
        """``y = A x`` for the (unfactorised) band matrix ``abT``."""
        n = abT.shape[0]
        for i in range(n):
            y[i] = 0.0
        for j in range(n):
            xj = x[j]
            if xj != 0.0:
                for i in range(max(0, j - KU), min(n, j + KL + 1)):
                    y[i] += abT[j, KV + i - j] * xj

    @jit
    def add_diagonal(abT, src, idx, value):
        """``abT = src`` with ``value`` added to the diagonal entries ``idx`` (band positions)."""
        n = src.shape[0]
        for j in range(n):
            for r in range(LDAB):
                abT[j, r] = src[j, r]
        for i in idx:
            abT[i, KV] += value

    @jit
    def band_blocks(abT, perm, diag, lower):
        """The node blocks of the assembled (unfactorised) band matrix ``abT`` (band ordering ``perm``: band
        position of natural unknown ``i``): ``diag[j] = A[node j, node j]`` ``(N, m, m)`` and ``lower[j - 1] =
        A[node j, node j - 1]`` ``(N - 1, m, m)``, in natural ordering."""
        N = diag.shape[0]
        m = diag.shape[1]
        for j in range(N):
            for a in range(m):
                ra = perm[m * j + a]
                for b in range(m):
                    cb = perm[m * j + b]
                    off = ra - cb
                    diag[j, a, b] = abT[cb, KV + off] if -KU <= off <= KL else 0.0
                if j > 0:
                    for b in range(m):
                        cb = perm[m * (j - 1) + b]
                        off = ra - cb
                        lower[j - 1, a, b] = abT[cb, KV + off] if -KU <= off <= KL else 0.0

    return BandSolver(kl, ku, band_lu, band_solve, band_matvec, add_diagonal, band_blocks)
