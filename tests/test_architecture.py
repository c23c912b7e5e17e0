"""The layers, checked on the import graph of the source (every import, also those inside functions).

demograsp/   shared core: imports no process package
library/     imports only the core
teacher/     the core and library, never sim/
grasper/     the core and library, never sim/
sim/         the core and library (talks to teacher and grasper over zenoh only)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("demograsp", "library", "teacher", "grasper", "sim")
FORBIDDEN = {
    "demograsp": {"sim", "teacher", "grasper", "library"},
    "library": {"sim", "teacher", "grasper"},
    "teacher": {"sim", "grasper"},
    "grasper": {"sim", "teacher"},
    "sim": {"teacher", "grasper"},
}


def imported_modules(source: str) -> set[str]:
    """Every module a source file imports: import statements anywhere, and
    ``importlib.import_module("literal")`` calls."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.add(node.args[0].value)
    return found


def violations(package: str, root: Path = ROOT) -> list[str]:
    out = []
    for path in sorted((root / package).rglob("*.py")):
        for module in sorted(imported_modules(path.read_text(encoding="utf-8"))):
            top = module.split(".")[0]
            if top in FORBIDDEN[package]:
                out.append(f"{path.relative_to(root)} imports {module}")
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_layers_hold(package):
    assert violations(package) == []


def test_the_check_sees_lazy_and_dynamic_imports(tmp_path):
    """The check would fail on a violation hidden inside a function or behind importlib."""
    core = tmp_path / "demograsp"
    core.mkdir()
    (core / "bad.py").write_text(
        "import importlib\n\ndef f():\n    from sim.world import scene\n    importlib.import_module('teacher.cli')\n"
    )
    found = violations("demograsp", tmp_path)
    assert found == ["demograsp/bad.py imports sim.world", "demograsp/bad.py imports teacher.cli"]


def module_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Project module -> the project modules it imports (packages resolve to their ``__init__``)."""
    files = {}
    for package in PACKAGES:
        for path in (root / package).rglob("*.py"):
            name = ".".join(path.relative_to(root).with_suffix("").parts)
            files[name.removesuffix(".__init__")] = path
    graph = {}
    for name, path in files.items():
        deps = set()
        for module in imported_modules(path.read_text(encoding="utf-8")):
            while module and module not in files:  # "from pkg.mod import name" -> pkg.mod
                module = module.rpartition(".")[0]
            if module and module != name:
                deps.add(module)
        graph[name] = deps
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(groups)


def test_no_import_cycles():
    assert import_cycles(module_graph()) == []


def test_cycle_check_finds_a_lazy_cycle():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_every_package_is_checked():
    on_disk = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    assert on_disk <= set(PACKAGES), f"new top-level package(s) without layer rules: {on_disk - set(PACKAGES)}"
