"""Torque limits |u| <= u_max by the paper's derivative multiplier and excess variable.

The formulas of :mod:`expert.variants.limits` against finite differences; problem 1 at 250 N m and a passive-elbow
sampler task at 400 N m (unconstrained peaks 329 and 689 N m) against CasADi + IPOPT with the bound as a box
on the same transcription, replayed through ``gym.make``; an infeasible limit; the CLI.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import expert.__main__ as expert_cli
from benchmarks.limits_check import limited_solver, replay_in_env
from expert import Problem, Solution, paper_problem, solve
from expert.core import formulation as fm
from expert.core.discretization import Discretization
from expert.variants import limits as L
from rr_env.integrators import rollout
from rr_env.tasks import TaskSampler

ELBOW_TASK = 53
"""Index in ``TaskSampler("elbow").sample_many(200, 0)``: unconstrained peak 688.6 N m (the suite's largest)."""


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_gradient_and_hessian_match_finite_differences(mu):
    rng = np.random.default_rng(1)
    cf = fm.coefficients(paper_problem(1).params, "elbow")
    z = rng.normal(size=(6, 2 * L.NL))
    z[:, L.IS] = np.abs(z[:, L.IS]) + 0.5
    g, H = L.gradient(cf, 2.0, mu, z), L.hessian(cf, 2.0, mu, z)
    e = 1e-6
    for i in range(2 * L.NL):
        zp, zm = z.copy(), z.copy()
        zp[:, i] += e
        zm[:, i] -= e
        np.testing.assert_allclose(
            g[:, i], (L.integrand(cf, 2.0, mu, zp) - L.integrand(cf, 2.0, mu, zm)) / (2 * e), atol=1e-7
        )
        np.testing.assert_allclose(
            H[:, :, i], (L.gradient(cf, 2.0, mu, zp) - L.gradient(cf, 2.0, mu, zm)) / (2 * e), atol=1e-7
        )
    np.testing.assert_array_equal(H, np.swapaxes(H, 1, 2))


@pytest.mark.parametrize("k", [2, 3])
def test_banded_jacobian_is_the_derivative_of_the_residual(k):
    p = paper_problem(k, N=6)
    d = L.LimitedDiscretization(Discretization.from_problem(p), 2.0, 0.3)
    rng = np.random.default_rng(k)
    U = rng.normal(size=(p.N, L.NL))
    U[:, -1] = np.cumsum(np.full(p.N, 0.7)) * p.h  # s > 0 for the barrier
    abT = L._band(*L.jacobian_blocks(d, U))  # the band storage of expert.core.band: abT[j, kv + i - j] = A[i, j]
    n, K = p.N * L.NL, L._K_NATURAL
    J = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - K), min(n, j + K + 1)):
            J[i, j] = abT[j, 2 * K + i - j]
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1e-6
        fd = (L.residual(d, U.ravel() + e) - L.residual(d, U.ravel() - e)).ravel() / 2e-6
        np.testing.assert_allclose(J[:, j], fd, atol=1e-6 * (1 + np.abs(fd).max()))


@pytest.mark.parametrize("k, mu", [(1, 0.0), (2, 0.3), (4, 1e-2)])
def test_compiled_kernels_are_the_numpy_system(k, mu):
    """expert.variants.limits_kernels (what the Newton loop runs) against the NumPy residual and band assembly
    above, fixed final rows included (problems 1 and 2: every final state fixed; 4: free theta1, dtheta1)."""
    p = paper_problem(k, N=7)
    d = L.LimitedDiscretization(Discretization.from_problem(p), 2.0, mu)
    rng = np.random.default_rng(k)
    U = rng.normal(size=(p.N, L.NL))
    U[:, -1] = np.cumsum(0.1 + np.abs(rng.normal(size=p.N))) * p.h
    R = L.residual(d, U)
    np.testing.assert_allclose(L._residual_compiled(d, U), R, rtol=0, atol=1e-13 * np.abs(R).max())
    ref = _dense(L._band(*L.jacobian_blocks(d, U)), L._K_NATURAL)
    X0, cf, lim, fixed, _ = d.packed
    pos = L._positions(p.passive)
    abT = L._BAND.storage(L.NL * p.N)
    assert L.lk.assemble(U, X0, cf, lim, fixed, pos, L._K, L._BAND.kv, abT) == 0
    perm = (np.arange(p.N)[:, None] * L.NL + pos[None, :]).ravel()  # band position of each natural unknown
    got = _dense(abT, L._K)[np.ix_(perm, perm)]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def _dense(abT, K):
    """The matrix of the band storage ``abT[j, 2 K + i - j] = A[i, j]`` (kl = ku = K)."""
    n = abT.shape[0]
    A = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - K), min(n, j + K + 1)):
            A[i, j] = abT[j, 2 * K + i - j]
    return A


