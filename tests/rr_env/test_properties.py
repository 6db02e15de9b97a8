"""Property-based tests (hypothesis) of the input contract of Task, ArmParams and the envs' step: random valid
inputs never raise, random invalid ones always raise ValueError (never another exception), and after an error
the env's state, RNG and episode are as before."""

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import rr_env
from rr_env import ArmParams, Task
from rr_env.params import ALPHA_RANGE, FIELD_MAX, MAX_CONDITION
from rr_env.tasks import N_MAX, STATE_MAX, T_RANGE
from tests.strategies import BAD_NUMBERS, ENV_SETTINGS, SCALAR_TYPES, SETTINGS, horizons, states, steps, targets


# --------------------------------------------------------------------------------------------------------
# Task
# --------------------------------------------------------------------------------------------------------
@SETTINGS
@given(x0=states, xf=targets, T=horizons, N=steps)
def test_valid_tasks_never_raise(x0, xf, T, N):
    t = Task(x0=x0, xf=xf, T=T, N=N)
    assert t.x0 == tuple(float(v) for v in x0) and type(t.T) is float and type(t.N) is int
    assert t.xf == tuple(None if v is None else float(v) for v in xf)
    assert Task.from_dict(t.to_dict()) == t


_TASK_FIELDS = ("x0", "xf", "T", "N")


@SETTINGS
@given(
    x0=states,
    xf=targets,
    T=horizons,
    N=steps,
    field=st.sampled_from(_TASK_FIELDS),
    index=st.integers(0, 3),
    bad=st.one_of(
        BAD_NUMBERS,
        st.floats(STATE_MAX * 1.0001, 1e300),
        st.floats(-1e300, -STATE_MAX * 1.0001),
        st.sampled_from(["whole:short", "whole:long", "whole:str", "whole:scalar", "whole:none"]),
    ),
)
def test_invalid_tasks_raise_value_error(x0, xf, T, N, field, index, bad):
    kwargs = dict(x0=list(x0), xf=list(xf), T=T, N=N)
    if isinstance(bad, str) and bad.startswith("whole:"):
        if field in ("T", "N"):
            kwargs[field] = {
                "whole:short": 0,
                "whole:long": -1,
                "whole:str": "1",
                "whole:scalar": 10**30,
                "whole:none": None,
            }[bad]
        else:
            kwargs[field] = {
                "whole:short": kwargs[field][:3],
                "whole:long": kwargs[field] + [0.0],
                "whole:str": "0000",
                "whole:scalar": 1.0,
                "whole:none": None,
            }[bad]
    elif field in ("x0", "xf"):
        if bad is None and field == "xf":
            kwargs["xf"] = [None] * 4  # None is a free component; all free is the invalid case
        else:
            kwargs[field][index] = bad
    elif field == "T":
        kwargs["T"] = (
            bad if not isinstance(bad, float) or not math.isfinite(bad) else math.copysign(T_RANGE[1] * 2, bad)
        )
    else:
        kwargs["N"] = bad if not isinstance(bad, float) else 2.5
    with pytest.raises(ValueError):
        Task(**kwargs)


@SETTINGS
@given(
    T=st.one_of(st.floats(-1e300, T_RANGE[0] * 0.999), st.floats(T_RANGE[1] * 1.001, 1e300)),
    N=st.one_of(st.integers(-(10**30), 0), st.integers(N_MAX + 1, 10**30)),
)
def test_task_limits(T, N):
    with pytest.raises(ValueError, match="Task.T"):
        Task(x0=(0, 0, 0, 0), xf=(1, 0, 0, 0), T=T)
    with pytest.raises(ValueError, match="Task.N"):
        Task(x0=(0, 0, 0, 0), xf=(1, 0, 0, 0), N=N)


# --------------------------------------------------------------------------------------------------------
# ArmParams
# --------------------------------------------------------------------------------------------------------
def _log(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


@st.composite
def arms(draw):
    """Physical arms over six decades of mass and four of length (always within the documented limits)."""
    m1, m2 = draw(_log(1e-3, 1e3)), draw(_log(1e-3, 1e3))
    l1, l2 = draw(_log(1e-2, 1e2)), draw(_log(1e-2, 1e2))
    r1, r2 = l1 * draw(st.floats(0.0, 1.0)), l2 * draw(st.floats(0.0, 1.0))
    Iz1, Iz2 = m1 * l1**2 * draw(st.floats(0.01, 1.0)), m2 * l2**2 * draw(st.floats(0.01, 1.0))
    kind = draw(st.sampled_from(SCALAR_TYPES[:3]))
    return dict(
        m1=kind(m1),
        m2=kind(m2),
        l1=kind(l1),
        l2=kind(l2),
        r1=kind(min(r1, l1)),
        r2=kind(min(r2, l2)),
        Iz1=kind(Iz1),
        Iz2=kind(Iz2),
    )


def _condition_ok(kw):
    p = ArmParams.__new__(ArmParams)  # the documented formula, without validation
    for k, v in kw.items():
        object.__setattr__(p, k, float(v))
    return p.condition_number <= MAX_CONDITION and ALPHA_RANGE[0] <= p.alpha <= ALPHA_RANGE[1]


@SETTINGS
@given(kw=arms().filter(_condition_ok))
def test_valid_arms_never_raise(kw):
    p = ArmParams(**kw)
    assert all(type(v) is float for v in p.to_dict().values())
    assert p.alpha > 2 * p.beta >= 0 and p.delta > 0 and p.min_det > 0
    # the inertia-constant representative has the same dynamics constants
    q = ArmParams.from_inertia_constants(p.alpha, p.beta, p.delta)
    assert (q.alpha, q.beta, q.delta) == pytest.approx((p.alpha, p.beta, p.delta), rel=1e-12)


@SETTINGS
@given(
    kw=arms(),
    field=st.sampled_from(("m1", "m2", "l1", "l2", "r1", "r2", "Iz1", "Iz2")),
    bad=st.one_of(BAD_NUMBERS, st.floats(FIELD_MAX * 1.001, 1e308), st.floats(-1e308, -1e-300)),
)
def test_invalid_arms_raise_value_error(kw, field, bad):
    kw[field] = bad
    with pytest.raises(ValueError, match=r"ArmParams"):
        ArmParams(**kw)


@SETTINGS
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=8, max_size=8))
def test_any_floats_construct_or_raise_value_error(values):
    kw = dict(zip(("m1", "m2", "l1", "l2", "r1", "r2", "Iz1", "Iz2"), values))
    try:
        p = ArmParams(**kw)
    except ValueError:
        return
    assert math.isfinite(p.alpha) and p.condition_number <= MAX_CONDITION


