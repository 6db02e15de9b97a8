"""Small datasets and the tiny branch atlas shared by the dataset, env-settings, learner and atlas tests (passive
shoulder datasets, N = 16: ~0.1 s a solve)."""

from __future__ import annotations

import pytest

from rr_env import TaskSampler
from tests.training.small_atlas import TINY
from tests.training.small_datasets import LOW_TORQUE, SMALL, SMALL_ELBOW
from training.atlas.build import build_atlas
from training.common.references import optimal_references
from training.datasets import generate


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """``(directory, summary)`` of :data:`small_datasets.SMALL`, generated on a pool of two workers."""
    out = tmp_path_factory.mktemp("ds")
    return out, generate(SMALL, out, workers=2)


@pytest.fixture(scope="session")
def small_elbow_dataset(tmp_path_factory):
    """``(directory, summary)`` of :data:`small_datasets.SMALL_ELBOW`, generated inline."""
    out = tmp_path_factory.mktemp("elbow")
    return out, generate(SMALL_ELBOW, out, workers=0)


@pytest.fixture(scope="session")
def low_torque_dataset(tmp_path_factory):
    """``(directory, summary)`` of :data:`small_datasets.LOW_TORQUE`, generated inline."""
    out = tmp_path_factory.mktemp("low")
    return out, generate(LOW_TORQUE, out, workers=0)


@pytest.fixture(scope="session")
def shoulder_references():
    """Cold solves of 8 passive-shoulder tasks (N = 64) of the training stream seed 11, not cached."""
    return optimal_references(TaskSampler("shoulder").sample_many(8, seed=11), "RRPassiveShoulder-v0", cache_dir=None)


@pytest.fixture(scope="session")
def tiny_atlas():
    """The atlas of :data:`small_atlas.TINY`, built inline."""
    return build_atlas(TINY, workers=0)
