"""The chapter's mission end to end on the in-process driver."""

from __future__ import annotations

import json

import pytest

from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc


def _summary(*overrides: str) -> dict:
    r = run_inproc(scn.load(None, list(overrides)))
    return json.loads(json.dumps(r.summary()))


def test_two_runs_give_the_same_bits() -> None:
    sc = scn.load(None, ["mission.duration_s=60"])
    a, b = run_inproc(sc), run_inproc(sc)
    assert a.recorder.rows == b.recorder.rows
    sa, sb = a.summary(), b.summary()
    sa.pop("wall_time_s"), sb.pop("wall_time_s")
    assert sa == sb
    other = run_inproc(scn.load(None, ["mission.duration_s=60", "seed=9"]))
    assert other.recorder.rows != a.recorder.rows


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_the_default_mission_reaches_search_done(seed: int) -> None:
    s = _summary(f"seed={seed}", "mission.stop=search_done", "mission.duration_s=600")
    assert s["search_time_s"] is not None and s["search_time_s"] < 600.0
    assert s["steps"] * 0.3 == pytest.approx(s["search_time_s"] + 0.3)  # stopped right after
    found = [t for t in s["targets"] if t["first_detected_s"] is not None]
    assert found, "search done without finding anything"
    assert s["all_found"] or all(a["final_mode"] == "target_tracking" for a in s["agents"])


def test_a_mission_whose_targets_must_all_be_found() -> None:
    """Two still targets inside two small search areas, one UAV for each:
    each UAV's search reaches its target long before the duration ends.

    (The eq. 14.6 reconstruction keeps a UAV near the middle of an area this
    small, so the targets sit near the middles.)"""
    s = _summary(
        "mission.stop=all_found",
        'search_areas=[{kind="rect", min_m=[300.0, 300.0], max_m=[900.0, 800.0]},'
        ' {kind="rect", min_m=[1500.0, 500.0], max_m=[2100.0, 1000.0]}]',
        'targets=[{id="a", position_m=[650.0, 500.0], velocity_mps=[0.0, 0.0], motion="constant_velocity"},'
        ' {id="b", position_m=[1750.0, 800.0], velocity_mps=[0.0, 0.0], motion="constant_velocity"}]',
    )
    assert s["all_found"] is True
    assert s["time_to_find_all_s"] is not None and s["time_to_find_all_s"] < 300.0
    assert [t["first_detected_by"] for t in s["targets"]] == ["uav-1", "uav-2"]  # each in its own area
    assert s["steps"] < 1000  # stopped at all_found


def test_the_summary_keeps_its_contract() -> None:
    s = _summary("mission.duration_s=30")
    types = {
        "scenario": str, "seed": int, "runner": str, "mode": str, "steps": int, "sim_time_s": float,
        "wall_time_s": float, "all_found": bool, "targets": list, "agents": list, "metrics": dict,
    }
    for key, kind in types.items():
        assert isinstance(s[key], kind), key
    assert s["mode"] == "lockstep" and s["runner"] == "inproc" and s["steps"] == 100
    assert s["search_time_s"] is None or isinstance(s["search_time_s"], float)
    assert s["time_to_find_all_s"] is None or isinstance(s["time_to_find_all_s"], float)
    assert set(s["targets"][0]) == {"id", "first_detected_s", "first_detected_by"}
    assert set(s["agents"][0]) == {"id", "final_mode", "tracks", "map_sha256"}
    assert len(s["agents"][0]["map_sha256"]) == 64
    assert 0.0 <= s["metrics"]["ospa_mean_m"] <= 100.0
    assert 0.0 < s["metrics"]["map_entropy_final"] <= 1.0
