"""Property-based tests (hypothesis) of the input contract of Problem and SolverOptions: random valid inputs never
raise, random invalid ones always raise ValueError naming the field (never another exception)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from expert import Problem, SolverOptions
from rr_env import Task
from rr_env.tasks import N_MAX
from tests.strategies import BAD_NUMBERS, SETTINGS, counts, horizons, reals, states, targets


# --------------------------------------------------------------------------------------------------------
# Problem and SolverOptions
# --------------------------------------------------------------------------------------------------------
@SETTINGS
@given(x0=states, xf=targets, T=horizons, N=counts(2, N_MAX), passive=st.sampled_from(("elbow", "shoulder")))
def test_problems_construct_or_raise_value_error(x0, xf, T, N, passive):
    try:
        p = Problem(passive, x0, xf, T, N)
    except ValueError as exc:
        assert passive == "shoulder" and "unreachable" in str(exc)  # the passive elbow reaches every target
        return
    assert p.task() == Task(x0, xf, T, N) and Problem.from_dict(p.to_dict()).to_dict() == p.to_dict()


_BAD_PROBLEM = {
    "passive": ["knee", "", "Elbow", 1],
    "x0": [(0, 0, 0), (0, 0, 0, 0, 0), "0000", 3.0, (0, math.nan, 0, 0), (0, 0, 2e6, 0), (0, 0, "1", 0)],
    "xf": [(None,) * 4, (1, 0, 0), (1, 0, math.inf, 0), (1j, 0, 0, 0)],
    "T": [0, -1.0, 1e-4, 1e4, 1e300, math.nan, "1"],
    "N": [1, 0, -3, N_MAX + 1, 10**9, 2.5, 64.0, "64"],
    "params": ["default", {"m1": 1.0}, 1.0],
}


@SETTINGS
@given(
    case=st.sampled_from([(f, v) for f, vs in _BAD_PROBLEM.items() for v in vs])
    | st.tuples(st.sampled_from(tuple(_BAD_PROBLEM)), BAD_NUMBERS)
)
def test_invalid_problems_raise_value_error(case):
    field, bad = case
    kwargs = dict(passive="elbow", x0=(0, 0, 0, 0), xf=(1, 0, 0, 0), T=1.0, N=16)
    kwargs[field] = bad
    if field == "xf" and bad is None:
        kwargs["xf"] = (None,) * 4
    with pytest.raises(ValueError, match="Problem"):
        Problem(**kwargs)


@SETTINGS
@given(tol=reals(1e-15, 1e-2), max_iter=counts(1, 10_000), n_starts=counts(1, 1000), seed=counts(0, 2**31 - 1))
def test_solver_options_accept_numpy_scalars(tol, max_iter, n_starts, seed):
    o = SolverOptions(tol=tol, max_iter=max_iter, n_starts=n_starts, seed=seed)
    assert type(o.tol) is float and type(o.n_starts) is int and o.n_starts == int(n_starts)


_BAD_OPTIONS = {
    "tol": [0, 0.0, -1e-10, 1e-16, 0.1, math.nan, "1e-10"],
    "max_iter": [0, -1, 10_001, 2.5, 200.0, "200"],
    "n_starts": [0, -1, 1001, 1.0, "16"],
    "max_starts": [0, 1001, 24.0],
    "seed": [-1, -(2**40), 0.5, "0"],
    "fallback": [0, 1, "True", None],
    "library_starts": [-1, 65, 2.0, "16"],
}


@SETTINGS
@given(
    case=st.sampled_from([(f, v) for f, vs in _BAD_OPTIONS.items() for v in vs])
    | st.tuples(st.sampled_from(tuple(_BAD_OPTIONS)), BAD_NUMBERS.filter(lambda v: not isinstance(v, (bool, np.bool_))))
)
def test_invalid_solver_options_raise_value_error(case):
    field, bad = case
    assume(not (field == "library_starts" and bad is None))  # None is its default: the arm's own count
    with pytest.raises(ValueError, match=f"SolverOptions.{field}"):
        SolverOptions(**{field: bad})


def test_the_recorded_options_keep_the_names_datasets_recorded():
    """Datasets record ``SolverOptions.to_dict()`` (training.datasets' settings and their hash): the field
    ``library_starts`` keeps its first recorded name, ``library``, so a dataset made before the rename keeps its
    settings and hash; ``from_dict`` reads the record back and rejects other keys."""
    assert SolverOptions().to_dict() == {
        "tol": 1e-10,
        "max_iter": 200,
        "n_starts": 16,
        "max_starts": 24,
        "seed": 0,
        "fallback": True,
        "library": None,
    }
    options = SolverOptions(library_starts=3, seed=2, fallback=False)
    assert SolverOptions.from_dict(options.to_dict()) == options and options.library_starts_for("elbow") == 3
    assert SolverOptions().library_starts_for("shoulder") == 2
    with pytest.raises(ValueError, match="unknown SolverOptions keys"):
        SolverOptions.from_dict({"library_starts": 3})
