"""Training imports its own modules at module level (tools/import_structure.py reads the imports from the code; the
layers themselves are the import-linter contract of pyproject.toml, checked by ``lint-imports`` in ``make test``)."""

from pathlib import Path

from tools.import_structure import scan

ROOT = Path(__file__).resolve().parents[2]
TRAINING = scan(ROOT).of("training")

def test_training_imports_its_modules_at_module_level():
    """(No cycle and no private import: tests/test_import_structure.py.)  Optional extras stay function-level."""
    assert [str(i) for i in TRAINING.function_level()] == []
