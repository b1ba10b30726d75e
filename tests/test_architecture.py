"""The house rules of docs/design.md ("The house"), read from the code itself: imports point
down the layers, no import circle, no module over 500 lines, no function over 80 lines, no
private name imported from another module."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ebvs_hybrid"

# Bottom to top; a module may import from its own layer and the layers below it.
LAYERS = [
    "errors",
    "files",
    "progress",
    "jit",
    "model",
    "servo",
    "hybrid",
    "scenario",
    "engines",
    "analysis",
    "report",
    "cli",
]
RANK = {
    "errors": 0,
    "files": 0,
    "version": 0,
    "progress": 0,
    "jit": 1,
    "model": 1,
    "servo": 2,
    "hybrid": 3,
    "scenario": 4,
}
RANK |= {"engines": 5, "analysis": 6, "report": 7, "cli": 8, "__init__": 9}


def _modules():
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG)
        if rel.parts[0] == "models":
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        yield ".".join(parts), f


MODULES = dict(_modules())


def _layer(mod: str) -> str:
    return mod.split(".")[0]


def _imports(path: Path, top_level_only: bool = False):
    """``(module imported, names, line)`` of every ``ebvs_hybrid`` import in ``path``."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ebvs_hybrid"):
            target = node.module.removeprefix("ebvs_hybrid").lstrip(".")
            names = [a.name for a in node.names]
            # `from ebvs_hybrid.x import module` imports that module
            subs = [f"{target}.{n}".strip(".") for n in names if f"{target}.{n}".strip(".") in MODULES]
            yield (subs or [target or "__init__"]), names, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "ebvs_hybrid" or a.name.startswith("ebvs_hybrid."):
                    yield [a.name.removeprefix("ebvs_hybrid").lstrip(".") or "__init__"], [], node.lineno


def test_every_module_belongs_to_a_layer():
    assert {_layer(m) for m in MODULES} <= set(RANK)


def test_imports_point_down_the_layers():
    """Every import, at module level or inside a function, points down (or within a layer):
    no exception (a call-time import up the layers hides a dependency, not removes it)."""
    up = []
    for mod, path in MODULES.items():
        for targets, _, line in _imports(path):
            for t in targets:
                if RANK[_layer(t)] > RANK[_layer(mod)]:
                    up.append(f"{path.relative_to(PKG.parent)}:{line} imports {t}")
    assert not up, "\n".join(up)


@pytest.mark.parametrize("top_level_only", [True, False], ids=["module-level", "with-call-time"])
def test_no_import_circle(top_level_only):
    """No circle among the module-level imports, nor once the imports made inside functions
    are counted too (a call-time import hides a circle from Python, not from a reader); a
    package's ``__init__`` re-exporting its modules is not an edge back."""
    graph = {m: set() for m in MODULES}
    for mod, path in MODULES.items():
        for targets, _, _ in _imports(path, top_level_only=top_level_only):
            graph[mod].update(t for t in targets if t in graph and t != mod and not mod.startswith(t + "."))
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for t in graph[m]:
            if state.get(t) == 1:
                pytest.fail("import circle: " + " -> ".join([*stack[stack.index(t) :], t]))
            if t not in state:
                visit(t, [*stack, t])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_modules_and_functions_are_small(mod):
    text = MODULES[mod].read_text()
    assert len(text.splitlines()) <= 500, f"{mod}: {len(text.splitlines())} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            assert n <= 80, f"{mod}.{node.name}: {n} lines"


def test_no_private_name_is_imported_from_another_module():
    bad = []
    for mod, path in MODULES.items():
        for _, names, line in _imports(path):
            bad += [f"{mod}:{line} {n}" for n in names if n.startswith("_") and not n.startswith("__")]
    assert not bad, "\n".join(bad)


def test_the_design_doc_names_every_layer():
    text = (PKG.parent / "docs" / "design.md").read_text()
    section = text[text.index("## The house") :]
    for layer in LAYERS:
        assert f"`{layer}" in section, layer
