"""The packages' import structure (tools/import_structure.py): no import cycle, no private name imported across
packages, no issue-numbered names, project imports at module level; the layers (rr_env <- expert <- training and
within each) are the import-linter contracts of pyproject.toml, which ``make test`` checks with ``lint-imports``."""

from pathlib import Path

import pytest

from tools.import_structure import scan

ROOT = Path(__file__).resolve().parents[1]
STRUCTURE = scan(ROOT)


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


def test_training_imports_its_modules_at_module_level():
    """Optional extras (torch, SB3, minari, ray) stay function-level where a module without them must import."""
    assert [str(i) for i in STRUCTURE.of("training").function_level()] == []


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
