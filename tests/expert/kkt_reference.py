"""A KKT matrix of the discrete problem built from scratch with CasADi (test helper; CasADi is a bench extra).

The discrete problem, written from the paper's equations (43)-(44) / (56)-(57) and (42), independently of
``expert.core.formulation``'s hand-derived derivatives and of the solver's node parametrisation::

    min  J = sum_k h u_k^2   over  p = (x_1..x_N without the fixed final components, u_0..u_{N-1})
    s.t. c_k(p) = 0,  k = 0..N-1,  with xm = (x_k + x_{k+1}) / 2, v = (x_{k+1} - x_k) / h:
         c1 = (alpha + 2 beta cos xm2) v3 + (delta + beta cos xm2) v4 - beta sin xm2 (2 xm3 xm4 + xm4^2) - S1 u_k
         c2 = (delta + beta cos xm2) v3 + delta v4 + beta sin xm2 xm3^2 - S2 u_k
         c3 = v1 - xm3,   c4 = v2 - xm4

Lagrangian ``L = J + sum_k mu_k . c_k`` with ``mu_k = h lam_k`` (X6..X9 differences of the solver's nodes).
The primal variables are the torques u_k here (the solver uses their integral X5): another congruence.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from expert.core import discretization as dz


class Reference:
    """Exact (symbolic) J, c, dc/dp and Hessian of L for one Discretization."""

    def __init__(self, disc: dz.Discretization):
        self.disc = disc
        N, h, cf = disc.N, disc.h, disc.cf
        self.free = np.flatnonzero(~disc.fixed[:4])
        nfree = 4 * (N - 1) + self.free.size
        p = ca.SX.sym("p", nfree + N)
        mu = ca.SX.sym("mu", 4 * N)
        xs = [ca.DM(disc.X0[:4])]
        i = 0
        for _ in range(1, N):
            xs.append(p[i : i + 4])
            i += 4
        last = [None] * 4
        for c in range(4):
            if disc.fixed[c]:
                last[c] = ca.SX(float(disc.target[c]))
            else:
                last[c] = p[i]
                i += 1
        xs.append(ca.vertcat(*last))
        u = p[i : i + N]
        self.n_x = i
        a, b, d, S1, S2 = cf.alpha, cf.beta, cf.delta, cf.S1, cf.S2
        cons = []
        for k in range(N):
            xm = 0.5 * (xs[k] + xs[k + 1])
            v = (xs[k + 1] - xs[k]) / h
            cb, sb = b * ca.cos(xm[1]), b * ca.sin(xm[1])
            cons += [
                (a + 2 * cb) * v[2] + (d + cb) * v[3] - sb * (2 * xm[2] * xm[3] + xm[3] ** 2) - S1 * u[k],
                (d + cb) * v[2] + d * v[3] + sb * xm[2] ** 2 - S2 * u[k],
                v[0] - xm[2],
                v[1] - xm[3],
            ]
        c = ca.vertcat(*cons)
        J = h * ca.sumsqr(u)
        L = J + ca.dot(mu, c)
        self.f_J = ca.Function("J", [p], [J])
        self.f_c = ca.Function("c", [p], [c])
        self.f_A = ca.Function("A", [p], [ca.jacobian(c, p)])
        self.f_W = ca.Function("W", [p, mu], [ca.hessian(L, p)[0]])
        self.n_p = nfree + N
        self.m = 4 * N

    def split(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p, mu)`` of the solver's unknowns ``U`` ``(N, 9)``."""
        disc = self.disc
        X = disc.full(U)
        xs = [X[k, :4] for k in range(1, disc.N)] + [X[disc.N, self.free]]
        u = np.diff(X[:, 4]) / disc.h
        p = np.concatenate(xs + [u])
        mu = np.diff(X[:, 5:], axis=0).ravel()
        return p, mu

    def kkt(self, U: np.ndarray) -> np.ndarray:
        """``[[W, A^T], [A, 0]]`` at the point ``U``."""
        p, mu = self.split(U)
        W = np.array(self.f_W(p, mu))
        A = np.array(self.f_A(p))
        return np.block([[W, A.T], [A, np.zeros((self.m, self.m))]])

    def J(self, p: np.ndarray) -> float:
        return float(self.f_J(p))

    def c(self, p: np.ndarray) -> np.ndarray:
        return np.array(self.f_c(p)).ravel()

    def A(self, p: np.ndarray) -> np.ndarray:
        return np.array(self.f_A(p))

    def project(self, p: np.ndarray, iters: int = 30) -> np.ndarray:
        """Gauss-Newton (minimum-norm) steps onto ``c(p) = 0``."""
        p = p.copy()
        for _ in range(iters):
            c = self.c(p)
            if np.max(np.abs(c)) < 1e-13:
                break
            A = self.A(p)
            p -= A.T @ np.linalg.solve(A @ A.T, c)
        return p


def inertia(M: np.ndarray, zero_rtol: float = 1e-11) -> tuple[int, int, int]:
    ev = np.linalg.eigvalsh(M)
    z = zero_rtol * float(np.max(np.abs(ev)))
    return int(np.sum(ev > z)), int(np.sum(ev < -z)), int(np.sum(np.abs(ev) <= z))


def reduced_hessian(ref: Reference, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(eigenvalues, feasible directions)`` of ``Z^T W Z`` (``Z`` an orthonormal basis of ``ker A``)."""
    import scipy.linalg

    p, mu = ref.split(U)
    W = np.array(ref.f_W(p, mu))
    Z = scipy.linalg.null_space(ref.A(p))
    w, V = np.linalg.eigh(Z.T @ W @ Z)
    return w, Z @ V
