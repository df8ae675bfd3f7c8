"""Scenario loading, merging, overrides, round trip and validation."""

from __future__ import annotations

import math
import pickle
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swarm.config import loader as sc
from swarm.config.schema import ScenarioError
from swarm.config.types import CameraSpec, SearchArea


def write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


# ---------------------------------------------------------------- the default

def test_default_matches_the_chapter() -> None:
    s = sc.load()
    assert s.mission.size_m == (2560.0, 1520.0)
    assert s.mission.cell_m == 20.0 and isinstance(s.mission.cell_m, float)
    assert s.mission.dt_s == 0.3
    assert s.mission.steps == 1000
    assert s.mission.flying_zone_min_m == (100.0, 100.0)
    assert s.mission.flying_zone_max_m == (2460.0, 1420.0)
    assert [u.id for u in s.uavs] == ["uav-1", "uav-2"]
    assert [u.altitude_m for u in s.uavs] == [239.0, 234.0]
    assert all(u.speed_mps == 20.0 and u.camera.fov_deg == 56.0 for u in s.uavs)
    assert s.uavs[0].max_turn_rate_rps == pytest.approx(0.2)
    assert [t.id for t in s.targets] == ["t1", "t2", "t3"]
    assert all(t.motion == "random_walk" and t.max_speed_mps == 5.0 for t in s.targets)
    assert s.targets[1].velocity_mps == (-1.0, -2.0)
    assert s.guidance.weights == (0.63, 0.26, 0.27, 0.03)
    assert [a.kind for a in s.search_areas] == ["circle", "rect"]
    assert s.sensor.alpha == 1.0 and s.sensor.beta == 0.0
    assert s.tracking.confirm_hits == 2 and isinstance(s.tracking.confirm_hits, int)
    assert s.seed == 1 and s.name == "chapter-default"


def test_default_text_keeps_comments() -> None:
    text = sc.default_text()
    assert "Table 14.1" in text
    assert sc.from_dict(tomllib.loads(text)) == sc.load()


def test_from_dict_does_not_modify_its_input() -> None:
    raw = tomllib.loads(sc.default_text())
    before = tomllib.loads(sc.default_text())
    sc.from_dict(raw)
    assert raw == before


# ---------------------------------------------------------------- merging and overrides

def test_file_merges_over_the_default(tmp_path: Path) -> None:
    path = write(tmp_path, """
name = "one-uav"
[mission]
dt_s = 0.5
[mission.flying_zone]
min_m = [200, 200]
[uav_defaults.camera]
fov_deg = 60
[[uavs]]
id = "solo"
position_m = [10, 20]
heading_deg = 0
altitude_m = 120
camera = { range_m = 250 }
""")
    s = sc.load(path)
    assert s.name == "one-uav"
    assert s.mission.dt_s == 0.5 and s.mission.cell_m == 20.0  # table merged key by key
    assert s.mission.flying_zone_min_m == (200.0, 200.0)
    assert s.mission.flying_zone_max_m == (2460.0, 1420.0)
    assert [u.id for u in s.uavs] == ["solo"]  # array of tables replaced whole
    solo = s.uavs[0]
    assert (solo.altitude_m, solo.speed_mps) == (120.0, 20.0)  # item key beats the default
    assert solo.camera == CameraSpec(fov_deg=60.0, range_m=250.0, slew_dps=150.0, max_tilt_deg=70.0)
    assert len(s.targets) == 3  # not in the file: the default's


def test_arrays_replace_and_targets_may_be_empty(tmp_path: Path) -> None:
    s = sc.load(write(tmp_path, "targets = []\n[guidance]\nweights = [1, 0, 0, 0]\n"))
    assert s.targets == ()
    assert s.guidance.weights == (1.0, 0.0, 0.0, 0.0)


def test_overrides_of_nested_and_indexed_keys() -> None:
    s = sc.load(overrides=[
        "mission.dt_s=0.5",
        "uav_defaults.camera.fov_deg=60",
        "uavs[0].altitude_m=200",
        "uavs[1].camera.range_m = 400",
        "mission.stop=search_done",
        "targets[2].position_m=[100, 200]",
        "name=my run",
    ])
    assert s.mission.dt_s == 0.5 and s.mission.steps == 600
    assert [u.camera.fov_deg for u in s.uavs] == [60.0, 60.0]
    assert s.uavs[0].altitude_m == 200.0 and s.uavs[1].altitude_m == 234.0
    assert s.uavs[1].camera.range_m == 400.0 and s.uavs[0].camera.range_m == 300.0
    assert s.mission.stop == "search_done"
    assert s.targets[2].position_m == (100.0, 200.0)
    assert s.name == "my run"


