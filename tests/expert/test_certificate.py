"""Second-order certificate (expert.core.certificate): the inertia of the KKT matrix of the discrete problem.

Checked against (a) a dense eigen-decomposition of the same matrix, (b) a KKT matrix built from scratch in the
``(p, mu)`` form with CasADi (tests/expert/kkt_reference.py; Sylvester's law: same inertia), and (c) for the saddle,
a feasible perturbation that lowers the energy (so the verdict "not a local minimum" is checked without
any eigenvalue).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from expert import SolverOptions, paper_problem, solve
from expert.core import discretization as dz
from expert.core import nodes
from expert.core.certificate import (
    Certificate,
    certify,
    equilibrate,
    inertia_block_ldl,
    inertia_dense,
    kkt_blocks,
    kkt_dense,
)
from expert.core.globalization import regularized_newton
from expert.core.initial import default_starts


def _newton_from_start(problem, index: int, n: int = 40, seed: int = 1) -> np.ndarray:
    """The globalised Newton (the solver's cold path) from default start ``index``: converged unknowns."""
    disc = dz.Discretization.from_problem(problem)
    ws = dz.Workspace(disc)
    U0 = ws.start(default_starts(problem, n, seed)[index].X)
    res = regularized_newton(disc, U0, tol=1e-10, workspace=ws)  # the compiled loop (scale: its own 1 + max |u|)
    assert res.converged, res.message
    return res.z.reshape(disc.N, 9)


@pytest.fixture(scope="module")
def solutions32():
    return {k: solve(paper_problem(k, N=32)) for k in (1, 2, 3, 4)}


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_paper_problems_are_strict_local_minima(solutions32, k):
    sol = solutions32[k]
    assert sol.success
    c = certify(sol.problem, sol)
    assert isinstance(c, Certificate)
    N = sol.problem.N
    nf = sum(sol.problem.solver_fixed)
    assert c.local_minimum is True, c.message
    assert c.inertia == (5 * N - nf, 4 * N, 0)
    assert c.n_constraints == c.expected_neg == 4 * N and c.n_primal == 5 * N - nf
    assert c.method == "block-ldl"
    # the dense reference agrees
    d = certify(sol.problem, sol, method="dense")
    assert d.method == "dense-eigh" and d.inertia == c.inertia and d.local_minimum is True
    assert c.to_dict()["inertia"] == list(c.inertia)


def test_saddle_reached_by_the_globalised_newton_is_rejected(kkt_ref):
    """Start 14 of the default starts (seed 1) of problem 1 at N = 16 converges to a stationary point with
    J = 112378.46 that has one direction of negative curvature: certify says False, and moving along that
    direction (projected back onto the constraints) lowers J as predicted by the curvature."""
    ref_mod = kkt_ref
    p = paper_problem(1, N=16)
    disc = dz.Discretization.from_problem(p)
    U = _newton_from_start(p, 14)
    assert dz.objective(disc, U) == pytest.approx(112378.45685, rel=1e-8)
    c = certify(disc, U)
    assert c.local_minimum is False, c.message
    assert c.inertia == (5 * 16 - 4 - 1, 4 * 16 + 1, 0)
    assert "1 direction(s) of negative curvature" in c.message
    ref = ref_mod.Reference(disc)
    assert ref_mod.inertia(ref.kkt(U)) == c.inertia
    w, V = ref_mod.reduced_hessian(ref, U)
    assert w[0] < -0.1 and w[1] > 0.0  # exactly one negative reduced curvature
    p0, _ = ref.split(U)
    J0 = ref.J(p0)
    for eps in (1e-2, -1e-2):
        q = ref.project(p0 + eps * V[:, 0])
        assert np.max(np.abs(ref.c(q))) < 1e-11  # feasible: a discrete trajectory with the same end states
        dJ = ref.J(q) - J0
        assert dJ < 0.0
        assert dJ == pytest.approx(0.5 * eps**2 * w[0], rel=1e-2)


def test_minimum_from_the_same_starts_rises_in_every_reduced_direction(kkt_ref):
    ref_mod = kkt_ref
    p = paper_problem(1, N=16)
    disc = dz.Discretization.from_problem(p)
    U = _newton_from_start(p, 0)
    assert dz.objective(disc, U) == pytest.approx(32001.0766, rel=1e-8)
    c = certify(disc, U)
    assert c.local_minimum is True
    ref = ref_mod.Reference(disc)
    w, V = ref_mod.reduced_hessian(ref, U)
    assert w[0] > 0.0
    p0, _ = ref.split(U)
    J0 = ref.J(p0)
    for j in (0, 1, 5):
        q = ref.project(p0 + 1e-2 * V[:, j])
        assert ref.J(q) - J0 == pytest.approx(0.5e-4 * w[j], rel=1e-2)


def _random_points(rng, disc, n):
    N = disc.N
    for _ in range(n):
        scale = np.concatenate(
            [rng.choice([0.3, 1.0, 3.0], 4), [rng.choice([0.1, 1.0, 10.0])], rng.choice([0.01, 1.0, 30.0], 4)]
        )
        U = rng.normal(size=(N, 9)) * scale
        U[-1, disc.fixed] = disc.target[disc.fixed]
        yield U


def test_block_ldl_agrees_with_dense_eigh_on_random_points():
    rng = np.random.default_rng(0)
    seen, fallbacks, n = set(), 0, 0
    for k in (1, 2, 3, 4):
        for N in (4, 7, 12):
            disc = dz.Discretization.from_problem(paper_problem(k, N=N))
            for U in _random_points(rng, disc, 25):
                D, L = equilibrate(*kkt_blocks(disc, U))
                ib, _ = inertia_block_ldl(D, L)
                idn, _ = inertia_dense(kkt_dense(D, L))
                n += 1
                if ib is None:
                    fallbacks += 1
                    continue
                assert ib == idn
                seen.add(idn[1] - 4 * N)
    assert fallbacks <= 0.05 * n
    assert len(seen) >= 3  # the points cover several saddle indices, not one inertia


def test_kkt_matrix_has_the_inertia_of_the_from_scratch_p_mu_form(kkt_ref):
    """Sylvester's law: the solver's Hessian in (p, X6..X9) is congruent to [[W, A^T], [A, 0]] in (p, mu)."""
    ref_mod = kkt_ref
    rng = np.random.default_rng(3)
    for k in (1, 2, 3, 4):
        for N in (3, 6):
            disc = dz.Discretization.from_problem(paper_problem(k, N=N))
            ref = ref_mod.Reference(disc)
            for U in _random_points(rng, disc, 6):
                K = ref.kkt(U)
                assert K.shape[0] == 9 * N - int(disc.fixed.sum())
                assert certify(disc, U, method="dense").inertia == ref_mod.inertia(K)


def test_not_stationary_or_not_converged_is_undecided(solutions32):
    sol = solutions32[1]
    disc = dz.Discretization.from_problem(sol.problem)
    rng = np.random.default_rng(0)
    c = certify(disc, rng.normal(size=(disc.N, 9)))
    assert c.local_minimum is None and "not a stationary point" in c.message
    failed = dataclasses.replace(sol, success=False, status=1)
    c = certify(sol.problem, failed)
    assert c.local_minimum is None and "did not converge" in c.message and c.inertia == (5 * 32 - 4, 128, 0)
    broken = dataclasses.replace(sol, success=False, status=3, x=np.full_like(sol.x, np.nan), residual_norm=np.inf)
    c = certify(sol.problem, broken)
    assert c.local_minimum is None and c.method == "none" and "not finite" in c.message
    assert c.to_dict()["residual_norm"] is None
    # node values (N + 1, 9) and flat unknowns are accepted too
    X = disc.full(np.zeros((disc.N, 9)))
    assert certify(disc, X).inertia == certify(disc, np.zeros(9 * disc.N)).inertia


def test_zero_eigenvalue_is_undecided_and_the_block_method_falls_back():
    """Problem 1 at N = 3 has 12 constraints and only 11 primal unknowns (8 interior states, 3 torques): the
    constraint Jacobian is rank deficient at every point, so the KKT matrix has a zero eigenvalue."""
    disc = dz.Discretization.from_problem(paper_problem(1, N=3))
    U = np.random.default_rng(1).normal(size=(3, 9))
    c = certify(disc, U)
    assert c.method == "dense-eigh" and c.inertia[2] == 1
    assert certify(disc, U, method="block").local_minimum is None
    D, L = equilibrate(*kkt_blocks(disc, U))
    assert inertia_block_ldl(D, L)[0] is None


def test_bad_input_raises():
    disc = dz.Discretization.from_problem(paper_problem(1, N=4))
    with pytest.raises(ValueError, match="shape"):
        certify(disc, np.zeros((5, 4)))
    with pytest.raises(ValueError, match="NaN"):
        certify(disc, np.full((4, 9), np.nan))
    with pytest.raises(ValueError, match="method"):
        certify(disc, np.zeros((4, 9)), method="lu")
    with pytest.raises(ValueError, match="Problem or a Discretization"):
        certify("problem 1", np.zeros((4, 9)))
    other = solve(paper_problem(3, N=8), options=SolverOptions(n_starts=1, max_starts=1))
    with pytest.raises(ValueError, match="another problem"):
        certify(paper_problem(4, N=8), other)
    with pytest.raises(ValueError, match="N = 8"):
        certify(disc, solve(paper_problem(3, N=8), options=SolverOptions(n_starts=1, max_starts=1)))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_kkt_blocks_are_the_hessian_blocks_of_the_integrand(solutions32, k):
    """The certificate reads its matrix off the Newton kernels' compiled assembly; it is the NumPy Hessian
    blocks of the integrand (expert.core.discretization.blocks) with the fixed rows and columns eliminated."""
    sol = solutions32[k]
    disc = dz.Discretization.from_problem(sol.problem)
    U = nodes.nodes_from_trajectory(sol.x, sol.u, sol.lam, sol.problem.h)[1:]
    D, L = kkt_blocks(disc, U)
    ref_D, ref_L, _ = dz.blocks(disc, U)
    f = disc.fixed
    ref_D, ref_L = ref_D.copy(), ref_L.copy()
    ref_D[-1][f, :], ref_D[-1][:, f], ref_L[-1][f, :] = 0.0, 0.0, 0.0
    ref_D[-1][f, f] = 1.0
    scale = np.max(np.abs(ref_D))
    np.testing.assert_allclose(D, ref_D, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(L, ref_L, rtol=0, atol=1e-13 * scale)
    assert np.array_equal(D, np.swapaxes(D, 1, 2))
