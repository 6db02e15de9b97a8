"""The names moved by the restructure still work at their old places for one release (with a DeprecationWarning
where they are deprecated, plain re-exports where the old module still is their home's front door)."""

import importlib

import pytest

import training.bc
import training.experts
from training.common import parallel, references, rollout, spec
from training.datasets import load_demonstrations
from training.experts import expert_demonstrations

REEXPORTS = [
    ("training.agents", "Agent", "training.common.agent"), ("training.agents", "load_agent", "training.common.registry"),
    ("training.agents", "as_task_list", "training.common.agent"),
    ("training.agents", "step_index", "training.common.observation"),
    ("training.agents", "ClosedLoopExpertAgent", "training.experts"),
    ("training.suites", "OptimalReference", "training.common.references"),
    ("training.suites", "optimal_references", "training.common.references"),
    ("training.suites", "solution_from_reference", "training.common.references"),
    ("training.suites", "passive_of", "training.common.spec"), ("training.suites", "task_key", "training.common.references"),
    ("training.bc", "Demonstrations", "training.common.demonstrations"), ("training.dagger", "collect", "training.common.rollout"),
    ("training.experts", "state_from_obs", "training.common.observation"),
    ("training._parallel", "run_tasks", "training.common.parallel"), ("training._extras", "require", "training.common.extras"),
    ("training.datasets.storage", "atomic_write_bytes", "training.common.io"),
]


@pytest.mark.parametrize("old, name, new", REEXPORTS)
def test_moved_names_are_importable_from_their_old_module(old, name, new):
    assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new), name)


@pytest.mark.parametrize("name, new", [("load_minari", load_demonstrations),
                                       ("demonstrations_from_references", expert_demonstrations)])
def test_deprecated_bc_names_warn_and_work(name, new):
    with pytest.warns(DeprecationWarning, match=f"training.bc.{name} is deprecated"):
        assert getattr(training.bc, name) is new
    with pytest.warns(DeprecationWarning, match="load_references"):
        assert callable(training.bc.references_from_minari)


def test_deprecated_env_settings_warns_and_gives_the_spec():
    with pytest.warns(DeprecationWarning, match="env_spec"):
        assert training.experts.env_settings("RRPassiveElbow-v0", 200) == ("elbow", 200.0)
    assert spec.env_spec("RRPassiveElbow-v0", max_torque=200).max_torque == 200.0
    assert references.DEFAULT_CACHE and rollout.collect and parallel.run_tasks
