"""The expert's compiled kernels (expert.core.system, expert.core.band, via Workspace) against the NumPy reference formulas,
and their behaviour on bad input (non-finite values, singular matrices, small N)."""

import math

import numpy as np
import pytest
from scipy.linalg.lapack import dgbsv

from expert import Problem, SolverOptions, paper_problem, solve
from expert.core import band
from expert.core import discretization as dz
from expert.core import globalization as gl
from expert.core import system as K
from expert.core.initial import default_starts, warm_start
from expert.core.newton import SINGULAR, damped_newton_compiled
from rr_env.tasks import TaskSampler
from tests.expert import discretization_reference as ref
from tests.expert.globalization_reference import regularized_newton_reference
from tests.expert.newton_reference import damped_newton

pytestmark = pytest.mark.usefixtures("expert_jit_warm")

SCALE = np.array([1, 1, 3, 3, 10, 30, 30, 30, 30])


def _point(disc, seed):
    U = np.random.default_rng(seed).normal(size=(disc.N, dz.NX)) * SCALE
    U[-1, disc.fixed] = disc.target[disc.fixed]
    return U


@pytest.mark.parametrize("k", [1, 2, 3, 4])
@pytest.mark.parametrize("N", [2, 3, 4, 7, 64])
def test_residual_and_assembly_match_the_reference(k, N):
    disc = dz.Discretization.from_problem(paper_problem(k, N=N))
    U = _point(disc, 10 * k + N)
    ws = dz.Workspace(disc)
    R, R_ref = ws.residual(U), ref.residual_reference(disc, U)
    assert np.max(np.abs(R - R_ref)) <= 1e-13 * (1.0 + np.max(np.abs(R_ref)))
    theta_ref = float(np.sum(np.abs(dz.constraint_values(disc, U))))
    assert ws.theta == pytest.approx(theta_ref, rel=1e-13)
    assert ws.cost == pytest.approx(dz.objective(disc, U), rel=1e-13)
    assert ws.rmax == np.max(np.abs(R))
    ab, ab_ref = ws.jacobian(U), ref.jacobian_banded_reference(disc, U).ab
    assert np.max(np.abs(ab - ab_ref)) <= 1e-13 * np.max(np.abs(ab_ref))
    np.testing.assert_allclose(
        ab, ref.banded(dz.blocks(disc, U), disc_variant(disc)).ab, rtol=0, atol=1e-12 * np.max(np.abs(ab))
    )
    J = ref.jacobian_dense(disc, U)
    np.testing.assert_array_equal(ws.dense_jacobian(U) != 0, np.abs(J) > 0)
    v = np.random.default_rng(N).normal(size=dz.NX * N)
    ws.assemble(U)
    np.testing.assert_allclose(ws.matvec(v), J @ v, rtol=1e-12, atol=1e-10 * np.max(np.abs(J)))


def disc_variant(disc):
    return "elbow" if disc.cf.S1 == 1.0 else "shoulder"


@pytest.mark.parametrize("k", [1, 3])
def test_band_lu_matches_lapack_and_dense_solve(k):
    """At points where the Jacobian is well conditioned, the compiled LU + solve give LAPACK's gbsv answer
    (same pivoting rule) and solve the dense system."""
    disc = dz.Discretization.from_problem(paper_problem(k, N=32))
    U = _point(disc, k)
    ws = dz.Workspace(disc)
    J = ref.jacobian_dense(disc, U)
    rhs = np.random.default_rng(0).normal(size=J.shape[0])
    ws.factorise(U)
    x = ws.solve_factored(rhs)
    assert np.max(np.abs(J @ x - rhs)) < 1e-9 * np.linalg.norm(J, np.inf) * np.max(np.abs(x))
    x_lapack = ref.jacobian_banded_reference(disc, U).solve(rhs)
    np.testing.assert_allclose(x, x_lapack, rtol=1e-8, atol=1e-10 * np.max(np.abs(x)))
    # regularised factorisation: shift on chosen diagonal entries
    idx = np.arange(0, J.shape[0], 3)
    ws.factorise(None, 5.0, idx)
    Js = J.copy()
    Js[idx, idx] += 5.0
    np.testing.assert_allclose(Js @ ws.solve_factored(rhs), rhs, atol=1e-8 * np.max(np.abs(rhs)) * np.linalg.cond(Js))


