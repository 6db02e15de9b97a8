"""expert.resolve, the lean warm re-solve: the same solution as expert.solve from the same guess, without the
certificate; its errors; and the warm start's same-grid path (no interpolation) against the interpolation."""

import dataclasses

import numpy as np
import pytest

from expert import Problem, Solution, SolverOptions, paper_problem, resolve, solve
from expert.core.initial import warm_start
from rr_env.tasks import TaskSampler

NO_FALLBACK = SolverOptions(fallback=False)


@pytest.fixture(scope="module", params=["elbow", "shoulder"])
def optima(request):
    """Two sampler tasks of one arm (angles modulo 2 pi, as the env's) and their cold optima."""
    passive = request.param
    tasks = TaskSampler(passive).sample_many(2, seed=5)
    return passive, [(t, solve(Problem.from_task(t, passive))) for t in tasks]


def _rest_of_task(passive, task, sol, k):
    """The re-solve of the closed-loop expert at step k: the rest of the task from x_k, warm from the plan."""
    left = task.N - k
    q = Problem(passive, tuple(float(v) for v in sol.x[k]), task.xf, left * task.dt, left)
    guess = dataclasses.replace(
        sol, problem=q, t=q.t, x=sol.x[k:], u=sol.u[k:], lam=sol.lam[k:], multipliers=sol.multipliers[k:]
    )
    return q, guess


def _moved_target(sol, delta=0.02):
    p = sol.problem
    xf = list(p.xf)
    for i in (0, 1) if p.passive == "elbow" else (1,):
        if xf[i] is not None:
            xf[i] += delta
    return dataclasses.replace(p, xf=tuple(xf))


def _assert_same_solution(lean: Solution, full: Solution):
    assert lean.success == full.success and lean.status == full.status
    assert lean.how == full.how and lean.winding == full.winding
    np.testing.assert_array_equal(lean.cost, full.cost)  # equal, or both NaN for a failed attempt
    np.testing.assert_array_equal(lean.x, full.x)
    np.testing.assert_array_equal(lean.u, full.u)
    np.testing.assert_array_equal(lean.multipliers, full.multipliers)
    assert lean.local_minimum is None and "certificate" not in lean.info


def test_resolve_is_solve_without_the_certificate(optima):
    passive, pairs = optima
    n = 0
    for task, sol in pairs:
        assert sol.success
        cases = [_rest_of_task(passive, task, sol, k) for k in (1, task.N // 2, task.N - 6)]
        cases.append((_moved_target(sol), sol))
        for q, guess in cases:
            for opts in (NO_FALLBACK, None):
                full = solve(q, guess=guess, options=opts)
                lean = resolve(q, guess, opts)
                assert full.success and "certificate" in full.info
                _assert_same_solution(lean, full)
                n += 1
    assert n == 16
    # a late step leaves a horizon below 1 s: solved in canonical units (time unit != 1), still the same
    task, sol = pairs[0]
    q, _ = _rest_of_task(passive, task, sol, task.N - 6)
    assert q.T < 1.0


def test_resolve_from_another_grid_and_after_a_failed_warm_start():
    base = solve(paper_problem(3))
    # another N: the guess is interpolated
    fine = paper_problem(3, N=96)
    _assert_same_solution(resolve(fine, base), solve(fine, guess=base))
    # a guess far from the optimum of a very different task: the warm start fails and the fallback's multistart
    # runs, uncertified too
    p1 = paper_problem(1)
    far = dataclasses.replace(base, problem=p1)
    for opts in (None, NO_FALLBACK):
        full, lean = solve(p1, guess=far, options=opts), resolve(p1, far, opts)
        assert "certificate" in full.info
        _assert_same_solution(lean, full)


def test_resolve_with_a_torque_limit_is_solve():
    base = solve(paper_problem(3))
    lim = dataclasses.replace(paper_problem(3), max_torque=0.9 * float(np.max(np.abs(base.u))))
    full, lean = solve(lim, guess=base), resolve(lim, base)
    assert full.success == lean.success and full.cost == lean.cost
    np.testing.assert_array_equal(full.u, lean.u)


@pytest.mark.parametrize(
    "args, match",
    [
        ((paper_problem(1), None), "resolve needs a guess"),
        (("not a problem", "guess"), "problem must be an expert.Problem"),
        ((paper_problem(1), "not a solution"), "guess must be an expert.Solution or None"),
    ],
)
def test_resolve_errors(args, match):
    with pytest.raises(ValueError, match=match):
        resolve(*args)


def test_resolve_rejects_bad_options():
    base = solve(paper_problem(4))
    with pytest.raises(ValueError, match="options must be an expert.SolverOptions or None"):
        resolve(paper_problem(4), base, {"tol": 1e-8})


def _interpolated(problem, gp, x, u, lam):
    """The warm start's interpolation (its formula for another N), applied at any N."""
    Ng, N = x.shape[0] - 1, problem.N
    s, sg = np.linspace(0.0, 1.0, N + 1), np.linspace(0.0, 1.0, Ng + 1)
    smid, sgmid = (np.arange(N) + 0.5) / N, (np.arange(Ng) + 0.5) / Ng
    r = gp.T / problem.T
    xn = np.stack([np.interp(s, sg, x[:, i]) for i in range(4)], -1)
    xn[:, 2:] *= r
    un = np.interp(smid, sgmid, u) * r * r
    lamn = np.stack([np.interp(smid, sgmid, lam[:, i]) for i in range(4)], -1) * r * r
    return xn, un, lamn


def test_warm_start_on_the_same_grid_equals_the_interpolation():
    base = solve(paper_problem(2))
    p = paper_problem(2)
    q = dataclasses.replace(p, x0=(0.1, -1.5, 0.2, 0.0), T=1.3)  # same N, another horizon and start
    st = warm_start(q, base.problem, base.x, base.u, base.lam)
    xn, un, lamn = _interpolated(q, base.problem, base.x, base.u, base.lam)
    s = np.linspace(0.0, 1.0, q.N + 1)
    d0 = np.asarray(q.x0) - xn[0]
    df = np.array([0.0 if v is None else v - xn[-1, i] for i, v in enumerate(q.xf)])
    xn = xn + (1.0 - s)[:, None] * d0[None, :] + s[:, None] * df[None, :]
    np.testing.assert_array_equal(st.X[:, :4], xn)
    np.testing.assert_array_equal(st.X[1:, 4], np.cumsum(q.h * un))
    np.testing.assert_array_equal(st.X[1:, 5:], np.cumsum(q.h * lamn, axis=0))
