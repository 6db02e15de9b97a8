"""Free final time (expert.variants.free_time): min J(T) + w T over an interval of horizons.

Oracle for the rest-to-rest problem 1: retiming is exact on the discrete problem, so J(T) = J(1) / T^3 and
T* = (3 J(1) / w)^(1/4).  Problem 4 (initial velocity 5 rad/s) has no such law and several branches.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from expert import paper_problem, solve
from expert.variants.free_time import (
    FreeTimeOptions,
    FreeTimeSolution,
    fixed_horizon,
    horizon_derivative,
    rest_to_rest,
    solve_free_time,
)

N = 16


@pytest.fixture(scope="module")
def p1():
    p = paper_problem(1, N=N)
    return p, solve(p)


def test_problem1_optimal_time_matches_the_scaling_law_and_a_fine_scan(p1):
    p, sol1 = p1
    w = 1e4
    r = solve_free_time(p, T_bounds=(0.5, 5.0), time_weight=w, solve=solve)
    assert isinstance(r, FreeTimeSolution) and r.success and r.status == 0
    assert r.bound_active is None and "interior optimum" in r.message
    T_law = (3.0 * sol1.cost / w) ** 0.25
    assert r.T == pytest.approx(T_law, rel=1e-5)
    assert r.cost == pytest.approx(sol1.cost / r.T**3, rel=1e-8)
    assert r.objective == pytest.approx(r.cost + w * r.T, rel=1e-12)
    # every evaluated horizon obeys J T^3 = J(1) (warm solves at the inner tolerance)
    JT3 = np.array([J * T**3 for T, J in r.curve])
    np.testing.assert_allclose(JT3, sol1.cost, rtol=1e-8)
    # an independent fine scan of J + w T with warm solves around the optimum
    Ts = np.linspace(0.9 * T_law, 1.1 * T_law, 41)
    F = np.array([solve(dataclasses.replace(p, T=float(T)), guess=sol1).cost + w * T for T in Ts])
    i = int(np.argmin(F))
    assert 0 < i < len(Ts) - 1
    c2, c1, _ = np.polyfit(Ts[i - 1 : i + 2], F[i - 1 : i + 2], 2)
    assert r.T == pytest.approx(-c1 / (2.0 * c2), abs=2e-4)
    assert r.objective <= F.min() + 1e-6 * abs(F.min())
    # the returned solution is the fixed-T solution at T*
    assert r.solution.problem.T == r.T and r.solution.success
    assert r.summary()["T"] == r.T and "solution" not in r.summary()


def test_stationarity_at_the_interior_optimum(p1):
    p, _ = p1
    w = 1e3
    r = solve_free_time(p, T_bounds=(0.5, 5.0), time_weight=w, solve=solve)
    assert r.bound_active is None
    assert r.dJdT == pytest.approx(-w, rel=1e-4)
    # independent central difference from the returned solution
    d = 1e-3 * r.T
    Jp = solve(dataclasses.replace(p, T=r.T + d), guess=r.solution).cost
    Jm = solve(dataclasses.replace(p, T=r.T - d), guess=r.solution).cost
    assert (Jp - Jm) / (2 * d) == pytest.approx(-w, rel=1e-4)
    assert Jp + w * (r.T + d) > r.objective and Jm + w * (r.T - d) > r.objective
    assert r.n_cold == 2 and r.n_solves < 60  # rest to rest: no cold scan


def test_zero_weight_makes_the_upper_bound_active(p1):
    p, sol1 = p1
    r = solve_free_time(p, T_bounds=(0.5, 3.0), time_weight=0.0, solve=solve)
    assert r.success and r.T == 3.0 and r.bound_active == "upper"
    assert "upper bound active" in r.message and "energy alone decreases with T" in r.message
    assert r.cost == pytest.approx(sol1.cost / 27.0, rel=1e-8)
    assert r.dJdT == pytest.approx(-3.0 * sol1.cost / 3.0**4, rel=1e-3)
    assert rest_to_rest(p) and not rest_to_rest(paper_problem(4, N=N))


def test_a_heavy_weight_makes_the_lower_bound_active(p1):
    p, sol1 = p1
    r = solve_free_time(p, T_bounds=(1.2, 3.0), time_weight=1e5, solve=solve)  # T_law = 0.80 < T_min
    assert r.T == 1.2 and r.bound_active == "lower" and "lower bound active" in r.message
    assert r.cost == pytest.approx(sol1.cost / 1.2**3, rel=1e-8)


def test_problem4_interior_optimum_without_a_scaling_law():
    """Initial velocity 5 rad/s: J(T) is not a power law; the search lands on a local minimiser of J + w T
    that a cold solve at T* does not beat."""
    p = paper_problem(4, N=N)
    w = 10.0
    r = solve_free_time(p, T_bounds=(0.5, 5.0), time_weight=w, solve=solve)
    assert r.success and r.bound_active is None
    assert r.n_cold == 1 + 2 + 1  # not rest to rest: the start, a cold scan at the two ends, the cold check
    # better than cold solves at horizons of its own choosing (a warm chain from T = 1 alone ends at 88.47)
    for T in (2.5, 3.5, 3.9, 4.5):
        assert r.objective < solve(dataclasses.replace(p, T=T)).cost + w * T
    assert r.objective < 77.25
    assert r.dJdT == pytest.approx(-w, rel=1e-3)
    cold = solve(dataclasses.replace(p, T=r.T))
    assert r.cost <= cold.cost * (1 + 1e-9)
    for s in (-1, 1):
        T = r.T * (1 + s * 0.02)
        assert solve(dataclasses.replace(p, T=T), guess=r.solution).cost + w * T > r.objective
    JT3 = [J * T**3 for T, J in r.curve]
    assert max(JT3) > 2 * min(JT3)  # no T^-3 law here


def test_bad_arguments_raise():
    p = paper_problem(1, N=4)
    for bounds in [(0.0, 1.0), (2.0, 1.0), (1.0, math.inf), (1.0,), "ab"]:
        with pytest.raises(ValueError, match="T_bounds"):
            solve_free_time(p, T_bounds=bounds, time_weight=1.0, solve=solve)
    for w in (-1.0, math.nan, "1", True):
        with pytest.raises(ValueError, match="time_weight"):
            solve_free_time(p, T_bounds=(0.5, 2.0), time_weight=w, solve=solve)
    with pytest.raises(ValueError, match="problem"):
        solve_free_time("p1", T_bounds=(0.5, 2.0), time_weight=1.0, solve=solve)
    with pytest.raises(ValueError, match="options"):
        solve_free_time(p, T_bounds=(0.5, 2.0), time_weight=1.0, options={"n_scan": 3}, solve=solve)
    with pytest.raises(ValueError, match="n_scan"):
        FreeTimeOptions(n_scan=2)
    with pytest.raises(ValueError, match="xtol"):
        FreeTimeOptions(xtol=0.0)
    with pytest.raises(ValueError, match="cold_scan"):
        FreeTimeOptions(cold_scan=1)
    for bad in (1, 10, 2.0):
        with pytest.raises(ValueError, match="n_cold_scan"):
            FreeTimeOptions(n_cold_scan=bad)


@pytest.mark.parametrize("k", [1, 4])
def test_horizon_derivative_is_the_slope_of_the_optimal_energy(k):
    """The envelope theorem: dJ/dT from one solution equals central differences of warm re-solves, also where
    the initial velocity is not zero (problem 4) and a rest-to-rest task's law gives -3 J / T."""
    p = paper_problem(k, N=N)
    T, e = 1.3, 1e-5
    sol = solve(fixed_horizon(p, T))
    up, dn = (solve(fixed_horizon(p, T + s * e), guess=sol).cost for s in (1, -1))
    d = horizon_derivative(sol)
    assert d == pytest.approx((up - dn) / (2 * e), rel=1e-6)
    if k == 1:
        assert d == pytest.approx(-3.0 * sol.cost / T, rel=1e-9)