# --------------------------------------------------------------------------------------------------------
# env.step
# --------------------------------------------------------------------------------------------------------
def _snapshot(env):
    base = env.unwrapped
    return (
        base.state.tolist(),
        base.energy,
        base.time,
        base.task,
        base._done,
        repr(base.np_random.bit_generator.state),
    )


valid_actions = st.one_of(
    st.floats(-1e6, 1e6, allow_nan=False).map(lambda a: np.array([a], dtype=np.float64)),
    st.floats(-1e6, 1e6, allow_nan=False, width=32).map(lambda a: np.array([a], dtype=np.float32)),
    st.floats(-1.0, 1.0).map(lambda a: [a]),
)
invalid_numeric_actions = st.one_of(
    st.sampled_from(
        [
            np.array([np.nan]),
            np.array([np.inf], dtype=np.float32),
            np.array([-np.inf]),
            np.zeros(2),
            np.zeros(()),
            np.zeros((1, 1)),
            np.zeros(0),
            [0.1, 0.2],
            [[0.3]],
        ]
    ),
    st.floats(allow_nan=False).map(lambda a: np.full(2, a)),
)


def _check_step_contract(env_id, seed, prefix, bad):
    env = gym.make(env_id)
    env.reset(seed=seed)
    for a in prefix:
        _, _, terminated, _, _ = env.step(a)
        if terminated:
            env.reset(seed=seed)
            break
    before = _snapshot(env)
    with pytest.raises(ValueError):
        env.step(bad)
    assert _snapshot(env) == before
    # the episode continues exactly as an env that never saw the bad action
    twin = gym.make(env_id)
    twin.reset(seed=seed)
    for a in prefix:
        _, _, terminated, _, _ = twin.step(a)
        if terminated:
            twin.reset(seed=seed)
            break
    a = np.array([0.25], dtype=np.float32)
    o1, r1, t1, _, i1 = env.step(a)
    o2, r2, t2, _, i2 = twin.step(a)
    assert np.array_equal(o1, o2) and r1 == r2 and t1 == t2 and i1["energy"] == i2["energy"]


@ENV_SETTINGS
@given(
    env_id=st.sampled_from(sorted(rr_env.ENV_IDS.values())),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(valid_actions, min_size=1, max_size=6),
)
def test_valid_actions_never_raise(env_id, seed, actions):
    env = gym.make(env_id)
    env.reset(seed=seed)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        assert np.all(np.isfinite(obs)) and math.isfinite(reward) and not truncated
        if terminated:
            assert "final_error" in info
            break


@ENV_SETTINGS
@given(
    env_id=st.sampled_from(sorted(rr_env.ENV_IDS.values())),
    seed=st.integers(0, 2**31 - 1),
    prefix=st.lists(valid_actions, max_size=3),
    bad=invalid_numeric_actions,
)
def test_invalid_actions_raise_and_change_nothing(env_id, seed, prefix, bad):
    _check_step_contract(env_id, seed, prefix, bad)


@pytest.mark.parametrize(
    "bad",
    [
        "0.5",
        None,
        pytest.param({"a": 0.5}, id="dict"),
        pytest.param(object(), id="object"),
        pytest.param(np.array(["0.5"]), id="str-array"),
        pytest.param(np.array([0.5 + 1j]), id="complex-array"),
        pytest.param([0.5j], id="complex-list"),
        pytest.param(np.array([object()]), id="object-array"),
    ],
)
@pytest.mark.parametrize("env_id", sorted(rr_env.ENV_IDS.values()))
def test_invalid_action_types_raise_value_error_and_change_nothing(env_id, bad):
    _check_step_contract(env_id, 3, [np.array([0.5], dtype=np.float32)], bad)


@ENV_SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    bad=st.sampled_from([np.full((3, 1), np.nan), np.zeros((2, 1)), np.zeros((3, 2)), np.array([0.1, np.inf, 0.2])]),
)
def test_vector_env_invalid_actions_change_nothing(seed, bad):
    venv = gym.make_vec("RRPassiveShoulder-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=seed)
    venv.step(np.full((3, 1), 0.1, dtype=np.float32))
    before = (venv.unwrapped.states.tolist(), [repr(r.bit_generator.state) for r in venv.unwrapped._rngs])
    with pytest.raises(ValueError):
        venv.step(bad)
    assert (venv.unwrapped.states.tolist(), [repr(r.bit_generator.state) for r in venv.unwrapped._rngs]) == before
