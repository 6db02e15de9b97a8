"""Every input of the expert finishes in time that grows as documented, or is refused by a documented limit.

* The winding search (expert.variants.windings): a plan that would span more than ``MAX_SPAN`` windings is a
  ``ValueError`` before any solve; a search solves at most ``MAX_WINDINGS`` windings, and one stopped by that
  limit says so (status 1); a lower bound costs the same however many turns the target is away.
* The second-order certificate (expert.core.certificate): above ``DENSE_MAX_N`` it never runs the dense
  eigendecomposition (O(N^3) time, O(N^2) memory), whatever the block LDL^T finds.
* The globalised Newton's multiplier reset (expert.core.globalization.least_squares_multipliers) stays banded.
"""

import dataclasses
import math
import tracemalloc

import numpy as np
import pytest

from expert import Problem, SolverOptions, paper_problem, resolve, solve
from expert.core import certificate
from expert.core import discretization as dz
from expert.core.certificate import DENSE_MAX_N, certify
from expert.core.globalization import least_squares_multipliers
from expert.variants.windings import MAX_SPAN, MAX_WINDINGS, literal, lower_bound, plan, search
from rr_env import TaskSampler

SPIN = Problem(passive="elbow", x0=(0, 0, 1e6, 0), xf=(1, 0, 0, 0), T=1.0, N=16)
"""The shoulder spinning at 1e6 rad/s: the passive-link deficit puts the predicted winding 698,892 turns away."""


def _no_solve(problem, *, guess=None, options=None):
    raise AssertionError(f"a winding was solved: {problem.describe()}")


def test_a_plan_beyond_the_span_limit_is_refused_before_any_solve():
    with pytest.raises(ValueError, match="MAX_SPAN") as exc:
        plan(SPIN)
    assert "698892" in str(exc.value) and "angles='literal'" in str(exc.value)
    with pytest.raises(ValueError, match="MAX_SPAN"):
        search(SPIN, _no_solve, SolverOptions(library_starts=0))
    with pytest.raises(ValueError, match="MAX_SPAN"):
        solve(SPIN)
    # the way out the message names: a literal target (here the one the spin stops at) is solved as written
    lit = dataclasses.replace(SPIN, angles="literal")
    assert plan(lit).base == (0, 0)  # no windings: nothing to refuse
    # a spin the search handles today keeps its plan
    slow = dataclasses.replace(SPIN, x0=(0, 0, 100.0, 0))
    assert abs(plan(slow).center[1] - plan(slow).base[1]) <= MAX_SPAN


def test_the_search_solves_at_most_max_windings_windings_and_says_when_it_stopped():
    """An energy profile that falls at every further winding (no lower bound applies: theta2 free) would be
    followed for ever; the search stops at MAX_WINDINGS windings and reports status 1."""
    p = Problem("elbow", (0, 0, 0, 0), (0.5, None, 0, 0), T=1.0, N=8)
    assert lower_bound(literal(p, (5, 0))) == 0.0
    template = solve(literal(p, (0, 0)), options=SolverOptions(n_starts=1, max_starts=1))
    assert template.success
    calls = []

    def falling(lp, *, guess=None, options=None):
        calls.append(round((lp.xf[0] - p.xf[0]) / (2 * math.pi)))
        if len(calls) > 50 * MAX_WINDINGS:
            raise RuntimeError("the search does not stop")
        return dataclasses.replace(template, problem=lp, cost=1e6 - calls[-1])

    sol = search(p, falling, SolverOptions(library_starts=0))
    assert 0 < len(set(calls)) <= MAX_WINDINGS
    assert not sol.success and sol.status == 1 and "MAX_WINDINGS" in sol.message
    assert sol.info["windings"]["limit_reached"] and "stopped" in sol.how
    assert sol.winding == (max(calls), 0)  # the best winding it reached, as every other field says


