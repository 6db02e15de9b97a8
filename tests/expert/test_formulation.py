"""The integrand G (eq. 50 / 75), its hand-derived derivatives and the discrete system (38)-(39)."""

import numpy as np
import pytest

from expert import Problem, paper_problem
from expert.core import discretization as dz
from expert.core import formulation as fm
from expert.core import nodes
from rr_env import ArmParams
from rr_env.integrators import rollout
from tests.expert import discretization_reference as ref

PASSIVE = ("elbow", "shoulder")


@pytest.mark.parametrize("passive", PASSIVE)
def test_gradient_and_hessian_match_finite_differences(passive):
    cf = fm.coefficients(ArmParams(m2=1.3, l1=0.8, r2=0.45, Iz2=0.7), passive)
    z = np.random.default_rng(1).normal(scale=2.0, size=(7, 18))
    g, H = fm.gradient(cf, z), fm.hessian(cf, z)
    eps = 1e-6
    for i in range(18):
        e = np.zeros(18)
        e[i] = eps
        g_fd = (fm.integrand(cf, z + e) - fm.integrand(cf, z - e)) / (2 * eps)
        H_fd = (fm.gradient(cf, z + e) - fm.gradient(cf, z - e)) / (2 * eps)
        np.testing.assert_allclose(g[:, i], g_fd, rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(H[:, :, i], H_fd, rtol=1e-7, atol=1e-7)
    np.testing.assert_array_equal(H, np.swapaxes(H, 1, 2))


@pytest.mark.parametrize("passive", PASSIVE)
def test_G_is_the_paper_integrand(passive):
    """G of eq. (50) (elbow) / (75) (shoulder) written out term by term."""
    p = ArmParams()
    a, b, d = p.alpha, p.beta, p.delta
    cf = fm.coefficients(p, passive)
    X = np.random.default_rng(2).normal(size=(5, 9))
    Xp = np.random.default_rng(3).normal(size=(5, 9))
    s, c = np.sin(X[:, 1]), np.cos(X[:, 1])
    row1 = (
        -b * s * X[:, 2] * X[:, 3]
        - b * s * X[:, 3] * (X[:, 2] + X[:, 3])
        + (a + 2 * b * c) * Xp[:, 2]
        + (d + b * c) * Xp[:, 3]
    )
    row2 = b * s * X[:, 2] ** 2 + (d + b * c) * Xp[:, 2] + d * Xp[:, 3]
    if passive == "elbow":
        row1 = row1 - Xp[:, 4]
    else:
        row2 = row2 - Xp[:, 4]
    G = (
        Xp[:, 4] ** 2
        + Xp[:, 5] * row1
        + Xp[:, 6] * row2
        + Xp[:, 7] * (Xp[:, 0] - X[:, 2])
        + Xp[:, 8] * (Xp[:, 1] - X[:, 3])
    )
    np.testing.assert_allclose(fm.integrand(cf, np.hstack([X, Xp])), G, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_discrete_jacobian_matches_finite_differences(k):
    p = paper_problem(k, N=5)
    disc = dz.Discretization.from_problem(p)
    U = np.random.default_rng(k).normal(size=(5, 9))
    J = ref.jacobian_dense(disc, U)
    eps = 1e-6
    J_fd = np.empty_like(J)
    for i in range(J.shape[1]):
        e = np.zeros(J.shape[1])
        e[i] = eps
        J_fd[:, i] = (dz.residual(disc, U.ravel() + e).ravel() - dz.residual(disc, U.ravel() - e).ravel()) / (2 * eps)
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-6)
    # block-tridiagonal: nothing beyond the neighbouring blocks, and the band storage solves the same system
    mask = np.abs(np.subtract.outer(np.arange(45) // 9, np.arange(45) // 9)) > 1
    assert np.all(J[mask] == 0.0)
    variant = p.passive
    np.testing.assert_allclose(dz.jacobian_banded(disc, U).ab, ref.banded(dz.blocks(disc, U), variant).ab, atol=1e-12)
    R = dz.residual(disc, U).ravel()
    np.testing.assert_allclose(dz.newton_direction(disc, U, R), np.linalg.solve(J, -R), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("passive", PASSIVE)
def test_residual_vanishes_at_the_trivial_exact_solution(passive):
    """At rest with zero torque and zero multipliers every equation (38)-(39) holds exactly."""
    x0 = (0.3, -1.1, 0.0, 0.0)
    p = Problem(
        passive=passive, x0=x0, xf=(0.3, -1.1, 0.0, 0.0) if passive == "elbow" else (None, -1.1, None, 0.0), N=16
    )
    disc = dz.Discretization.from_problem(p)
    X = nodes.nodes_from_trajectory(np.tile(x0, (17, 1)), np.zeros(16), np.zeros((16, 4)), p.h)
    assert np.max(np.abs(dz.residual(disc, X[1:]))) < 1e-14


@pytest.mark.parametrize("passive", PASSIVE)
def test_multiplier_rows_are_the_implicit_midpoint_rule(passive):
    """Rows X6..X9 vanish on a trajectory of rr_env's midpoint integrator, whatever the multipliers."""
    p = Problem(passive=passive, x0=(0.2, 0.5, 1.0, -0.5), xf=(None, None, None, 0.0), T=1.0, N=32)
    rng = np.random.default_rng(4)
    u = rng.normal(scale=3.0, size=32)
    x = rollout(p.params, passive, np.array(p.x0), u, p.h, method="midpoint")
    X = nodes.nodes_from_trajectory(x, u, rng.normal(size=(32, 4)), p.h)
    disc = dz.Discretization.from_problem(p)
    R = dz.residual(disc, X[1:])
    assert np.max(np.abs(R[:, 5:])) < 1e-10
    assert np.max(np.abs(dz.constraint_values(disc, X[1:]))) < 1e-10


def test_objective_gradient_matches_finite_differences():
    p = paper_problem(2, N=6)
    disc = dz.Discretization.from_problem(p)
    U = np.random.default_rng(5).normal(size=(6, 9))
    g = dz.objective_gradient(disc, U)
    eps = 1e-6
    for j in range(6):
        e = np.zeros((6, 9))
        e[j, 4] = eps
        fd = (dz.objective(disc, U + e) - dz.objective(disc, U - e)) / (2 * eps)
        assert abs(fd - g[j, 4]) < 1e-5 * (1 + abs(fd))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_fast_kernels_match_the_reference_assembly(k):
    """The compiled kernels behind Workspace equal the NumPy reference formulas at a generic point."""
    p = paper_problem(k, N=16)
    disc = dz.Discretization.from_problem(p)
    rng = np.random.default_rng(k)
    U = rng.normal(size=(p.N, dz.NX)) * np.array([1, 1, 3, 3, 10, 30, 30, 30, 30])
    U[-1, disc.fixed] = disc.target[disc.fixed]
    R, R_ref = dz.residual(disc, U), ref.residual_reference(disc, U)
    assert np.max(np.abs(R - R_ref)) <= 1e-12 * (1.0 + np.max(np.abs(R_ref)))
    # Both band assemblies solve the dense Jacobian's system.
    dense = ref.jacobian_dense(disc, U)
    rhs = rng.normal(size=dz.NX * p.N)
    for band in (dz.jacobian_banded(disc, U), ref.jacobian_banded_reference(disc, U)):
        assert np.allclose(dense @ band.solve(rhs), rhs, rtol=1e-8, atol=1e-8)
