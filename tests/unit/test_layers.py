"""Import layering: the base modules do not import what is built on them.

An AST scan of every ``import`` in ``src/stochveh`` (module-level and inside functions) builds the
module graph; its strongly connected components are the import cycles. Package ``__init__`` ↔
own sub-module edges are the usual package pattern and are ignored, and so are cycles among the
modules of one sub-package (e.g. ``runner/core`` ↔ ``runner/executors``): a layer is a package.
There is no cross-layer cycle left (docs/architecture.md); a new one fails this test.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from stochveh.registry import Registry

SRC = Path(__file__).resolve().parents[2] / "src"

KNOWN: set[frozenset[str]] = set()  # cross-layer cycles still tolerated: none


def _graph() -> dict[str, set[str]]:
    files = {}
    for p in (SRC / "stochveh").rglob("*.py"):
        parts = p.relative_to(SRC).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    name = ".".join(base + ([node.module] if node.module else []))
                else:
                    name = node.module or ""
                targets = [name] + [f"{name}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                # the package pattern: a package and its own sub-modules
                if t in files and t != mod and not t.startswith(mod + ".") and not mod.startswith(t + "."):
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[frozenset[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_scan_finds_a_planted_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset("abc")]


def test_no_cross_layer_import_cycle():
    found = [c for c in _cycles(_graph()) if len({m.split(".")[1] for m in c}) > 1]  # spans layers
    new = [sorted(c) for c in found if not any(c <= k or k <= c for k in KNOWN)]
    assert not new, f"import cycles: {new}"
    for mod in ("stochveh.report.html", "stochveh.terrain.base", "stochveh.vehicles.python_fn",
                "stochveh.vehicles.base", "stochveh.spec.model", "stochveh.external.model"):
        assert not any(mod in c for c in found), mod


def test_registry_imports_declared_plugins_on_first_lookup(tmp_path, monkeypatch):
    reg: Registry[int] = Registry("thing")
    (tmp_path / "stochveh_test_plugin_a.py").write_text(
        "from test_layers_registry import REG\nREG.add('a', 1, 'first')\n")
    (tmp_path / "test_layers_registry.py").write_text("REG = None\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import test_layers_registry

    test_layers_registry.REG = reg
    reg.add_plugins("stochveh_test_plugin_a")
    assert "a" in reg and reg.get("a") == 1 and reg.doc("a") == "first" and reg.names() == ["a"]
    reg.add_plugins("no_such_module_stochveh")
    assert reg.get("a") == 1  # a lookup imports plug-ins only up to the one that provides the name
    with pytest.raises(ModuleNotFoundError):
        reg.names()  # the full list imports every plug-in


def test_builtin_kinds_and_templates_are_found_without_importing_them():
    from stochveh.terrain import TERRAINS
    from stochveh.vehicles import TEMPLATES, get_template

    assert {"flat", "iso8608", "crg", "like"} <= set(TERRAINS.names())
    assert {"quarter_car", "wheeled", "tracked_half"} <= set(TEMPLATES.names())
    tpl = get_template("python:stochveh.vehicles.python_fn.testfunctions:ishigami")
    assert tpl.name.startswith("python:")


def test_templates_read_their_presets_as_the_model_file_loader_does():
    """vehicles/base reads presets without the study layer; every shipped preset gives the tree
    (values, units, source) that the model-file loader gives for the same file."""
    from stochveh.spec.model import load_model_file
    from stochveh.vehicles import TEMPLATES, get_template
    from stochveh.vehicles.base import load_preset_file

    n = 0
    for name in TEMPLATES.names():
        tpl = get_template(name)
        for preset in tpl.presets():
            path = tpl.preset_path(preset)
            mine, ref = load_preset_file(path, name), load_model_file(path, expect_template=name).params
            assert dict(mine.items()) == dict(ref.items()) and mine.dims == ref.dims, (name, preset)
            n += 1
    assert n >= 3


def test_no_module_imports_another_modules_private_name():
    """A seam other modules use has a public name in the module that owns it."""
    found = []
    for p in (SRC / "stochveh").rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("stochveh")):
                found += [f"{p.relative_to(SRC)}: {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, found