WIDTHS = [(12, 12), (14, 14), (21, 21), (3, 5)]
"""Band widths: the 9-component system's, the torque limits' (expert.variants.limits, and its NumPy reference's in
the natural ordering) and an unsymmetric one."""


def _random_band(rng, n, kl, ku, spread=0):
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(max(0, i - kl), min(n, i + ku + 1)):
            A[i, j] = rng.normal() * 10.0 ** rng.integers(-spread, spread + 1) if rng.random() < 0.6 else 0.0
    return A


def _storage(solver, A):
    n = A.shape[0]
    abT = solver.storage(n)
    for j in range(n):
        for i in range(max(0, j - solver.ku), min(n, j + solver.kl + 1)):
            abT[j, solver.kv + i - j] = A[i, j]
    return abT


@pytest.mark.parametrize("kl, ku", WIDTHS)
@pytest.mark.parametrize("n", [1, 2, 3, 12, 13, 25, 60])
def test_band_lu_on_random_band_matrices_equals_lapack(n, kl, ku):
    """Any size (also below the band's width, where the loops' short branches run) and right-hand sides with
    zero entries (the substitutions skip them)."""
    solver = band.band_solver(kl, ku)
    rng = np.random.default_rng(3 + n)
    for trial in range(5):
        A = _random_band(rng, n, kl, ku)
        abT = _storage(solver, A)
        b = rng.normal(size=n) * (rng.random(n) < (0.5 if trial % 2 else 1.0))
        lu, piv = abT.copy(), np.zeros(n, dtype=np.int64)
        if solver.lu(lu, piv) != 0:  # a structurally singular draw (possible at small n): LAPACK agrees
            assert dgbsv(kl, ku, abT.T.copy(order="F"), b.copy())[3] != 0
            continue
        x = b.copy()
        solver.solve(lu, piv, x)
        _, _, x_lapack, info = dgbsv(kl, ku, abT.T.copy(order="F"), b.copy())
        assert info == 0
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(x, x_lapack, rtol=1e-12, atol=1e-12)
        y = np.empty(n)
        solver.matvec(abT, x, y)
        np.testing.assert_allclose(y, A @ x, rtol=1e-12, atol=1e-12 * (1 + np.abs(A).max() * np.abs(x).max()))


def _dgbtf2_dense(A, kl):
    """LAPACK's unblocked band LU (dgbtf2) written densely with NumPy: the pivot is the first largest entry of
    the column within the band, the interchange covers the columns from j on (earlier multipliers stay where
    they were computed), the multipliers are the column times the pivot's reciprocal, and the update is one
    multiply and one subtraction per entry."""
    A = A.copy()
    n = A.shape[0]
    piv = np.zeros(n, dtype=np.int64)
    for j in range(n):
        km = min(kl, n - 1 - j)
        p = int(np.argmax(np.abs(A[j : j + km + 1, j])))
        piv[j] = j + p
        if A[j + p, j] != 0.0:
            if p:
                A[[j, j + p], j:] = A[[j + p, j], j:]
            A[j + 1 : j + km + 1, j] *= 1.0 / A[j, j]
            A[j + 1 : j + km + 1, j + 1 :] -= np.outer(A[j + 1 : j + km + 1, j], A[j, j + 1 :])
    return A, piv


@pytest.mark.parametrize("kl, ku", WIDTHS)
@pytest.mark.parametrize("n", [1, 13, 60])
def test_band_lu_factors_are_those_of_dgbtf2_bit_for_bit(n, kl, ku):
    """The compiled LU (unsigned flat indices, vector-register column updates) performs dgbtf2's operations in
    its order, for every band width: its factors equal the dense NumPy transcription exactly, not just to
    rounding."""
    solver = band.band_solver(kl, ku)
    rng = np.random.default_rng(40 + n)
    for trial in range(4):
        A = _random_band(rng, n, kl, ku, spread=3)
        lu, piv = _storage(solver, A), np.zeros(n, dtype=np.int64)
        solver.lu(lu, piv)
        F, piv_ref = _dgbtf2_dense(A, kl)
        np.testing.assert_array_equal(piv, piv_ref)
        for j in range(n):
            for i in range(max(0, j - solver.kv), min(n, j + kl + 1)):
                assert lu[j, solver.kv + i - j] == F[i, j], (trial, i, j)


