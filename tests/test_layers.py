"""The house's layering (DEVELOPERS.md): nothing imports upward, and no module imports itself
back through others.

Layers, top to bottom: commands → batch → run → plan → evaluation → mission → controllers → sim →
the base modules (errors, photometry, paths, native, cli's helpers). The import graph is read
with ``ast`` from the source folders that pyproject.toml maps to packages (sim/, controllers/,
evaluation/ live outside lightcrew/, which import-graph libraries such as grimp do not follow).
Every import counts, ``TYPE_CHECKING`` and function-level ones included: a type-only or late
upward import is still an upward dependency.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    "lightcrew.commands",
    "lightcrew.batch",
    "lightcrew.run",
    "lightcrew.plan",
    "lightcrew.evaluation",
    "lightcrew.mission",
    "lightcrew.controllers",
    "lightcrew.sim",
)
BASE_MODULES = ("lightcrew.errors", "lightcrew.photometry", "lightcrew.paths", "lightcrew.native")


def _source_modules() -> dict[str, Path]:
    """Module name -> file, for every package pyproject.toml installs."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    package_dirs: dict[str, str] = config["package-dir"]
    modules: dict[str, Path] = {}
    for package in config["packages"]:
        top = max((p for p in package_dirs if package == p or package.startswith(p + ".")), key=len)
        folder = ROOT / package_dirs[top] / Path(*package[len(top) :].split(".")[1:])
        for file in sorted(folder.glob("*.py")):
            name = package if file.stem == "__init__" else f"{package}.{file.stem}"
            modules[name] = file
    return modules


def _imports(name: str, file: Path, known: set[str]) -> set[str]:
    """The lightcrew modules ``name`` imports (``from pkg import module``: the module)."""
    is_package = file.stem == "__init__"
    found: set[str] = set()
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            targets = [f"{module}.{alias.name}" for alias in node.names] + [module]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """Module -> the lightcrew modules it imports directly."""
    modules = _source_modules()
    known = set(modules)
    graph = {name: _imports(name, file, known) for name, file in modules.items()}
    # A package's __init__ is imported on the way to each of its modules: not an edge that
    # makes a cycle of its own.
    return {m: {t for t in targets if not m.startswith(t + ".")} for m, targets in graph.items()}


def _layer(module: str) -> int | None:
    for rank, layer in enumerate(LAYERS):
        if module == layer or module.startswith(layer + "."):
            return rank
    return len(LAYERS) if module in BASE_MODULES else None


def test_the_graph_holds_every_layer(graph: dict[str, set[str]]) -> None:
    for layer in LAYERS:
        assert sum(m.startswith(layer + ".") for m in graph) >= 3, layer
    assert "lightcrew.controllers.obstacle_map" in graph["lightcrew.mission.checks"]


def test_no_layer_imports_a_layer_above_it(graph: dict[str, set[str]]) -> None:
    upward = sorted(
        f"{module} imports {target}"
        for module, targets in graph.items()
        for target in targets
        if (low := _layer(module)) is not None
        and (high := _layer(target)) is not None
        and high < low
    )
    assert not upward, "upward imports:\n" + "\n".join(upward)


def _strongly_connected(nodes: set[str], edges: dict[str, set[str]]) -> list[set[str]]:
    """Tarjan's algorithm, iterative; components of more than one node."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[set[str]] = []
    counter = 0
    for root in sorted(nodes):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.add(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(component)
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(edges.get(child, ())))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return found


def test_no_import_cycles_between_modules(graph: dict[str, set[str]]) -> None:
    cycles = _strongly_connected(set(graph), graph)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(sorted(c)) for c in cycles)


def test_the_cycle_finder_finds_a_cycle() -> None:
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _strongly_connected(set(edges), edges) == [{"a", "b", "c"}]