def test_the_band_ordering_is_narrower_than_the_natural_one():
    """The Jacobian's pattern (generic point, both joints): 14 sub- and super-diagonals in the band ordering, 18 in
    the natural one (the generic block-tridiagonal bound: 21)."""
    for k in (1, 4):
        p = paper_problem(k, N=6)
        d = L.LimitedDiscretization(Discretization.from_problem(p), 2.0, 0.3)
        rng = np.random.default_rng(k)
        U = rng.normal(size=(p.N, L.NL))
        U[:, -1] = np.cumsum(np.full(p.N, 0.7)) * p.h
        A = _dense(L._band(*L.jacobian_blocks(d, U)), L._K_NATURAL)
        pos = L._positions(p.passive)
        perm = (np.arange(p.N)[:, None] * L.NL + pos[None, :]).ravel()
        B = np.zeros_like(A)
        B[np.ix_(perm, perm)] = A  # B[perm[a], perm[b]] = A[a, b]: the band ordering
        width = lambda M: int(np.max(np.abs(np.subtract(*np.nonzero(M)))))  # noqa: E731
        assert (width(A), width(B)) == (18, L._K) == (18, 14)


def _check_kkt(sol, umax):
    nu = np.asarray(sol.info["limits"]["nu"])
    on = np.asarray(sol.info["on_limit"])
    assert np.all(np.abs(sol.u) <= umax)
    np.testing.assert_allclose(np.abs(sol.u[on]), umax, rtol=1e-9)  # saturated arcs
    assert np.all(nu[on] > 0) and np.all(np.abs(nu[~on]) < 1e-8)  # multiplier positive exactly on the limit
    assert sol.info["limits"]["polished"]  # the paper's exact system (mu = 0)


def test_problem_1_at_250_Nm_saturates_and_ipopt_agrees(cm):
    p = dataclasses.replace(paper_problem(1, N=64), max_torque=250.0)
    sol = solve(p)
    assert sol.success, sol.message
    free = sol.info["limits"]
    assert free["unconstrained_peak"] == pytest.approx(329.4, abs=0.1)
    assert sol.cost == pytest.approx(38846.6739, rel=1e-8) and sol.cost > free["unconstrained_cost"]
    _check_kkt(sol, 250.0)
    on = np.asarray(sol.info["on_limit"])
    assert on.sum() == 28 and np.sum(np.diff(on.astype(int)) != 0) >= 2  # saturated arcs, not isolated steps
    X = rollout(p.params, p.passive, np.array(p.x0), sol.u, p.h)
    assert np.max(np.abs(X[-1] - np.array(p.xf))) < 1e-8
    base = solve(paper_problem(1, N=64))
    r = cm.solve_problem(p, x_guess=base.x, u_guess=base.u)
    assert r.success and abs(r.cost - sol.cost) <= 1e-6 * sol.cost
    assert np.max(np.abs(r.u)) <= 250.0 * (1 + 1e-7)
    d = json.loads(json.dumps(sol.to_dict()))
    back = Solution.from_dict(d)
    assert back.problem.max_torque == 250.0 and back.info["on_limit"] == sol.info["on_limit"]


@pytest.mark.parametrize("index, J", [(ELBOW_TASK, 58815.5605), (112, 51510.9144)])
def test_sampler_task_above_400_Nm_replays_in_the_env_within_the_limit(cm, index, J):
    # task 112 (peak 432 N m) needs the adaptive mu continuation: a fixed mu / 10 schedule stopped at mu = 160
    # the literal target: the winding the env would also accept needs far less (test_windings)
    task = TaskSampler("elbow").sample_many(index + 1, 0)[index].literal()
    p = dataclasses.replace(Problem.from_task(task, "elbow"), max_torque=400.0)
    sol = solve(p)
    assert sol.success, sol.message
    lim = sol.info["limits"]
    assert lim["unconstrained_peak"] > 430.0 and sol.cost >= lim["unconstrained_cost"]
    assert sol.cost == pytest.approx(J, rel=1e-8)
    _check_kkt(sol, 400.0)
    r = replay_in_env(sol)
    assert r.ok and r.final_error < 1e-6 and r.max_action <= 1.0
    assert r.energy == pytest.approx(sol.cost, rel=1e-9)
    base = solve(Problem.from_task(task, "elbow"))
    ip = cm.solve_problem(p, x_guess=base.x, u_guess=base.u)
    assert ip.success and abs(ip.cost - sol.cost) <= 1e-6 * sol.cost


def test_an_inactive_limit_returns_the_unconstrained_optimum():
    p = paper_problem(1, N=16)
    free = solve(p)
    sol = solve(dataclasses.replace(p, max_torque=1000.0))
    assert sol.success and sol.cost == free.cost and not any(sol.info["on_limit"])
    assert "limit inactive" in sol.info["limits"]["message"]


def test_an_infeasible_limit_is_a_failure_with_a_clear_message():
    # problem 1 in T = 1 s needs about 237 N m at N = 32 (IPOPT reports Infeasible_Problem_Detected below)
    sol = solve(dataclasses.replace(paper_problem(1, N=32), max_torque=100.0))
    assert not sol.success and sol.status != 0
    assert "too small" in sol.message and "100 N m" in sol.message
    assert sol.info["limits"]["stalled_at"] > 200.0


def test_cli_max_torque(capsys):
    code = expert_cli.main(["solve", "--paper-problem", "1", "--N", "32", "--max-torque", "280"])
    out = capsys.readouterr().out
    assert code == 0 and "steps on the limit" in out and "|u| <= 280 N m" in out


def test_an_inactive_limit_replays_in_the_env_with_the_limit():
    sol = limited_solver(400.0)(paper_problem(1, N=64))  # N = 64: the env refines no step
    assert sol.success and sol.problem.max_torque == 400.0 and sol.info["env_replay"]["ok"]
