"""The shape of the package: no import cycles, no overlong modules, a light ``import rwoa``.

The import graph is read from the source (``ast``), not from ``sys.modules``, so that it
sees every import statement: module-level, deferred (inside functions) and
``TYPE_CHECKING`` blocks alike. An edge ``a -> b`` means module ``a`` has an import
statement that loads module ``b`` of the package:

* ``import rwoa.x.y`` and ``from rwoa.x.y import name`` load ``rwoa.x.y``;
* ``from rwoa.x import y`` loads the submodule ``rwoa.x.y`` when ``y`` is one, else
  ``rwoa.x`` (its ``__init__``);
* relative imports resolve against the importing module's package;
* the parent packages that Python initialises on the way (``rwoa.x`` for ``import
  rwoa.x.y``) are not edges: every submodule would otherwise "import" its own package.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1] / "src" / "rwoa"
MAX_MODULE_LINES = 600


def module_files(package_root: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every ``.py`` under ``package_root``."""
    modules = {}
    for path in sorted(package_root.rglob("*.py")):
        parts = path.relative_to(package_root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _imported_modules(
    node: ast.Import | ast.ImportFrom, package: str, modules: Mapping[str, Path]
) -> Iterator[str]:
    """The package modules one import statement loads (see the module docstring)."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name
        return
    base = node.module or ""
    if node.level:
        parts = package.split(".")
        anchor = parts[: len(parts) - node.level + 1]
        base = ".".join(anchor + ([base] if base else []))
    for alias in node.names:
        submodule = f"{base}.{alias.name}"
        yield submodule if submodule in modules else base


def import_graph(package_root: Path) -> dict[str, set[str]]:
    """Module -> the package modules it imports (module-level and deferred)."""
    modules = module_files(package_root)
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for target in _imported_modules(node, package, modules):
                    if target in modules and target != name:
                        graph[name].add(target)
    return graph


def strongly_connected(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))
    return sorted(components)


def cycle_in(component: list[str], graph: Mapping[str, set[str]]) -> list[str]:
    """One concrete cycle ``[a, b, ..., a]`` through the first module of ``component``."""
    members = set(component)
    start = component[0]
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), start]
                if child not in came_from:
                    came_from[child] = node
                    following.append(child)
        frontier = following
    raise AssertionError(f"{component} is not strongly connected")


def _write_package(root: Path, files: Mapping[str, str]) -> Path:
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root / "pkg"


def test_analysis_resolves_every_kind_of_import(tmp_path):
    package = _write_package(
        tmp_path,
        {
            "pkg/__init__.py": "from pkg.a import A\n",
            "pkg/a.py": "from . import b\nA = 1\n",
            "pkg/b.py": "def f():\n    import pkg.sub.c as c\n    return c\n",
            "pkg/sub/__init__.py": "",
            "pkg/sub/c.py": "from ..a import A\nfrom pkg.sub import d, NAME\n",
            "pkg/sub/d.py": "import os\nfrom pkg import sub\n",
        },
    )
    assert import_graph(package) == {
        "pkg": {"pkg.a"},
        "pkg.a": {"pkg.b"},  # `from . import b` is the submodule, not the package
        "pkg.b": {"pkg.sub.c"},  # deferred import; the implicit `pkg.sub` is no edge
        "pkg.sub": set(),
        "pkg.sub.c": {"pkg.a", "pkg.sub", "pkg.sub.d"},  # NAME is not a module: the __init__
        "pkg.sub.d": {"pkg.sub"},  # `from pkg import sub`: the subpackage sub
    }


def test_analysis_finds_a_deferred_cycle_and_names_it(tmp_path):
    package = _write_package(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "from pkg.b import g\n",
            "pkg/b.py": "def g():\n    from pkg import c\n",
            "pkg/c.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.a\n",
            "pkg/d.py": "import pkg.a\n",
        },
    )
    graph = import_graph(package)
    components = strongly_connected(graph)
    assert components == [["pkg.a", "pkg.b", "pkg.c"]]
    assert cycle_in(components[0], graph) == ["pkg.a", "pkg.b", "pkg.c", "pkg.a"]


def test_the_analysis_sees_the_real_package():
    graph = import_graph(PACKAGE_ROOT)
    assert {"rwoa", "rwoa.sim", "rwoa.sim.episode", "rwoa.robot"} <= set(graph)
    assert "rwoa.sim.base" in graph["rwoa.sim.episode"]
    assert "rwoa.sim" not in graph["rwoa.sim.episode"]  # its own package, implicitly


def test_no_import_cycles_inside_rwoa():
    graph = import_graph(PACKAGE_ROOT)
    cycles = [
        f"{', '.join(c)} (e.g. {' -> '.join(cycle_in(c, graph))})"
        for c in strongly_connected(graph)
    ]
    assert not cycles, "modules in import cycles inside rwoa:\n  " + "\n  ".join(cycles)


def test_no_module_exceeds_the_line_limit():
    lengths = {
        name: len(path.read_text().splitlines())
        for name, path in module_files(PACKAGE_ROOT).items()
    }
    too_long = sorted((count, name) for name, count in lengths.items() if count > MAX_MODULE_LINES)
    assert not too_long, f"modules over {MAX_MODULE_LINES} lines: " + ", ".join(
        f"{name} ({count})" for count, name in reversed(too_long)
    )


@pytest.mark.parametrize("heavy", ["numba", "pinocchio", "coal", "mujoco", "matplotlib"])
def test_import_rwoa_stays_light(heavy):
    """``import rwoa`` (obstacles, DS, errors) loads none of the heavy backends."""
    code = f"import sys, rwoa; print({heavy!r} in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert result.stdout.strip() == "False", f"import rwoa loads {heavy}"
