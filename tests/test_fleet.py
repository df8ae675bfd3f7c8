"""``[fleet]``: a swarm in one table (swarm/config/fleet.py), and ``swarm scenario --uavs N``."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from swarm.config import loader
from swarm.config.ids import natural_sorted
from swarm.config.schema import ScenarioError
from swarm.drivers.lockstep import run_inproc

ZONE = ((100.0, 100.0), (2460.0, 1420.0))  # the default's flying zone


def _fleet(*items: str) -> list:
    return list(loader.load(None, list(items)).uavs)


def _inside_zone(xy: np.ndarray) -> bool:
    (x0, y0), (x1, y1) = ZONE
    return bool(np.all((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)))


@pytest.mark.parametrize("layout", ["origin", "line", "grid", "circle", "random"])
@pytest.mark.parametrize("count", [1, 7, 64])
def test_every_layout_makes_count_uavs_with_ordered_ids_in_the_zone(layout: str, count: int) -> None:
    """Ids ``uav-`` plus the number padded to the count's width, so plain and
    natural order agree; altitudes in turn; every start in the flying zone
    (the origin layout: all at the chapter's home, the origin)."""
    uavs = _fleet(f"fleet.count={count}", f'fleet.layout="{layout}"', "fleet.altitudes_m=[239, 234, 200]")
    ids = [u.id for u in uavs]
    width = len(str(count))
    assert ids == [f"uav-{i:0{width}d}" for i in range(1, count + 1)]
    assert sorted(ids) == natural_sorted(ids) == ids
    assert [u.altitude_m for u in uavs] == [(239.0, 234.0, 200.0)[i % 3] for i in range(count)]
    xy = np.array([u.position_m for u in uavs])
    if layout == "origin":
        assert np.all(xy == 0.0)
    else:
        assert _inside_zone(xy)
    if layout == "grid" and count > 1:
        gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) + np.eye(count) * 1e9
        assert gaps.min() > 50.0, "two UAVs start on top of each other"


def test_line_grid_and_circle_are_where_they_say() -> None:
    """line: evenly along the zone's lower edge, ends on its corners; grid:
    the cells' centres, as square as the zone allows; circle: on the radius,
    each heading along the circle."""
    line = np.array([u.position_m for u in _fleet("fleet.count=5", 'fleet.layout="line"')])
    assert np.allclose(line[:, 1], 100.0) and np.allclose(line[:, 0], np.linspace(100.0, 2460.0, 5))
    grid = _fleet("fleet.count=12", 'fleet.layout="grid"')
    xs, ys = sorted({u.position_m[0] for u in grid}), sorted({u.position_m[1] for u in grid})
    assert (len(xs), len(ys)) == (5, 3)  # 2360 x 1320 m: 5 columns, 3 rows (the last row part-filled)
    circle = _fleet("fleet.count=8", 'fleet.layout="circle"', "fleet.center_m=[1000, 700]", "fleet.radius_m=300")
    for u in circle:
        dx, dy = u.position_m[0] - 1000.0, u.position_m[1] - 700.0
        assert math.hypot(dx, dy) == pytest.approx(300.0)
        tangent = math.degrees(math.atan2(dx, -dy))  # counter-clockwise along the circle
        assert (u.heading_deg - tangent) % 360.0 == pytest.approx(0.0, abs=1e-9) or \
            (u.heading_deg - tangent) % 360.0 == pytest.approx(360.0, abs=1e-9)


def test_the_random_layout_follows_the_seed() -> None:
    a = [u.position_m for u in _fleet("fleet.count=16", 'fleet.layout="random"', "seed=5")]
    b = [u.position_m for u in _fleet("fleet.count=16", 'fleet.layout="random"', "seed=5")]
    c = [u.position_m for u in _fleet("fleet.count=16", 'fleet.layout="random"', "seed=6")]
    assert a == b and a != c


def test_a_fleet_replaces_the_uavs_and_resolves_without_itself() -> None:
    """The default's two UAVs are gone; the resolved TOML lists the fleet's
    UAVs, has no [fleet], and loads back to the same scenario."""
    sc = loader.load(None, ["fleet.count=3", "fleet.layout=\"line\""])
    assert [u.id for u in sc.uavs] == ["uav-1", "uav-2", "uav-3"]
    text = loader.to_toml(sc)
    assert "fleet" not in tomllib.loads(text)
    assert loader.from_dict(tomllib.loads(text)) == sc


@pytest.mark.parametrize(("item", "path"), [
    ("fleet.count=0", "fleet.count"),
    ("fleet.count=2.5", "fleet.count"),
    ('fleet.layout="spiral"', "fleet.layout"),
    ('fleet.id_prefix="uav7"', "fleet.id_prefix"),
    ("fleet.altitudes_m=[]", "fleet.altitudes_m"),
    ("fleet.altitudes_m=[200, -1]", "fleet.altitudes_m[1]"),
    ("fleet.radius_m=-3", "fleet.radius_m"),
])
def test_a_bad_fleet_is_refused_naming_the_key(item: str, path: str) -> None:
    with pytest.raises(ScenarioError) as e:
        loader.load(None, ["fleet.count=4", item])
    assert e.value.path == path


def test_a_fleet_without_a_count_and_a_fleet_off_the_map_are_refused() -> None:
    with pytest.raises(ScenarioError) as e:
        loader.load(None, ['fleet.layout="line"'])
    assert e.value.path == "fleet.count"
    with pytest.raises(ScenarioError) as e:
        loader.load(None, ["fleet.count=2", 'fleet.layout="line"', "fleet.end_m=[9000, 100]"])
    assert e.value.path.startswith("uavs[1]")


def test_swarm_scenario_uavs_prints_a_fleet_that_loads_and_runs() -> None:
    """``swarm scenario --uavs 16`` prints the default with a [fleet] of 16
    in place of its two [[uavs]]; that scenario runs (in process, 30 steps)
    with 16 UAVs, each searching area i mod 2 in id order; a bad count is
    refused with exit code 2."""
    out = subprocess.run([sys.executable, "-m", "swarm.cli", "scenario", "--uavs", "16"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    raw = tomllib.loads(out)
    assert raw["fleet"]["count"] == 16 and "uavs" not in raw
    sc = loader.with_overrides(loader.from_dict(raw), "mission.duration_s=9")
    assert len(sc.uavs) == 16
    result = run_inproc(sc, timeline=False)
    summary = result.summary()
    assert summary["steps"] == 30
    bad = subprocess.run([sys.executable, "-m", "swarm.cli", "scenario", "--uavs", "0"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "fleet.count" in bad.stderr
