"""Shared test fixtures."""

import pytest


@pytest.fixture(scope="session")
def expert_jit_warm():
    """Compile (or load from numba's on-disk cache) the expert's kernels once per test run."""
    from expert import _kernels

    _kernels.warm_up()
