"""Second-order certificate: is a stationary point of the discrete system (38)-(39) a strict local minimum?

## The discrete problem as a constrained minimisation

The residual R of :mod:`expert.core.discretization` is the gradient of the discrete functional
``I_h = sum_k h G(z_k)``.  ``G = u^2 + lam . c`` is linear in the multipliers, so with the primal unknowns
``p`` (x1..x4 and X5 at the nodes 1..N, minus the fixed final components) and the interval multipliers
``mu_k = X^d_{k+1} - X^d_k = h lam_k`` (``X^d`` = X6..X9, ``X^d_0 = 0``)

    I_h(p, X^d) = L(p, mu) = J(p) + sum_{k=0}^{N-1} mu_k . c_k(p),     J = sum_k h u_k^2,

the Lagrangian of  ``min_p J(p)  s.t.  c_k(p) = 0`` (``4 N`` constraints: the implicit-midpoint dynamics of
every interval).  A stationary point of (38)-(39) is a KKT point of that problem.

## The test

The second-order sufficient condition (a strict local minimum when ``A = dc/dp`` has full row rank and the
Hessian of L is positive definite on ``ker A``) is an inertia test on the KKT matrix
``K = [[W, A^T], [A, 0]]``, ``W = d^2 L / dp^2``: it holds iff

    inertia(K) = (n_p, 4 N, 0)          (positive, negative, zero eigenvalues)

(Gould 1985; Nocedal & Wright, Thm 16.3).  More negative eigenvalues than constraints (and none zero) means a
direction of negative curvature on the constraint set: the point is a saddle or a maximum, **not** a local
minimum (the second-order necessary condition fails; ``K`` nonsingular implies full-rank ``A``).  A zero
eigenvalue leaves the question open (``local_minimum = None``).

The matrix used is the Hessian of ``I_h`` in the solver's own unknowns ``(p, X^d)``: the Jacobian dR/dU of
:func:`expert.core.discretization.blocks` with the rows **and** columns of the fixed final components deleted
(their rows in dR/dU are unit rows; eliminating them is the same as treating those values as constants).
It is ``T^T K T`` with ``T = diag(I, D)`` and ``mu = D X^d`` (``D`` unit lower bidiagonal per component, so
invertible), a congruence: by Sylvester's law of inertia it has the inertia of ``K``.  The tests check this
against a KKT matrix built from scratch in the ``(p, mu)`` form.

## O(N) computation

The matrix is symmetric block tridiagonal with 9x9 blocks.  The block
LDL^T recursion ``S_1 = D_1``, ``S_{k+1} = D_{k+1} - L_k S_k^{-1} L_k^T`` gives, by Haynsworth's inertia
additivity, ``inertia = sum_k inertia(S_k)`` whenever every ``S_k`` is nonsingular.  For every node the
18x18 matrix ``[[S_k, L_k^T], [L_k, D_{k+1}]]`` is eliminated in its leading block by an LDL^T with
Bunch-Kaufman pivoting (1x1 and 2x2 pivots, interchanges inside the block), which gives the inertia of
``S_k`` (Sylvester) and leaves ``S_{k+1}`` in the trailing block.  A pivot whose eigenvalue is below
``pivot_rtol`` times the largest entry of ``S_k`` sends the computation to the dense fallback
(``scipy.linalg.eigh`` of the whole matrix; also used for ``N <= dense_below``).
``Certificate.method`` says which one ran.  The matrix is first equilibrated by a symmetric Ruiz scaling (a
diagonal congruence, inertia unchanged): its entries range from ``h/4`` to ``1/h`` times the problem's
scales, so unscaled pivot blocks have far smaller eigenvalue ratios than scaled ones, already at small N.
The elimination and the scaling are compiled (numba); what a certificate costs beside a warm and a cold solve:
``results/certificate_cost.md`` (``benchmarks/certificate_cost.py``).

To keep all blocks 9x9 the fixed final components are not deleted but replaced by unit rows and columns,
which adds exactly ``n_fixed`` positive eigenvalues (a direct sum with an identity); they are subtracted.

## Large N: no dense fallback above ``DENSE_MAX_N``

The dense fallback costs O(N^3) time and O(N^2) memory (the 9N x 9N matrix), so it runs only for
``N <= dense_max_n`` (:data:`DENSE_MAX_N` = 128).  The pivots of the equilibrated matrix shrink with the step:
the smallest pivot ratio falls like h to h^2 as N grows, so a fixed ``pivot_rtol`` would call every large-N
solution "nearly singular" and send it to the dense fallback.  Above ``dense_max_n`` the threshold therefore
scales as ``pivot_rtol (dense_max_n / N)^2`` (:func:`pivot_threshold`: continuous at ``dense_max_n``, never
below :data:`PIVOT_FLOOR`); ``benchmarks/expert_large_n.py --reference`` checks the block method's inertia there
against the signs of the eigenvalues of a banded eigenvalue computation, and measures the pivot ratios, times
and memory (``results/expert_large_n.md``).  A pivot below the threshold leaves the verdict undecided
(``local_minimum = None``, the message says why), so a certificate costs O(N) time and memory at every N.  (The
dense method's ``zero_rtol`` = 1e-11 is meant for the small N where it runs: it would call the smallest
eigenvalues of a large-N matrix zero.)
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
from numba import njit

from expert.core import discretization as dz
from expert.core.system import BAND
from expert.problem import Problem
from expert.solution import Solution

__all__ = [
    "Certificate",
    "certify",
    "with_certificate",
    "kkt_blocks",
    "equilibrate",
    "kkt_dense",
    "inertia_block_ldl",
    "inertia_dense",
    "pivot_threshold",
    "DENSE_MAX_N",
    "PIVOT_FLOOR",
]

NX = dz.NX
NC = 4
"""Constraints per interval (c1..c4)."""
DENSE_MAX_N = 128
"""The largest N at which :func:`certify` runs the dense eigendecomposition (module docstring: O(N^3) time and
O(N^2) memory; its cost at this N: ``results/expert_large_n.md``)."""
PIVOT_FLOOR = 1e-12
"""The block method's pivot threshold never falls below this (about 4500 times the unit roundoff)."""


