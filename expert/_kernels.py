"""Compiled kernels of the discrete system (38)-(39): residual, Jacobian assembly, banded LU and solves, and
the warm path's whole damped Newton loop.

These are the expert's hot loops, compiled with numba (``@njit(cache=True, nogil=True)``: the first process compiles
them, about 5 s for the cold path's kernels and 11 s for :func:`damped_newton`, and stores the machine code
in ``__pycache__``; later processes load it in well under a second, ``benchmarks/expert_startup.py``).  Every kernel
is a plain function of float64 arrays and scalars; the shapes are checked by the callers
(:class:`expert.discretization.Workspace`), never here, so no kernel is reachable with a wrong shape.
Non-finite inputs propagate to non-finite outputs (they never crash a kernel); the callers turn them into
the solver's ``SINGULAR`` status.  The kernels release the GIL (``nogil``), so the command lines' main thread takes a
Ctrl-C at once while a worker thread is inside one of them (:func:`rr_env.cli.run_interruptibly`); the floats are the same.

The formulas are those of :mod:`expert.formulation` (integrand G, its gradient and Hessian) and of
the direct NumPy assembly of ``tests/expert/discretization_reference.py``, written out per interval.
``tests/expert/test_kernels.py`` checks every kernel against those references.

## Conventions

| name | meaning |
|------|---------|
| ``U`` | ``(N, 9)`` unknown node values ``X_1 .. X_N`` |
| ``X0`` | ``(9,)`` node 0 |
| ``cf`` | ``(6,)`` float64: ``alpha, beta, delta, S1, S2, h`` (:func:`pack`) |
| ``fixed`` | ``(9,)`` int64 0/1: components imposed at node N (their rows are ``U_N,i - target_i``) |
| ``pos`` | ``(9,)`` int64: position of each component inside a node's block in the band ordering |
| ``abT`` | ``(9 N, 2 KL + KU + 1)`` C-contiguous: the transpose of LAPACK's ``gbtrf`` band storage, i.e. ``abT[j, KL + KU + i - j] = A[i, j]`` (band ordering); the first ``KL`` columns hold the LU's fill-in |

The band LU is LAPACK's unblocked ``dgbtf2`` (partial pivoting by rows inside the band), and the solve is
``dgbtrs`` without transposition; both are written for this storage.  Partial pivoting is needed: the
Jacobian is the Hessian of a Lagrangian (a saddle-point matrix), whose 9x9 diagonal blocks may be singular,
so a block-tridiagonal LU without pivoting across blocks is not safe.

Numba checks every signed array index for wrap-around (a negative index counts from the end); the hot loops
of :func:`band_lu`, :func:`band_solve` and :func:`assemble` address the band storage through its flat view
with unsigned indices, which it does not check (the LU 1.5x, the assembly 1.25x faster than with
``abT[j, r]``; the same operations, hence the same floats).  Numba also leaves LLVM's SLP vectoriser off, so a
loop of 12 elements runs one element at a time; the full-column updates of the LU are written as vector
operations (:func:`_sub_scaled`, an intrinsic that emits LLVM ``<4 x double>`` multiplies and subtractions:
the same floats as the scalar loop).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic, overload

from expert.formulation import HESSIAN_PATTERN

__all__ = ["pack", "residual", "assemble", "band_lu", "band_solve", "band_matvec", "add_diagonal", "damped_newton", "regularized_newton",
           "warm_up", "KL", "KU", "LDAB"]

NX = 9
KL = KU = 12
"""Sub- and super-diagonals of the Jacobian in the band ordering."""
KV = KL + KU
"""Column of ``abT`` that holds the main diagonal."""
LDAB = 2 * KL + KU + 1
"""Columns of ``abT``."""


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
        if not (isinstance(a, types.Array) and isinstance(b, types.Array) and isinstance(i, types.Integer)
                and isinstance(j, types.Integer)):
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


_vector_kl = _sub_scaled(KL)


def _sub_scaled_kl(a, i, b, j, f):
    """``a[i:i + KL] -= b[j:j + KL] * f``: a column's rank-1 update.  Compiled code runs it in vector registers
    (:func:`_sub_scaled`, through the overload below); this loop is what runs with ``NUMBA_DISABLE_JIT=1``."""
    for k in range(KL):
        a[i + k] -= b[j + k] * f


@overload(_sub_scaled_kl)
def _sub_scaled_kl_compiled(a, i, b, j, f):
    return lambda a, i, b, j, f: _vector_kl(a, i, b, j, f)


def _block_pairs() -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns ``(r, c)`` of the 9 x 9 node blocks to which an interval's Hessian can contribute: where
    one of ``A[r, c]``, ``B[r, c]``, ``B[c, r]``, ``C[r, c]`` (:func:`assemble`) holds an entry of
    :data:`expert.formulation.HESSIAN_PATTERN` (or its mirror), in row-major order.  The other pairs would add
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
        # G_X (only x2, x3, x4) and G_X' (expert.formulation.gradient)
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
    for c in range(NX):
        if fixed[c]:
            R[N - 1, c] = U[N - 1, c] - target[c]
    rmax = 0.0
    for j in range(N):
        for c in range(NX):
            v = abs(R[j, c])
            if not v <= rmax:  # also propagates NaN
                rmax = v
    return rmax, theta, du2 * invh


@njit(cache=True, nogil=True)
def assemble(U, X0, cf, fixed, pos, abT):
    """dR/dU at ``U`` into the band storage ``abT`` (band ordering ``pos``; see the module docstring).

    Interval ``k`` contributes ``h P^T H_k P`` (``P = [[I/2, I/2], [-I/h, I/h]]``) to the blocks of nodes
    ``k, k+1``: with ``A = h/4 H_xx``, ``B = 1/2 H_xX'``, ``C = 1/h H_X'X'`` these are ``Laa = A - B - B^T + C``,
    ``Lab = A + B - B^T - C`` and ``Lbb = A + B + B^T + C``.  Rows of fixed components become unit rows.
    The band entries are addressed as in :func:`band_lu` (flat view, unsigned indices).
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
        # the entries of expert.formulation.HESSIAN_PATTERN (z = (X, X'): x2..x4 = 1..3, v1..v4 = 9..12,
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
            (1, 1, e_x2x2), (1, 2, e_x2x3), (1, 3, e_x2x4), (1, 11, e_x2v3), (1, 12, e_x2v4),
            (2, 2, e_x3x3), (2, 3, e_x3x4), (3, 3, e_x4x4), (13, 13, 2.0),
            (14, 1, -2.0 * bs * v3 - bs * v4 - bc * q), (14, 2, -2.0 * bs * x4), (14, 3, -2.0 * bs * (x3 + x4)),
            (14, 11, a + 2.0 * bc), (14, 12, d + bc), (14, 13, -S1),
            (15, 1, -bs * v3 + bc * x3 * x3), (15, 2, 2.0 * bs * x3), (15, 11, d + bc), (15, 12, d), (15, 13, -S2),
            (16, 9, 1.0), (16, 2, -1.0), (17, 10, 1.0), (17, 3, -1.0),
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
        for i0, j0, val in entries:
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
def add_diagonal(abT, src, idx, value):
    """``abT = src`` with ``value`` added to the diagonal entries ``idx`` (band positions)."""
    n = src.shape[0]
    for j in range(n):
        for r in range(LDAB):
            abT[j, r] = src[j, r]
    for i in idx:
        abT[i, KV] += value


