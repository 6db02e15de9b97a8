"""Fixtures of the expert's tests: the CasADi + IPOPT reference solver (benchmarks/casadi_midpoint.py) and the
KKT reference built with CasADi (kkt_reference.py), both skipped when casadi (the ``bench`` extra) is missing."""

import pytest


@pytest.fixture(scope="session")
def cm():
    """:mod:`benchmarks.casadi_midpoint` (IPOPT on the expert's discrete problem)."""
    pytest.importorskip("casadi")
    from benchmarks import casadi_midpoint

    return casadi_midpoint


@pytest.fixture(scope="session")
def kkt_ref():
    """:mod:`tests.expert.kkt_reference` (the KKT matrix from scratch with CasADi)."""
    pytest.importorskip("casadi")
    from tests.expert import kkt_reference

    return kkt_reference