def test_apply_override_parses_toml_values_else_bare_strings() -> None:
    raw: dict = {"mission": {}, "uavs": [{"id": "a"}]}
    sc.apply_override(raw, "mission.size_m=[100, 200]")
    sc.apply_override(raw, "mission.stop=all_found")
    sc.apply_override(raw, 'uavs[0].id="b c"')
    sc.apply_override(raw, "uavs[0].camera.fov_deg=45")
    sc.apply_override(raw, "mission.flying_zone={ min_m = [0, 0], max_m = [1, 1] }")
    assert raw == {
        "mission": {"size_m": [100, 200], "stop": "all_found",
                    "flying_zone": {"min_m": [0, 0], "max_m": [1, 1]}},
        "uavs": [{"id": "b c", "camera": {"fov_deg": 45}}],
    }


def test_with_overrides() -> None:
    s = sc.load()
    t = sc.with_overrides(s, "seed=7", "uavs[1].heading_deg=90")
    assert (t.seed, t.uavs[1].heading_deg) == (7, 90.0)
    assert t.uavs[0] == s.uavs[0] and t.mission == s.mission


# ---------------------------------------------------------------- the round trip

def test_round_trip_through_toml(tmp_path: Path) -> None:
    s = sc.load(overrides=["mission.stop=all_found", "targets[0].motion=constant_velocity"])
    text = sc.to_toml(s)
    assert "uav_defaults" not in text and "target_defaults" not in text
    assert sc.from_dict(tomllib.loads(text)) == s
    assert sc.load(write(tmp_path, text)) == s  # merged over the default, still equal


def test_round_trip_without_targets() -> None:
    s = sc.load(overrides=["targets=[]"])
    assert s.targets == ()
    assert sc.from_dict(tomllib.loads(sc.to_toml(s))) == s


def test_override_may_set_a_schema_key_the_file_leaves_out(tmp_path: Path) -> None:
    path = write(tmp_path, '[[uavs]]\nid = "a"\nposition_m = [5, 5]\naltitude_m = 100\n')
    s = sc.load(path, ["uav_defaults.heading_deg=30"])
    assert s.uavs[0].heading_deg == 30.0


def test_from_dict_names_a_missing_section() -> None:
    raw = tomllib.loads(sc.default_text())
    del raw["tracking"]
    with pytest.raises(ScenarioError) as info:
        sc.from_dict(raw)
    assert (info.value.path, info.value.message) == ("tracking", "missing key")


# ---------------------------------------------------------------- bad scenarios

UAV = 'id = "a"\nposition_m = [0, 0]\nheading_deg = 0\naltitude_m = 100\n'