@njit(cache=True, nogil=True)
def band_blocks(abT, perm, diag, lower):
    """The node blocks of the assembled (unfactorised) band matrix ``abT`` (band ordering ``perm``: band
    position of natural unknown ``i``): ``diag[j] = A[node j, node j]`` ``(N, 9, 9)`` and ``lower[j - 1] =
    A[node j, node j - 1]`` ``(N - 1, 9, 9)``, in natural ordering (the certificate's block-tridiagonal form)."""
    N = diag.shape[0]
    for j in range(N):
        for a in range(NX):
            ra = perm[NX * j + a]
            for b in range(NX):
                cb = perm[NX * j + b]
                off = ra - cb
                diag[j, a, b] = abT[cb, KV + off] if -KU <= off <= KL else 0.0
            if j > 0:
                for b in range(NX):
                    cb = perm[NX * (j - 1) + b]
                    off = ra - cb
                    lower[j - 1, a, b] = abT[cb, KV + off] if -KU <= off <= KL else 0.0


@njit(cache=True, nogil=True)
def band_lu(abT, piv):
    """LU factorisation with partial pivoting of the band matrix in ``abT``, in place (LAPACK ``dgbtf2``).

    Returns 0, or ``j + 1`` when ``U[j, j]`` is exactly zero (the matrix is singular; as LAPACK's ``info``),
    or ``-1`` when a non-finite pivot appeared.

    The storage is addressed through its flat view with unsigned indices: entry ``(i, c)`` of the band matrix
    is ``flat[c (LDAB - 1) + KV + i]``, and the ``KL`` entries below it in column ``c`` follow it.  Numba
    checks a signed index for wrap-around on every access; with unsigned ones it does not, which makes the
    factorisation about 1.5x faster (the same operations in the same order, so the same floats).  The rank-1
    update of a full column runs in vector registers (:func:`_sub_scaled`, again the same floats): another 1.4x.
    """
    n = abT.shape[0]
    flat = abT.reshape(-1)
    step = np.uint64(LDAB - 1)  # from entry (i, c) to (i, c + 1)
    ju = 0
    info = 0
    lv = np.empty(KL)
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
                for c in range(j, ju + 1):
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
                    if km == KL:
                        for c in range(j + 1, ju + 1):
                            f = flat[q]
                            if f != 0.0:
                                _sub_scaled_kl(flat, q + np.uint64(1), lv, 0, f)
                            q += step
                    else:
                        for c in range(j + 1, ju + 1):
                            f = flat[q]
                            if f != 0.0:
                                for i in range(km):
                                    flat[q + np.uint64(1 + i)] -= lv[i] * f
                            q += step
        elif info == 0:
            info = j + 1
    return info


