"""The expert at any physical scale (expert.core.scaling): rescaled arms and horizons give the same trajectory,
with u and J scaled exactly."""

import numpy as np
import pytest

from expert import Problem, paper_problem, solve
from expert.core.scaling import Units, canonical, solution_in, units
from rr_env import ArmParams

N = 32


def _arm(p: ArmParams, mass: float = 1.0, length: float = 1.0) -> ArmParams:
    """Masses x mass, lengths x length, inertias x mass length^2 (alpha, beta, delta x mass length^2)."""
    il = mass * length**2
    return ArmParams(
        m1=p.m1 * mass,
        m2=p.m2 * mass,
        l1=p.l1 * length,
        l2=p.l2 * length,
        r1=p.r1 * length,
        r2=p.r2 * length,
        Iz1=p.Iz1 * il,
        Iz2=p.Iz2 * il,
    )


def _rescaled(p: Problem, mass: float = 1.0, length: float = 1.0, tau: float = 1.0) -> Problem:
    """The same task with the arm rescaled and time stretched by tau (velocities / tau)."""
    f = (1.0, 1.0, 1.0 / tau, 1.0 / tau)
    x0 = tuple(v * k for v, k in zip(p.x0, f))
    xf = tuple(None if v is None else v * k for v, k in zip(p.xf, f))
    return Problem(p.passive, x0, xf, p.T * tau, p.N, _arm(p.params, mass, length), angles=p.angles)


@pytest.fixture(scope="module")
def base():
    return {k: solve(paper_problem(k, N=N)) for k in (1, 3)}


def _check(sol, ref, torque: float, energy: float, tau: float = 1.0):
    assert sol.success, sol.message
    f = np.array([1.0, 1.0, 1.0 / tau, 1.0 / tau])
    np.testing.assert_allclose(sol.x / f, ref.x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sol.u / torque, ref.u, rtol=1e-6, atol=1e-6 * np.abs(ref.u).max())
    assert sol.cost / energy == pytest.approx(ref.cost, rel=1e-9)
    np.testing.assert_allclose(sol.t, ref.t * tau, rtol=1e-12)
    assert sol.problem.params.alpha == pytest.approx(ref.problem.params.alpha * torque * tau**2, rel=1e-12)


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("s", [1e-3, 100.0, 1e6])
def test_masses_and_inertias_scaled_by_s(base, k, s):
    """u scales by s and J by s^2; the trajectory is the same (P1 at s = 100, 1e3, 1e6 failed before the scaling)."""
    sol = solve(_rescaled(paper_problem(k, N=N), mass=s))
    _check(sol, base[k], torque=s, energy=s * s)


@pytest.mark.parametrize("k, length, tau", [(1, 10.0, 10.0), (3, 1e2, 1.0), (3, 1e-2, 1e-3), (1, 1.0, 1e3)])
def test_lengths_and_time_rescaled(base, k, length, tau):
    """Lengths x lambda (alpha x lambda^2) and time x tau: u x lambda^2 / tau^2, J x lambda^4 / tau^3."""
    sol = solve(_rescaled(paper_problem(k, N=N), length=length, tau=tau))
    torque = length**2 / tau**2
    _check(sol, base[k], torque=torque, energy=torque**2 * tau, tau=tau)


def test_paper_arm_is_solved_as_written():
    """Canonical units of the paper's arm with T in [1, 3] s are 1: no mapping, the solver sees the problem itself."""
    for k in (1, 2, 3, 4):
        assert units(paper_problem(k)).is_identity and canonical(paper_problem(k)) is None
    p = paper_problem(1)
    assert units(Problem(p.passive, p.x0, p.xf, 2.5, 16)).is_identity
    u = units(Problem(p.passive, p.x0, p.xf, 10.0, 16, _arm(p.params, mass=2.0)))
    assert u.mass == pytest.approx(2.0) and u.time == pytest.approx(10.0 / 3.0)


def test_solution_units_round_trip(base):
    sol = base[3]
    u = Units(7.0, 0.25)
    there = solution_in(sol, sol.problem, u, to_physical=True)
    back = solution_in(there, sol.problem, u, to_physical=False)
    for name in ("x", "u", "multipliers", "lam"):
        np.testing.assert_allclose(getattr(back, name), getattr(sol, name), rtol=1e-14)
    assert there.cost == pytest.approx(sol.cost * u.energy, rel=1e-12)
    # lam of the actuated row (the elbow's, lam2, for the passive shoulder) is 2 u, in both units
    np.testing.assert_allclose(there.lam[:, 1], 2.0 * there.u, rtol=1e-8, atol=1e-8 * np.abs(there.u).max())


def test_warm_start_across_scales(base):
    """A guess from the unit arm warm-starts the same task on a heavy arm (the guess is mapped too)."""
    heavy = _rescaled(paper_problem(3, N=N), mass=1e4)
    sol = solve(heavy, guess=base[3])
    assert sol.success and "warm start" in sol.how
    _check(sol, base[3], torque=1e4, energy=1e8)
