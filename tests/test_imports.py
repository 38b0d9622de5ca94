"""The project's source read as source: no import circles, torch and the baselines off the scoring
path, modules and functions of a size a reader takes in.

An import counts wherever it stands: at module level, under ``if TYPE_CHECKING:`` or inside a function.
A circle through any of them is one a reader has to untangle, and one a refactor turns into an import
error; a lazy import of torch on the scoring path is torch on the scoring path the first time it runs.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("benchmark", "baselines")
# scoring a submission and ranking and reporting scores: needs neither torch nor a model (STYLE.md 1)
SCORING_PATH = ("benchmark.formats", "benchmark.metrics", "benchmark.evaluate", "benchmark.results",
                "benchmark.leaderboard", "benchmark.report")
# the rooms that render the records or sit on top of the library: the only ones that import benchmark.report
ABOVE_THE_LIBRARY = ("benchmark.report", "benchmark.serve", "benchmark.cli")


def _module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the project's packages."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def imports_of(source: str, module: str, is_package: bool) -> list[tuple[str, tuple[str, ...], bool]]:
    """Every import of a module's source: (absolute name of the module imported from, the names imported
    from it (none for ``import a.b``), eager), eager unless the import is inside a function."""
    found = []

    def visit(node: ast.AST, eager: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend((alias.name, (), eager) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    package = module.split(".") if is_package else module.split(".")[:-1]
                    package = package[: len(package) - child.level + 1]
                    base = ".".join([*package, base] if base else package)
                found.append((base, tuple(alias.name for alias in child.names), eager))
            visit(child, eager and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)))

    visit(ast.parse(source), True)
    return found


def _targets(base: str, names: tuple[str, ...], modules: set[str]) -> set[str]:
    """The project modules an import names: ``a.b`` for ``from a import b`` when ``a.b`` is a module, else ``a``."""
    submodules = {f"{base}.{name}" for name in names if f"{base}.{name}" in modules}
    whole = {base} if base in modules and (not names or len(submodules) < len(names)) else set()
    return submodules | whole


def _graph() -> tuple[dict[str, set[str]], dict[str, set[str]], dict[str, list[str]]]:
    """(all edges, eager edges) between the project's modules, and every name each module imports from."""
    files = _module_files()
    every: dict[str, set[str]] = {name: set() for name in files}
    eager: dict[str, set[str]] = {name: set() for name in files}
    raw: dict[str, list[str]] = {}
    for name, path in files.items():
        found = imports_of(path.read_text(encoding="utf-8"), name, path.name == "__init__.py")
        raw[name] = [target for base, names, _ in found for target in (base, *(f"{base}.{n}" for n in names))]
        for base, names, at_load in found:
            targets = _targets(base, names, set(files)) - {name}
            every[name] |= targets
            if at_load:
                eager[name] |= targets
    return every, eager, raw


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            if component:
                found.append(sorted([v, *component]))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    return sorted(found)


def _in(module: str, rooms: tuple[str, ...]) -> bool:
    return any(module == room or module.startswith(room + ".") for room in rooms)


def test_the_reader_sees_imports_under_type_checking_and_in_functions():
    source = ("from typing import TYPE_CHECKING\nfrom . import sibling\nif TYPE_CHECKING:\n    from a.b import C\n"
              "def f():\n    import torch\n")
    found = imports_of(source, "pkg.mod", is_package=False)
    assert ("pkg", ("sibling",), True) in found and ("a.b", ("C",), True) in found and ("torch", (), False) in found
    assert _targets("pkg", ("sibling", "name"), {"pkg", "pkg.sibling"}) == {"pkg", "pkg.sibling"}
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles():
    every, _, _ = _graph()
    found = circles(every)
    lines = [" <-> ".join(c) + ": " + "; ".join(f"{m} -> {', '.join(sorted(every[m] & set(c)))}" for m in c)
             for c in found]
    assert not found, "import circles:\n" + "\n".join(lines)


@pytest.mark.parametrize("banned", ["torch", "baselines"])
def test_scoring_path_imports_neither_torch_nor_the_baselines(banned):
    every, eager, raw = _graph()
    loaded = {m for m in every if _in(m, SCORING_PATH)}  # and what they import when they load
    todo = list(loaded)
    while todo:
        for target in eager[todo.pop()] - loaded:
            loaded.add(target)
            todo.append(target)
    offenders = sorted({f"{m} imports {target}" for m in loaded for target in raw[m] if _in(target, (banned,))})
    assert {"benchmark.evaluate", "benchmark.leaderboard.board", "benchmark.report.writers"} <= loaded
    assert not offenders, "\n".join(offenders)


def test_only_the_report_and_the_cli_import_the_report():
    every, _, _ = _graph()
    offenders = sorted(f"{m} imports {target}" for m, targets in every.items() for target in targets
                       if m.startswith("benchmark") and not _in(m, ABOVE_THE_LIBRARY)
                       and _in(target, ("benchmark.report",)))
    assert not offenders, "\n".join(offenders)


MAX_FILE_LINES = 400  # a module a reader takes in at one sitting
MAX_FUNCTION_LINES = 60  # a function's code, its docstring not counted


def test_modules_and_functions_stay_within_the_size_bounds():
    offenders = []
    for module, path in _module_files().items():
        source = path.read_text(encoding="utf-8")
        if source.count("\n") > MAX_FILE_LINES:
            offenders.append(f"{module}: {source.count(chr(10))} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if ast.get_docstring(node) is not None:
                    lines -= node.body[0].end_lineno - node.body[0].lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    offenders.append(f"{module}.{node.name}: {lines} lines besides its docstring")
    assert not offenders, "\n".join(offenders)
