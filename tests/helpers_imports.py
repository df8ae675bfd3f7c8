"""The project's import graph, read from the source with ``ast`` (no import
runs): every ``import`` and ``from ... import`` counts, lazy ones inside
functions included, since a lazy import is still a dependency."""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("swarm", "agents", "netem")


@cache
def modules() -> dict[str, Path]:
    """Dotted module name -> its file, for every module of the packages."""
    found = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _resolve(name: str) -> str | None:
    """The project module ``name`` refers to (a name inside a module: the module)."""
    mods = modules()
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def imported_names(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Every dotted name a module imports (``from a import b`` gives ``a.b``)."""
    pkg = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names |= {f"{base}.{a.name}" for a in node.names} | {base}
    return names


@cache
def graph() -> dict[str, frozenset[str]]:
    """Module -> the project modules it imports (itself excluded)."""
    out = {}
    for mod, path in modules().items():
        tree = ast.parse(path.read_text(), filename=str(path))
        deps = {_resolve(n) for n in imported_names(tree, mod, path.name == "__init__.py")}
        out[mod] = frozenset(d for d in deps if d and d != mod and not mod.startswith(d + "."))
    return out


def closure(roots: set[str]) -> set[str]:
    """``roots`` and every project module they import, transitively."""
    seen, todo = set(roots), list(roots)
    while todo:
        for dep in graph()[todo.pop()]:
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def cycles() -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    g, index, low, stack, on, out = graph(), {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out