@njit(cache=True, nogil=True)
def band_solve(lu, piv, b):
    """Solve ``A x = b`` in place with the factorisation of :func:`band_lu` (LAPACK ``dgbtrs``, no transpose).

    The arithmetic of ``dgbtrs`` in its order (the same floats); each substitution carries the entry it needs
    next in a local variable instead of reading it back from the vector update that just wrote it, which
    shortens the chain of dependent operations from one entry to the next.  Indices are unsigned, as in
    :func:`band_lu` (no wrap-around checks).  (Vector registers, as in :func:`band_lu`, do not make it faster:
    each substitution waits for the one before.)
    """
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


@njit(cache=True, nogil=True)
def band_matvec(abT, x, y):
    """``y = A x`` for the (unfactorised) band matrix ``abT`` (band ordering)."""
    n = abT.shape[0]
    for i in range(n):
        y[i] = 0.0
    for j in range(n):
        xj = x[j]
        if xj != 0.0:
            for i in range(max(0, j - KU), min(n, j + KL + 1)):
                y[i] += abT[j, KV + i - j] * xj



@njit(cache=True, nogil=True)
def _scale(U, X0, invh):
    """``1 + max_k |u_k|`` (the residual scale of the convergence test)."""
    N = U.shape[0]
    m = abs(U[0, 4] - X0[4])
    for k in range(1, N):
        v = abs(U[k, 4] - U[k - 1, 4])
        if v > m:
            m = v
    return 1.0 + m * invh


@njit(cache=True, nogil=True)
def _solve_natural(lu, piv, perm, R, d):
    """``d = -J^{-1} R`` in natural ordering with the band LU (band position of unknown i is ``perm[i]``)."""
    n = lu.shape[0]
    b = np.empty(n)
    Rf = R.ravel()
    for i in range(n):
        b[perm[i]] = -Rf[i]
    band_solve(lu, piv, b)
    df = d.ravel()
    for i in range(n):
        df[i] = b[perm[i]]


