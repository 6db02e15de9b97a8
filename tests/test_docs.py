"""The documentation runs as written: every ```python snippet of README.md and docs/**/*.md, their result comments,
the results tables they quote, and the paths they name.

* **Snippets.**  Each ```python block runs in a fresh namespace, in a temporary working directory.  A block whose
  fence is preceded by the line ``<!-- readme-test: slow -->`` needs a long run (e.g. PPO training): it runs only
  with the slow tests (``make test-slow``).  There is no way to skip a snippet altogether.
* **Result comments.**  A line ``EXPR  # -> VALUE`` (optionally ``# -> VALUE; a remark``) states what EXPR gives:
  the test evaluates EXPR at that point of the snippet and compares it with the Python literal VALUE (a number
  to the digits written, i.e. within one unit of its last digit; ``True`` / ``False`` / ``None``; a string,
  a prefix when it ends with ``...``; tuples and lists element by element).  A number in a snippet's comment is
  either such a checked value or no result at all.
* **Quoted results.**  A table preceded by ``<!-- results-table: results/NAME.md -->`` must appear line by line
  in that results file (the headline tables of the README are copies, never edited by hand).
* **Results files.**  Every ``results/*.md`` has a provenance header and is written by ``make bench``.
* **Paths.**  Every repository path a document names in backticks or links to exists.
* **Docstrings.**  The result comments with numbers in the packages' docstrings (``sol.cost ~ 34528.7``) are
  checked here too (:data:`DOCSTRING_RESULTS`).
"""

from __future__ import annotations

import ast
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SLOW_MARKER = "<!-- readme-test: slow -->"
RESULT = re.compile(r"^(?P<indent>\s*)(?P<expr>\S.*?)\s+# -> (?P<value>.+?)(?:;.*)?$")
RESULTS_TABLE = re.compile(r"^<!-- results-table: (?P<path>results/[\w./-]+\.md) -->$")
PENDING = {"results/windings_check.md", "results/bench_env.md"}
"""Files other work writes (the results of benchmarks/windings_check.py and benchmarks/bench_env.py): linked from
the docs, not necessarily present in every checkout."""


def rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def snippets(path: Path) -> list[tuple[int, str, bool]]:
    """(line number, code, slow) of every ```python block of ``path``."""
    lines = path.read_text().splitlines()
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


SNIPPETS = [(rel(p), line, code, slow) for p in DOCS for line, code, slow in snippets(p)]


# --------------------------------------------------------------------------------------------------------------
# Result comments
# --------------------------------------------------------------------------------------------------------------
def _unit(text: str) -> float:
    """One unit of the last digit of a number literal: 1e-3 for ``34528.676``, 1e-7 for ``1.2e-06``."""
    mant, _, exp = text.lower().lstrip("+-").partition("e")
    decimals = len(mant.partition(".")[2])
    return 10.0 ** ((int(exp) if exp else 0) - decimals)


def _expected(node: ast.AST, source: str):
    """``(value, unit)`` pairs of a literal (nested for tuples and lists; unit None for an exact comparison)."""
    if isinstance(node, (ast.Tuple, ast.List)):
        return [_expected(e, source) for e in node.elts]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and isinstance(node.operand, ast.Constant):
        value, unit = _expected(node.operand, source)
        return -value, unit
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, float) or (
            isinstance(v, int) and not isinstance(v, bool) and re.search(r"[.eE]", ast.get_source_segment(source, node))
        ):
            return float(v), _unit(ast.get_source_segment(source, node))
        return v, None
    raise ValueError(f"not a literal: {ast.get_source_segment(source, node)!r}")


def _matches(actual, expected) -> bool:
    if isinstance(expected, list):
        items = list(actual) if isinstance(actual, (tuple, list, np.ndarray)) else None
        return items is not None and len(items) == len(expected) and all(map(_matches, items, expected))
    value, unit = expected
    if isinstance(value, bool) or value is None:
        return actual is value or (isinstance(actual, (bool, np.bool_)) and bool(actual) is value)
    if isinstance(value, str):
        return actual == value or (value.endswith("...") and isinstance(actual, str) and actual.startswith(value[:-3]))
    if isinstance(value, int) and unit is None:
        return isinstance(actual, (int, np.integer)) and not isinstance(actual, bool) and int(actual) == value
    try:
        a = float(actual)
    except (TypeError, ValueError):
        return False
    return math.isfinite(a) and abs(a - value) <= unit * (1 + 1e-9)


def check_result(actual, value: str, where: str) -> None:
    expected = _expected(ast.parse(value, mode="eval").body, value)
    assert _matches(actual, expected), f"{where}: the comment says {value}, the code gives {actual!r}"


