"""No import circles in cosim (issue 16).

- Every cosim module imports in a fresh interpreter (all of them, one after another).
- The static import graph of cosim/ (``ast``, module-level imports only: statements executed when
  the module is imported, including those under ``if``/``try`` and in class bodies, not those in
  functions or under ``if TYPE_CHECKING``) has no cycle; nor has the graph of every import,
  those inside functions included (they hid the circles issue 16 found). Importing ``a.b.c`` runs ``a`` and
  ``a.b`` first, so an import is an edge to the module and to each of its packages, except the
  packages the importing module itself lives in (those are already being imported: a package
  that re-exports its own submodules is not a circle).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "cosim"


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def cosim_modules(root: Path = ROOT) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))
            if "__pycache__" not in p.parts}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def module_level_imports(tree: ast.Module, functions: bool = False):
    """The Import / ImportFrom nodes run when the module is imported (with ``functions``: all)."""
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            if functions:
                stack.extend(ast.iter_child_nodes(node))
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
        else:
            stack.extend(ast.iter_child_nodes(node))


def import_graph(functions: bool = False, root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the modules of ``root``'s package it imports (see the module docstring)."""
    mods = cosim_modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        package = mod if is_pkg else mod.rpartition(".")[0]
        own = {".".join(mod.split(".")[:i]) for i in range(1, mod.count(".") + 1)}
        if is_pkg:
            own.add(mod)
        targets: set[str] = set()
        for node in module_level_imports(ast.parse(path.read_text(), str(path)), functions):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
                continue
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            targets.add(src)
            targets.update(f"{src}.{a.name}" for a in node.names if f"{src}.{a.name}" in mods)
        for t in targets:
            parts = t.split(".")
            for i in range(1, len(parts) + 1):
                dep = ".".join(parts[:i])
                if dep in mods and dep != mod and dep not in own:
                    graph[mod].add(dep)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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

    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_module_level_import_cycles():
    graph = import_graph()
    assert graph["cosim.cli.app"] >= {"cosim.experiments.cli", "cosim.gui.cli", "cosim.cli.runs"}
    assert "cosim.cli.options" in graph["cosim.experiments.cli"]
    assert cycles(graph) == []


def test_no_circles_even_through_imports_inside_functions():
    """Imports inside functions (kept for start-up time: the engine, SUMO, numba) hid circles:
    cli <-> experiments.cli <-> gui.cli, and fcw.params <-> fcw.registry (-> fcw.algorithms).
    Counting every import, wherever it is, there is none."""
    graph = import_graph(functions=True)
    assert "cosim.fcw.registry" not in graph["cosim.fcw.params"]
    assert cycles(graph) == []


def test_cycle_detection_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_module_level_imports_skip_functions_and_type_checking():
    tree = ast.parse("from cosim.cli.options import add_run_options\n")
    assert [n.module for n in module_level_imports(tree)] == ["cosim.cli.options"]
    tree = ast.parse("def f():\n    import cosim.engine\nif TYPE_CHECKING:\n    import x\n")
    assert list(module_level_imports(tree)) == []
    assert len(list(module_level_imports(tree, functions=True))) == 1


def test_a_package_init_that_imports_back_through_a_submodule_is_a_circle(tmp_path):
    """``pkg/__init__`` importing ``pkg.app``, which imports ``pkg.other.cli``, which imports
    ``pkg.sub.opts``: importing ``pkg.sub.opts`` runs ``pkg/sub/__init__`` first; if that
    imports ``pkg.app``, it is a circle. A package importing its own submodules is not."""
    root = tmp_path / "pkg"
    files = {
        "__init__.py": "from pkg import app\n",  # re-exports its own submodule: fine
        "app.py": "from pkg.other import cli\n",
        "other/__init__.py": "",
        "other/cli.py": "from pkg.sub.opts import x\n",
        "sub/__init__.py": "",
        "sub/opts.py": "from . import helpers\nx = 1\n",
        "sub/helpers.py": "import pkg.sub\n",  # its own package: fine
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    graph = import_graph(root=root)
    assert graph["pkg.sub.opts"] == {"pkg.sub.helpers"}
    assert cycles(graph) == []
    (root / "sub/__init__.py").write_text("from pkg.app import *\n")
    assert cycles(import_graph(root=root)) == [["pkg.app", "pkg.other.cli", "pkg.sub"]]


@pytest.mark.sumo  # imports libsumo, numba kernels and the GUI modules: ~10 s
def test_every_module_imports_in_a_fresh_interpreter():
    names = [m for m in cosim_modules() if not m.endswith("__main__")]
    code = f"import importlib\nfor m in {names!r}:\n    importlib.import_module(m)\nprint({len(names)})"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600, cwd=ROOT.parent)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == str(len(names))
