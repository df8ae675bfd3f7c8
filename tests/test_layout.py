"""Where a thing lives is part of its design: the folders name the rings
(DESIGN.md section 1), each ring imports only the rings below it, and no
module imports one that imports it back."""

from __future__ import annotations

import pytest
from helpers_imports import closure, cycles, graph, modules

# ring (a package prefix) -> the rings it may import, itself included
ALLOWED: dict[str, set[str]] = {
    "swarm.config": {"swarm.config"},
    "swarm.core": {"swarm.core"},
    "netem": {"netem", "swarm.config"},
    "swarm.protocol": {"swarm.protocol", "swarm.config", "swarm.core"},
    "agents": {"agents", "swarm.protocol", "swarm.config", "swarm.core"},
    "swarm.world": {"swarm.world", "agents", "swarm.protocol", "swarm.config", "swarm.core"},
    "swarm.bus": {"swarm.bus"},
    "swarm.outputs": {"swarm.outputs", "swarm.protocol", "swarm.config", "swarm.core"},  # a step's Frame: protocol
    "swarm.deploy": {"swarm.deploy", "swarm.protocol", "swarm.config", "swarm.core"},
}
BELOW_THE_DRIVERS = set(ALLOWED) | {"swarm.drivers"}
ALLOWED["swarm.drivers"] = BELOW_THE_DRIVERS | {"netem"}
ALLOWED["swarm.sweep"] = ALLOWED["swarm.drivers"] | {"swarm.sweep"}
ALLOWED["swarm.bench"] = ALLOWED["swarm.sweep"] | {"swarm.bench"}
ALLOWED["swarm.api"] = ALLOWED["swarm.sweep"] | {"swarm.api"}  # the notebooks' facade over the drivers and sweeps


def _ring(module: str) -> str | None:
    hits = [r for r in ALLOWED if module == r or module.startswith(r + ".")]
    return max(hits, key=len) if hits else None


def test_no_module_imports_one_that_imports_it_back() -> None:
    assert cycles() == []


def test_the_cycle_finder_sees_a_cycle(monkeypatch: pytest.MonkeyPatch) -> None:
    import helpers_imports

    fake = {"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"}), "d": frozenset({"a"})}
    monkeypatch.setattr(helpers_imports, "graph", lambda: fake)
    assert helpers_imports.cycles() == [["a", "b", "c"]]


def test_the_graph_sees_lazy_and_relative_imports() -> None:
    g = graph()
    assert "swarm.drivers.runtime.child" in g["swarm.cli"]  # imported inside a function
    assert "swarm.core.kernels" in g["swarm.core.probmap"]  # a relative import
    assert len(modules()) > 60


@pytest.mark.parametrize("ring", sorted(ALLOWED))
def test_each_ring_imports_only_the_rings_below_it(ring: str) -> None:
    members = [m for m in graph() if _ring(m) == ring]
    assert members, f"no module in {ring}"
    bad = {(m, d) for m in members for d in graph()[m] if _ring(d) not in ALLOWED[ring]}
    assert not bad, f"{ring} may import only {sorted(ALLOWED[ring])}: {sorted(bad)}"


def test_the_config_ring_is_a_leaf() -> None:
    """The pure modules reach the scenario's types, never its file loader."""
    pure = {m for m in graph() if _ring(m) in {"swarm.core", "netem", "swarm.protocol", "agents", "swarm.world"}}
    reached = closure(pure)
    assert "swarm.config.types" in reached and "swarm.config.loader" not in reached
