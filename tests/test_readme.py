"""Every ```python snippet of README.md runs as written (issue 10, item 5).

Each snippet runs in a fresh namespace, in a temporary working directory.  A snippet whose fence is preceded
by the line ``<!-- readme-test: slow -->`` needs a long run (e.g. PPO training): it runs only with the slow
tests (``make test-slow``).  There is no way to skip a snippet altogether.
"""

import os
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
SLOW_MARKER = "<!-- readme-test: slow -->"


def snippets() -> list[tuple[int, str, bool]]:
    """(line number, code, slow) of every ```python block."""
    lines = README.read_text().splitlines()
    out = []
    i = 0
    while i < len(lines):
        if lines[i].strip() == "```python":
            start = i + 1
            j = start
            while lines[j].strip() != "```":
                j += 1
            prev = next((lines[k].strip() for k in range(i - 1, -1, -1) if lines[k].strip()), "")
            out.append((start + 1, "\n".join(lines[start:j]), prev == SLOW_MARKER))
            i = j
        i += 1
    return out


SNIPPETS = snippets()


def test_the_readme_has_python_snippets():
    assert len(SNIPPETS) >= 2
    assert all(re.search(r"\S", code) for _, code, _ in SNIPPETS)


@pytest.mark.parametrize(
    "line, code",
    [pytest.param(line, code, marks=[pytest.mark.slow] if slow else [], id=f"README.md:{line}")
     for line, code, slow in SNIPPETS],
)
def test_readme_snippet_runs(line, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.environ.setdefault("MPLBACKEND", "Agg")
    exec(compile(code, f"README.md:{line}", "exec"), {"__name__": "__readme__"})
