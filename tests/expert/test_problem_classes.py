"""The problem classes through :func:`expert.solve`: the certificate on every solve, Problem's free final time
(T=None, T_bounds, time_weight), the torque-limit field, their round trips and the CLI options."""

import json
import math

import pytest

import expert.__main__ as expert_cli
from expert import Problem, Solution, paper_problem, solve

P1 = dict(passive="elbow", x0=(0.0, -math.pi / 2, 0.0, 0.0), xf=(math.pi / 2, -math.pi / 2, 0.0, 0.0), angles="literal")


def test_every_solve_carries_the_certificate_and_it_round_trips():
    sol = solve(paper_problem(1, N=16))
    assert sol.success and sol.local_minimum is True
    c = sol.info["certificate"]
    assert c["local_minimum"] is True and c["inertia"] == [5 * 16 - 4, 4 * 16, 0]
    d = json.loads(json.dumps(sol.to_dict()))  # strict JSON
    back = Solution.from_dict(d)
    assert back.local_minimum is True and back.info == sol.info and back.cost == sol.cost


def test_free_final_time_through_solve_obeys_the_exact_law():
    # rest to rest: J(T) = J(1) / T^3 on the discrete problem, so T* = (3 J(1) / w)^(1/4)
    w = 1e4
    J1 = solve(paper_problem(1, N=16)).cost
    p = Problem(**P1, T=None, T_bounds=(0.5, 5.0), time_weight=w, N=16)
    sol = solve(p)
    law = (3.0 * J1 / w) ** 0.25
    assert sol.success and sol.problem.T == pytest.approx(law, abs=1e-5)
    assert sol.problem.T_bounds is None and sol.problem.time_weight == 0.0
    ft = sol.info["free_time"]
    assert ft["bound_active"] is None and ft["T"] == sol.problem.T and "interior optimum" in ft["message"]
    assert sol.local_minimum is True
    # the cold seed and the branch's T* by the law (no scan): every evaluated horizon has J T^3 = J(1)
    assert len(ft["curve"]) >= 2 and all(J * T**3 == pytest.approx(J1, rel=1e-8) for T, J in ft["curve"])
    json.dumps(sol.to_dict())


def test_free_time_with_zero_weight_reports_the_active_upper_bound():
    p = Problem(**P1, T=None, T_bounds=(0.5, 2.0), N=16)
    sol = solve(p)
    assert sol.success and sol.problem.T == 2.0
    assert sol.info["free_time"]["bound_active"] == "upper"
    assert "upper bound active" in sol.info["free_time"]["message"]


def test_problem_round_trips_with_the_new_fields():
    for p in (
        Problem(**P1, T=None, T_bounds=(0.5, 5), time_weight=10, N=16),
        Problem(**P1, T=1.5, N=16, max_torque=250),
        Problem(**P1, N=16),
    ):
        d = json.loads(json.dumps(p.to_dict()))
        assert Problem.from_dict(d) == p
    assert "T_bounds" not in Problem(**P1).to_dict()  # plain problems keep their dict
    assert Problem(**P1, T=None, T_bounds=(1, 2)).free_time


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(T=None), "T_bounds is not given"),
        (dict(T=1.0, T_bounds=(0.5, 2)), "T must be None when Problem.T_bounds"),
        (dict(T=None, T_bounds=(2, 1)), "T_min < T_max"),
        (dict(T=None, T_bounds=(0.5,)), "pair"),
        (dict(T=None, T_bounds=(0, 1)), "T_bounds\\[0\\]"),
        (dict(T=None, T_bounds=(0.5, 2), time_weight=-1), "time_weight must be a finite number >= 0"),
        (dict(T=None, T_bounds=(0.5, 2), time_weight=math.nan), "time_weight"),
        (dict(T=1.0, time_weight=3.0), "needs a free final time"),
        (dict(max_torque=0.0), "max_torque"),
        (dict(max_torque=-5), "max_torque"),
        (dict(max_torque=math.inf), "max_torque"),
        (dict(max_torque="400"), "max_torque"),
    ],
)
def test_problem_rejects_bad_free_time_and_limit_fields(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Problem(**P1, **kwargs)


def test_a_free_time_problem_has_no_grid():
    p = Problem(**P1, T=None, T_bounds=(0.5, 2))
    with pytest.raises(ValueError, match="free final time"):
        _ = p.h


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--free-T", "2", "1"], "TMIN < TMAX"),
        (["--free-T", "0", "1"], "--free-T"),
        (["--free-T", "0.5"], "--free-T"),
        (["--time-weight", "5"], "--time-weight needs --free-T"),
        (["--free-T", "0.5", "2", "--time-weight", "-1"], "--time-weight"),
        (["--free-T", "0.5", "2", "--T", "1"], "exclude"),
        (["--max-torque", "0"], "--max-torque"),
        (["--max-torque", "nan"], "--max-torque"),
    ],
)
def test_cli_rejects_bad_free_time_and_limit_values(argv, match, capsys, monkeypatch):
    monkeypatch.setattr(expert_cli, "solve", lambda *a, **k: pytest.fail("solved despite a bad argument"))
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(expert_cli.main(["solve", "--paper-problem", "1", "--N", "16"] + argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err and match.split()[0].strip("\\") in err


def test_cli_free_time_prints_the_optimum_and_the_certificate(capsys):
    code = expert_cli.main(["solve", "--paper-problem", "1", "--N", "16", "--free-T", "0.5", "2"])
    out = capsys.readouterr().out
    assert code == 0
    assert "local minimum: True" in out and "upper bound active" in out and "T = 2 s" in out