BAD = [
    # (case id, file text or None, overrides, key path, message fragment)
    ("unknown-top", "foo = 1\n", [], "foo", "unknown key; allowed keys: seed, name, mission"),
    ("unknown-nested", "[mission]\nspeed = 3\n", [], "mission.speed", "allowed keys: size_m, cell_m"),
    ("unknown-in-uav", f"[[uavs]]\n{UAV}colour = 'red'\n", [], "uavs[0].colour", "unknown key"),
    ("unknown-in-camera", "[uav_defaults.camera]\nzoom = 2\n", [], "uav_defaults.camera.zoom", "range_m"),
    ("unknown-in-flying-zone", "[mission]\nflying_zone = { min_m = [1, 1], max_m = [9, 9], z = 1 }\n",
     [], "mission.flying_zone.z", "allowed keys: min_m, max_m"),
    ("missing-item-key", "[[uavs]]\nid = 'a'\n", [], "uavs[0].position_m", "missing key"),
    ("not-a-table", None, ["mission=3"], "mission", "expected a table, got 3 (int)"),
    ("wrong-type", None, ["mission.dt_s=abc"], "mission.dt_s", "expected a number, got 'abc' (str)"),
    ("bool-as-number", None, ["mission.cell_m=true"], "mission.cell_m", "got True (bool)"),
    ("float-as-int", None, ["tracking.confirm_hits=2.5"], "tracking.confirm_hits", "expected an integer"),
    ("string-as-string", None, ["name=3"], "name", "expected a string, got 3 (int)"),
    ("nan", None, ["mission.dt_s=nan"], "mission.dt_s", "must be finite, got nan"),
    ("inf", None, ["sensor.position_sigma_m=inf"], "sensor.position_sigma_m", "must be finite"),
    ("wrong-length", None, ["mission.size_m=[1, 2, 3]"], "mission.size_m", "expected an array of 2 numbers"),
    ("weights-length", None, ["guidance.weights=[1, 2]"], "guidance.weights", "array of 4 numbers"),
    ("element-type", None, ["uavs[0].position_m=[0, 'x']"], "uavs[0].position_m", "element 1: expected a number"),
    ("dt-zero", None, ["mission.dt_s=0"], "mission.dt_s", "must be > 0, got 0.0"),
    ("alpha-above-1", None, ["sensor.alpha=1.5"], "sensor.alpha", "must be in [0, 1], got 1.5"),
    ("fov-180", None, ["uav_defaults.camera.fov_deg=180"], "uav_defaults.camera.fov_deg", "in (0, 180)"),
    ("tilt-90", None, ["uavs[1].camera.max_tilt_deg=90"], "uavs[1].camera.max_tilt_deg", "in [0, 90)"),
    ("negative-weight", None, ["guidance.weights=[1, -1, 0, 0]"], "guidance.weights", ">= 0 throughout"),
    ("seed-negative", None, ["seed=-1"], "seed", "must be >= 0"),
    ("confirm-window", None, ["tracking.confirm_window=1"], "tracking.confirm_window", "confirm_hits 2"),
    ("cell-larger-than-map", None, ["mission.cell_m=2000"], "mission.cell_m", "larger than the map"),
    ("bad-stop", None, ["mission.stop=forever"], "mission.stop", "must be one of 'duration', 'search_done'"),
    ("bad-motion", None, ["targets[1].motion=teleport"], "targets[1].motion", "'random_walk'"),
    ("bad-kind", None, ["search_areas[0].kind=hexagon"], "search_areas[0].kind", "'circle', 'rect'"),
    ("circle-with-rect-key", None, ["search_areas[0].min_m=[0, 0]"], "search_areas[0].min_m",
     "not allowed for kind 'circle'; its keys: kind, center_m, radius_m"),
    ("circle-missing-radius", "[[search_areas]]\nkind = 'circle'\ncenter_m = [600, 600]\n", [],
     "search_areas[0].radius_m", "missing key"),
    ("circle-outside-map", None, ["search_areas[0].radius_m=700"], "search_areas[0]", "not inside the map"),
    ("rect-min-above-max", None, ["search_areas[1].max_m=[1000, 1210]"], "search_areas[1].max_m",
     "must exceed min_m (1010.0, 310.0)"),
    ("rect-outside-map", None, ["search_areas[1].max_m=[2600, 1210]"], "search_areas[1].max_m",
     "outside the map"),
    ("flying-zone-outside", None, ["mission.flying_zone.max_m=[2460, 1600]"], "mission.flying_zone.max_m",
     "(2460.0, 1600.0) is outside the map 2560 x 1520 m"),
    ("no-search-area", "search_areas = []\n", [], "search_areas", "at least 1 item"),
    ("no-uav", "uavs = []\n", [], "uavs", "at least 1 item"),
    ("uav-outside-map", None, ["uavs[1].position_m=[3000, 10]"], "uavs[1].position_m",
     "(3000.0, 10.0) is outside the map 2560 x 1520 m"),
    ("target-outside-map", None, ["targets[2].position_m=[10, -5]"], "targets[2].position_m",
     "outside the map"),
    ("duplicate-uav-ids", None, ["uavs[1].id=uav-1"], "uavs[1].id", "duplicate id 'uav-1' (also uavs[0])"),
    ("duplicate-target-ids", None, ["targets[2].id=t1"], "targets[2].id", "duplicate id 't1' (also targets[0])"),
    ("bad-uav-id", None, ['uavs[0].id="uav 1"'], "uavs[0].id", "must match [A-Za-z0-9_-]+"),
    ("range-below-altitude", None, ["uavs[1].camera.range_m=170"], "uavs[1].camera.range_m",
     "the camera sees nothing"),
    ("velocity-above-max", None, ["targets[0].velocity_mps=[4, 4]"], "targets[0].velocity_mps",
     "exceeds max_speed_mps 5"),
    ("max-speed-above-vmax", None, ["target_defaults.max_speed_mps=12"], "targets[0].max_speed_mps",
     "exceeds mission.target_max_speed_mps 10"),
    ("malformed-toml", "[mission\n", [], "", "invalid TOML"),
    ("override-unknown-key", None, ["mission.speed_mps=3"], "mission.speed_mps", "unknown key"),
    ("override-unknown-nested", None, ["uavs[0].camera.zoom=2"], "uavs[0].camera.zoom", "unknown key"),
    ("override-index-on-table", None, ["mission[0].dt_s=1"], "mission[0].dt_s", "unknown key"),
    ("override-index-out-of-range", None, ["uavs[5].altitude_m=100"], "uavs[5].altitude_m",
     "index 5 out of range: there are 2 item(s)"),
    ("override-without-value", None, ["mission.dt_s"], "mission.dt_s", "KEY=VALUE"),
]


