"""Test-session setup: compile (or load from numba's on-disk cache) the compiled kernels once per test run."""

import pytest


@pytest.fixture(scope="session", autouse=True)
def _warm_env_kernels():
    """The env's kernels (every env test uses them)."""
    from rr_env import _kernels

    _kernels.warm_up()


@pytest.fixture(scope="session")
def expert_jit_warm():
    """The expert's kernels, once per test run."""
    import expert

    expert.warm_up_kernels()


@pytest.fixture
def file_in_the_way(tmp_path):
    """A file where a command line is asked to create a folder (its bad-path checks)."""
    f = tmp_path / "a_file"
    f.write_text("x")
    return f
