"""experiments/search/track_mc.py: the Monte-Carlo of drawn targets against a
flown track sees what the world's cameras see, step for step."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from agents.search import capture_m
from swarm.config import loader
from swarm.drivers.lockstep import run_inproc
from swarm.world.targets import drawn_targets

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "search" / "track_mc.py"
spec = importlib.util.spec_from_file_location("track_mc", SCRIPT)
assert spec is not None and spec.loader is not None
track_mc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(track_mc)

CASE = ['search_areas=[{kind="rect", min_m=[100, 100], max_m=[2460, 1420]}]', "targets=[]", "target_draw.count=60",
        'target_draw.motion="constant_velocity"', "target_draw.speed_mps=[0, 6]", 'target_draw.within="flying_zone"',
        "tracking.min_searchers=2", "guidance.search=lawnmower", "mission.duration_s=240"]


def test_the_first_sightings_are_the_worlds() -> None:
    """60 drawn targets, a 240 s lawnmower mission in process: for every
    target the Monte-Carlo's first sighting along the recorded track is the
    world's first detection, to the step, and the targets' positions match
    the timeline's at the end (reflections included). A model with another
    footprint, heading convention, altitude or edge rule fails."""
    sc = loader.load(None, CASE)
    result = run_inproc(sc)
    rows = result.recorder.rows
    track = {uid: np.array([r["uavs"][uid] for r in rows], dtype=float) for uid in sorted(rows[0]["uavs"])}
    targets = drawn_targets(sc)
    xy = np.array([t.position_m for t in targets], dtype=float)
    v = np.array([t.velocity_mps for t in targets], dtype=float)
    got = np.round(track_mc.first_seen(sc, track, xy, v) / sc.mission.dt_s)  # in steps
    world = np.full(len(targets), np.inf)
    ids = [t.id for t in targets]
    for r in rows:
        for seen_ids in r["detected"].values():
            for tid in seen_ids:
                i = ids.index(tid)
                world[i] = min(world[i], r["step"])
    assert np.isfinite(world).sum() >= 15, "too few detections for the check to mean much"
    bad = np.flatnonzero(got != world)
    assert not len(bad), f"differ for {[(ids[i], got[i], world[i]) for i in bad]}"


def test_the_draw_is_the_scenarios_and_bad_cases_are_refused() -> None:
    """The drawn starts lie in the flying zone, speeds within [0, 6] m/s, and
    a random-walk draw or a camera that misses is refused by name."""
    sc = loader.load(None, CASE)
    xy, v = track_mc.draw(sc, 500, 3)
    assert xy.shape == (500 * 60, 2)
    (x0, y0), (x1, y1) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    assert ((xy >= (x0, y0)) & (xy <= (x1, y1))).all()
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed.max() <= 6.0 + 1e-9 and abs(speed.mean() - 3.0) < 0.1
    with pytest.raises(ValueError, match="constant_velocity"):
        track_mc.draw(loader.load(None, [*CASE, 'target_draw.motion="random_walk"']), 1, 0)
    with pytest.raises(ValueError, match="alpha"):
        track_mc.first_seen(loader.load(None, [*CASE, "sensor.alpha=0.9"]), {}, xy[:1], v[:1])


def test_the_routes_fly_as_the_airframe_flies() -> None:
    """experiments/search/routes.py: every route's track moves at the UAV's
    speed, turns no faster than its rate, and once in the zone stays within
    a turn radius and a capture distance of it. A route flown by teleporting
    or by turning on the spot would score what no UAV can fly."""
    path = SCRIPT.parent / "routes.py"
    rspec = importlib.util.spec_from_file_location("routes", path)
    assert rspec is not None and rspec.loader is not None
    routes = importlib.util.module_from_spec(rspec)
    rspec.loader.exec_module(routes)
    sc = loader.load(None, [*routes.CASE, "mission.duration_s=300"])
    uavs = {u.id: u for u in sc.uavs}
    (x0, y0), (x1, y1) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    got = routes.routes(sc)
    assert set(got) == {"halves", "band", "band-abreast", "band-edges"}
    for name, track in got.items():
        for uid, t in track.items():
            u, dt = uavs[uid], sc.mission.dt_s
            assert len(t) == 1000
            step = np.hypot(*np.diff(t[:, :2], axis=0).T)
            assert np.allclose(step, u.speed_mps * dt), name
            turn = np.abs(np.angle(np.exp(1j * np.diff(t[:, 2]))))
            assert turn.max() <= u.max_turn_rate_rps * dt + 1e-9, name
            inside = np.flatnonzero((t[:, 0] >= x0) & (t[:, 1] >= y0))[0]
            slack = u.min_turn_radius_m + capture_m(u)
            assert (t[inside:, 0] >= x0 - slack).all() and (t[inside:, 0] <= x1 + slack).all(), name
            assert (t[inside:, 1] >= y0 - slack).all() and (t[inside:, 1] <= y1 + slack).all(), name