@njit(cache=True, nogil=True)
def _norm2(d):
    s = 0.0
    for v in d.ravel():
        s += v * v
    return math.sqrt(s)


@njit(cache=True, nogil=True)
def _diff_norm2(a, b, c):
    """``||a - c b||_2``."""
    s = 0.0
    af = a.ravel()
    bf = b.ravel()
    for i in range(af.shape[0]):
        v = af[i] - c * bf[i]
        s += v * v
    return math.sqrt(s)


@njit(cache=True, nogil=True)
def damped_newton(U, X0, cf, fixed, target, pos, perm, tol, max_iter, min_step, chord_contraction, chord_ratio,
                  hist, steps):
    """The damped Newton loop of :mod:`expert.newton` (``damped_newton`` of ``tests/expert/newton_reference.py``)
    on the system (38)-(39), entirely compiled (the warm-start path): Deuflhard's affine-covariant damping (the
    natural monotonicity test on the simplified Newton correction, NLEQ-ERR) with chord steps.

    ``U`` ``(N, 9)`` is the start and is overwritten by the last iterate.  ``hist`` / ``steps`` receive the
    residual history and the accepted step lengths.  Returns ``(status, iterations, chord_steps, n_hist,
    residual_norm, why)``: status as in :mod:`expert.newton`; ``why`` explains a SINGULAR status (0: non-finite
    residual at the start, 1: zero pivot, 2: non-finite Jacobian, 3: non-finite direction).
    """
    N = U.shape[0]
    n = NX * N
    invh = 1.0 / cf[5]
    R = np.empty((N, NX))
    Rt = np.empty((N, NX))
    Ut = np.empty((N, NX))
    d = np.empty((N, NX))
    db = np.empty((N, NX))
    db_prev = np.empty((N, NX))
    lu = np.empty((n, LDAB))
    piv = np.empty(n, dtype=np.int64)
    cap = hist.shape[0]
    rn, _, _ = residual(U, X0, cf, fixed, target, R)
    hist[0] = rn
    nh = 1
    ns = 0
    n_chord = 0
    it = 0
    have_prev = False
    nd_prev = 0.0
    ndb_prev = 0.0
    lam_prev = 1.0
    if not math.isfinite(rn):
        return 3, 0, 0, nh, rn, 0
    while True:
        if rn <= tol * _scale(U, X0, invh):
            return 0, it, n_chord, nh, rn, -1
        if it == max_iter or nh >= cap:
            return 1, it, n_chord, nh, rn, -1
        it += 1
        assemble(U, X0, cf, fixed, pos, lu)
        info = band_lu(lu, piv)
        if info != 0:
            return 3, it - 1, n_chord, nh, rn, 1 if info > 0 else 2
        _solve_natural(lu, piv, perm, R, d)
        nd = _norm2(d)
        if not math.isfinite(nd):
            return 3, it - 1, n_chord, nh, rn, 3
        lam = 1.0
        if have_prev:  # predicted step length (Deuflhard's a-priori estimate)
            den = _diff_norm2(db_prev, d, 1.0) * nd
            if den > 0.0:
                lam = min(1.0, nd_prev * ndb_prev / den * lam_prev)
        reduced = False
        theta = 0.0
        while True:
            if lam < min_step:
                return 2, it, n_chord, nh, rn, -1
            for k in range(N):
                for c in range(NX):
                    Ut[k, c] = U[k, c] + lam * d[k, c]
            rt, _, _ = residual(Ut, X0, cf, fixed, target, Rt)
            ndb = math.inf
            if math.isfinite(rt):
                _solve_natural(lu, piv, perm, Rt, db)
                ndb = _norm2(db)
            if not math.isfinite(ndb):
                lam *= 0.1
                reduced = True
                continue
            theta = ndb / nd
            den = _diff_norm2(db, d, 1.0 - lam)
            mu = 0.5 * nd * lam * lam / den if den > 0.0 else math.inf
            if theta >= 1.0:  # natural monotonicity test failed: a-posteriori estimate
                lam = min(mu, 0.5 * lam)
                reduced = True
                continue
            lam_new = min(1.0, mu)
            if lam < 1.0 and not reduced and lam_new >= 4.0 * lam:
                lam = lam_new
                continue
            break
        U[:, :] = Ut
        R[:, :] = Rt
        rn = rt
        hist[nh] = rn
        nh += 1
        steps[ns] = lam
        ns += 1
        have_prev = True
        nd_prev = nd
        ndb_prev = ndb
        lam_prev = lam
        db_prev[:, :] = db
        if lam == 1.0 and theta <= chord_contraction:
            # chord steps: db is the simplified Newton correction at the new iterate (the same factorisation)
            while rn > tol * _scale(U, X0, invh) and nh < cap:
                for k in range(N):
                    for c in range(NX):
                        Ut[k, c] = U[k, c] + db[k, c]
                rt, _, _ = residual(Ut, X0, cf, fixed, target, Rt)
                if not rt <= chord_ratio * rn:  # also for NaN
                    break
                U[:, :] = Ut
                R[:, :] = Rt
                rn = rt
                hist[nh] = rn
                nh += 1
                steps[ns] = 1.0
                ns += 1
                n_chord += 1
                have_prev = False  # the a-priori estimate needs the correction of a Newton step
                if rn <= tol * _scale(U, X0, invh):
                    break  # converged: the next correction would not be used (the loop's head returns)
                _solve_natural(lu, piv, perm, R, db)


