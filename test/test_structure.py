"""The architecture, checked from the source: layers, import cycles and module sizes.

These read the package's source files with :mod:`ast` (nothing is imported), so they
hold for the code as written, whatever a test run happens to import.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PACKAGE = "drillstring_twin"
ROS_ROOTS = frozenset({
    "rclpy", "rosidl_runtime_py", "builtin_interfaces", "std_msgs", "sensor_msgs",
    "geometry_msgs", "diagnostic_msgs", "std_srvs", "rcl_interfaces", "rosgraph_msgs",
})
MAX_MODULE_LINES = 700
MAX_PARAMETERS = 10


def _modules(repo_root: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package."""
    root = repo_root / PACKAGE
    modules = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(repo_root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


def _is_type_checking_block(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _import_nodes(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement, lazy ones inside functions included (not TYPE_CHECKING)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if _is_type_checking_block(node):
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _imported_names(module: str, path: Path) -> set[str]:
    """Absolute dotted names that ``module`` imports (``from x import y`` gives x and x.y)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in _import_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
            continue
        if node.level:
            base_parts = package.split(".")
            base_parts = base_parts[: len(base_parts) - (node.level - 1)]
            base = ".".join(base_parts + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        names.add(base)
        names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def _graph(repo_root: Path) -> dict[str, set[str]]:
    """Import graph between the package's modules (edges to package modules only)."""
    modules = _modules(repo_root)
    return {
        module: {name for name in _imported_names(module, path) if name in modules} - {module}
        for module, path in modules.items()
    }


def _without_parent_packages(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """Drop edges from a module to the packages that contain it (``__init__`` re-exports)."""
    return {
        module: {t for t in targets if not module.startswith(t + ".")}
        for module, targets in graph.items()
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_no_import_cycle_between_modules(repo_root: Path) -> None:
    assert _cycles(_without_parent_packages(_graph(repo_root))) == []


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]


@pytest.mark.parametrize(
    ("layer", "forbidden"),
    [
        ("model", {"ros", f"{PACKAGE}.analysis", f"{PACKAGE}.nodes", f"{PACKAGE}.bags"}),
        ("analysis", {"ros", f"{PACKAGE}.nodes", f"{PACKAGE}.bags"}),
        ("bags", {"ros", f"{PACKAGE}.nodes", f"{PACKAGE}.analysis"}),
    ],
)
def test_layers_import_only_downwards(repo_root: Path, layer: str, forbidden: set[str]) -> None:
    offenders = []
    for module, path in _modules(repo_root).items():
        if not module.startswith(f"{PACKAGE}.{layer}"):
            continue
        for name in _imported_names(module, path):
            root = name.split(".")[0]
            if ("ros" in forbidden and root in ROS_ROOTS) or any(
                name == f or name.startswith(f + ".") for f in forbidden if f != "ros"
            ):
                offenders.append(f"{module} imports {name}")
    assert offenders == []


def test_no_module_is_longer_than_the_limit(repo_root: Path) -> None:
    long = {
        module: n
        for module, path in _modules(repo_root).items()
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}


def _parameter_count(function: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    arguments = function.args
    names = [*arguments.posonlyargs, *arguments.args, *arguments.kwonlyargs]
    if names and names[0].arg in ("self", "cls"):
        names = names[1:]
    return len(names) + (arguments.vararg is not None) + (arguments.kwarg is not None)


@pytest.mark.parametrize("layer", ["model", "analysis"])
def test_no_function_takes_more_than_ten_parameters(repo_root: Path, layer: str) -> None:
    offenders = {}
    for module, path in _modules(repo_root).items():
        if not module.startswith(f"{PACKAGE}.{layer}"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            is_function = isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            if is_function and (count := _parameter_count(node)) > MAX_PARAMETERS:
                offenders[f"{module}.{node.name}"] = count
    assert offenders == {}
