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
rows).  Each interval contributes ``h P^T (d^2 G) P`` with ``P = [[I/2, I/2], [-I/h, I/h]]``.  Inside each
node the 9 components are reordered (:data:`_ORDER`) so that the band has 12 sub- and super-diagonals
(instead of the 17 of a generic block-tridiagonal matrix with 9x9 blocks), and the matrix is factorised by
banded LU with partial pivoting in O(N) work.

## Implementation

:class:`Workspace` is what the solver uses: it holds the buffers of one solve and calls the compiled kernels
of :mod:`expert.core.system` (residual, band assembly) and :mod:`expert.core.band` (LU, solves, products).  :func:`residual`,
:func:`jacobian_banded` and :func:`newton_direction` are one-shot conveniences over it.  :func:`blocks` is the
NumPy block form of the Jacobian (the certificate's matrix); the readable NumPy formulas the kernels are
tested against (test-only) live in ``tests/expert/discretization_reference.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dgbsv as _gbsv

from expert.core import formulation as fm
from expert.core import system as sy
from expert.core.nodes import energy, node_trajectory, start_unknowns
from expert.problem import Problem

__all__ = [
    "Discretization",
    "Banded",
    "KL",
    "KU",
    "NX",
    "solution_arrays",
    "residual",
    "objective",
    "objective_gradient",
    "objective_gradient_dot",
    "constraint_values",
    "jacobian_banded",
    "Blocks",
    "blocks",
    "interval_blocks",
    "Workspace",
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
    def from_problem(cls, problem: Problem) -> Discretization:
        X0 = np.zeros(NX)
        X0[:4] = problem.x0
        solver_fixed = problem.solver_fixed
        fixed = np.zeros(NX, dtype=bool)
        fixed[:4] = solver_fixed
        target = np.zeros(NX)
        target[:4] = [v if f else 0.0 for v, f in zip(problem.xf, solver_fixed)]
        return cls(fm.coefficients(problem.params, problem.passive), problem.N, problem.h, X0, fixed, target)

    def full(self, U: np.ndarray) -> np.ndarray:
        """All node values ``(N + 1, 9)`` from the unknowns ``U`` (``(N, 9)`` or flat)."""
        return np.vstack([self.X0[None, :], np.asarray(U, dtype=np.float64).reshape(self.N, NX)])

    def points(self, U: np.ndarray) -> np.ndarray:
        """The interval midpoints ``z = (X_mid, X')``, shape ``(N, 18)``."""
        X = self.full(U)
        return np.hstack([0.5 * (X[:-1] + X[1:]), (X[1:] - X[:-1]) / self.h])


def solution_arrays(
    disc: Discretization, U: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """From the unknowns ``U``: all node values ``(N + 1, 9)``, states, torques, multipliers (as
    :func:`trajectory_from_nodes` of :meth:`Discretization.full`) and the energy J, in one compiled pass."""
    return node_trajectory(np.ascontiguousarray(U, dtype=np.float64).reshape(disc.N, NX), disc.X0, float(disc.h))


def residual(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """Residual ``(N, 9)`` of the system (38)-(39) at the unknowns ``U`` (rows: nodes 1..N)."""
    return Workspace(disc).residual(U)


def objective(disc: Discretization, U: np.ndarray) -> float:
    """J = sum_k h u_k^2 with ``u_k = (X5_{k+1} - X5_k) / h``."""
    return float(energy(np.ascontiguousarray(U, dtype=np.float64).reshape(disc.N, NX), disc.X0, float(disc.h)))


def objective_gradient(disc: Discretization, U: np.ndarray) -> np.ndarray:
    """dJ/dU, shape ``(N, 9)`` (only the X5 column is non-zero)."""
    X5 = np.concatenate([[disc.X0[4]], np.asarray(U).reshape(disc.N, NX)[:, 4]])
    u = np.diff(X5) / disc.h
    g = np.zeros((disc.N, NX))
    g[:, 4] = 2.0 * u
    g[:-1, 4] -= 2.0 * u[1:]
    return g


def objective_gradient_dot(disc: Discretization, U: np.ndarray, d: np.ndarray) -> float:
    """The directional derivative ``dJ/dU . d`` (``d`` of shape ``(N, 9)``)."""
    return float(np.dot(objective_gradient(disc, U)[:, 4], np.asarray(d).reshape(disc.N, NX)[:, 4]))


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
KL, KU = sy.KL, sy.KU
"""Sub- and super-diagonals of the Jacobian in the band ordering."""


def _variant(cf: fm.Coefficients) -> str:
    return "elbow" if cf.S1 == 1.0 else "shoulder"


class Banded(NamedTuple):
    """dR/dU in LAPACK band storage (``KL`` = ``KU`` = 12 after reordering the components of each node).

    A container for tests and diagnostics; :meth:`solve` uses SciPy's LAPACK ``gbsv`` (the reference solver;
    the solver itself uses :class:`Workspace`)."""

    ab: np.ndarray
    """``(2 KL + KU + 1, 9 N)`` band storage for ``gbsv``."""
    perm: np.ndarray
    """Band position of each natural unknown index ``9 j + c``."""

    def solve(self, rhs: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """``x`` with ``A x = rhs`` (natural ordering, flat); raises ``numpy.linalg.LinAlgError`` if singular."""
        b = np.empty(rhs.size)
        b[self.perm] = np.asarray(rhs).ravel()
        _, _, x, info = _gbsv(
            KL, KU, self.ab if overwrite else self.ab.copy(order="F"), b, overwrite_ab=1, overwrite_b=1
        )
        if info != 0:
            raise np.linalg.LinAlgError(f"banded LU: singular Jacobian (gbsv info = {info})")
        return x[self.perm]


class Workspace:
    """Buffers of one solve and the compiled kernels of :mod:`expert.core.system` and :mod:`expert.core.band` behind a small NumPy API.

    | method | what |
    |--------|------|
    | :meth:`residual` | R ``(N, 9)`` (also sets :attr:`theta`, the constraint violation ``sum_k |c_k|_1``) |
    | :meth:`assemble` | dR/dU into the workspace's band matrix (kept for :meth:`matvec` and regularised factorisations) |
    | :meth:`factorise` | LU of the assembled matrix, optionally with a shift on chosen diagonal entries |
    | :meth:`solve_factored` | solve with the last LU (chord steps reuse it) |
    | :meth:`direction` | assemble + factorise + solve: the Newton direction |
    | :meth:`matvec` | product with the assembled (unfactorised) matrix |

    Every method checks the shape of its input (``U`` of ``N x 9`` numbers, right-hand sides of ``9 N``) before
    a kernel sees it, so a kernel never indexes out of bounds.  Non-finite values are not errors here: they
    propagate (a non-finite residual, a ``LinAlgError`` from :meth:`factorise`) and the Newton loops report
    them as ``SINGULAR``.  One workspace per solve (the buffers make it not thread-safe).
    """

    def __init__(self, disc: Discretization):
        self.disc = disc
        self.N = N = disc.N
        self.n = NX * N
        cf = disc.cf
        self.h = disc.h
        self.invh = 1.0 / disc.h
        self.cf = sy.pack(cf.alpha, cf.beta, cf.delta, cf.S1, cf.S2, disc.h)
        self.X0 = np.ascontiguousarray(disc.X0, dtype=np.float64)
        self.fixed = disc.fixed.astype(np.int64)
        self.target = np.ascontiguousarray(disc.target, dtype=np.float64)
        self.pos, self.perm, self.iperm = _orderings(N, _variant(cf))
        self._assembled_at: np.ndarray | None = None
        self.factorised = False
        self.theta = float("nan")
        """Constraint violation ``sum_k |c_k|_1`` at the point of the last :meth:`residual` call."""
        self.rmax = float("nan")
        """``max |R|`` of the last :meth:`residual` call."""
        self.cost = float("nan")
        """Energy ``J = sum_k h u_k^2`` at the point of the last :meth:`residual` call."""

    # -- buffers of the Python-level factorisation (allocated on first use: the compiled Newton loops have their own)
    @cached_property
    def _ab(self) -> np.ndarray:
        return np.zeros((self.n, sy.LDAB))

    @cached_property
    def _lu(self) -> np.ndarray:
        return np.zeros((self.n, sy.LDAB))

    @cached_property
    def _piv(self) -> np.ndarray:
        return np.zeros(self.n, dtype=np.int64)

    @cached_property
    def _b(self) -> np.ndarray:
        return np.zeros(self.n)

    @cached_property
    def _y(self) -> np.ndarray:
        return np.zeros(self.n)

    # -- input checks ------------------------------------------------------------------------------
    def _U(self, U: np.ndarray) -> np.ndarray:
        U = np.asarray(U, dtype=np.float64)
        if U.size != self.n:
            raise ValueError(f"U must hold N x 9 = {self.n} values, got shape {U.shape}")
        return np.ascontiguousarray(U.reshape(self.N, NX))

    def _vec(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64).ravel()
        if v.size != self.n:
            raise ValueError(f"vector must hold 9 N = {self.n} values, got {v.size}")
        return v

    # -- evaluation ---------------------------------------------------------------------------------
    def start(self, X: np.ndarray) -> np.ndarray:
        """The unknowns ``U`` ``(N, 9)`` of a start ``X`` (node values ``(N + 1, 9)``, e.g.
        :attr:`expert.core.initial.Start.X`): nodes 1..N, a new array, with the fixed components of node N set to
        their target values (one compiled pass)."""
        X = np.asarray(X, dtype=np.float64)
        if X.shape != (self.N + 1, NX):
            raise ValueError(f"a start must have shape ({self.N + 1}, {NX}) (node values), got {X.shape}")
        return start_unknowns(np.ascontiguousarray(X), self.fixed, self.target)

    def scale(self, U: np.ndarray) -> float:
        """``1 + max_k |u_k|`` (the residual scale of the convergence test)."""
        c = np.asarray(U).reshape(self.N, NX)[:, 4]
        m = float(np.max(np.abs(c[1:] - c[:-1]))) if self.N > 1 else 0.0
        return 1.0 + max(m, abs(float(c[0]) - float(self.X0[4]))) * self.invh

    def residual(self, U: np.ndarray) -> np.ndarray:
        """R ``(N, 9)`` at ``U`` (eq. 38-39; fixed rows ``U_N,i - xf_i``), a new array; also sets :attr:`rmax`,
        :attr:`theta` and :attr:`cost`."""
        R = np.empty((self.N, NX))
        self.rmax, self.theta, self.cost = sy.residual(self._U(U), self.X0, self.cf, self.fixed, self.target, R)
        return R

    def objective(self, U: np.ndarray) -> float:
        """J = sum_k h u_k^2."""
        return objective(self.disc, U)

    def jacobian(self, U: np.ndarray) -> np.ndarray:
        """dR/dU at ``U`` in LAPACK band storage ``(2 KL + KU + 1, 9 N)``, Fortran-ordered, band ordering (a new
        array; the transpose of the kernels' storage)."""
        abT = np.empty((self.n, sy.LDAB))
        sy.assemble(self._U(U), self.X0, self.cf, self.fixed, self.pos, abT)
        return abT.T

    def assemble(self, U: np.ndarray) -> None:
        """dR/dU at ``U`` into the workspace's band matrix (used by :meth:`factorise` and :meth:`matvec`)."""
        U = self._U(U)
        sy.assemble(U, self.X0, self.cf, self.fixed, self.pos, self._ab)
        self._assembled_at = U.copy()

    def factorise(self, U: np.ndarray | None = None, shift: float = 0.0, shift_index: np.ndarray | None = None) -> None:
        """LU-factorise dR/dU (at ``U``, or the matrix of the last :meth:`assemble` when ``U`` is None), with
        ``shift`` added to the diagonal entries ``shift_index`` (natural unknown indices); raises
        ``numpy.linalg.LinAlgError`` when the matrix is singular or not finite."""
        self.factorised = False
        if U is not None:
            self.assemble(U)
        elif self._assembled_at is None:
            raise np.linalg.LinAlgError("nothing assembled to factorise")
        if shift != 0.0 and shift_index is not None and len(shift_index):
            sy.BAND.add_diagonal(self._lu, self._ab, self.perm[np.asarray(shift_index, dtype=np.int64)], float(shift))
        else:
            self._lu[:] = self._ab
        info = sy.BAND.lu(self._lu, self._piv)
        if info != 0:
            why = "non-finite entries" if info < 0 else f"zero pivot at unknown {info - 1}"
            raise np.linalg.LinAlgError(f"banded LU: singular Jacobian ({why})")
        self.factorised = True

    def solve_factored(self, rhs: np.ndarray) -> np.ndarray:
        """``x`` with ``J x = rhs`` (flat, natural ordering) for the last factorised J."""
        if not self.factorised:
            raise np.linalg.LinAlgError("no factorisation available")
        b = self._b
        b[self.perm] = self._vec(rhs)
        sy.BAND.solve(self._lu, self._piv, b)
        return b[self.perm]

    def direction(self, U: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The Newton direction ``-J(U)^{-1} R`` ``(N, 9)``; keeps the factorisation for chord steps."""
        self.factorise(U)
        return self.solve_factored(-self._vec(R)).reshape(self.N, NX)

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``J v`` (flat, natural ordering) with the matrix of the last :meth:`assemble`."""
        if self._assembled_at is None:
            raise np.linalg.LinAlgError("nothing assembled")
        b = self._b
        b[self.perm] = self._vec(v)
        sy.BAND.matvec(self._ab, b, self._y)
        return self._y[self.perm]

    def diagonal(self, natural_index: np.ndarray) -> np.ndarray:
        """Diagonal entries of the assembled matrix at the given natural unknowns."""
        return self._ab[self.perm[natural_index], sy.KV]

    def jacobian_entries(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """dR/dU at ``U`` as coordinate lists ``(row, column, value)`` of its non-zeros in natural ordering."""
        abT = np.empty((self.n, sy.LDAB))
        sy.assemble(self._U(U), self.X0, self.cf, self.fixed, self.pos, abT)
        j, r = np.nonzero(abT)
        i = j + r - sy.KV
        return self.iperm[i], self.iperm[j], abT[j, r]

    def dense_jacobian(self, U: np.ndarray) -> np.ndarray:
        """dR/dU at ``U`` as a dense ``(9N, 9N)`` matrix in natural ordering (diagnostics)."""
        J = np.zeros((self.n, self.n))
        i, j, v = self.jacobian_entries(U)
        J[i, j] = v
        return J


@lru_cache(maxsize=64)
def _orderings(N: int, variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pos, perm, iperm)``: position of each component inside a node's band block, band position of each
    natural unknown, and natural unknown at each band position."""
    pos = np.empty(NX, dtype=np.int64)
    pos[list(_ORDER[variant])] = np.arange(NX)
    perm = (np.arange(N)[:, None] * NX + pos[None, :]).ravel()
    iperm = np.empty_like(perm)
    iperm[perm] = np.arange(perm.size)
    for a in (pos, perm, iperm):
        a.setflags(write=False)
    return pos, perm, iperm


class Blocks(NamedTuple):
    """The block-tridiagonal matrix dR/dU (the Hessian of ``I_h`` with the fixed rows replaced by unit rows)."""

    diag: np.ndarray
    """``(N, n, n)``: dR_j / dU_j."""
    lower: np.ndarray
    """``(N-1, n, n)``: dR_j / dU_{j-1} (``lower[i]`` is row block ``i + 1``)."""
    upper: np.ndarray
    """``(N-1, n, n)``: dR_j / dU_{j+1} (``upper[i]`` is row block ``i``)."""


def interval_blocks(H: np.ndarray, h: float, fixed: np.ndarray) -> Blocks:
    """The blocks of dR/dU from the Hessians ``H`` ``(N, 2n, 2n)`` of the integrand at the interval midpoints
    ``z = (X_mid, X')``, for ``n`` components per node (9 here, 11 with a torque limit, :mod:`expert.variants.limits`).

    Interval k contributes ``h P^T H_k P`` with ``P = [[I/2, I/2], [-I/h, I/h]]``; the rows of the ``fixed``
    ``(n,)`` components of node N are unit rows."""
    n = H.shape[-1] // 2
    A = 0.25 * h * H[:, :n, :n]
    B = 0.5 * H[:, :n, n:]
    Bt = np.swapaxes(B, 1, 2)
    C = H[:, n:, n:] / h
    Laa = A - B - Bt + C
    Lab = A + B - Bt - C
    Lbb = A + B + Bt + C
    diag = Lbb.copy()
    diag[:-1] += Laa[1:]
    lower = np.swapaxes(Lab, 1, 2)[1:].copy()  # row node j, column node j-1:  d^2 L_{j-1} / db da
    upper = Lab[1:]  # row node j, column node j+1: d^2 L_j / da db
    if fixed.any():
        diag[-1, fixed, :] = 0.0
        diag[-1, fixed, fixed] = 1.0
        lower[-1, fixed, :] = 0.0
    return Blocks(diag, lower, upper)


def blocks(disc: Discretization, U: np.ndarray) -> Blocks:
    """The blocks of dR/dU at ``U`` from :func:`expert.core.formulation.hessian` (NumPy: the reference for the
    compiled assembly, which :func:`expert.core.certificate.kkt_blocks` reads its blocks off)."""
    return interval_blocks(fm.hessian(disc.cf, disc.points(U)), disc.h, disc.fixed)


def jacobian_banded(disc: Discretization, U: np.ndarray) -> Banded:
    """dR/dU in LAPACK band storage (:class:`Banded`), assembled by the compiled kernel."""
    ws = Workspace(disc)
    return Banded(ws.jacobian(U), ws.perm)


def newton_direction(disc: Discretization, U: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Solve ``J(U) dU = -R`` in O(N) (banded LU); raises ``numpy.linalg.LinAlgError`` when J is singular."""
    return Workspace(disc).direction(U, R).ravel()
