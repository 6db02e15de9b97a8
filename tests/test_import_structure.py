"""The packages' import structure (tools/import_structure.py): no import cycle, no private name imported across
packages, no issue-numbered names, project imports at module level, and the expert's layers importing downwards."""

from pathlib import Path

import pytest

from tools.import_structure import scan

ROOT = Path(__file__).resolve().parents[1]
STRUCTURE = scan(ROOT)

EXPERT_LAYERS = {
    # core: imports nothing above it
    "expert.problem": 0, "expert.solution": 0, "expert.formulation": 0, "expert._kernels": 0,
    "expert.discretization": 0, "expert.newton": 0, "expert.globalization": 0, "expert.initial": 0,
    "expert.replay": 0, "expert.multistart": 0, "expert.scaling": 0, "expert.targets": 0, "expert.library": 0,
    "expert.certificate": 1,
    # the problem classes: the core (and the certificate) only, never the driver
    "expert.variants": 2, "expert.variants.limits": 2, "expert.variants.final_value": 2,
    "expert.variants.free_time": 2, "expert.variants.windings": 2, "expert.variants.tolerance": 2,
    "expert.solver": 3,
    # above the driver (and the package itself, which re-exports the driver's names)
    "expert": 4, "expert.suite": 4, "expert.limits_check": 4, "expert.plotting": 4, "expert.__main__": 4,
    "expert.limits": 4, "expert.final_value": 4, "expert.free_time": 4, "expert.windings": 4,
}
"""Layer of every expert module (expert/__init__.py documents them): a module imports only lower or equal layers."""


@pytest.mark.parametrize("package", ["rr_env", "expert", "training"])
def test_no_import_cycles(package):
    assert STRUCTURE.of(package).cycles() == []


@pytest.mark.parametrize("package", ["rr_env", "expert", "training"])
def test_no_private_names_imported_across_packages(package):
    assert [str(i) for i in STRUCTURE.of(package).private()] == []


@pytest.mark.parametrize("package", ["rr_env", "expert", "training"])
def test_no_issue_numbered_names(package):
    assert list(STRUCTURE.of(package).issue_names) == []


def test_no_issue_numbered_test_files():
    names = [p.relative_to(ROOT) for p in (ROOT / "tests").rglob("*.py") if "issue" in p.name]
    assert names == []


def test_rr_env_and_expert_import_their_modules_at_module_level():
    """Function-level imports only for optional extras and rendering: none are needed in rr_env and expert."""
    assert [str(i) for i in STRUCTURE.of("rr_env", "expert").function_level()] == []


def test_few_function_level_imports_in_the_whole_project():
    assert len(STRUCTURE.function_level()) <= 30


def test_every_expert_module_has_a_layer():
    assert sorted(m for m in STRUCTURE.of("expert").modules if m not in EXPERT_LAYERS) == []


def test_the_expert_layers_import_downwards():
    upward = [str(i) for i in STRUCTURE.of("expert").imports
              if i.target in EXPERT_LAYERS and EXPERT_LAYERS[i.target] > EXPERT_LAYERS[i.module]]
    assert upward == []


def test_the_counter_finds_cycles_private_and_function_level_imports(tmp_path):
    """The counter itself, on a small package with one of each."""
    pkg = tmp_path / "expert"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from expert import b\nfrom rr_env._hidden import x\n")
    (pkg / "b.py").write_text("def f():\n    from expert.a import g\n\n\ndef issue12_fix():\n    pass\n")
    (tmp_path / "rr_env").mkdir()
    (tmp_path / "rr_env" / "__init__.py").write_text("")
    (tmp_path / "rr_env" / "_hidden.py").write_text("x = 1\n")
    s = scan(tmp_path, ("rr_env", "expert"))
    assert s.cycles() == [["expert.a", "expert.b"]]
    assert [str(i) for i in s.private()] == ["expert.a:2 <- rr_env._hidden.x"]
    assert [str(i) for i in s.function_level()] == ["expert.b:2 <- expert.a.g"]
    assert s.issue_names == ("expert.b.issue12_fix",)
