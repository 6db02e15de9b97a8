"""The expert's solver: the paper's problems, independent replay, warm starts, honest failure reporting."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from expert import Problem, Solution, SolverOptions, paper_problem, solve
from expert.core import discretization as dz
from expert.core import multistart as ms
from expert.core import nodes
from expert.core.initial import LADDER, bump_states, iter_default_starts, start_from
from expert.core.newton import NewtonResult
from expert.replay import verify_solution
from expert.solution import SPURIOUS
from rr_env import ArmParams
from rr_env.dynamics import holonomic_theta1, mass_matrix_c, momentum_c, shoulder_momentum
from rr_env.integrators import rollout
from rr_env.tasks import TaskSampler

# Lowest J of the same discrete problem found by CasADi + IPOPT from 37 starts per problem (independent check;
# tests/data/ipopt_paper_optima.json says which command produced them); the paper's numbers are 34518.5 and 5647.2.
IPOPT = json.loads((Path(__file__).resolve().parents[1] / "data" / "ipopt_paper_optima.json").read_text())
IPOPT_J = {int(k): v["lowest_J"] for k, v in IPOPT["N64"]["problems"].items()}


@pytest.fixture(scope="module")
def paper_solutions():
    return {k: solve(paper_problem(k)) for k in (1, 2, 3, 4)}


def assert_replays(sol: Solution, atol: float = 1e-6) -> None:
    """Independent verification: rr_env's midpoint integrator driven by sol.u reaches the fixed target."""
    p = sol.problem
    x = rollout(p.params, p.passive, np.array(p.x0), sol.u, p.h, method="midpoint")
    for i, target in enumerate(p.xf):
        if target is not None and i not in sol.implied:
            assert abs(x[-1, i] - target) < atol, (i, x[-1, i], target)
    np.testing.assert_allclose(x, sol.x, atol=1e-6)
    assert sol.cost == pytest.approx(p.h * float(np.sum(sol.u**2)), rel=1e-12)
    assert sol.cost == pytest.approx(float(np.sum(np.diff(p.t) * sol.u**2)), rel=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_paper_problems_from_the_default_initialiser(paper_solutions, k):
    sol = paper_solutions[k]
    assert sol.success and sol.status == 0, sol.message
    assert sol.cost == pytest.approx(IPOPT_J[k], rel=1e-7)
    assert "multistart" in sol.how and sol.starts
    assert_replays(sol)


def test_problem_1_low_energy_optimum_and_paper_value(paper_solutions):
    sol = paper_solutions[1]
    assert abs(sol.cost - 34518.5) / 34518.5 < 1e-3  # within 0.1 % of the paper
    # the multistart really saw worse local optima and kept the lowest
    costs = [r.cost for r in sol.starts if r.converged]
    assert min(costs) == pytest.approx(sol.cost) and max(costs) > 1.5 * sol.cost


def test_problem_3_holonomic_constraint_eq62(paper_solutions):
    sol = paper_solutions[3]
    p = sol.problem
    theta1_eq62 = float(holonomic_theta1(p.params, np.array(p.x0), math.pi))
    assert theta1_eq62 == pytest.approx(-1.10248, abs=1e-5)
    # discretisation error of the midpoint rule, O(h^2): 5.3e-6 at N = 64
    assert abs(sol.x[-1, 0] - theta1_eq62) < 2e-5
    assert sol.implied == (2,) and abs(sol.implied_error[0]) < 1e-5  # dtheta1(T) = 0 is implied and freed
    assert np.ptp(shoulder_momentum(p.params, sol.x)) < 5e-4  # midpoint conserves p to O(h^2)


def test_problem_3_error_is_second_order():
    e = {}
    for N in (32, 64):
        sol = solve(paper_problem(3, N=N))
        e[N] = sol.x[-1, 0] - float(holonomic_theta1(sol.problem.params, np.array(sol.problem.x0), math.pi))
    assert 3.0 < e[32] / e[64] < 5.0


def test_problem_4_momentum_checks_eq78_eq81(paper_solutions):
    sol = paper_solutions[4]
    p = sol.problem
    c1 = -float(momentum_c(p.params, p.x0[1], p.x0[2], p.x0[3]))
    assert c1 == pytest.approx(-22.5)
    b11, b12, _ = mass_matrix_c(p.params, float(sol.x[-1, 1]))
    w1_eq81 = (-c1 - b12 * sol.x[-1, 3]) / b11
    assert w1_eq81 == pytest.approx(9.0, abs=1e-9)
    assert abs(sol.x[-1, 2] - w1_eq81) < 3e-3  # O(h^2) momentum drift of the midpoint rule (1.6e-3)
    assert sol.x[-1, 2] == pytest.approx(9.00163, abs=1e-4)  # the paper's value
    # theta1(T) by quadrature of eq. (80) along the computed theta2(t) (the paper's check gives 6.18705)
    th2, w2 = sol.x[:, 1], sol.x[:, 3]
    b11, b12, _ = mass_matrix_c(p.params, th2)
    rate = -(b12 * w2 + c1) / b11
    theta1 = float(np.sum(0.5 * (rate[1:] + rate[:-1]) * p.h))
    assert abs(sol.x[-1, 0] - theta1) < 5e-3
    assert sol.x[-1, 0] == pytest.approx(6.17, abs=0.02)


def test_multipliers_obey_the_control_row(paper_solutions):
    """Row X5 of (38)-(39): 2 u - lam . S = 0, i.e. the actuated row's multiplier is 2 u."""
    for _k, sol in paper_solutions.items():
        j = 0 if sol.problem.passive == "elbow" else 1
        np.testing.assert_allclose(sol.lam[:, j], 2.0 * sol.u, atol=1e-6 * (1 + np.max(np.abs(sol.u))))
        np.testing.assert_allclose(np.diff(sol.multipliers, axis=0) / sol.problem.h, sol.lam, atol=1e-8)


def test_warm_start_from_a_neighbouring_task_and_another_N(paper_solutions):
    base = paper_solutions[1]
    p = base.problem
    q = Problem(p.passive, p.x0, (p.xf[0], p.xf[1] + 0.05, 0.0, 0.0), p.T, p.N, angles="literal")
    warm = solve(q, guess=base)
    assert warm.success and warm.how.startswith("warm start")
    assert warm.iterations <= 8
    cold = solve(q)
    assert warm.cost == pytest.approx(cold.cost, rel=1e-8)
    assert_replays(warm)
    fine = solve(p.with_N(128), guess=base)
    assert fine.success and fine.iterations <= 8
    assert fine.cost == pytest.approx(IPOPT["N128"]["problems"]["1"]["lowest_J"], rel=1e-7)  # IPOPT at N = 128


@pytest.mark.parametrize("passive", ["elbow", "shoulder"])
def test_random_tasks_replay(passive):
    for task in TaskSampler(passive).sample_many(6, seed=11):
        sol = solve(Problem.from_task(task, passive))
        assert sol.success, (task, sol.message)
        assert_replays(sol)


def test_non_convergence_is_reported_not_hidden():
    sol = solve(paper_problem(1), options=SolverOptions(max_iter=2, n_starts=1, max_starts=1))
    assert not sol.success and sol.status in (1, 2, 3)
    assert "no start converged" in sol.message and sol.residual_norm > 0
    assert len(sol.starts) == 1 and not sol.starts[0].converged


def test_solution_dict_round_trip(paper_solutions):
    sol = paper_solutions[4]
    d = json.loads(json.dumps(sol.to_dict()))
    back = Solution.from_dict(d)
    np.testing.assert_array_equal(back.x, sol.x)
    np.testing.assert_array_equal(back.u, sol.u)
    assert back.cost == sol.cost and back.problem == sol.problem and back.starts == sol.starts


def test_paper_problem_definitions():
    p = paper_problem(2, N=32)
    assert (p.passive, p.N, p.T) == ("elbow", 32, 1.0)
    assert p.xf == (math.pi / 2, -math.pi / 2, None, 0.0)
    assert paper_problem(3).implied == (2,) and paper_problem(4).implied == ()
    assert Problem.from_task(p.task(), "elbow") == p
    assert Problem.from_task("elbow", p.task()) == p  # also in the order of Problem(passive, ...)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(passive="knee"), "passive"),
        (dict(x0=(0, 0, 0)), "x0"),
        (dict(x0=(0, float("nan"), 0, 0)), "finite"),
        (dict(xf=(None, None, None, None)), "at least one"),
        (dict(T=0.0), "Problem.T must lie in"),
        (dict(N=1), r"Problem.N must be an integer in \[2, 100000\]"),
        (dict(N=2.5), "N"),
        (dict(params="default"), "params"),
    ],
)
def test_bad_problems_raise(kwargs, match):
    args = dict(passive="elbow", x0=(0, 0, 0, 0), xf=(1, 0, 0, 0), T=1.0, N=16)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Problem(**args)


