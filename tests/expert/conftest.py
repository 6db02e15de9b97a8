"""Fixtures of the expert's tests: the CasADi + IPOPT reference solver (benchmarks/casadi_midpoint.py) and the
KKT reference built with CasADi (kkt_reference.py), both skipped when casadi (the ``bench`` extra) is missing."""

import importlib.util
import sys
from pathlib import Path

import pytest

CASADI_MIDPOINT = Path(__file__).resolve().parents[2] / "benchmarks" / "casadi_midpoint.py"


@pytest.fixture(scope="session")
def cm():
    """``benchmarks/casadi_midpoint.py`` as a module (IPOPT on the expert's discrete problem)."""
    pytest.importorskip("casadi")
    if "casadi_midpoint" not in sys.modules:
        spec = importlib.util.spec_from_file_location("casadi_midpoint", CASADI_MIDPOINT)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["casadi_midpoint"] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
    return sys.modules["casadi_midpoint"]


@pytest.fixture(scope="session")
def kkt_ref():
    """:mod:`tests.expert.kkt_reference` (the KKT matrix from scratch with CasADi)."""
    pytest.importorskip("casadi")
    from tests.expert import kkt_reference

    return kkt_reference
