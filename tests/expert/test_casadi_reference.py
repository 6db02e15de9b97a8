"""The CasADi + IPOPT reference (benchmarks/casadi_midpoint.py) solves the same discrete problem that rr_env replays.

The tests of the reference are skipped when casadi (a benchmark extra) is not installed (the ``cm`` fixture).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.expert_suite import run_suite
from expert.replay import verify_solution
from rr_env import ArmParams
from rr_env.dynamics import holonomic_theta1
from rr_env.integrators import rollout
from rr_env.tasks import Task, TaskSampler


def _replay(passive, x0, u, T):
    return rollout(ArmParams(), passive, np.asarray(x0, float), u, T / len(u), method="midpoint")


def test_problem1_replays_onto_target_and_cost_recomputes(cm):
    passive, x0, xf = cm.paper_problems()[1]
    N, T = 32, 1.0
    r = cm.solve_casadi(passive, x0, xf, T, N, x_guess=cm.guess_bump(x0, xf, N, T, 0.0, math.pi))
    assert r.success, r.status
    xs = _replay(passive, x0, r.u, T)
    np.testing.assert_allclose(xs[-1], xf, atol=1e-6)
    np.testing.assert_allclose(xs, r.x, atol=1e-6)
    assert r.cost == pytest.approx(T / N * float(np.sum(r.u**2)), rel=1e-12)
    # the low-energy optimum (the straight-line start lands on a local optimum with J about 2x higher)
    assert r.cost < 40000.0


def test_problem3_free_components_and_holonomic_constraint(cm):
    passive, x0, xf = cm.paper_problems()[3]
    N, T = 64, 1.0
    r = cm.solve_casadi(passive, x0, xf, T, N)
    assert r.success, r.status
    xs = _replay(passive, x0, r.u, T)
    np.testing.assert_allclose(xs[-1, [1, 3]], [math.pi, 0.0], atol=1e-6)
    # theta1 free: it lands on the holonomic constraint (eq. 62) up to the O(h^2) discretisation error
    assert xs[-1, 0] == pytest.approx(float(holonomic_theta1(ArmParams(), np.zeros(4), math.pi)), abs=1e-4)
    assert r.cost == pytest.approx(T / N * float(np.sum(r.u**2)), rel=1e-12)


def test_bad_input_raises(cm):
    with pytest.raises(ValueError, match="xf must have 4"):
        cm.solve_casadi("elbow", (0, 0, 0, 0), (1, 0, 0), 1.0, 16)
    with pytest.raises(ValueError, match="x0 components must be finite"):  # None is a free component
        cm.solve_casadi("elbow", (float("nan"), 0, 0, 0), (1, 0, 0, 0), 1.0, 16)
    with pytest.raises(ValueError, match="max_torque"):
        cm.solve_casadi("elbow", (0, 0, 0, 0), (1, 0, 0, 0), 1.0, 16, max_torque=-1.0)
    with pytest.raises(ValueError, match="passive"):
        cm.solve_casadi("wrist", (0, 0, 0, 0), (1, 0, 0, 0), 1.0, 16)


def test_suite_with_casadi_solver_verifies_and_resumes(cm, tmp_path):
    """The robustness suite's independent checks (benchmarks.expert_suite, expert.replay) accept IPOPT's solutions,
    reject a tampered one, and a rerun resumes."""

    calls = []

    def ipopt(problem):
        calls.append(problem)
        r = cm.solve_problem(problem)
        return SimpleNamespace(
            success=r.success,
            status=r.status,
            message=r.status,
            cost=r.cost,
            x=r.x,
            u=r.u,
            iterations=r.iterations,
            how="ipopt from the straight line",
        )

    out = tmp_path / "suite.jsonl"
    first = run_suite("shoulder", 3, seed=1, out=out, solve=ipopt, progress=False)
    assert first.n_solved == 3 and len(calls) == 3
    again = run_suite("shoulder", 5, seed=1, out=out, solve=ipopt, progress=False)
    assert len(calls) == 5 and again.n_tasks == 5  # the first three came from the file
    assert [r.index for r in again.results] == list(range(5))
    assert max(r.replay_error for r in again.results) <= 1e-6

    pb = calls[0]
    r = cm.solve_problem(pb)
    assert verify_solution(pb, r.u, r.cost).ok
    bad = r.u.copy()
    bad[3] += 1e-3
    v = verify_solution(pb, bad, r.cost)
    assert not v.ok and "replay misses the target" in v.message
    assert not verify_solution(pb, r.u, 1.01 * r.cost).ok


def test_suite_reports_an_unreachable_task_as_a_failure_with_its_reason():

    class Unreachable(TaskSampler):
        def sample_many(self, n, seed):  # theta1(T) contradicts the holonomic constraint (eq. 62)
            return [Task(x0=(0.0, 0.0, 0.0, 0.0), xf=(1.0, math.pi, None, 0.0), T=1.0)] * n

    rep = run_suite("shoulder", 1, sampler=Unreachable("shoulder"), solve=lambda p: None, progress=False)
    (r,) = rep.failures
    assert r.status == "invalid_problem" and "holonomic" in r.message