def test_unreachable_shoulder_task_raises():
    with pytest.raises(ValueError, match="unreachable"):
        Problem("shoulder", (0, 0, 0, 0), (0.5, math.pi, None, 0.0), 1.0, 64)  # eq. 62 forces theta1 = -1.1025
    with pytest.raises(ValueError, match="unreachable"):
        Problem("shoulder", (0, 0, 1.0, 0), (None, 1.0, 0.0, 0.0), 1.0, 64)  # momentum cannot vanish


def test_bad_solver_arguments_raise():
    with pytest.raises(ValueError, match="tol"):
        SolverOptions(tol=-1.0)
    with pytest.raises(ValueError, match="n_starts"):
        SolverOptions(n_starts=0)
    with pytest.raises(ValueError, match="problem"):
        solve("problem 1")
    with pytest.raises(ValueError, match="guess"):
        solve(paper_problem(3), guess=np.zeros(3))


def test_other_arm_parameters():
    params = ArmParams(m1=2.0, l1=0.7, r1=0.3, m2=0.8, r2=0.6, Iz1=0.5, Iz2=0.3)
    sol = solve(Problem("shoulder", (0.1, 0.2, 0.5, -0.3), (None, 1.5, None, 0.0), 1.5, 64, params))
    assert sol.success
    assert_replays(sol)


