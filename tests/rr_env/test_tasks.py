"""Tasks: the paper's problems, validation, round trips, the conservation-law checks and the sampler."""

import json
import math

import numpy as np
import pytest

from rr_env import ArmParams, dynamics
from rr_env.tasks import PAPER_TASK_PASSIVE, Task, TaskSampler, implied_components, paper_task, wrap_angle

PI = math.pi


def test_paper_tasks_match_the_paper():
    t1, t2, t3, t4 = (paper_task(k) for k in (1, 2, 3, 4))
    assert t1.x0 == (0.0, -PI / 2, 0.0, 0.0) and t1.xf == (PI / 2, -PI / 2, 0.0, 0.0)  # eq. (54)
    assert t2.xf == (PI / 2, -PI / 2, None, 0.0) and t2.fixed == (True, True, False, True)  # eq. (55)
    assert t3.x0 == (0.0, 0.0, 0.0, 0.0) and t3.xf == (None, PI, 0.0, 0.0)  # eq. (59)
    assert t4.x0 == (0.0, 0.0, 5.0, 0.0) and t4.xf == (None, PI, None, 0.0)  # eq. (77)
    for t in (t1, t2, t3, t4):
        assert t.T == 1.0 and t.N == 64 and t.dt == pytest.approx(1 / 64)
    assert paper_task(3, N=128).dt == pytest.approx(1 / 128)
    assert PAPER_TASK_PASSIVE == {1: "elbow", 2: "elbow", 3: "shoulder", 4: "shoulder"}
    with pytest.raises(ValueError, match="paper task k"):
        paper_task(5)


def test_round_trip_through_json():
    for t in [paper_task(k) for k in range(1, 5)] + TaskSampler("shoulder").sample_many(5, seed=3):
        d = json.loads(json.dumps(t.to_dict()))
        assert Task.from_dict(d) == t
    assert Task.from_dict({"x0": [0, 0, 0, 0], "xf": [1, None, None, None]}) == Task(
        (0, 0, 0, 0), (1, None, None, None), 1.0, 64
    )


def test_coercion_to_float_tuples():
    t = Task(np.array([0, 1, 2, 3]), [np.float32(1.5), None, 2, None], T=2, N=np.int64(10))
    assert t.x0 == (0.0, 1.0, 2.0, 3.0) and all(type(v) is float for v in t.x0)
    assert t.xf == (1.5, None, 2.0, None) and type(t.T) is float and type(t.N) is int
    hash(t)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"x0": (0, 0, 0), "xf": (1, 0, 0, 0)}, "Task.x0 must have 4"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0)}, "Task.xf must have 4"),
        ({"x0": (0, math.nan, 0, 0), "xf": (1, 0, 0, 0)}, r"Task.x0\[1\] \(theta2\) must be finite"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, math.inf, 0)}, r"Task.xf\[2\] \(dtheta1\) must be finite"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, "a", 0)}, r"Task.xf\[2\]"),
        ({"x0": (0, 0, 0, 0), "xf": (None,) * 4}, "at least one"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0, 0), "T": 0.0}, "Task.T must lie in"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0, 0), "T": math.nan}, "Task.T must be finite"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0, 0), "N": 0}, "Task.N must be an integer in"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0, 0), "N": 8.0}, "Task.N must be an integer in"),
        ({"x0": (0, 0, 0, 0), "xf": (1, 0, 0, 0), "N": True}, "Task.N must be an integer in"),
        ({"x0": 3, "xf": (1, 0, 0, 0)}, "Task.x0 must be a sequence"),
    ],
)
def test_invalid_tasks_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Task(**kwargs)


def test_from_dict_errors():
    with pytest.raises(ValueError, match="unknown task keys \\['dt'\\]"):
        Task.from_dict({"x0": [0] * 4, "xf": [1, 0, 0, 0], "dt": 0.1})
    with pytest.raises(ValueError, match="missing the keys \\['xf'\\]"):
        Task.from_dict({"x0": [0] * 4})


def test_implied_components_on_the_paper_problems():
    assert implied_components(paper_task(1), "elbow") == ()
    assert implied_components(paper_task(2), "elbow") == ()
    # Problem 3: p(x0) = 0, so dtheta2(T) = 0 at theta2(T) = pi forces dtheta1(T) = 0 (eq. 58).
    assert implied_components(paper_task(3), "shoulder") == (2,)
    assert implied_components(paper_task(4), "shoulder") == ()