def test_every_newton_loop_has_the_one_band_solver():
    """The 9-component system's loops and the torque limits' Newton loop factorise with expert.core.band."""
    from expert.variants import limits

    assert K.BAND is band.band_solver(12, 12) and limits._BAND is band.band_solver(14, 14)
    with pytest.raises(ValueError, match="band widths"):
        band.band_solver(-1, 2)


def test_every_band_width_has_its_own_numba_cache_index():
    """The cache file of a compiled function is named by its qualified name and line: one per width, or two
    processes compiling two widths at once could leave one index entry pointing at the other width's code."""
    names = {band.band_solver(*w).lu.py_func.__qualname__ for w in WIDTHS}
    assert len(names) == len(WIDTHS)


def test_vector_register_update_is_the_scalar_loop_bit_for_bit():
    """``a[i:i + 12] -= b[j:j + 12] * f`` in LLVM vector operations gives the floats of the scalar loop (no
    fused multiply-add), signed zeros, infinities and NaN included, and touches nothing outside the range; so
    does the helper called from Python (its uncompiled loop)."""
    from numba import njit

    sub = band.sub_scaled_column

    @njit
    def vector(a, i, b, j, f):
        sub(a, i, b, j, f)

    @njit
    def scalar(a, i, b, j, f):
        for k in range(12):
            a[i + k] -= b[j + k] * f

    rng = np.random.default_rng(7)
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1e308])
    for trial in range(20):
        a = rng.normal(size=40) * 10.0 ** rng.integers(-300, 300, size=40)
        b = rng.normal(size=30) * 10.0 ** rng.integers(-10, 10, size=30)
        if trial % 2:
            a[rng.integers(0, 40, size=5)] = rng.choice(special, size=5)
            b[rng.integers(0, 30, size=5)] = rng.choice(special, size=5)
        i, j, f = int(rng.integers(0, 28)), int(rng.integers(0, 18)), float(rng.normal() * 10.0 ** rng.integers(-5, 5))
        x, y, z = a.copy(), a.copy(), a.copy()
        vector(x, np.uint64(i), b, j, f)
        scalar(y, i, b, j, f)
        with np.errstate(all="ignore"):  # uncompiled (what runs with NUMBA_DISABLE_JIT=1): NumPy scalars warn
            sub(z, np.uint64(i), b, j, f)
        assert x.tobytes() == y.tobytes() == z.tobytes()
    with pytest.raises(ValueError, match="multiple of 4"):
        band._sub_scaled(10)


def test_singular_and_non_finite_matrices_raise_linalg_error():
    disc = dz.Discretization.from_problem(paper_problem(1, N=8))
    ws = dz.Workspace(disc)
    U = _point(disc, 1)
    ws.assemble(U)
    col = ws.perm[20]
    ws._ab[col, :] = 0.0  # a zero column: exactly singular
    with pytest.raises(np.linalg.LinAlgError, match="zero pivot"):
        ws.factorise()
    lu, piv = np.zeros((18, K.LDAB)), np.zeros(18, dtype=np.int64)
    assert K.BAND.lu(lu, piv) == 1
    U[3, 2] = np.nan
    with pytest.raises(np.linalg.LinAlgError, match="non-finite"):
        ws.factorise(U)
    assert np.any(np.isnan(ws.residual(U)[2:4])) and not math.isfinite(ws.theta)  # NaN propagates, no crash
    with pytest.raises(np.linalg.LinAlgError, match="no factorisation"):
        ws.solve_factored(np.zeros(ws.n))