# -- globalised Newton (expert.globalization.regularized_newton, compiled) ------------------------------------

@njit(cache=True, nogil=True)
def _gd(U, X0, d, invh):
    """``dJ/dU . d`` (only the X5 column of the gradient is non-zero: ``2 u_k - 2 u_(k+1)``)."""
    N = U.shape[0]
    s = 0.0
    prev = X0[4]
    for k in range(N):
        u = (U[k, 4] - prev) * invh
        g = 2.0 * u
        if k + 1 < N:
            g -= 2.0 * (U[k + 1, 4] - U[k, 4]) * invh
        s += g * d[k, 4]
        prev = U[k, 4]
    return s


@njit(cache=True, nogil=True)
def regularized_newton(U, X0, cf, fixed, target, pos, perm, pidx, pmask, tol, max_iter, min_step, kappa, delta0,
                       delta_max, armijo, consts, hist, steps, fa, fb, state, resume):
    """``regularized_newton_reference`` (``tests/expert/globalization_reference.py``) entirely compiled: the same
    iteration (regularised direction, filter line search, restoration, least-squares multiplier resets) with the
    same constants (``consts``: GAMMA_THETA, GAMMA_PHI, DELTA_SWITCH, S_THETA, S_PHI, THETA_MAX_FACT, FULL_STEP_DECREASE,
    DELTA_INC, DELTA_DEC, RESTORE_DELTA, MAX_RESTORE, DUAL_RESET, DIVERGED, MAX_DUAL_RESETS).

    ``U`` ``(N, 9)`` (fixed components of node N already imposed) is overwritten by the last iterate; ``pidx``
    are the primal unknowns (natural indices), ``pmask`` their 0/1 mask; ``hist`` / ``steps`` (length
    ``max_iter + 1``) receive the residual history and step lengths; ``fa`` / ``fb`` (length ``max_iter + 2``)
    hold the filter and ``state`` (8) the loop's counters between calls.  Returns ``(status, iterations,
    n_hist, residual_norm, why, n_resets)``: status as in :mod:`expert.newton`, or 4 (reset the multipliers)
    when the multipliers ran away: the caller then replaces the multipliers of ``U`` by their least-squares
    values (:func:`expert.globalization.least_squares_multipliers`, a rare step left in Python so that the
    iterates equal the reference's) and calls again with ``resume=1`` and the same buffers, which finishes
    that iteration and continues.  ``why`` = 0 non-finite start, 1 no regularisation passed the curvature
    test, 2 no step accepted, 3 diverged, -1 otherwise.
    """
    g_theta, g_phi, d_switch, s_theta, s_phi, theta_max_fact, full_dec = (
        consts[0], consts[1], consts[2], consts[3], consts[4], consts[5], consts[6])
    d_inc, d_dec, restore_delta = consts[7], consts[8], consts[9]
    max_restore, dual_reset, diverged, max_resets = int(consts[10]), consts[11], consts[12], int(consts[13])
    N = U.shape[0]
    n = NX * N
    invh = 1.0 / cf[5]
    R = np.empty((N, NX))
    Rt = np.empty((N, NX))
    Ut = np.empty((N, NX))
    d = np.empty((N, NX))
    ab = np.empty((n, LDAB))
    lu = np.empty((n, LDAB))
    piv = np.empty(n, dtype=np.int64)
    b = np.empty(n)
    y = np.empty(n)
    bidx = np.empty(pidx.shape[0], dtype=np.int64)
    for i in range(pidx.shape[0]):
        bidx[i] = perm[pidx[i]]
    if resume == 0:
        nf = 0  # filter entries (fa, fb) = (theta, J); at most one new entry per iteration
        n_restore = 0
        n_resets = 0
        delta_last = 0.0
        rn, theta, phi = residual(U, X0, cf, fixed, target, R)
        hist[0] = rn
        nh = 1
        if not math.isfinite(rn):
            return 3, 0, nh, rn, 0, n_resets
        theta_max = theta_max_fact * max(1.0, theta)
        it = 0
        t = 1.0
        pending = False
    else:  # after a multiplier reset: finish the iteration that triggered it
        it, nh, nf, n_restore, n_resets = int(state[0]), int(state[1]), int(state[2]), int(state[3]), int(state[4])
        delta_last, theta_max, t = state[5], state[6], state[7]
        rn, theta, phi = residual(U, X0, cf, fixed, target, R)
        pending = True
    while True:
        if pending:
            hist[nh] = rn
            steps[nh - 1] = t
            nh += 1
            it += 1
            pending = False
            if not rn <= diverged * (1.0 + hist[0]):
                return 2, it, nh, rn, 3, n_resets
        if rn <= tol * _scale(U, X0, invh):
            return 0, it, nh, rn, -1, n_resets
        if it == max_iter:
            return 1, it, nh, rn, -1, n_resets
        # -- regularised direction: the smallest delta whose step passes the curvature test --
        assemble(U, X0, cf, fixed, pos, ab)
        delta = 0.0
        found = False
        while True:
            if delta != 0.0:
                add_diagonal(lu, ab, bidx, delta)
            else:
                lu[:, :] = ab
            ok = band_lu(lu, piv) == 0
            if ok:
                _solve_natural(lu, piv, perm, R, d)
                df = d.ravel()
                for i in range(n):
                    if not math.isfinite(df[i]):
                        ok = False
                        break
            if ok:
                df = d.ravel()
                dd = 0.0
                for i in range(n):
                    v = df[i] * pmask[i]
                    b[perm[i]] = v
                    dd += v * v
                band_matvec(ab, b, y)
                curv = 0.0
                for i in range(n):
                    curv += df[i] * pmask[i] * y[perm[i]]
                curv += delta * dd
                if curv >= kappa * dd:
                    if delta > 0.0:
                        delta_last = delta
                    found = True
                    break
            delta = max(delta0, d_dec * delta_last) if delta == 0.0 else d_inc * delta
            if delta > delta_max:
                break
        if not found:
            return 3, it, nh, rn, 1, n_resets
        # -- filter line search --
        gd = _gd(U, X0, d, invh)
        t = 1.0
        accepted = False
        rt = math.nan
        thetat = math.nan
        phit = math.nan
        while t >= min_step:
            for k in range(N):
                for c in range(NX):
                    Ut[k, c] = U[k, c] + t * d[k, c]
            rt, thetat, phit = residual(Ut, X0, cf, fixed, target, Rt)
            if math.isfinite(rt):
                if t == 1.0 and delta == 0.0 and rt <= full_dec * rn:
                    accepted = True
                    break
                acc = thetat <= theta_max
                if acc:
                    for q in range(nf):
                        if thetat >= fa[q] and phit >= fb[q]:
                            acc = False
                            break
                if acc:
                    ftype = gd < 0.0 and t * (-gd) ** s_phi > d_switch * theta ** s_theta
                    if ftype:
                        ok = phit <= phi + armijo * t * gd
                    else:
                        ok = thetat <= (1.0 - g_theta) * theta or phit <= phi - g_phi * theta
                    if ok:
                        if not ftype:
                            fa[nf] = (1.0 - g_theta) * theta
                            fb[nf] = phi - g_phi * theta
                            nf += 1
                        accepted = True
                        break
            t *= 0.5
        # -- restoration: (nearly) minimum-norm step onto the linearised constraints --
        if not accepted and n_restore < max_restore and theta > 0.0:
            n_restore += 1
            dmax = 0.0
            for i in range(bidx.shape[0]):
                v = abs(ab[bidx[i], KV])
                if not v <= dmax:
                    dmax = v
            add_diagonal(lu, ab, bidx, restore_delta * (1.0 + dmax))
            if band_lu(lu, piv) == 0:
                _solve_natural(lu, piv, perm, R, d)
            else:
                d[:, :] = 0.0
            t = 1.0
            while t >= min_step:
                for k in range(N):
                    for c in range(NX):
                        Ut[k, c] = U[k, c] + t * d[k, c]
                rt, thetat, phit = residual(Ut, X0, cf, fixed, target, Rt)
                if math.isfinite(thetat) and thetat <= (1.0 - g_theta) * theta:
                    if math.isfinite(rt):
                        keep = 0
                        for q in range(nf):
                            if fa[q] < thetat:
                                fa[keep] = fa[q]
                                fb[keep] = fb[q]
                                keep += 1
                        nf = keep
                        accepted = True
                    break
                t *= 0.5
        if not accepted:
            return 2, it + 1, nh, rn, 2, n_resets
        U[:, :] = Ut
        R[:, :] = Rt
        rn = rt
        theta = thetat
        phi = phit
        pending = True
        if rn > dual_reset * (1.0 + hist[0]) and n_resets < max_resets:
            n_resets += 1
            state[0], state[1], state[2], state[3], state[4] = it, nh, nf, n_restore, n_resets
            state[5], state[6], state[7] = delta_last, theta_max, t
            return 4, it, nh, rn, -1, n_resets


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel by calling it once on a tiny system."""
    N = 2
    U = np.zeros((N, NX))
    X0 = np.zeros(NX)
    cf = pack(3.5, 0.5, 1.25, 1.0, 0.0, 0.5)
    fixed = np.zeros(NX, dtype=np.int64)
    fixed[:4] = 1
    pos = np.arange(NX, dtype=np.int64)
    pos.setflags(write=False)  # as Workspace passes it (read-only arrays are a distinct numba type)
    R = np.empty((N, NX))
    residual(U, X0, cf, fixed, np.zeros(NX), R)
    abT = np.zeros((NX * N, LDAB))
    assemble(U, X0, cf, fixed, pos, abT)
    lu = np.zeros_like(abT)
    add_diagonal(lu, abT, np.arange(NX * N, dtype=np.int64), 1.0)
    piv = np.zeros(NX * N, dtype=np.int64)
    band_lu(lu, piv)
    b = np.ones(NX * N)
    band_solve(lu, piv, b)
    band_matvec(abT, b, np.empty(NX * N))
    perm = np.arange(NX * N, dtype=np.int64)
    perm.setflags(write=False)
    damped_newton(U, X0, cf, fixed, np.zeros(NX), pos, perm, 1e-9, 2, 1e-8, 0.5, 0.1, np.zeros(8), np.zeros(8))
    pidx = np.arange(5, dtype=np.int64)
    consts = np.array([1e-5, 1e-5, 1.0, 1.1, 2.3, 1e4, 0.9, 8.0, 0.25, 1e6, 50.0, 1e8, 1e14, 3.0])
    for resume in (0, 1):
        regularized_newton(U, X0, cf, fixed, np.zeros(NX), pos, perm, pidx, np.ones(NX * N), 1e-9, 2, 1e-10, 1e-8,
                           1e-3, 1e12, 1e-4, consts, np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(4), np.zeros(8),
                           resume)


# -- warm starts and solutions (the Python-side bookkeeping of a warm re-solve, compiled) -----------------------

@njit(cache=True, nogil=True)
def start_unknowns(X, fixed, target):
    """The unknowns ``U`` ``(N, 9)`` of a start ``X`` ``(N + 1, 9)`` (nodes 1..N, a new array) with the fixed
    components of node N set to their ``target`` values (``expert.discretization.Workspace.start``)."""
    N = X.shape[0] - 1
    U = np.empty((N, NX))
    for k in range(N):
        for c in range(NX):
            U[k, c] = X[k + 1, c]
    for c in range(NX):
        if fixed[c]:
            U[N - 1, c] = target[c]
    return U


@njit(cache=True, nogil=True)
def warm_nodes(x, u, lam, r, x0, fixed4, xf, h):
    """Node values ``(N + 1, 9)`` of a warm start on the guess's own grid (``expert.initial.warm_start``): states
    ``x`` ``(N+1, 4)``, torques ``u`` ``(N,)``, multipliers ``lam`` ``(N, 4)`` of a solution of horizon ``r`` times
    the problem's, time-scaled (velocities ``* r``, torques and multipliers ``* r**2``) and blended linearly in
    normalised time onto the problem's initial state ``x0`` and its fixed target components (``fixed4``, values
    ``xf``); the integrated columns as in ``expert.discretization.nodes_from_trajectory``."""
    N = u.shape[0]
    X = np.zeros((N + 1, NX))
    d0 = np.empty(4)
    df = np.zeros(4)
    for i in range(4):
        sc = r if i >= 2 else 1.0
        d0[i] = x0[i] - x[0, i] * sc
        if fixed4[i]:
            df[i] = xf[i] - x[N, i] * sc
    for k in range(N + 1):
        s = k / N
        for i in range(4):
            sc = r if i >= 2 else 1.0
            X[k, i] = x[k, i] * sc + (1.0 - s) * d0[i] + s * df[i]
    for k in range(N):  # (v r) r, as numpy's u * r * r: the same floats as the uncompiled warm start
        X[k + 1, 4] = X[k, 4] + h * (u[k] * r * r)
        for i in range(4):
            X[k + 1, 5 + i] = X[k, 5 + i] + h * (lam[k, i] * r * r)
    return X


@njit(cache=True, nogil=True)
def node_trajectory(U, X0, h):
    """From the unknowns ``U`` ``(N, 9)``: all node values ``(N + 1, 9)``, states ``(N + 1, 4)``, torques ``(N,)``,
    multipliers ``(N, 4)`` (``expert.discretization.trajectory_from_nodes``) and the energy ``sum_k h u_k^2``."""
    N = U.shape[0]
    X = np.empty((N + 1, NX))
    X[0, :] = X0
    X[1:, :] = U
    x = X[:, :4].copy()
    u = np.empty(N)
    lam = np.empty((N, 4))
    J = 0.0
    for k in range(N):
        u[k] = (X[k + 1, 4] - X[k, 4]) / h
        J += h * u[k] * u[k]
        for i in range(4):
            lam[k, i] = (X[k + 1, 5 + i] - X[k, 5 + i]) / h
    return X, x, u, lam, J


@njit(cache=True, nogil=True)
def energy(U, X0, h):
    """``J = sum_k h u_k^2`` with ``u_k = (X5_{k+1} - X5_k) / h`` at the unknowns ``U`` ``(N, 9)``."""
    s = 0.0
    prev = X0[4]
    for k in range(U.shape[0]):
        d = U[k, 4] - prev
        s += d * d
        prev = U[k, 4]
    return s / h
