"""The import structure of training, read from its code: every module imports only its own layer or the ones below
(as SB3's algorithms import only its common), no circle, no private name of another package, and no import of a
project module inside a function."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

LAYERS = [
    ["training.common"],
    ["training.features", "training.suites", "training.datasets", "training.plots"],
    ["training.experts", "training.evaluate", "training.wrappers"],
    ["training.agents", "training.bc", "training.ppo"],
    ["training.dagger"],
    ["training.benchmark"],
    ["training", "training._extras", "training._parallel"],
]
"""Lowest first; a module is in the layer of its longest listed prefix."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / "training").rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


def _layer(module: str) -> int:
    best, layer = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, layer = len(p), i
    assert layer is not None, f"{module} is in no layer of LAYERS"
    return layer


def _imports(path: Path):
    """(imported module, name or None, at module level?) of every import statement."""
    tree = ast.parse(path.read_text())
    top = set()

    def mark(body):
        for n in body:
            top.add(id(n))
            for block in ("body", "orelse", "finalbody"):
                if isinstance(n, (ast.If, ast.Try)):
                    mark(getattr(n, block, []))
            if isinstance(n, ast.Try):
                for h in n.handlers:
                    mark(h.body)

    mark(tree.body)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None, id(node) in top
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for a in node.names:
                yield node.module, a.name, id(node) in top


MODULES = _modules()


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_only_its_layer_and_the_ones_below(module):
    mods = set(MODULES)
    for target, name, at_top in _imports(MODULES[module]):
        full = f"{target}.{name}" if name and f"{target}.{name}" in mods else target
        pkg = full.split(".")[0]
        if pkg not in ("training", "rr_env", "expert"):
            continue
        assert at_top, f"{module} imports {full} inside a function"
        if pkg != "training":
            private = [p for p in full.split(".")[1:] + [name or ""] if p.startswith("_") and not p.startswith("__")]
            assert not private, f"{module} imports the private {full}.{name} of another package"
            continue
        if full == module or full == "training":
            continue
        assert _layer(full) <= _layer(module), f"{module} (layer {_layer(module)}) imports {full} (layer {_layer(full)})"


def test_no_import_circle_among_the_modules_of_training():
    mods = set(MODULES)
    graph = {m: set() for m in mods}
    for m, path in MODULES.items():
        for target, name, _ in _imports(path):
            full = f"{target}.{name}" if name and f"{target}.{name}" in mods else target
            while full and full not in mods:
                full = full.rpartition(".")[0]
            if full and full != m and not m.startswith(full + "."):  # a package's __init__ runs first anyway
                graph[m].add(full)
    state: dict[str, int] = {}

    def visit(v, stack):
        state[v] = 1
        for w in graph[v]:
            if state.get(w) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(w):] + [w]))
            if w not in state:
                visit(w, stack + [w])
        state[v] = 2

    for v in sorted(graph):
        if v not in state:
            visit(v, [v])