def pivot_threshold(N: int, pivot_rtol: float = 1e-8, dense_max_n: int = DENSE_MAX_N) -> float:
    """The block LDL^T's pivot threshold at ``N``: ``pivot_rtol`` up to ``dense_max_n``, ``pivot_rtol
    (dense_max_n / N)^2`` above (the pivots shrink with the step; module docstring), at least
    ``min(pivot_rtol, PIVOT_FLOOR)``."""
    if N <= dense_max_n:
        return float(pivot_rtol)
    return max(pivot_rtol * (dense_max_n / N) ** 2, min(pivot_rtol, PIVOT_FLOOR))


class Certificate(NamedTuple):
    """Outcome of :func:`certify`.

    | field | meaning |
    |-------|---------|
    | ``local_minimum`` | ``True``: second-order sufficient condition holds (strict local minimum of the discrete problem); ``False``: more negative eigenvalues than constraints and none zero (a saddle or maximum); ``None``: undecided (a zero eigenvalue, or the point is not stationary) |
    | ``inertia`` | ``(n_pos, n_neg, n_zero)`` of the KKT matrix |
    | ``n_constraints`` | ``4 N`` (the dynamics c1..c4 on every interval) |
    | ``n_primal`` | primal unknowns ``5 N - n_fixed`` |
    | ``expected_neg`` | negative eigenvalues of a strict local minimum (= ``n_constraints``) |
    | ``method`` | ``"block-ldl"`` (O(N)), ``"dense-eigh"`` (fallback / small N), ``"none"`` (a failed Solution with a non-finite iterate) |
    | ``seconds`` | wall time of the certificate |
    | ``message`` | one line: the verdict and why |
    | ``residual_norm`` | ``||R||_inf`` at the point (stationarity) |
    | ``min_pivot`` | smallest pivot eigenvalue over the largest entry of its block (block-ldl), or ``min |eig| / max |eig|`` (dense) |
    """

    local_minimum: bool | None
    inertia: tuple[int, int, int]
    n_constraints: int
    n_primal: int
    expected_neg: int
    method: str
    seconds: float
    message: str
    residual_norm: float
    min_pivot: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (for ``Solution.info``; non-finite numbers as None)."""
        d = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self._asdict().items()}
        d["inertia"] = list(self.inertia)
        return d


# ----------------------------------------------------------------------------------------------------
def _unknowns(disc: dz.Discretization, point) -> tuple[np.ndarray, bool | None]:
    """``(U (N, 9), converged flag or None)`` from a Solution, node values ``(N + 1, 9)`` or unknowns."""
    if isinstance(point, Solution):
        if point.problem.N != disc.N:
            raise ValueError(f"the solution has N = {point.problem.N}, the discretisation N = {disc.N}")
        X = np.zeros((disc.N + 1, NX))
        X[:, :4] = point.x
        X[1:, 4] = np.cumsum(disc.h * np.asarray(point.u, dtype=np.float64))
        X[:, 5:] = point.multipliers
        return X[1:], bool(point.success) and bool(np.all(np.isfinite(X)))
    U = np.asarray(point, dtype=np.float64)
    if U.shape == (disc.N + 1, NX):
        U = U[1:]
    elif U.size == disc.N * NX:
        U = U.reshape(disc.N, NX)
    else:
        raise ValueError(f"U must have shape ({disc.N}, 9), ({disc.N + 1}, 9) or ({disc.N * NX},), got {U.shape}")
    if not np.all(np.isfinite(U)):
        raise ValueError("U contains NaN or inf")
    return U, None


def kkt_blocks(disc: dz.Discretization, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The KKT matrix at ``U`` as symmetric block-tridiagonal blocks ``(diag (N, 9, 9), lower (N-1, 9, 9))``
    (``lower[k]``: row node k + 2, column node k + 1).

    The rows and columns of the fixed final components are eliminated; to keep every block 9x9 they are
    replaced by unit rows and columns (``diag[-1]`` gets a 1 on their diagonal, nothing else), which adds
    exactly ``n_fixed`` positive eigenvalues (the matrix is the direct sum of the reduced one and an
    identity).  Unscaled; :func:`equilibrate` scales it."""
    diag, lower = np.empty((disc.N, NX, NX)), np.empty((max(disc.N - 1, 0), NX, NX))
    ws = dz.Workspace(disc)  # dR/dU by the Newton kernels' compiled assembly, read off as node blocks
    BAND.blocks(ws.jacobian(U).T, ws.perm, diag, lower)
    fixed = disc.fixed
    if fixed.any():
        diag[-1][fixed, :] = 0.0
        diag[-1][:, fixed] = 0.0
        diag[-1][fixed, fixed] = 1.0
        if disc.N > 1:
            lower[-1][fixed, :] = 0.0
    return diag, lower


