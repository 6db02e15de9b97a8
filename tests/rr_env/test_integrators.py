"""rr_env.integrators: convergence orders, conservation with zero torque, agreement, the implicit midpoint equations."""

import math

import numpy as np
import pytest

from rr_env import ArmParams
from rr_env import dynamics as D
from rr_env import integrators as I
from rr_env.tasks import paper_task

P = ArmParams()
X0 = np.array([0.2, 0.7, 2.0, -3.0])


def _ratios(errors):
    e = np.asarray(errors)
    return e[:-1] / e[1:]


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
@pytest.mark.parametrize("method, order", [("midpoint", 2), ("rk4", 4)])
def test_zero_torque_invariants_converge_at_the_order(passive, method, order):
    """With u = 0 the kinetic energy (and, here for both arms, the momentum of eq. 58) is conserved; the drift
    over T = 1 s shrinks by 2^order when dt halves."""
    energy, momentum = [], []
    for N in (32, 64, 128):
        X = I.rollout(P, passive, X0, np.zeros(N), 1.0 / N, method)
        energy.append(np.abs(D.kinetic_energy(P, X) - D.kinetic_energy(P, X0)).max())
        momentum.append(np.abs(D.shoulder_momentum(P, X) - D.shoulder_momentum(P, X0)).max())
    lo, hi = 0.8 * 2**order, 1.15 * 2**order
    for errs in (energy, momentum):
        assert errs[-1] < (1e-4 if order == 2 else 1e-8)
        assert np.all((_ratios(errs) > lo) & (_ratios(errs) < hi)), errs


def test_momentum_conserved_under_elbow_torque():
    """Passive shoulder: any elbow torque leaves the momentum of eq. (58) unchanged (to the integrator's order)."""
    rng = np.random.default_rng(1)
    u = np.repeat(rng.uniform(-40, 40, 16), 8)  # piecewise constant on 16 intervals, refined below
    errs = []
    for r in (1, 2, 4):
        X = I.rollout(P, "shoulder", X0, np.repeat(u, r), 1.0 / (128 * r), "midpoint")
        errs.append(np.abs(D.shoulder_momentum(P, X) - D.shoulder_momentum(P, X0)).max())
    assert errs[-1] < 1e-4 and np.all((_ratios(errs) > 3.2) & (_ratios(errs) < 4.6)), errs


@pytest.mark.parametrize("k", [1, 4])
def test_methods_agree_with_the_reference_at_their_orders(k):
    task = paper_task(k)
    passive = "elbow" if k == 1 else "shoulder"
    u_coarse = 60.0 * np.sin(np.linspace(0.0, 2 * math.pi, 16, endpoint=False))
    x0 = np.array(task.x0)
    errs = {"midpoint": [], "rk4": []}
    for r in (8, 16, 32):  # N = 128, 256, 512 with the same piecewise-constant torque (asymptotic regime)
        u = np.repeat(u_coarse, r)
        dt = task.T / len(u)
        ref = I.rollout(P, passive, x0, u_coarse, task.T / 16, "reference")[-1]
        for m in errs:
            errs[m].append(np.abs(I.rollout(P, passive, x0, u, dt, m)[-1] - ref).max())
    assert np.all((_ratios(errs["midpoint"]) > 3.5) & (_ratios(errs["midpoint"]) < 4.5)), errs
    # RK4 approaches its asymptotic ratio 16 from above here (problem 4 spins at 5-9 rad/s): 23, 21, ...
    assert np.all((_ratios(errs["rk4"]) > 12) & (_ratios(errs["rk4"]) < 26)), errs
    assert errs["midpoint"][0] < 2e-2 and errs["rk4"][0] < 1e-4


def test_rk4_substeps_equal_smaller_steps():
    a = I.step(P, "elbow", X0, 7.0, 0.1, "rk4", substeps=4)
    b = I.rollout(P, "elbow", X0, np.full(4, 7.0), 0.025, "rk4")[-1]
    assert np.allclose(a, b, rtol=0, atol=1e-13)


