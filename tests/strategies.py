"""Hypothesis strategies shared by the property-based tests of rr_env and the expert: numbers as users pass them
(Python and numpy scalars), states, targets, horizons, step counts and values that are no valid number."""

import math

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from rr_env.tasks import N_MAX, STATE_MAX, T_RANGE

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ENV_SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# numbers as users pass them: Python and numpy scalars
SCALAR_TYPES = (float, np.float64, np.float32, int, np.int64)


def _as(kind, v):
    if kind in (int, np.int64):
        return kind(round(v)) if abs(v) < 2**62 else float(v)
    return kind(v)


def reals(lo, hi):
    """Finite reals in [lo, hi], as Python floats or numpy scalars (rounded ints when the type is integral)."""
    return (
        st.tuples(st.sampled_from(SCALAR_TYPES), st.floats(lo, hi, allow_nan=False))
        .map(lambda kv: _as(*kv))
        .filter(lambda v: lo <= float(v) <= hi)
    )


def counts(lo, hi):
    return st.tuples(st.sampled_from((int, np.int64, np.int32)), st.integers(lo, min(hi, 2**31 - 1))).map(
        lambda kv: kv[0](kv[1])
    )


BAD_NUMBERS = st.sampled_from(
    [
        math.nan,
        math.inf,
        -math.inf,
        np.float32("nan"),
        "1.0",
        b"1",
        1 + 2j,
        np.complex128(1),
        None,
        [1.0],
        {"v": 1.0},
        object(),
        True,
        np.bool_(False),
    ]
)

state = reals(-STATE_MAX, STATE_MAX)
states = st.lists(state, min_size=4, max_size=4)
targets = st.lists(st.one_of(st.none(), state), min_size=4, max_size=4).filter(
    lambda xf: any(v is not None for v in xf)
)
horizons = reals(*T_RANGE)
steps = counts(1, N_MAX)
