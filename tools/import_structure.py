"""Import structure of the project's packages, read from the source (nothing is imported or executed).

    python tools/import_structure.py [ROOT] [--list]

| measure | what counts |
|---------|-------------|
| import cycles | strongly connected components (more than one module) of the graph "module A imports module B"; imports inside functions count too |
| private cross-package imports | a name or a module whose name starts with ``_`` (not dunder) imported from another of the packages |
| function-level imports | imports of a project module that are not at module level (inside a function, method or class body); one per imported name |
| issue-numbered names | functions, classes and files named after an issue (``issue9``, ``issue_10``) |

Module level includes the bodies of ``if`` / ``try`` statements at module level (optional imports).
``tests/test_import_structure.py`` runs it: no cycle and no private cross-package import in ``rr_env`` and
``expert``, the expert's layers (core, variants, driver, above) import downwards only.
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PACKAGES", "Import", "Structure", "scan", "main"]

PACKAGES = ("rr_env", "expert", "training")
"""The project's packages (what counts as a project module)."""

_ISSUE = re.compile(r"issue_?\d")


@dataclass(frozen=True)
class Import:
    """One imported name (or module) of a project module."""

    module: str
    """The importing module (dotted, a package as its own name)."""
    target: str
    """The project module imported from."""
    name: str | None
    """The name imported from it (``from target import name``), None for ``import target``."""
    line: int
    function_level: bool

    def __str__(self) -> str:
        what = self.target + (
            "" if self.name is None or f"{self.target}.{self.name}" == self.target else f".{self.name}"
        )
        return f"{self.module}:{self.line} <- {what}"

    @property
    def cross_package(self) -> bool:
        return self.target.split(".")[0] != self.module.split(".")[0]

    @property
    def private(self) -> bool:
        """A private name or module of another package."""
        if not self.cross_package:
            return False
        private_name = self.name is not None and self.name.startswith("_") and not self.name.startswith("__")
        private_module = any(s.startswith("_") and not s.startswith("__") for s in self.target.split(".")[1:])
        return private_name or private_module


@dataclass(frozen=True)
class Structure:
    """The import structure of the packages under one root."""

    modules: tuple[str, ...]
    imports: tuple[Import, ...]
    issue_names: tuple[str, ...]

    def edges(self) -> dict[str, set[str]]:
        graph: dict[str, set[str]] = defaultdict(set)
        for imp in self.imports:
            graph[imp.module].add(imp.target)
        return graph

    def cycles(self) -> list[list[str]]:
        """The strongly connected components with more than one module (Tarjan), each sorted."""
        graph = self.edges()
        index: dict[str, int] = {}
        low: dict[str, int] = {}
        stack: list[str] = []
        on: set[str] = set()
        out: list[list[str]] = []
        counter = [0]

        def visit(v: str) -> None:
            index[v] = low[v] = counter[0]
            counter[0] += 1
            stack.append(v)
            on.add(v)
            for w in graph[v]:
                if w not in index:
                    visit(w)
                    low[v] = min(low[v], low[w])
                elif w in on:
                    low[v] = min(low[v], index[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))

        limit = sys.getrecursionlimit()
        sys.setrecursionlimit(max(limit, 10_000))
        try:
            for v in self.modules:
                if v not in index:
                    visit(v)
        finally:
            sys.setrecursionlimit(limit)
        return sorted(out)

    def private(self) -> list[Import]:
        return [i for i in self.imports if i.private]

    def function_level(self) -> list[Import]:
        return [i for i in self.imports if i.function_level]

    def of(self, *packages: str) -> Structure:
        """The part of the structure whose importing modules belong to ``packages``."""
        keep = lambda m: m.split(".")[0] in packages  # noqa: E731
        return Structure(
            tuple(m for m in self.modules if keep(m)),
            tuple(i for i in self.imports if keep(i.module)),
            tuple(n for n in self.issue_names if keep(n.replace(os.sep, ".").split(".")[0])),
        )

    def summary(self) -> str:
        cyc = self.cycles()
        lines = [f"modules: {len(self.modules)}", f"import cycles: {len(cyc)}"]
        lines += [f"  - {', '.join(c)}" for c in cyc]
        lines.append(f"private names imported across packages: {len(self.private())}")
        lines.append(f"function-level imports of the project's own modules: {len(self.function_level())}")
        lines.append(f"issue-numbered names: {len(self.issue_names)}")
        return "\n".join(lines)


def _modules(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            rel = ".".join(path.relative_to(root).with_suffix("").parts)
            mods[rel[: -len(".__init__")] if rel.endswith(".__init__") else rel] = path
    return mods


def _resolve(mods: dict[str, Path], module: str, node: ast.Import | ast.ImportFrom) -> list[tuple[str, str | None]]:
    """``(target module, imported name)`` pairs of one import statement (targets may lie outside the project)."""
    if isinstance(node, ast.Import):
        return [(a.name, None) for a in node.names]
    base = node.module or ""
    if node.level:
        parts = module.split(".")
        pkg = parts if mods[module].name == "__init__.py" else parts[:-1]
        pkg = pkg[: len(pkg) - node.level + 1]
        base = ".".join(pkg + ([base] if base else []))
    return [(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base, a.name) for a in node.names]


def _module_level(tree: ast.Module) -> set[int]:
    """ids of the statements at module level (including the bodies of module-level if / try)."""
    top: set[int] = set()

    def mark(body: list[ast.stmt]) -> None:
        for n in body:
            top.add(id(n))
            if isinstance(n, ast.If):
                mark(n.body)
                mark(n.orelse)
            elif isinstance(n, ast.Try):
                mark(n.body)
                for h in n.handlers:
                    mark(h.body)
                mark(n.orelse)
                mark(n.finalbody)

    mark(tree.body)
    return top


def scan(root: str | os.PathLike = ".", packages: tuple[str, ...] = PACKAGES) -> Structure:
    """The import structure of ``packages`` under ``root`` (module docstring)."""
    root = Path(root)
    mods = _modules(root, packages)
    imports: list[Import] = []
    issues: list[str] = []
    for module, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        top = _module_level(tree)
        if _ISSUE.search(path.name):
            issues.append(str(path.relative_to(root)))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and _ISSUE.search(node.name):
                issues.append(f"{module}.{node.name}")
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target, name in _resolve(mods, module, node):
                t = target
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if not t or t == module:
                    continue
                imports.append(Import(module, t, name, node.lineno, id(node) not in top))
    return Structure(tuple(mods), tuple(imports), tuple(issues))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/import_structure.py", description=__doc__.split("\n")[0])
    ap.add_argument("root", nargs="?", default=".", help="the repository (default: the current folder)")
    ap.add_argument("--list", action="store_true", help="also list every private and function-level import")
    a = ap.parse_args(argv)
    s = scan(a.root)
    for title, part in (("whole project", s), *((pkg, s.of(pkg)) for pkg in PACKAGES)):
        print(f"## {title}\n{part.summary()}\n")
    if a.list:
        for title, items in (("private cross-package", s.private()), ("function-level", s.function_level())):
            print(f"## {title} imports\n" + "\n".join(str(i) for i in items) + "\n")
        if s.issue_names:
            print("## issue-numbered names\n" + "\n".join(s.issue_names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
