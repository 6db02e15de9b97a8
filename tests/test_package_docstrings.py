"""No measured figures in the docstrings and comments of ``rr_env`` and ``expert``: timings, memory, speed-ups and
counts of tasks belong to the results files (``results/<name>.md``), which a rerun rewrites; the code links them."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FIGURE = re.compile(
    r"\b\d+(?:\.\d+)? ?(?:ms|µs|us)\b"  # a time
    r"|\b\d+(?:\.\d+)? ?[kMG]B\b"  # a memory size
    r"|\b\d+(?:\.\d+)?x (?:faster|slower)\b"  # a speed-up
    r"|\b\d+ ?/ ?\d{3}\b"
)  # a count of tasks: 199 / 200


@pytest.mark.parametrize("package", ["rr_env", "expert"])
def test_no_measured_figures_in_the_packages_docstrings_and_comments(package):
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for n, line in enumerate(path.read_text().splitlines(), 1):
            found += [f"{rel}:{n}: {m.group(0)}" for m in FIGURE.finditer(line)]
    assert found == []