def test_midpoint_solves_the_implicit_midpoint_equations():
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-3, 3, (50, 2)), rng.uniform(-8, 8, (50, 2))])
    u = rng.uniform(-300, 300, 50)
    dt = 1 / 64
    for passive in ("elbow", "shoulder"):
        xn = I.step(P, passive, x, u, dt)
        residual = xn - x - dt * D.state_derivative(P, passive, 0.5 * (x + xn), u)
        assert np.abs(residual).max() < 1e-11


def test_batched_and_single_steps_agree():
    rng = np.random.default_rng(2)
    x = np.column_stack([rng.uniform(-3, 3, (8, 2)), rng.uniform(-5, 5, (8, 2))])
    u = rng.uniform(-100, 100, 8)
    for m in ("midpoint", "rk4", "reference"):
        batched = I.step(P, "shoulder", x, u, 0.02, m)
        single = np.stack([I.step(P, "shoulder", xi, float(ui), 0.02, m) for xi, ui in zip(x, u)])
        assert np.allclose(batched, single, rtol=0, atol=1e-12), m
    assert I.step(P, "elbow", x.reshape(2, 4, 4), u.reshape(2, 4), 0.02).shape == (2, 4, 4)


def test_integrator_errors():
    with pytest.raises(ValueError, match="method must be one of"):
        I.step(P, "elbow", X0, 0.0, 0.1, method="euler")
    with pytest.raises(ValueError, match="substeps must be a positive integer"):
        I.step(P, "elbow", X0, 0.0, 0.1, method="rk4", substeps=0)
    with pytest.raises(ValueError, match="passive must be"):
        I.step(P, "knee", X0, 0.0, 0.1)


def test_midpoint_substeps_equal_smaller_steps():
    """``substeps`` is honoured by the midpoint rule too (single state and batch alike)."""
    a = I.step(P, "elbow", X0, 7.0, 0.1, "midpoint", substeps=4)
    b = X0
    for _ in range(4):
        b = I.step(P, "elbow", b, 7.0, 0.025, "midpoint")
    assert np.allclose(a, b, rtol=0, atol=1e-13)
    batch = I.step(P, "elbow", np.stack([X0, X0]), np.array([7.0, 7.0]), 0.1, "midpoint", substeps=4)
    assert np.allclose(batch, a[None], rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="substeps must be a positive integer"):
        I.step(P, "elbow", X0, 0.0, 0.1, method="midpoint", substeps=0)


def _fd_jacobians(passive, x, u, dt, eps=1e-6):
    P = ArmParams()
    A = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        A[:, j] = (I.step(P, passive, x + e, u, dt) - I.step(P, passive, x - e, u, dt)) / (2 * eps)
    du = eps * max(1.0, abs(u))
    B = (I.step(P, passive, x, u + du, dt) - I.step(P, passive, x, u - du, dt)) / (2 * du)
    return A, B


@pytest.mark.parametrize("passive", ["shoulder", "elbow"])
def test_midpoint_jacobians_match_finite_differences_and_propagate_to_second_order(passive):
    P, N, dt = ArmParams(), 32, 1.0 / 32
    t = (np.arange(N) + 0.5) / N
    u = 40.0 * np.sin(2 * np.pi * t) + 15.0 * np.cos(5 * np.pi * t)
    x = I.rollout(P, passive, np.array([0.3, -1.0, 0.5, -0.2]), u, dt)
    A, B = I.midpoint_jacobians(P, passive, x, u, dt)
    assert A.shape == (N, 4, 4) and B.shape == (N, 4)
    for k in (0, N // 2, N - 1):
        Af, Bf = _fd_jacobians(passive, x[k], u[k], dt)
        assert np.abs(A[k] - Af).max() <= 1e-7 * (1 + np.abs(Af).max())
        assert np.abs(B[k] - Bf).max() <= 1e-7 * (1 + np.abs(Bf).max())
    # the derivative: a small perturbation of the state and torque propagates linearly to second order
    dx, du, k = 1e-4 * np.array([1.0, -0.5, 2.0, 1.0]), 1e-3, 3
    nxt = I.step(P, passive, x[k] + dx, u[k] + du, dt)
    assert np.abs(nxt - x[k + 1] - A[k] @ dx - B[k] * du).max() < 1e-6