def test_a_bound_is_exact_and_cheap_however_many_turns_away():
    """Rest to rest, the passive elbow's bound is 12 (alpha - 2 beta)^2 Q^2 / T^3 with Q linear along the
    diagonal: sqrt(bound) must grow by the same step per turn near (summed piece by piece) and 150,000 turns away
    (by the periodicity: before, that bound summed 38 million pieces)."""
    task = TaskSampler("elbow").sample_many(1, 101)[0]
    p = Problem.from_task(task, "elbow")
    r = lambda k: math.sqrt(lower_bound(literal(p, (k, -k))))  # noqa: E731
    near = r(11) - r(10)
    for k in (2_000, 150_000):  # (a literal target angle lies within 1e6 rad: |k| <= 159,154)
        assert r(k + 1) - r(k) == pytest.approx(near, rel=1e-9)
    assert r(150_000) == pytest.approx(r(10) + (150_000 - 10) * near, rel=1e-9)


def test_large_N_certificates_never_run_the_dense_eigendecomposition(monkeypatch):
    """Paper problem 1 at N = 2048: the block LDL^T's smallest pivot ratio is 8.7e-9 (it falls like h..h^2);
    before, that sent the certificate to scipy.linalg.eigh of an 18432 x 18432 matrix (2.7 GB, minutes)."""
    p = paper_problem(1, N=2048)
    sol = resolve(p, guess=solve(paper_problem(1)))
    assert sol.success

    def dense(*args, **kwargs):
        raise AssertionError("the dense eigendecomposition ran above DENSE_MAX_N")

    monkeypatch.setattr(certificate, "inertia_dense", dense)
    c = certify(p, sol)
    assert c.method == "block-ldl" and c.local_minimum is True and c.inertia == (5 * 2048 - 4, 4 * 2048, 0)
    # a pivot the block method cannot decide is undecided there, and says why (no dense fallback)
    c = certify(p, sol, pivot_rtol=1e-4)  # scaled to 3.9e-7 at N = 2048
    assert c.local_minimum is None and c.method == "block-ldl" and f"N <= {DENSE_MAX_N}" in c.message
    with pytest.raises(ValueError, match="dense_max_n"):
        certify(p, sol, method="dense")


def test_the_dense_fallback_still_decides_small_N():
    """At N <= DENSE_MAX_N nothing changed: the block method's threshold, and the dense fallback behind it."""
    p = paper_problem(1, N=32)
    sol = solve(p)
    c = certify(p, sol, pivot_rtol=0.5)  # every pivot "nearly singular": the dense eigh decides
    assert c.method == "dense-eigh" and c.local_minimum is True
    assert np.isclose(certify(p, sol, method="dense").min_pivot, c.min_pivot)


def _peak_bytes(f):
    tracemalloc.start()
    try:
        out = f()
        return out, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_least_squares_multiplier_reset_stays_banded_at_large_N():
    """Before, it formed the dense normal matrix of the 4N multipliers: 2.1 GB at N = 4096, 48 GB at N = 20000
    (a MemoryError inside the first start of ``python -m expert solve --paper-problem 1 --N 20000``)."""
    N = 4096
    disc = dz.Discretization.from_problem(paper_problem(1, N=N))
    U = np.random.default_rng(0).normal(size=(N, 9))
    V, peak = _peak_bytes(lambda: least_squares_multipliers(disc, U))
    assert peak < 20_000 * N, peak  # a solve needs about 10 kB per subinterval
    assert np.array_equal(V[:, :5], U[:, :5])  # only the multipliers change
    # the multipliers solve the stationarity rows in the least-squares sense: the residual is orthogonal to the
    # Jacobian's multiplier columns (the residual is linear in them)
    small = dz.Discretization.from_problem(paper_problem(1, N=32))
    Us = np.random.default_rng(1).normal(size=(32, 9))
    Vs = least_squares_multipliers(small, Us)
    wss = dz.Workspace(small)
    Rs = wss.residual(Vs).ravel()
    i, j, v = wss.jacobian_entries(Vs)
    J = np.zeros((wss.n, wss.n))
    np.add.at(J, (i, j), v)
    cols = np.flatnonzero(np.tile(np.arange(9) >= 5, 32))
    assert np.max(np.abs(J[:, cols].T @ Rs)) < 1e-8 * (1 + np.max(np.abs(J)) * np.max(np.abs(Rs)))