def test_workspace_checks_shapes_before_the_kernels():
    ws = dz.Workspace(dz.Discretization.from_problem(paper_problem(2, N=8)))
    with pytest.raises(ValueError, match="N x 9"):
        ws.residual(np.zeros((7, 9)))
    with pytest.raises(ValueError, match="N x 9"):
        ws.assemble(np.zeros(10))
    ws.factorise(_point(ws.disc, 0))
    with pytest.raises(ValueError, match="9 N"):
        ws.solve_factored(np.zeros(5))
    with pytest.raises(ValueError, match=r"shape \(9, 9\)"):
        ws.start(np.zeros((8, 9)))


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_workspace_start_takes_nodes_1_to_N_and_imposes_the_fixed_target(passive):
    """``Workspace.start`` (compiled) is ``X[1:]`` with the solver-fixed components of node N set to the target:
    the free (and, on the passive shoulder, implied) components keep the start's values; ``X`` is not modified."""
    task = TaskSampler(passive).sample_many(1, 3)[0]
    p = Problem.from_task(task, passive)
    disc = dz.Discretization.from_problem(p)
    X = np.random.default_rng(0).standard_normal((p.N + 1, dz.NX))
    X0 = X.copy()
    U = dz.Workspace(disc).start(X)
    expected = X[1:].copy()
    expected[-1, disc.fixed] = disc.target[disc.fixed]
    assert np.array_equal(U, expected) and np.array_equal(X, X0) and not np.shares_memory(U, X)
    assert np.array_equal(disc.fixed[:4], p.solver_fixed) and (passive == "elbow" or not disc.fixed[:4].all())


@pytest.mark.parametrize("k", [1, 2, 3, 4])
@pytest.mark.parametrize("N", [2, 3, 4])
def test_small_N_solves_or_fails_through_the_status(k, N):
    """Issue 10: N = 2..4 used to raise an AssertionError in the band stencil."""
    sol = solve(paper_problem(k, N=N), options=SolverOptions(n_starts=2, max_starts=2, max_iter=50))
    assert sol.status in (0, 1, 2, 3, 4)  # 4: converged only to roots the env's midpoint replay does not reproduce
    assert sol.success == (sol.status == 0)
    if sol.success:
        assert np.all(np.isfinite(sol.u)) and math.isfinite(sol.cost)


def test_absurd_velocities_and_non_finite_guesses_end_in_a_status():
    p = Problem("elbow", (0.0, 0.0, 1e6, -1e6), (1.0, 0.0, 0.0, 0.0), 1.0, 16)
    sol = solve(p, options=SolverOptions(n_starts=1, max_starts=1, max_iter=30))
    assert sol.status in (0, 1, 2, 3) and sol.success == (sol.status == 0)
    base = solve(paper_problem(3, N=16))
    bad = type(base)(**{**base.__dict__, "x": np.full_like(base.x, np.nan)})
    sol = solve(paper_problem(3, N=16), guess=bad, options=SolverOptions(fallback=False))
    assert not sol.success and sol.status == SINGULAR and "non-finite" in sol.message


def _warm_system(k: int, delta: float):
    """Paper problem k (N = 32) with its theta2 target moved by ``delta``, and the warm start from its optimum."""
    p = paper_problem(k, N=32)
    base = solve(p)
    xf = list(p.xf)
    xf[1] += delta
    q = Problem(p.passive, p.x0, tuple(xf), p.T, p.N)
    disc = dz.Discretization.from_problem(q)
    return disc, dz.Workspace(disc).start(warm_start(q, p, base.x, base.u, base.lam).X)