def test_multistart_skips_converged_starts_whose_controls_do_not_replay(monkeypatch):
    """A converged start whose controls miss the target on replay (a spurious root of the midpoint equations)
    is never the returned optimum: the next-lowest converged start that replays is; if none replays, the solve
    fails with status 4."""
    p = paper_problem(1, N=32)
    base = solve(p, options=SolverOptions(n_starts=8))
    conv = sorted({round(r.cost, 6) for r in base.starts if r.converged})
    assert base.success and len(conv) >= 2 and "rejected" not in base.how
    lowest = base.cost
    real = ms._ReplayCheck.replays
    calls = []

    def fake(self, res):  # the lowest-J root "does not replay"
        calls.append(1)
        J = dz.objective(self.disc, res.z)
        return False if abs(J - lowest) <= 1e-6 * lowest else real(self, res)

    monkeypatch.setattr(ms._ReplayCheck, "replays", fake)
    sol = solve(p, options=SolverOptions(n_starts=8))
    assert sol.success and sol.cost > lowest * (1 + 1e-6) and abs(sol.cost - conv[1]) <= 1e-5 * conv[1]
    assert "rejected" in sol.how and "spurious" in sol.how
    assert len(calls) <= sum(r.converged for r in sol.starts)  # lazily: each start replayed at most once
    monkeypatch.setattr(ms._ReplayCheck, "replays", lambda self, res: False)
    bad = solve(p, options=SolverOptions(n_starts=4, max_starts=6))
    assert not bad.success and bad.status == SPURIOUS and "spurious" in bad.message


def test_a_spurious_root_of_the_midpoint_equations_is_not_returned():
    """Problem 4 at N = 2 (h = 0.5 s, 5 rad/s at the start): both starts converge to a root of (38)-(39) whose
    controls, replayed by the env's midpoint stepper, miss the target; before the replay check solve reported it
    as a success."""
    p = paper_problem(4, N=2)
    sol = solve(p, options=SolverOptions(n_starts=2, max_starts=2, max_iter=50))
    assert all(r.converged for r in sol.starts)
    assert sol.status == SPURIOUS and not sol.success
    assert not verify_solution(p, sol.u, sol.cost).ok


def test_replay_check_accepts_a_real_solution_and_rejects_perturbed_controls():
    p = paper_problem(3, N=32)
    sol = solve(p)
    disc = dz.Discretization.from_problem(p)
    chk = ms._ReplayCheck(p, disc, [])
    U = nodes.nodes_from_trajectory(sol.x, sol.u, sol.lam, p.h)[1:]
    res = NewtonResult(U.ravel(), True, 0, "", 0, 0.0, (), (), float("nan"))
    assert chk.replays(res)
    U2 = U.copy()
    U2[:, 4] *= 1.01  # 1 % more torque everywhere: the replay misses the target
    assert not chk.replays(res._replace(z=U2.ravel()))


def test_multistart_stops_when_its_first_starts_agree_and_keeps_the_optimum(monkeypatch):
    """Problem 4 (the passive shoulder's one basin): the first ms.AGREE["shoulder"] default starts all converge to
    one J, the multistart stops there and returns the optimum that every start reaches; problem 2 (the passive
    elbow, several optima): no stop, every default start runs."""
    p4, p2 = paper_problem(4, N=32), paper_problem(2, N=32)
    early, early2, agree = solve(p4), solve(p2), ms.AGREE["shoulder"]
    monkeypatch.setattr(ms, "AGREE", {"elbow": None, "shoulder": None})
    full, full2 = solve(p4), solve(p2)
    assert len(full.starts) == 16 and len(early.starts) == agree < 16
    assert f"stopped: the first {agree} starts all reached it" in early.how
    assert all(abs(r.cost - full.cost) <= 1e-9 * full.cost for r in full.starts)  # one basin: the stop is exact
    assert early.success and early.local_minimum and abs(early.cost - full.cost) <= 1e-9 * full.cost
    np.testing.assert_allclose(early.u, full.u, rtol=0, atol=1e-6 * np.abs(full.u).max())
    assert len(early2.starts) == len(full2.starts) == 16 and "stopped" not in early2.how
    assert early2.cost == full2.cost and np.array_equal(early2.u, full2.u)  # no stop: the same floats


def test_lazy_default_starts_are_the_listed_ones():
    """The multistart builds its default starts one at a time (the line computed once): the same node vectors,
    to the bit, as building each start from scratch."""
    p = paper_problem(2, N=16)
    lazy = list(iter_default_starts(p, 9, 3))
    rng = np.random.default_rng(3)
    amps = list(LADDER) + [(rng.uniform(-2.5 * math.pi, 2.5 * math.pi), rng.uniform(-math.pi, math.pi)) for _ in "ab"]
    for s, (pa, aa) in zip(lazy, amps, strict=True):
        assert np.array_equal(s.X, start_from(p, bump_states(p, pa, aa), "").X)
