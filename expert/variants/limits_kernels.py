"""The discrete system of the torque-limits variant (11 components per node), compiled: its residual and its
Jacobian in band storage.

The Newton loop of :mod:`expert.variants.limits` spends its iterations here.  The formulas are those of
:func:`expert.variants.limits.residual` and :func:`expert.variants.limits.jacobian_blocks` (the NumPy reference,
built on :mod:`expert.core.formulation`), written out per interval as :mod:`expert.core.system` writes those of
the 9-component system; ``tests/expert/test_limits.py`` checks both kernels against the reference.  Shapes are
the caller's to check; non-finite inputs propagate to non-finite outputs.

| name | meaning |
|------|---------|
| ``U`` | ``(N, 11)`` unknown node values ``X_1 .. X_N`` |
| ``X0`` | ``(11,)`` node 0 |
| ``cf`` | ``(6,)`` float64: ``alpha, beta, delta, S1, S2, h`` (:func:`expert.core.system.pack`) |
| ``lim`` | ``(2,)`` float64: ``u_max, mu`` |
| ``fixed`` | ``(11,)`` int64 0/1: components imposed at node N (their rows are ``U_N,i - target_i``) |
| ``pos`` | ``(11,)`` int64: position of each component inside a node's block (``expert.variants.limits._ORDER``) |
| ``abT`` | ``(11 N, ldab)``: the band storage of :mod:`expert.core.band` in that ordering |
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from expert.core.system import fixed_rows_and_max

__all__ = ["NL", "residual", "assemble"]

NL = 11
"""Components per node (X1..X11)."""


@njit(cache=True, nogil=True)
def _gradient(z, cf, lim, g):
    """dG_lim/dz at the 22-vector ``z`` into ``g`` (:func:`expert.variants.limits.gradient`)."""
    a, b, d, S1, S2 = cf[0], cf[1], cf[2], cf[3], cf[4]
    umax, mu = lim[0], lim[1]
    x2, x3, x4 = z[1], z[2], z[3]
    v1, v2, v3, v4, u = z[11], z[12], z[13], z[14], z[15]
    l1, l2, l3, l4, nu, s = z[16], z[17], z[18], z[19], z[20], z[21]
    co = math.cos(x2)
    sn = math.sin(x2)
    bs = b * sn
    bc = b * co
    q = 2.0 * x3 * x4 + x4 * x4
    b11 = a + 2.0 * bc
    b12 = d + bc
    for i in range(2 * NL):
        g[i] = 0.0
    g[1] = l1 * (-2.0 * bs * v3 - bs * v4 - bc * q) + l2 * (-bs * v3 + bc * x3 * x3)
    g[2] = l1 * (-2.0 * bs * x4) + l2 * (2.0 * bs * x3) - l3
    g[3] = l1 * (-2.0 * bs * (x3 + x4)) - l4
    g[11] = l3
    g[12] = l4
    g[13] = l1 * b11 + l2 * b12
    g[14] = l1 * b12 + l2 * d
    g[15] = 2.0 * u - S1 * l1 - S2 * l2 + 2.0 * nu * u
    g[16] = b11 * v3 + b12 * v4 - bs * q - S1 * u
    g[17] = b12 * v3 + d * v4 + bs * x3 * x3 - S2 * u
    g[18] = v1 - x3
    g[19] = v2 - x4
    g[20] = u * u - umax * umax + s * s
    g[21] = 2.0 * nu * s - (2.0 * mu / s if mu != 0.0 else 0.0)


@njit(cache=True, nogil=True)
def _hessian(z, cf, lim, H):
    """d^2 G_lim/dz^2 at the 22-vector ``z`` into ``H`` (22, 22) (:func:`expert.variants.limits.hessian`)."""
    b, d, S1, S2 = cf[1], cf[2], cf[3], cf[4]
    mu = lim[1]
    x2, x3, x4 = z[1], z[2], z[3]
    v3, v4, u = z[13], z[14], z[15]
    l1, l2, nu, s = z[16], z[17], z[20], z[21]
    co = math.cos(x2)
    sn = math.sin(x2)
    bs = b * sn
    bc = b * co
    q = 2.0 * x3 * x4 + x4 * x4
    for i in range(2 * NL):
        for j in range(2 * NL):
            H[i, j] = 0.0
    H[1, 1] = l1 * (-2.0 * bc * v3 - bc * v4 + bs * q) + l2 * (-bc * v3 - bs * x3 * x3)
    H[1, 2] = l1 * (-2.0 * bc * x4) + l2 * (2.0 * bc * x3)
    H[1, 3] = l1 * (-2.0 * bc * (x3 + x4))
    H[1, 13] = l1 * (-2.0 * bs) + l2 * (-bs)
    H[1, 14] = l1 * (-bs)
    H[2, 2] = l2 * (2.0 * bs)
    H[2, 3] = l1 * (-2.0 * bs)
    H[3, 3] = l1 * (-2.0 * bs)
    H[15, 15] = 2.0 + 2.0 * nu
    H[16, 1] = -2.0 * bs * v3 - bs * v4 - bc * q
    H[16, 2] = -2.0 * bs * x4
    H[16, 3] = -2.0 * bs * (x3 + x4)
    H[16, 13] = cf[0] + 2.0 * bc
    H[16, 14] = d + bc
    H[16, 15] = -S1
    H[17, 1] = -bs * v3 + bc * x3 * x3
    H[17, 2] = 2.0 * bs * x3
    H[17, 13] = d + bc
    H[17, 14] = d
    H[17, 15] = -S2
    H[18, 11] = 1.0
    H[18, 2] = -1.0
    H[19, 12] = 1.0
    H[19, 3] = -1.0
    H[15, 20] = 2.0 * u
    H[20, 21] = 2.0 * s
    H[21, 21] = 2.0 * nu + (2.0 * mu / (s * s) if mu != 0.0 else 0.0)
    for i in range(2 * NL):
        for j in range(i):
            v = H[i, j] + H[j, i]  # one of each symmetric pair is set
            H[i, j] = v
            H[j, i] = v


@njit(cache=True, nogil=True)
def _point(U, X0, k, invh, z):
    """The midpoint values and slopes of interval ``k`` (nodes ``k``, ``k + 1``) into ``z``."""
    for c in range(NL):
        p = X0[c] if k == 0 else U[k - 1, c]
        z[c] = 0.5 * (p + U[k, c])
        z[NL + c] = (U[k, c] - p) * invh


@njit(cache=True, nogil=True)
def residual(U, X0, cf, lim, fixed, target, R):
    """R ``(N, 11)`` at ``U`` into ``R`` (:func:`expert.variants.limits.residual`); returns ``max |R|``."""
    h = cf[5]
    invh = 1.0 / h
    hh = 0.5 * h
    N = U.shape[0]
    z = np.empty(2 * NL)
    g = np.empty(2 * NL)
    for j in range(N):
        for c in range(NL):
            R[j, c] = 0.0
    for k in range(N):
        _point(U, X0, k, invh, z)
        _gradient(z, cf, lim, g)
        for c in range(NL):
            half = hh * g[c]
            R[k, c] += half + g[NL + c]
            if k > 0:
                R[k - 1, c] += half - g[NL + c]
    return fixed_rows_and_max(U, fixed, target, R)


@njit(cache=True, nogil=True)
def assemble(U, X0, cf, lim, fixed, pos, kl, kv, abT):
    """dR/dU at ``U`` into the band storage ``abT`` (component ``c`` of a node at position ``pos[c]`` of its block,
    ``kl`` sub-diagonals, the main diagonal in column ``kv``): interval ``k`` adds ``h P^T H_k P`` with ``P = [[I/2, I/2], [-I/h, I/h]]``
    (:func:`expert.variants.limits.jacobian_blocks`); the rows of the fixed components of node N are unit rows."""
    h = cf[5]
    invh = 1.0 / h
    N = U.shape[0]
    n = NL
    for r in range(abT.shape[0]):
        for c in range(abT.shape[1]):
            abT[r, c] = 0.0
    z = np.empty(2 * n)
    H = np.empty((2 * n, 2 * n))
    out = 0
    for k in range(N):
        _point(U, X0, k, invh, z)
        _hessian(z, cf, lim, H)
        rb = n * k  # node k + 1 = U row k
        ra = n * (k - 1)  # node k = U row k - 1 (node 0 is known)
        for i in range(n):
            pi = pos[i]
            for j in range(n):
                pj = pos[j]
                A = 0.25 * h * H[i, j]
                B = 0.5 * H[i, n + j]
                Bt = 0.5 * H[n + i, j]
                C = H[n + i, n + j] * invh
                if A == 0.0 and B == 0.0 and Bt == 0.0 and C == 0.0:
                    continue  # outside the pattern (and outside the band of the ordering)
                if abs(pi - pj) > kl or n + pj - pi > kl:  # the offsets written below
                    out = -1  # an entry the band cannot hold: the ordering does not fit the pattern
                    continue
                abT[rb + pj, kv + pi - pj] += A + B + Bt + C  # (b_i, b_j)
                if k > 0:
                    Lab = A + B - Bt - C  # d^2 L_k / da_i db_j
                    abT[ra + pj, kv + pi - pj] += A - B - Bt + C  # (a_i, a_j)
                    abT[rb + pj, kv + (ra + pi) - (rb + pj)] += Lab  # (a_i, b_j)
                    abT[ra + pi, kv + (rb + pj) - (ra + pi)] += Lab  # (b_j, a_i)
    last = n * (N - 1)
    for c in range(n):
        if fixed[c]:
            r = last + pos[c]
            for col in range(max(0, r - kl), min(n * N, r + kl + 1)):
                abT[col, kv + r - col] = 0.0
            abT[r, kv] = 1.0
    return out