def with_result_checks(code: str, path: str, first: int) -> str:
    """``code`` (whose first line is line ``first`` of ``path``) with every ``EXPR  # -> VALUE`` line turned into a
    check of EXPR against VALUE."""
    out = []
    for k, line in enumerate(code.splitlines()):
        where = f"{path}:{first + k}"
        m = RESULT.match(line)
        if m is None:
            if "# ->" in line:
                raise AssertionError(f"{where}: '# ->' must follow a complete one-line expression: {line!r}")
            out.append(line)
            continue
        try:
            ast.parse(m["expr"], mode="eval")
            ast.parse(m["value"], mode="eval")
        except SyntaxError as exc:
            raise AssertionError(f"{where}: not an expression and a literal: {line!r}") from exc
        out.append(f"{m['indent']}__check_result__(({m['expr']}), {m['value']!r}, {where!r})")
    return "\n".join(out)


def test_the_docs_have_python_snippets():
    assert {p for p, *_ in SNIPPETS} >= {
        "README.md",
        "docs/environments.md",
        "docs/expert.md",
        "docs/datasets.md",
        "docs/benchmark.md",
    }
    assert all(re.search(r"\S", code) for *_, code, _ in SNIPPETS)


@pytest.mark.parametrize(
    "path, line, code",
    [
        pytest.param(path, line, code, marks=[pytest.mark.slow] if slow else [], id=f"{path}:{line}")
        for path, line, code, slow in SNIPPETS
    ],
)
def test_snippet_runs(path, line, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.environ.setdefault("MPLBACKEND", "Agg")
    namespace = {"__name__": "__docs__", "__check_result__": check_result}
    exec(compile(with_result_checks(code, path, line), f"{path}:{line}", "exec"), namespace)


def test_result_comments_are_checked_as_written():
    check_result((True, 34528.676, 2, "line"), "True, 34528.676, 2, 'line'", "self-test")
    check_result(1.2345e-6, "1.2e-06", "self-test")
    check_result("interior optimum T* = 1.79 s", "'interior optimum...'", "self-test")
    for actual, value in [(34528.69, "34528.676"), (3, "2"), (False, "True"), (1.4e-6, "1.2e-06"), ((1, 2), "1, 2, 3")]:
        with pytest.raises(AssertionError):
            check_result(actual, value, "self-test")
    with pytest.raises(AssertionError, match="not an expression and a literal"):
        with_result_checks("x = f(1,  # -> 2\n      3)", "self-test", 1)


# --------------------------------------------------------------------------------------------------------------
# Quoted results tables, results files, paths
# --------------------------------------------------------------------------------------------------------------
def quoted_tables() -> list[tuple[str, int, str, list[str]]]:
    out = []
    for p in DOCS:
        lines = p.read_text().splitlines()
        for i, line in enumerate(lines):
            m = RESULTS_TABLE.match(line.strip())
            if m:
                j = i + 1
                while j < len(lines) and not lines[j].strip():
                    j += 1
                table = []
                while j < len(lines) and lines[j].startswith("|"):
                    table.append(lines[j])
                    j += 1
                out.append((rel(p), i + 1, m["path"], table))
    return out


@pytest.mark.parametrize("doc, line, results, table", [pytest.param(*q, id=f"{q[0]}:{q[1]}") for q in quoted_tables()])
def test_quoted_results_tables_are_copies(doc, line, results, table):
    assert len(table) >= 3, f"{doc}:{line}: no table after the marker"
    source = (ROOT / results).read_text().splitlines()
    missing = [row for row in table if row not in source]
    assert missing == [], f"{doc}:{line}: rows not in {results} (copy the table again): {missing[:2]}"


def test_the_readme_quotes_one_results_table():
    """The headline benchmark table once; beside it only the robustness sweep's tables."""
    quoted = [q[2] for q in quoted_tables() if q[0] == "README.md"]
    others = [r for r in quoted if not r.startswith("results/robustness_")]
    assert len(others) == 1, quoted


def bench_target() -> str:
    text = (ROOT / "Makefile").read_text()
    return re.search(r"^bench:.*?\n((?:\t.*\n|#.*\n)+)", text, re.M).group(1)


def test_every_results_file_has_a_provenance_header_and_is_written_by_make_bench():
    written = set(re.findall(r"--markdown (results/[\w.-]+\.md)", bench_target()))
    for p in sorted((ROOT / "results").glob("*.md")):
        head = p.read_text().splitlines()[0]
        assert head.startswith(("<!-- written by `", "<!-- carried over ")), f"{rel(p)}: no provenance header"
        assert rel(p) in written, f"{rel(p)}: not written by `make bench`"
    assert written, "make bench writes no results file"


PATH_TOKEN = re.compile(r"`((?:rr_env|expert|training|tests|benchmarks|tools|docs|results)/[\w./-]*)`")
LINK = re.compile(r"\]\((?!https?:|#|mailto:)([^)#\s]+)(?:#[^)]*)?\)")


def named_paths() -> list[tuple[str, str]]:
    out = []
    for p in DOCS:
        text = p.read_text()
        for m in PATH_TOKEN.finditer(text):
            out.append((rel(p), m.group(1)))
        for m in LINK.finditer(text):
            target = (p.parent / m.group(1)).resolve()
            if ROOT in target.parents or target == ROOT:
                out.append((rel(p), target.relative_to(ROOT).as_posix()))
    return out


def test_every_named_path_exists():
    missing = sorted(
        {(doc, path) for doc, path in named_paths() if path.rstrip("/") not in PENDING and not (ROOT / path).exists()}
    )
    assert missing == []


SOURCE_PATH = re.compile(r"\b((?:docs|results|benchmarks)/[\w./-]*\w\.(?:md|py|json|csv|yaml|yml))\b")
"""A file of the repository's docs, results or benchmarks named in a package's source (a docstring's citation)."""


def test_every_path_a_packages_source_names_exists():
    """A docstring that cites a page, a results file or a benchmark script names one that is there: no dead
    citation of a measurement."""
    missing = sorted(
        {
            (rel(src), path)
            for pkg in ("rr_env", "expert", "training")
            for src in (ROOT / pkg).rglob("*.py")
            for path in SOURCE_PATH.findall(src.read_text())
            if path not in PENDING and not (ROOT / path).exists()
        }
    )
    assert missing == []


# --------------------------------------------------------------------------------------------------------------
# Result comments with numbers in the packages' docstrings
# --------------------------------------------------------------------------------------------------------------
def _paper_problem_1_cost():
    from expert import paper_problem, solve

    return solve(paper_problem(1)).cost


def _free_time_T():
    from expert import paper_problem, solve
    from expert.variants.free_time import solve_free_time

    return solve_free_time(paper_problem(1), T_bounds=(0.5, 5.0), time_weight=1e4, solve=solve).T


DOCSTRING_RESULTS = {
    ("expert/__init__.py", "sol.cost ~ 34528.7"): (_paper_problem_1_cost, "34528.7", False),
    ("expert/variants/free_time.py", "T* ~ 1.79 s"): (_free_time_T, "1.79", True),
}
"""Every ``~ NUMBER`` of a comment in a docstring example of the packages: (how to compute it, the value, slow)."""


def test_every_docstring_result_comment_is_checked():
    found = set()
    for p in sorted(ROOT.glob("*/**/*.py")):
        if p.parts[len(ROOT.parts)] not in ("rr_env", "expert", "training"):
            continue
        for line in p.read_text().splitlines():
            for m in re.finditer(r"#.*?((?:[\w.*]+) ~ [\d.]+(?: s)?)", line):
                found.add((rel(p), m.group(1)))
    assert found <= set(DOCSTRING_RESULTS), f"unchecked: {sorted(found - set(DOCSTRING_RESULTS))}"


@pytest.mark.parametrize(
    "key",
    [
        pytest.param(k, marks=[pytest.mark.slow] if slow else [], id=f"{k[0]}: {k[1]}")
        for k, (_, _, slow) in DOCSTRING_RESULTS.items()
    ],
)
def test_docstring_result_comment(key):
    compute, value, _ = DOCSTRING_RESULTS[key]
    check_result(compute(), value, f"{key[0]}: {key[1]}")


# --------------------------------------------------------------------------------------------------------------
# The experiments pages quote only what their results files hold
# --------------------------------------------------------------------------------------------------------------
EXPERIMENTS = sorted(p for p in (ROOT / "docs" / "experiments").glob("*.md") if p.name != "README.md")
_NOT_AFTER = r"(?<![\w.\-])(?<![≥≤<>])(?<![≥≤<>] )"
FIGURE = re.compile(
    _NOT_AFTER + r"(\d+(?:,\d{3})*(?:\.\d+)?)\s?(%|×)|" + _NOT_AFTER + r"(\d+\.\d{2,}|\d{2,}\.\d+)(?![\w.])"
)
"""A measured figure of a page's prose: a percentage, a multiple (``12.3×``) or a decimal with at least three
significant digits (``1.005``, ``94.7``); code (``...`` and ```blocks```) is not prose, and a figure after a
comparison sign (``≥ 95 %``, ``≤ 1.05``) is a bound the page sets (a target, a threshold), not a measurement."""
CODE = re.compile(r"```.*?```|`[^`\n]*`", re.S)


def page_figures(path: Path) -> list[str]:
    prose = CODE.sub(" ", path.read_text())
    return [m.group(1) or m.group(3) for m in FIGURE.finditer(prose)]


def linked_results(path: Path) -> list[Path]:
    text = path.read_text()
    out = []
    for m in LINK.finditer(text):
        target = (path.parent / m.group(1)).resolve()
        if target.parent == ROOT / "results" and target.suffix == ".md" and target.exists():
            out.append(target)
    return out


@pytest.mark.parametrize("page", EXPERIMENTS, ids=lambda p: p.name)
def test_an_experiments_page_quotes_only_figures_its_results_files_hold(page):
    """Every figure of an experiments page's prose stands in a results file the page links (written by a command
    anyone can rerun): a rerun that changes it shows up here, not as a stale page."""
    results = " ".join(r.read_text().replace(",", "") for r in linked_results(page))
    missing = sorted({f for f in page_figures(page) if f.replace(",", "") not in results})
    assert missing == [], f"{rel(page)} quotes figures none of its linked results files hold: {missing[:40]}"