@pytest.mark.parametrize(("text", "overrides", "path", "fragment"),
                         [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_bad_scenarios(tmp_path: Path, text: str | None, overrides: list[str], path: str,
                       fragment: str) -> None:
    with pytest.raises(ScenarioError) as info:
        sc.load(write(tmp_path, text) if text is not None else None, overrides)
    assert info.value.path == path
    assert fragment in info.value.message


def test_malformed_toml_names_the_file_and_the_parser_message(tmp_path: Path) -> None:
    path = write(tmp_path, "[mission\n")
    with pytest.raises(ScenarioError) as info:
        sc.load(path)
    try:
        tomllib.loads("[mission\n")
    except tomllib.TOMLDecodeError as exc:
        expected = str(exc)
    assert path in info.value.message and expected in info.value.message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="No such file") as info:
        sc.load(str(tmp_path / "absent.toml"))
    assert info.value.path == ""


def test_error_text_and_pickling() -> None:
    e = ScenarioError("mission.dt_s", "must be > 0")
    assert str(e) == "scenario error at mission.dt_s: must be > 0"
    assert str(ScenarioError("", "bad file")) == "scenario error: bad file"
    again = pickle.loads(pickle.dumps(e))
    assert (again.path, again.message, str(again)) == (e.path, e.message, str(e))
    assert isinstance(e, ValueError)


# ---------------------------------------------------------------- search area geometry

def test_circle_geometry() -> None:
    c = SearchArea(kind="circle", center_m=(100.0, 100.0), radius_m=50.0)
    inside = c.contains(np.array([100.0, 150.0, 151.0, 100.0]), np.array([100.0, 100.0, 100.0, 160.0]))
    assert inside.tolist() == [True, True, False, False]
    assert c.distance_inside(100.0, 100.0) == 50.0
    assert c.distance_inside(130.0, 140.0) == pytest.approx(0.0)
    assert c.distance_inside(200.0, 100.0) == -50.0
    assert c.nearest_point(200.0, 100.0) == (150.0, 100.0)
    assert c.nearest_point(100.0, 40.0) == (100.0, 50.0)
    assert c.nearest_point(110.0, 120.0) == (110.0, 120.0)
    assert c.area_m2 == pytest.approx(math.pi * 2500.0)


def test_rect_geometry() -> None:
    r = SearchArea(kind="rect", min_m=(0.0, 0.0), max_m=(10.0, 20.0))
    inside = r.contains(np.array([0.0, 5.0, 10.5, 5.0]), np.array([0.0, 20.0, 5.0, -0.1]))
    assert inside.tolist() == [True, True, False, False]
    assert r.distance_inside(5.0, 5.0) == 5.0
    assert r.distance_inside(2.0, 10.0) == 2.0
    assert r.distance_inside(15.0, 10.0) == -5.0
    assert r.distance_inside(13.0, 24.0) == -5.0  # past a corner: 3-4-5
    assert r.nearest_point(13.0, 24.0) == (10.0, 20.0)
    assert r.nearest_point(-3.0, 5.0) == (0.0, 5.0)
    assert r.nearest_point(4.0, 6.0) == (4.0, 6.0)
    assert r.area_m2 == 200.0


def test_default_search_areas_hold_their_targets() -> None:
    s = sc.load()
    circle, rect = s.search_areas
    assert circle.area_m2 == pytest.approx(math.pi * 500.0**2)
    assert rect.area_m2 == 1440.0 * 900.0
    xs, ys = np.array([t.position_m for t in s.targets]).T
    assert (circle.contains(xs, ys) | rect.contains(xs, ys)).all()