def test_the_cold_scan_at_the_ends_reaches_the_every_point_optimum_of_problem_4():
    """Problem 4's warm chains end on different branches; the default cold scan (the two ends) finds the same
    optimum as a cold solve at every scan point, with fewer cold solves (results/free_time_scan.md)."""
    p = paper_problem(4, N=N)
    every = solve_free_time(p, (0.5, 5.0), 10.0, FreeTimeOptions(n_cold_scan=9), solve=solve)
    ends = solve_free_time(p, (0.5, 5.0), 10.0, solve=solve)
    assert every.n_cold == 9 + 1 and ends.n_cold < every.n_cold
    assert ends.objective == pytest.approx(every.objective, rel=1e-9)


def test_failed_inner_solves_are_reported_not_hidden():
    from expert import SolverOptions

    opts = FreeTimeOptions(n_scan=3, inner=SolverOptions(max_iter=1, n_starts=1, max_starts=1))
    r = solve_free_time(paper_problem(1, N=8), T_bounds=(0.5, 2.0), time_weight=1.0, options=opts, solve=solve)
    assert not r.success and r.status == 1 and "no inner solve converged" in r.message
    assert not r.solution.success and r.curve == () and math.isinf(r.objective)
    import json

    d = json.loads(json.dumps(r.summary(), allow_nan=False))
    assert d["objective"] is None and d["success"] is False


@pytest.mark.parametrize("w, bounds", [(1e4, (0.5, 5.0)), (0.0, (0.5, 3.0)), (1e5, (1.2, 3.0))])
def test_rest_to_rest_law_reaches_the_searched_optimum(w, bounds):
    """A rest-to-rest task: the branch's T* in closed form (law_horizon) with two cold and one warm solve gives the
    optimum that the scan and Brent search (cold_scan=False) converge to, with J + w T no higher."""
    p = paper_problem(2, N=N)  # dtheta1(T) free, every fixed velocity zero
    assert rest_to_rest(p)
    law = solve_free_time(p, T_bounds=bounds, time_weight=w, solve=solve)
    search = solve_free_time(p, T_bounds=bounds, time_weight=w, options=FreeTimeOptions(cold_scan=False), solve=solve)
    assert law.success and search.success and law.bound_active == search.bound_active
    assert law.n_cold == 2 and law.n_solves <= 3 < search.n_solves
    assert law.T == pytest.approx(search.T, abs=1e-5)
    assert law.objective <= search.objective * (1 + 1e-10)
    assert law.objective == pytest.approx(search.objective, rel=1e-9)
    assert law.dJdT == pytest.approx(search.dJdT, rel=1e-3)
    assert "J T^3 = const" in law.message