@pytest.mark.parametrize("k,delta", [(1, 0.05), (2, 0.05), (3, 0.05), (4, 0.05), (1, 1.0), (2, 1.0)])
def test_compiled_damped_newton_equals_the_python_reference(k, delta):
    """The warm path's compiled damped Newton (damped steps and chord steps included: a target moved by 1 rad
    needs step lengths down to 0.03) takes the same steps as the Python reference damped_newton
    (tests/expert/newton_reference.py) driven by the Workspace kernels."""
    disc, U0 = _warm_system(k, delta)
    ws = dz.Workspace(disc)
    shape = (disc.N, dz.NX)
    ref_res = damped_newton(
        lambda z: ws.residual(z.reshape(shape)).ravel(),
        lambda z: ws.factorise(z.reshape(shape)),
        ws.solve_factored,
        U0.ravel(),
        tol=1e-10,
        scale=ws.scale,
        max_iter=200,
    )
    res = damped_newton_compiled(dz.Workspace(disc), U0, tol=1e-10, max_iter=200)
    assert res.converged and ref_res.converged
    assert (res.iterations, res.chord_steps, len(res.residual_history)) == (
        ref_res.iterations,
        ref_res.chord_steps,
        len(ref_res.residual_history),
    )
    np.testing.assert_allclose(res.steps, ref_res.steps, rtol=1e-6)
    np.testing.assert_allclose(res.z, ref_res.z, rtol=1e-8, atol=1e-8)
    bad = U0.copy()
    bad[2, 3] = np.inf
    out = damped_newton_compiled(dz.Workspace(disc), bad)
    assert out.status == SINGULAR and "non-finite" in out.message
    if delta > 0.5:
        assert min(res.steps) < 0.5


def test_damped_newton_steps_do_not_depend_on_the_scaling_of_the_equations():
    """The step-length control is affine covariant: multiplying the equations by any non-singular diagonal
    matrix D (R -> D R, J -> D J) leaves the iterates unchanged, which a residual merit ||R||^2 does not (the
    rows of (38)-(39) mix equations of very different sizes).  Checked on the reference loop from a far warm
    start (damped steps), with the convergence test switched off for a fixed number of iterations."""
    disc, U0 = _warm_system(1, 1.0)
    ws = dz.Workspace(disc)
    shape = (disc.N, dz.NX)
    D = np.exp(np.random.default_rng(0).uniform(-6.0, 6.0, U0.size))  # row scales over 5 orders of magnitude
    runs = []
    for w in (np.ones(U0.size), D):
        res = damped_newton(
            lambda z, w=w: w * ws.residual(z.reshape(shape)).ravel(),
            lambda z: ws.factorise(z.reshape(shape)),
            lambda rhs, w=w: ws.solve_factored(rhs / w),
            U0.ravel(),
            tol=0.0,
            max_iter=6,
        )
        runs.append(res)
    a, b = runs
    assert a.iterations == b.iterations == 6 and min(a.steps) < 0.5
    np.testing.assert_allclose(a.steps, b.steps, rtol=1e-6)  # equal up to the rounding of ill-conditioned solves
    np.testing.assert_allclose(a.z, b.z, rtol=1e-6, atol=1e-6)


def test_compiled_globalized_newton_takes_the_reference_steps(monkeypatch):
    """expert.core.globalization.regularized_newton (one compiled loop) and regularized_newton_reference (its loop in
    Python) take the same steps from far-away default starts: same statuses, iterations, residual histories and
    step lengths, including starts that go through restoration steps and least-squares multiplier resets."""
    task = TaskSampler("elbow").sample_many(1, 0)[0]
    prob = Problem.from_task(task, "elbow")
    disc = dz.Discretization.from_problem(prob)
    resets = []
    ls = gl.least_squares_multipliers
    monkeypatch.setattr(gl, "least_squares_multipliers", lambda *a: resets.append(1) or ls(*a))
    statuses = set()
    for st in default_starts(prob, 8, 0):
        U0 = st.X[1:].copy()
        ws = dz.Workspace(disc)
        with np.errstate(all="ignore"):
            a = gl.regularized_newton(disc, U0, tol=1e-10, max_iter=200, workspace=dz.Workspace(disc))
            b = regularized_newton_reference(disc, U0, tol=1e-10, scale=ws.scale, max_iter=200, workspace=ws)
        assert (a.status, a.iterations, a.message) == (b.status, b.iterations, b.message), st.label
        np.testing.assert_allclose(a.residual_history, b.residual_history, rtol=1e-9)
        np.testing.assert_allclose(a.steps, b.steps, rtol=0)
        np.testing.assert_allclose(a.z, b.z, rtol=1e-9, atol=1e-9)
        statuses.add(a.status)
    assert 0 in statuses and len(resets) >= 2  # both variants reset the multipliers at least once
    bad = np.full((disc.N, dz.NX), np.nan)
    out = gl.regularized_newton(disc, bad)
    assert out.status == SINGULAR and "non-finite" in out.message
