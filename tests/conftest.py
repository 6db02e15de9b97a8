"""Test-session setup: compile (or load from numba's cache) the env kernels once, before the first test."""

import pytest


@pytest.fixture(scope="session", autouse=True)
def _warm_env_kernels():
    from rr_env import _kernels

    _kernels.warm_up()
