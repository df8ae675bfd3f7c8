"""Targets drawn from the seed: ``[target_draw]`` and ``swarm.world.targets``."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from swarm.config import loader as scn
from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.drivers.lockstep import run_inproc
from swarm.world.model import World
from swarm.world.targets import drawn_targets, pick_area, scenario_targets


def _drawn(*overrides: str) -> Scenario:
    return scn.load(None, ["target_draw.count=3", *overrides])


def _starts(sc: Scenario) -> np.ndarray:
    return np.array([t.position_m for t in drawn_targets(sc)]).reshape(-1, 2)


def test_the_default_draws_nothing() -> None:
    sc = scn.load(None)
    assert sc.target_draw.count == 0
    assert scenario_targets(sc) == sc.targets


def test_the_same_seed_draws_the_same_targets_and_another_seed_others() -> None:
    a, b = drawn_targets(_drawn()), drawn_targets(_drawn())
    assert a == b and [t.id for t in a] == ["d1", "d2", "d3"]
    other = drawn_targets(_drawn("seed=2"))
    assert all(t.position_m != o.position_m for t, o in zip(a, other))


def test_drawn_targets_come_after_the_explicit_ones() -> None:
    sc = _drawn()
    assert [t.id for t in scenario_targets(sc)] == ["t1", "t2", "t3", "d1", "d2", "d3"]
    assert World(sc).target_ids == ("t1", "t2", "t3", "d1", "d2", "d3")


def test_a_larger_count_keeps_the_first_targets() -> None:
    three, five = drawn_targets(_drawn()), drawn_targets(_drawn("target_draw.count=5"))
    assert five[:3] == three


def test_starts_lie_in_the_flying_zone() -> None:
    sc = scn.load(None, ["target_draw.count=500", "target_draw.within=flying_zone"])
    xy = _starts(sc)
    lo, hi = np.array(sc.mission.flying_zone_min_m), np.array(sc.mission.flying_zone_max_m)
    assert ((xy >= lo) & (xy <= hi)).all()
    # uniform over the zone: each half of it holds about half of the starts
    assert abs(np.mean(xy[:, 0] < (lo[0] + hi[0]) / 2) - 0.5) < 0.08


def test_starts_lie_in_a_search_area() -> None:
    sc = scn.load(None, ["target_draw.count=2000"])
    xy = _starts(sc)
    inside = np.array([a.contains(xy[:, 0], xy[:, 1]) for a in sc.search_areas])
    assert inside.any(axis=0).all()
    assert 0.3 < float(np.mean(inside[0])) < 0.5  # the circle: 0.38 of the union's area, and a bit of the overlap


def test_an_area_is_picked_in_proportion_to_its_area() -> None:
    areas = scn.load(None).search_areas
    share = np.array([a.area_m2 for a in areas]) / sum(a.area_m2 for a in areas)
    picks = [pick_area(areas, u) for u in (np.arange(10_000) + 0.5) / 10_000]
    assert np.mean([p is areas[0] for p in picks]) == pytest.approx(share[0], abs=1e-3)


def test_speeds_and_headings_over_many_draws() -> None:
    sc = scn.load(None, ["target_draw.count=2000", "target_draw.speed_mps=[0, 6]",
                         "target_draw.motion=constant_velocity"])
    v = np.array([t.velocity_mps for t in drawn_targets(sc)])
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed.min() >= 0.0 and speed.max() <= 6.0
    assert abs(float(speed.mean()) - 3.0) < 0.2  # uniform on [0, 6]; its standard error is 0.04
    heading = np.arctan2(v[:, 1], v[:, 0])
    resultant = math.hypot(float(np.mean(np.cos(heading))), float(np.mean(np.sin(heading))))
    assert resultant < 0.08  # uniform headings: about 1 / sqrt(2000) = 0.02
    assert all(t.motion == "constant_velocity" for t in drawn_targets(sc))


def test_a_fixed_speed_is_exact() -> None:
    sc = scn.load(None, ["target_draw.count=50", "target_draw.speed_mps=[4, 4]"])
    speeds = [math.hypot(*t.velocity_mps) for t in drawn_targets(sc)]
    assert speeds == pytest.approx([4.0] * 50)


@pytest.mark.parametrize("override, path", [
    ("target_draw.count=-1", "target_draw.count"),
    ("target_draw.count=1.5", "target_draw.count"),
    ("target_draw.speed_mps=[3, 2]", "target_draw.speed_mps"),
    ("target_draw.speed_mps=[-1, 2]", "target_draw.speed_mps"),
    ("target_draw.speed_mps=[0, 11]", "target_draw.speed_mps"),  # above mission.target_max_speed_mps
    ("target_draw.speed_mps=[1]", "target_draw.speed_mps"),
    ("target_draw.within=everywhere", "target_draw.within"),
    ("target_draw.motion=teleport", "target_draw.motion"),
    ("target_draw.velocity_tau_s=0", "target_draw.velocity_tau_s"),
    ("target_draw.accel_sigma_mps2=-0.1", "target_draw.accel_sigma_mps2"),
    ("targets[1].id=d2", "targets[1].id"),  # the id of a drawn target
])
def test_bad_tables_are_refused_naming_the_key(override: str, path: str) -> None:
    with pytest.raises(ScenarioError) as err:
        scn.load(None, ["target_draw.count=3", override])
    assert err.value.path == path


def test_an_explicit_d_id_is_fine_when_nothing_is_drawn_under_it() -> None:
    sc = scn.load(None, ["target_draw.count=1", "targets[1].id=d2"])
    assert [t.id for t in scenario_targets(sc)] == ["t1", "d2", "t3", "d1"]


def test_an_unknown_key_in_the_table_is_refused() -> None:
    with pytest.raises(ScenarioError) as err:
        scn.load(None, ["target_draw.number=3"])
    assert err.value.path == "target_draw.number"


def test_to_toml_then_load_gives_the_same_drawn_targets() -> None:
    sc = _drawn("target_draw.within=flying_zone", "seed=5")
    again = scn.from_dict(tomllib.loads(scn.to_toml(sc)))
    assert again == sc
    assert drawn_targets(again) == drawn_targets(sc)
    assert drawn_targets(scn.with_overrides(sc, "seed=6")) != drawn_targets(sc)  # the spec, not the draw, is kept


def test_a_run_with_only_drawn_targets() -> None:
    sc = scn.load(None, ["targets=[]", "target_draw.count=3", "mission.duration_s=30"])
    assert sc.targets == ()
    result = run_inproc(sc)
    summary = result.summary()
    assert [t["id"] for t in summary["targets"]] == ["d1", "d2", "d3"]
    assert len(result.recorder.rows[0]["targets"]) == 3
    start = np.array(result.recorder.rows[0]["targets"])
    assert start == pytest.approx(_starts(sc), abs=1e-3)  # the world starts them where the draw put them