def test_unreachable_momentum():
    # Problem 4 with dtheta1(T) fixed to something other than the momentum's 9 rad/s (eq. 81).
    t = Task((0, 0, 5, 0), (None, PI, 4.0, 0.0))
    with pytest.raises(
        ValueError,
        match=r"dtheta1 = 4.0 contradicts the conserved momentum \(eq. 58\) p\(x0\) = 22.5.*requires dtheta1\(T\) = 9.0",
    ):
        implied_components(t, "shoulder")
    assert implied_components(Task((0, 0, 5, 0), (None, PI, 9.0, 0.0)), "shoulder") == (2,)
    # Fixed velocities that no theta2 reconciles with the momentum.
    with pytest.raises(ValueError, match="no theta2"):
        implied_components(Task((0, 0, 5, 0), (None, None, 0.0, 0.0)), "shoulder")
    # ... and ones that some theta2 does: p = 22.5 = (3.5 + cos th2) * 5 at cos th2 = 1.
    assert implied_components(Task((0, 0, 5, 0), (None, None, 5.0, 0.0)), "shoulder") == ()


def test_unreachable_holonomic():
    required = float(dynamics.holonomic_theta1(ArmParams(), np.zeros(4), PI))
    assert required == pytest.approx(-1.10248, abs=1e-5)  # the paper's value after eq. (62)
    with pytest.raises(ValueError, match=r"holonomic constraint \(eq. 62\).*requires theta1\(T\) = -1.1024"):
        implied_components(Task((0, 0, 0, 0), (0.0, PI, 0.0, 0.0)), "shoulder")
    assert implied_components(Task((0, 0, 0, 0), (required, PI, 0.0, 0.0)), "shoulder") == (0, 2)
    assert implied_components(Task((0, 0, 0, 0), (required + 2 * PI, PI, None, None)), "shoulder") == (0,)
    # Nonzero momentum: theta1(T) is confined to an interval (problem 4: width T p (1/2.5 - 1/4.5) = 4 rad).
    assert implied_components(Task((0, 0, 5, 0), (6.17172, PI, None, 0.0)), "shoulder") == ()
    with pytest.raises(ValueError, match="outside the range"):
        implied_components(Task((0, 0, 5, 0), (2.0, PI, None, 0.0)), "shoulder")
    with pytest.raises(ValueError, match="passive must be"):
        implied_components(paper_task(1), "wrist")


def test_sampler_is_deterministic_and_follows_its_table():
    for passive in ("elbow", "shoulder"):
        s = TaskSampler(passive)
        a, b, c = s.sample_many(50, seed=7), s.sample_many(50, seed=7), s.sample_many(50, seed=8)
        assert a == b and a != c
        for t in a:
            assert -PI <= t.x0[0] <= PI and -PI <= t.x0[1] <= PI and 1.0 <= t.T <= 3.0 and t.N == 64
            assert implied_components(t, passive) == ()
            if passive == "elbow":
                assert t.x0[2:] == (0.0, 0.0) and t.xf[2:] == (0.0, 0.0)
                assert abs(t.xf[0] - t.x0[0]) <= PI / 2 and abs(t.xf[1] - t.x0[1]) <= PI / 2
            else:
                assert t.fixed == (False, True, False, True) and t.xf[3] == 0.0
                assert max(abs(t.x0[2]), abs(t.x0[3])) <= 2.0 and abs(t.xf[1] - t.x0[1]) <= PI
        # The batched form used by the vector env reproduces sample().
        rng1, rng2 = np.random.default_rng(1), np.random.default_rng(1)
        t = s.sample(rng1)
        x0, xf, T = s.task_arrays(s.draw(rng2)[None])
        assert tuple(x0[0]) == t.x0 and T[0] == t.T
        assert [None if math.isnan(v) else v for v in xf[0]] == list(t.xf)


def test_sampler_validation():
    with pytest.raises(ValueError, match="passive"):
        TaskSampler("wrist")
    with pytest.raises(ValueError, match="TaskSampler.T_range must be positive"):
        TaskSampler("elbow", T_range=(0.0, 1.0))
    with pytest.raises(ValueError, match="TaskSampler.velocity_range must have low <= high"):
        TaskSampler("elbow", velocity_range=(1.0, -1.0))
    with pytest.raises(ValueError, match="TaskSampler.N"):
        TaskSampler("elbow", N=0)


def test_wrap_angle():
    assert wrap_angle(PI) == PI and wrap_angle(-PI) == PI and wrap_angle(3 * PI / 2) == pytest.approx(-PI / 2)


def test_wrap_angle_float_and_array_agree():
    a = np.array([-3 * math.pi, -math.pi, -1.0, 0.0, math.pi, 3 * math.pi, 7.5, -7.5])
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    assert np.allclose(w, [wrap_angle(float(v)) for v in a], rtol=0, atol=1e-12)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
