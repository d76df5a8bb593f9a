"""The package's layers: each module imports only from its own layer and those below it."""

from __future__ import annotations

import ast
import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mtjax"
LAYERS = ("core", "engine", "analysis", "audit", "cli")  # lowest first
# The modules that import by name: the lazy notebook API, and the analysis workers' tasks and
# preloads. The names they import are string constants, which _imports counts as imports.
BY_NAME = {"mtjax", "mtjax.cli.workers"}
NAMED = re.compile(r"mtjax(\.\w+)+(:\w+)?")  # a module, or "module:function"


def _modules() -> dict[str, Path]:
    return {
        ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"): p
        for p in PACKAGE.rglob("*.py")
    }


def _imports(path: Path, named: bool = True) -> list[str]:
    """The mtjax modules ``path`` imports; ``named``: with those it names as strings (imported
    where they are used, so they count for the layers but make no import cycle)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif named and isinstance(node, ast.Constant) and isinstance(node.value, str):
            found += [node.value.split(":")[0]] if NAMED.fullmatch(node.value) else []
    return [m for m in found if m == "mtjax" or m.startswith("mtjax.")]


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_module_sits_in_a_layer_but_the_entry_points():
    loose = {m for m in _modules() if _layer(m) is None}  # the layers' own __init__ sit in them
    assert loose == {"mtjax", "mtjax.sweep", "mtjax.collect"}


def test_no_module_imports_from_a_layer_above_it():
    wrong = []
    for module, path in _modules().items():
        mine = _layer(module)
        if mine is None:
            continue
        for target in _imports(path):
            theirs = _layer(target)
            if target == "mtjax" or (theirs is not None and theirs > mine):
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_no_import_cycles():
    mods = _modules()
    edges = {m: {t for t in _imports(p, False) if t in mods and t != m} for m, p in mods.items()}
    for m in ("mtjax", "mtjax.sweep"):  # the entry points re-export; nothing imports them back
        edges.pop(m)
    done, path = set(), []

    def visit(m):
        assert m not in path, " -> ".join(path[path.index(m) :] + [m])
        if m in done:
            return
        path.append(m)
        for t in edges.get(m, ()):
            visit(t)
        path.pop()
        done.add(m)

    for m in edges:
        visit(m)


def test_no_imports_by_string_or_path_but_of_names_the_layer_checks_see():
    for module, path in _modules().items():
        text = path.read_text()
        for needle in ("import_module", "spec_from_file_location", "__import__("):
            assert needle not in text or module in BY_NAME, f"{module} uses {needle}"
    pipeline = _imports(PACKAGE / "cli" / "pipeline.py")
    assert "mtjax.analysis.stats" in pipeline  # a worker's task, named as a string


def test_the_api_names_modules_that_exist():
    mods = _modules()
    assert set(_imports(PACKAGE / "__init__.py")) <= set(mods)