def equilibrate(diag: np.ndarray, lower: np.ndarray, sweeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric Ruiz equilibration ``S M S`` (S positive diagonal: a congruence, inertia unchanged), which
    brings the largest entry of every row near 1.  Unscaled the matrix mixes entries of size h/4 and 1/h and
    the multiplier rows (the pivot blocks' eigenvalue ratios reach 1e-11 at N = 16; 1e-5 after scaling)."""
    D = np.ascontiguousarray(diag, dtype=np.float64).copy()
    L = np.ascontiguousarray(lower, dtype=np.float64).copy()
    _equilibrate(D, L, sweeps)
    return D, L


@njit(cache=True, nogil=True)
def _equilibrate(D, L, sweeps):  # pragma: no cover - compiled
    N, n = D.shape[0], D.shape[1]
    r = np.empty((N, n))
    for _ in range(sweeps):
        r[:] = 0.0
        for k in range(N):
            for i in range(n):
                for j in range(n):
                    a = abs(D[k, i, j])
                    if a > r[k, i]:
                        r[k, i] = a
        for k in range(N - 1):
            for i in range(n):
                for j in range(n):
                    a = abs(L[k, i, j])  # row of node k + 1, column of node k
                    if a > r[k + 1, i]:
                        r[k + 1, i] = a
                    if a > r[k, j]:
                        r[k, j] = a
        for k in range(N):
            for i in range(n):
                r[k, i] = 1.0 / np.sqrt(r[k, i]) if r[k, i] > 0.0 else 1.0
        for k in range(N):
            for i in range(n):
                for j in range(n):
                    D[k, i, j] *= r[k, i] * r[k, j]
        for k in range(N - 1):
            for i in range(n):
                for j in range(n):
                    L[k, i, j] *= r[k + 1, i] * r[k, j]


def kkt_dense(diag: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """The dense symmetric matrix ``(9 N, 9 N)`` of the blocks ``(diag, lower)``."""
    N = diag.shape[0]
    M = np.zeros((NX * N, NX * N))
    for k in range(N):
        M[NX * k : NX * (k + 1), NX * k : NX * (k + 1)] = diag[k]
    for k in range(N - 1):
        M[NX * (k + 1) : NX * (k + 2), NX * k : NX * (k + 1)] = lower[k]
        M[NX * k : NX * (k + 1), NX * (k + 1) : NX * (k + 2)] = lower[k].T
    return M


def _count(ev: np.ndarray, zero: float) -> tuple[int, int, int]:
    return int(np.sum(ev > zero)), int(np.sum(ev < -zero)), int(np.sum(np.abs(ev) <= zero))


def inertia_dense(M: np.ndarray, zero_rtol: float = 1e-11) -> tuple[tuple[int, int, int], float]:
    """``(inertia, min |eig| / max |eig|)`` of a dense symmetric matrix by ``scipy.linalg.eigh``; eigenvalues
    with ``|lambda| <= zero_rtol * max |lambda|`` count as zero."""
    ev = scipy.linalg.eigh(M, eigvals_only=True, check_finite=False)
    big = float(np.max(np.abs(ev))) if ev.size else 0.0
    return _count(ev, zero_rtol * big), (float(np.min(np.abs(ev))) / big if big > 0 else 0.0)


def inertia_block_ldl(
    diag: np.ndarray, lower: np.ndarray, pivot_rtol: float = 1e-8
) -> tuple[tuple[int, int, int] | None, float]:
    """Inertia of the symmetric block-tridiagonal matrix ``(diag, lower)`` by the block LDL^T recursion and
    Haynsworth additivity (module docstring), O(N) (compiled).  Returns ``(None, ratio)`` as soon as a pivot
    is nearly singular (its eigenvalue below ``pivot_rtol`` times the largest entry of its ``S_k``), else
    ``(inertia, smallest such ratio)``."""
    D = np.ascontiguousarray(diag, dtype=np.float64)
    L = np.ascontiguousarray(lower, dtype=np.float64)
    pos, neg, worst = _block_ldl(D, L, float(pivot_rtol))
    if pos < 0:
        return None, worst
    return (int(pos), int(neg), 0), worst


@njit(cache=True, nogil=True)
def _bunch_kaufman(M, m, rtol):  # pragma: no cover - compiled
    """Eliminate the leading ``m`` rows and columns of the symmetric ``M`` in place by LDL^T with
    Bunch-Kaufman pivoting (1x1 and 2x2 pivots, interchanges restricted to the leading ``m`` indices), so
    that ``M[m:, m:]`` becomes the Schur complement.  Returns ``(pos, neg, ratio)``: the signs of the pivots'
    eigenvalues (Sylvester: the inertia of ``M[:m, :m]``) and the smallest pivot eigenvalue over the largest
    entry of ``M[:m, :m]``; ``pos = -1`` when that ratio falls below ``rtol`` (nearly singular)."""
    n = M.shape[0]
    alpha = (1.0 + np.sqrt(17.0)) / 8.0
    scale = 0.0
    for i in range(m):
        for j in range(m):
            scale = max(scale, abs(M[i, j]))
    if scale == 0.0:
        return -1, -1, 0.0
    pos = 0
    neg = 0
    worst = np.inf
    k = 0
    while k < m:
        absakk = abs(M[k, k])
        r = k
        colmax = 0.0
        for i in range(k + 1, m):
            a = abs(M[i, k])
            if a > colmax:
                colmax = a
                r = i
        size = 1
        swap = k
        if absakk < alpha * colmax:
            rowmax = 0.0
            for j in range(k, m):
                if j != r:
                    rowmax = max(rowmax, abs(M[r, j]))
            if absakk * rowmax >= alpha * colmax * colmax:
                pass
            elif abs(M[r, r]) >= alpha * rowmax:
                swap = r
            else:
                size = 2
                swap = r
        t = k if size == 1 else k + 1
        if swap != t:
            for j in range(n):
                tmp = M[t, j]
                M[t, j] = M[swap, j]
                M[swap, j] = tmp
            for i in range(n):
                tmp = M[i, t]
                M[i, t] = M[i, swap]
                M[i, swap] = tmp
        if size == 1:
            d = M[k, k]
            ratio = abs(d) / scale
            worst = min(worst, ratio)
            if not ratio >= rtol:
                return -1, -1, worst
            if d > 0.0:
                pos += 1
            else:
                neg += 1
            for i in range(k + 1, n):
                f = M[i, k] / d
                if f != 0.0:
                    for j in range(k + 1, n):
                        M[i, j] -= f * M[k, j]
            k += 1
        else:
            a = M[k, k]
            b = M[k + 1, k]
            c = M[k + 1, k + 1]
            half = 0.5 * (a + c)
            rad = np.sqrt(0.25 * (a - c) ** 2 + b * b)
            e1 = half + rad
            e2 = half - rad
            ratio = min(abs(e1), abs(e2)) / scale
            worst = min(worst, ratio)
            if not ratio >= rtol:
                return -1, -1, worst
            pos += (e1 > 0.0) + (e2 > 0.0)
            neg += (e1 <= 0.0) + (e2 <= 0.0)
            det = a * c - b * b
            for i in range(k + 2, n):
                w1 = (c * M[i, k] - b * M[i, k + 1]) / det
                w2 = (a * M[i, k + 1] - b * M[i, k]) / det
                if w1 != 0.0 or w2 != 0.0:
                    for j in range(k + 2, n):
                        M[i, j] -= w1 * M[k, j] + w2 * M[k + 1, j]
            k += 2
    return pos, neg, worst


@njit(cache=True, nogil=True)
def _block_ldl(D, L, pivot_rtol):  # pragma: no cover - compiled
    """Block LDL^T: for every node the 2x2-block matrix [[S_k, L_k^T], [L_k, D_{k+1}]] is eliminated by
    :func:`_bunch_kaufman` in its leading block, which leaves S_{k+1} in the trailing one."""
    N, n = D.shape[0], D.shape[1]
    pos = 0
    neg = 0
    worst = np.inf
    M = np.empty((2 * n, 2 * n))
    S = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            S[i, j] = D[0, i, j]
    for k in range(N):
        if k < N - 1:
            for i in range(n):
                for j in range(n):
                    M[i, j] = S[i, j]
                    M[n + i, j] = L[k, i, j]
                    M[j, n + i] = L[k, i, j]
                    M[n + i, n + j] = D[k + 1, i, j]
            p, q, ratio = _bunch_kaufman(M, n, pivot_rtol)
            for i in range(n):
                for j in range(n):
                    S[i, j] = 0.5 * (M[n + i, n + j] + M[n + j, n + i])
        else:
            p, q, ratio = _bunch_kaufman(S, n, pivot_rtol)
        worst = min(worst, ratio)
        if p < 0:
            return -1, -1, worst
        pos += p
        neg += q
    return pos, neg, worst


def certify(
    problem_or_disc: Problem | dz.Discretization,
    point,
    *,
    method: str = "auto",
    dense_below: int = 0,
    pivot_rtol: float = 1e-8,
    zero_rtol: float = 1e-11,
    stationary_tol: float = 1e-6,
    dense_max_n: int = DENSE_MAX_N,
) -> Certificate:
    """Second-order certificate of the point ``point`` of the discrete problem (module docstring).

    ``point``: an :class:`expert.Solution` of this problem, node values ``(N + 1, 9)`` or the unknowns
    ``U`` ``(N, 9)``.  ``method``: ``"auto"`` (block LDL^T, dense fallback up to ``dense_max_n``), ``"block"``
    (no fallback: an undecided pivot gives ``local_minimum = None``) or ``"dense"`` (``ValueError`` for ``N >
    dense_max_n``: raise ``dense_max_n`` to pay its O(N^3) time and O(N^2) memory).  The block method's pivot
    threshold is :func:`pivot_threshold` (``pivot_rtol`` up to ``dense_max_n``).  A point whose residual exceeds
    ``stationary_tol * (1 + max |u|)`` (or a Solution with ``success = False``) gets ``local_minimum = None``
    with its inertia still reported.  The fixed final components of ``U`` are taken from the problem's target
    for the matrix (the residual, hence the stationarity test, uses them as given).
    """
    t0 = time.perf_counter()
    if isinstance(problem_or_disc, Problem):
        if isinstance(point, Solution) and point.problem != problem_or_disc:
            raise ValueError(
                f"the solution belongs to another problem: {point.problem.describe()} vs {problem_or_disc.describe()}"
            )
        disc = dz.Discretization.from_problem(problem_or_disc)
    elif isinstance(problem_or_disc, dz.Discretization):
        disc = problem_or_disc
    else:
        raise ValueError(f"certify needs an expert.Problem or a Discretization, got {type(problem_or_disc).__name__}")
    if method not in ("auto", "block", "dense"):
        raise ValueError(f"method must be 'auto', 'block' or 'dense', got {method!r}")
    if isinstance(dense_max_n, bool) or not isinstance(dense_max_n, (int, np.integer)) or dense_max_n < 0:
        raise ValueError(f"dense_max_n must be an integer >= 0, got {dense_max_n!r}")
    if dense_below > dense_max_n:
        raise ValueError(f"dense_below = {dense_below} exceeds dense_max_n = {dense_max_n}")
    N = disc.N
    if method == "dense" and N > dense_max_n:
        raise ValueError(
            f"method='dense' at N = {N}: the dense eigendecomposition (O(N^3) time, O(N^2) memory: "
            f"{(NX * N) ** 2 * 8 / 1e9:.2g} GB here) runs only for N <= dense_max_n = {dense_max_n} "
            "(expert.core.certificate.DENSE_MAX_N); pass a larger dense_max_n to pay for it"
        )
    U, converged = _unknowns(disc, point)
    nf = int(np.sum(disc.fixed))
    m = NC * N
    n_p = 5 * N - nf
    if not np.all(np.isfinite(U)):  # only a failed Solution gets here (arrays with NaN raise above)
        return Certificate(
            None,
            (0, 0, 0),
            m,
            n_p,
            m,
            "none",
            time.perf_counter() - t0,
            "undecided: the solve did not converge and its last iterate is not finite",
            float(point.residual_norm),
            math.nan,
        )
    X5 = np.concatenate([[disc.X0[4]], U[:, 4]])
    scale = 1.0 + float(np.max(np.abs(np.diff(X5)))) / disc.h
    if converged is None:
        with np.errstate(all="ignore"):
            rn = float(np.max(np.abs(dz.residual(disc, U))))
        stationary = rn <= stationary_tol * scale
    else:  # a Solution: its own convergence test (||R||_inf <= tol (1 + max |u|))
        rn = float(point.residual_norm)
        stationary = converged

    Uk = U.copy()
    Uk[-1, disc.fixed] = disc.target[disc.fixed]  # the matrix of the problem, where those are constants
    D, L = equilibrate(*kkt_blocks(disc, Uk))
    inertia = None
    used = "block-ldl"
    ratio = math.nan
    rtol = pivot_threshold(N, pivot_rtol, dense_max_n)
    if method != "dense" and N > dense_below:
        inertia, ratio = inertia_block_ldl(D, L, rtol)
    if inertia is None and method != "block" and N <= dense_max_n:
        used = "dense-eigh"
        inertia, ratio = inertia_dense(kkt_dense(D, L), zero_rtol)
    if inertia is None:
        why = f"undecided: a pivot block of the block LDL^T is nearly singular (ratio {ratio:.1e})"
        if method == "auto":  # N > dense_max_n
            why = (
                f"{why[:-1]} < {rtol:.1e} at N = {N}), and the dense fallback runs only for N <= {dense_max_n} "
                "(O(N^3) time, O(N^2) memory; expert.core.certificate.DENSE_MAX_N)"
            )
        return Certificate(None, (0, 0, 0), m, n_p, m, used, time.perf_counter() - t0, why, rn, ratio)
    if nf and inertia[0] < nf:  # pragma: no cover - the unit rows always contribute nf positive eigenvalues
        raise AssertionError("inertia lost the unit rows of the fixed components")
    inertia = (inertia[0] - nf, inertia[1], inertia[2])
    pos, neg, zero = inertia
    if not stationary:
        why = "the solve did not converge" if converged is False else f"not a stationary point (||R||_inf = {rn:.2e})"
        verdict, msg = None, f"undecided: {why}; inertia {inertia}"
    elif zero > 0:
        verdict, msg = (
            None,
            (
                f"undecided: {zero} zero eigenvalue(s) of the KKT matrix (degenerate: "
                f"rank-deficient constraints or a singular reduced Hessian)"
            ),
        )
    elif neg == m and pos == n_p:
        verdict, msg = (
            True,
            (
                f"strict local minimum: inertia {inertia}, exactly {m} negative eigenvalues "
                f"(one per constraint), none zero"
            ),
        )
    elif neg > m:
        verdict, msg = (
            False,
            (
                f"not a local minimum: {neg - m} direction(s) of negative curvature on the "
                f"constraint set (inertia {inertia}, {m} constraints)"
            ),
        )
    else:  # neg < m with no zero eigenvalue cannot happen for a KKT matrix; report it
        verdict, msg = None, f"undecided: inertia {inertia} is not that of a KKT matrix with {m} constraints"
    return Certificate(verdict, inertia, m, n_p, m, used, time.perf_counter() - t0, msg, rn, ratio)


def with_certificate(sol: Solution) -> Solution:
    """``sol`` with ``local_minimum`` and ``info["certificate"]`` from :func:`certify` (:func:`expert.solve`
    certifies every plain solve; the cost: ``results/certificate_cost.md``); a certificate that cannot be computed leaves
    ``local_minimum = None``."""
    try:
        c = certify(sol.problem, sol)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:  # pragma: no cover - defensive
        return replace(
            sol,
            local_minimum=None,
            info={**sol.info, "certificate": {"local_minimum": None, "message": f"not computed: {exc}"}},
        )
    return replace(sol, local_minimum=c.local_minimum, info={**sol.info, "certificate": c.to_dict()})
