"""The layout rules of docs/architecture.md, checked on the source (issue 9).

* no import cycle between modules (module-level imports; imports inside functions are the
  deliberate way to break one and are not counted);
* only ``drivelines/model/`` imports SymPy;
* modules under 700 lines and functions under 100 lines, unless the function says why with a
  ``# long: <reason>`` comment just above it or in its first lines (a module: in its first 30
  lines).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("drivelines", "ems")
MODULE_LINES = 700
FUNCTION_LINES = 100


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _top_level_imports(name: str, path: Path) -> set[str]:
    """Modules of ours imported at module level (TYPE_CHECKING blocks excluded)."""
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    is_package = path.name == "__init__.py"

    def visit(nodes):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if isinstance(node, (ast.If, ast.Try)):
                visit(node.body)
                visit(getattr(node, "orelse", []))
                for h in getattr(node, "handlers", []):
                    visit(h.body)
                continue
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".") if is_package else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - node.level + 1]
                    base = ".".join([*pkg, base] if base else pkg)
                found.add(base)
                found.update(f"{base}.{a.name}" for a in node.names)

    visit(tree.body)
    # importing a submodule always imports its parent packages first: an edge to one's own
    # package is never what closes a cycle, so only the named modules count
    return {m for m in found if m in MODULES and m != name and not name.startswith(m + ".")}


def test_no_import_cycles():
    graph = {name: _top_level_imports(name, path) for name, path in MODULES.items()}
    # a package's __init__ is imported before its submodules: an edge sub -> package is only
    # a cycle if the package imports the submodule back at module level (checked as any edge)
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def dfs(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                dfs(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            dfs(node)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_only_the_model_package_imports_sympy():
    offenders = []
    for name, path in MODULES.items():
        if name.startswith("drivelines.model"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            if any(m == "sympy" or m.startswith("sympy.") for m in mods):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, offenders


def _reason(lines: list[str], start: int, count: int) -> bool:
    return any("# long:" in line for line in lines[start : start + count])


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_and_function_sizes(name):
    path = MODULES[name]
    text = path.read_text()
    lines = text.splitlines()
    problems = []
    if len(lines) > MODULE_LINES and not _reason(lines, 0, 30):
        problems.append(f"{len(lines)} lines (> {MODULE_LINES}, no '# long:' reason)")
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)]) - 1
            if n > FUNCTION_LINES and not _reason(lines, max(first - 3, 0), 11):
                problems.append(f"{node.name}() at line {node.lineno}: {n} lines")
    assert not problems, f"{path.relative_to(ROOT)}: " + "; ".join(problems)
