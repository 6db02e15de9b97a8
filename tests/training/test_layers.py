"""The import layers of training (tools/import_structure.py reads them from the code): every module imports only its
own layer or the ones below, as SB3's algorithms import only its ``common``."""

from pathlib import Path

import pytest

from tools.import_structure import scan

ROOT = Path(__file__).resolve().parents[2]
TRAINING = scan(ROOT).of("training")

LAYERS = [
    ["training.common"],
    ["training.features", "training.suites", "training.datasets", "training.plots"],
    ["training.experts", "training.agents", "training.evaluate", "training.wrappers", "training.sb3",
     "training.callbacks", "training.score", "training.handover"],
    ["training.bc", "training.ppo", "training.plan_library", "training.suite_refine"],
    ["training.dagger", "training.plan_network"],
    ["training.benchmark"],
    ["training", "training.__main__"],
]
"""Lowest first; a module is in the layer of its longest listed prefix (training/__init__.py documents them)."""


def layer(module: str) -> int:
    best, found = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, found = len(p), i
    assert found is not None, f"{module} is in no layer"
    return found


@pytest.mark.parametrize("module", sorted(TRAINING.modules))
def test_a_module_imports_only_its_layer_and_the_ones_below(module):
    upward = [f"{i} (layer {layer(i.target)} > {layer(module)})" for i in TRAINING.imports
              if i.module == module and i.target.split(".")[0] == "training" and i.target != "training"
              and layer(i.target) > layer(module)]
    assert upward == []


def test_training_imports_its_modules_at_module_level():
    """(No cycle and no private import: tests/test_import_structure.py.)  Optional extras stay function-level."""
    assert [str(i) for i in TRAINING.function_level()] == []
