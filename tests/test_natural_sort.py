"""Ids listed to a person come in natural order: uav-2 before uav-10."""

from __future__ import annotations

import pytest

from swarm.config import loader as scn
from swarm.config.ids import natural_key, natural_sorted
from swarm.config.types import Scenario
from swarm.drivers.lockstep import run_inproc
from swarm.world.recorder import Recorder


@pytest.mark.parametrize("ids, expected", [
    (["uav-10", "uav-2", "uav-1"], ["uav-1", "uav-2", "uav-10"]),
    (["d10", "d9", "t1", "d1"], ["d1", "d9", "d10", "t1"]),
    (["a2b10", "a2b9", "a10b1"], ["a2b9", "a2b10", "a10b1"]),
    (["uav-02", "uav-2", "uav-1"], ["uav-1", "uav-02", "uav-2"]),  # equal numbers: the string decides
    (["b", "a", "10", "9"], ["9", "10", "a", "b"]),
    (["x", "x1", ""], ["", "x", "x1"]),
])
def test_natural_order(ids: list[str], expected: list[str]) -> None:
    assert natural_sorted(ids) == expected
    assert sorted(ids, key=natural_key) == expected


def test_the_key_compares_numbers_by_value() -> None:
    assert natural_key("uav-2") < natural_key("uav-10")
    assert natural_key("uav-10") < natural_key("uav-11")
    assert natural_key("uav-9") != natural_key("uav-09")


def _twelve(*overrides: str) -> Scenario:
    raw = scn.raw_scenario()
    raw["uavs"] = [{"id": f"uav-{i}", "position_m": [100.0 * i, 0.0], "heading_deg": 45.0} for i in range(1, 13)]
    for item in overrides:
        scn.apply_override(raw, item)
    return scn.from_dict(raw)


def test_a_twelve_uav_run_lists_its_agents_in_natural_order() -> None:
    result = run_inproc(_twelve("mission.duration_s=1.5"))
    ids = [a["id"] for a in result.summary()["agents"]]
    assert ids == [f"uav-{i}" for i in range(1, 13)]
    assert sorted(ids) != ids  # plain string order would differ
    assert list(result.recorder.snapshots[-1].maps) == ids  # the snapshots' panels too


def test_the_died_list_is_in_natural_order() -> None:
    rec = Recorder(_twelve(), "inproc")
    rec.died.update({"uav-10": 4, "uav-2": 7, "uav-1": 9})
    assert [d["id"] for d in rec.summary(0.0)["died"]] == ["uav-1", "uav-2", "uav-10"]
