"""The package's dependencies run one way, and its imports sit at the top of its modules.

Read from the source with ``ast`` (nothing is imported): a unit is a top-level module or
subpackage of ``ramvo`` (``ramvo.model``, ``ramvo.predict``, ...). The graph of units
must have no cycle, and imports of ramvo modules inside functions are allowed only where
``ramvo --help`` needs them to stay fast (``ramvo/cli/`` and ``ramvo/__init__.py``).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ramvo"
LAZY_ALLOWED = ("ramvo.cli", "ramvo")


def _module_name(path: Path) -> str:
    parts = path.with_suffix("").relative_to(PACKAGE.parent).parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _target(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _unit(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _imports() -> list[tuple[str, str, bool, int]]:
    """(module, imported ramvo module, inside a function, line) for every import in the package."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        tree = ast.parse(path.read_text(), str(path))
        in_function: set[int] = set()
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                in_function.update(id(n) for n in ast.walk(fn) if n is not fn)
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom):
                targets = [_target(node, module, path.name == "__init__.py")]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                if target == "ramvo" or target.startswith("ramvo."):
                    found.append((module, target, id(node) in in_function, node.lineno))
    return found


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(edges.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state and (found := visit(v)):
                return found
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(edges):
        if u not in state and (found := visit(u)):
            return found
    return None


def test_units_depend_on_each_other_one_way() -> None:
    edges: dict[str, set[str]] = defaultdict(set)
    for module, target, _, _ in _imports():
        src, dst = _unit(module), _unit(target)
        if src != dst and dst != "ramvo" and src != "ramvo.__main__":
            edges[src].add(dst)
    assert "ramvo.model" in edges and "ramvo.predict" in edges["ramvo.export"]  # the graph was read
    assert _cycle(edges) is None, f"import cycle between packages: {' -> '.join(_cycle(edges) or [])}"


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}}) is None


def test_ramvo_modules_are_imported_at_the_top() -> None:
    lazy = [f"{module}:{line} imports {target}" for module, target, inside, line in _imports()
            if inside and not any(module == p or module.startswith(p + ".") for p in LAZY_ALLOWED[:1])
            and module != "ramvo"]
    assert not lazy, "in-function imports of ramvo modules outside ramvo/cli/:\n" + "\n".join(lazy)
