"""The pure core does no I/O: no asyncio, no zenoh, no clock, no global random state."""

from __future__ import annotations

import ast

import pytest
from helpers_imports import ROOT, closure, modules

PURE_RINGS = ("swarm.core", "swarm.protocol", "swarm.world", "agents", "netem")
# the pure rings and every project module they import, transitively
PURE = sorted(closure({m for m in modules() if any(m == r or m.startswith(r + ".") for r in PURE_RINGS)}))
FORBIDDEN_MODULES = {"asyncio", "zenoh", "time", "random", "socket", "threading", "subprocess", "datetime"}
FORBIDDEN_CALLS = {"open", "print", "input"}
FORBIDDEN_NUMPY_RANDOM = {"seed", "rand", "randn", "random", "randint", "normal", "uniform", "choice", "shuffle"}


def _imports(tree: ast.AST) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


def _bad_calls(tree: ast.AST) -> list[str]:
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in FORBIDDEN_CALLS:
            bad.append(f.id)
        # np.random.<legacy global function>(...)
        if (
            isinstance(f, ast.Attribute)
            and f.attr in FORBIDDEN_NUMPY_RANDOM
            and isinstance(f.value, ast.Attribute)
            and f.value.attr == "random"
        ):
            bad.append(f"np.random.{f.attr}")
    return bad


def test_the_pure_set_follows_imports_out_of_the_rings() -> None:
    assert len(PURE) >= 30
    assert {"swarm.config.types", "swarm.config.links", "swarm.core.kernels"} <= set(PURE)


@pytest.mark.parametrize("module", PURE)
def test_pure_module_has_no_io(module: str) -> None:
    path = modules()[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    assert not (_imports(tree) & FORBIDDEN_MODULES), f"{module} imports {_imports(tree) & FORBIDDEN_MODULES}"
    assert not _bad_calls(tree), f"{module} calls {_bad_calls(tree)}"


def test_the_checker_catches_a_violation() -> None:
    tree = ast.parse("import asyncio\nimport numpy as np\nx = np.random.rand(3)\nprint(x)\n")
    assert "asyncio" in _imports(tree)
    assert set(_bad_calls(tree)) == {"print", "np.random.rand"}


def test_process_start_skips_heavy_imports_it_does_not_need() -> None:
    """A swarm's processes start faster (``startup_s``) without filterpy (its
    ``kalman`` package pulls in scipy.stats, for a fallback used only with a
    singular S) and scipy.ndimage (only law A of propagation needs it)."""
    import subprocess
    import sys

    code = (
        "import sys, swarm.cli, swarm.drivers.runtime.run, swarm.drivers.runtime.world_proc, swarm.drivers.runtime.agent_proc;"
        "print(sorted(m for m in ('filterpy', 'scipy.ndimage', 'scipy.stats', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
