"""The world model: airframes, gimbals, targets and detections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.config import loader as scn
from swarm.protocol.records import Command
from swarm.world.model import World


def _world(*overrides: str) -> World:
    return World(scn.load(None, overrides))


def test_uav_flies_at_constant_speed_and_turns_within_its_limit() -> None:
    w = _world()
    body = w.state.uavs["uav-1"]
    start_heading = body.heading_rad
    for k in range(50):
        xy = body.xy.copy()
        heading = body.heading_rad
        w.advance({"uav-1": Command("uav-1", k, start_heading + math.pi, 0.0, 0.0)})
        assert np.hypot(*(body.xy - xy)) == pytest.approx(20.0 * 0.3)
        assert abs(math.remainder(body.heading_rad - heading, 2 * math.pi)) <= 0.2 * 0.3 + 1e-12


def test_gimbal_slews_at_its_rate_and_tilt_is_capped() -> None:
    w = _world()
    body = w.state.uavs["uav-1"]
    w.advance({"uav-1": Command("uav-1", 0, body.heading_rad, 1.0, 1.5)})
    assert body.pan_rad == pytest.approx(math.radians(150) * 0.3)
    assert body.tilt_rad == pytest.approx(math.radians(150) * 0.3)
    for k in range(1, 20):
        w.advance({"uav-1": Command("uav-1", k, body.heading_rad, 1.0, 1.5)})
    assert body.pan_rad == pytest.approx(1.0)
    assert body.tilt_rad == pytest.approx(math.radians(70))


def test_constant_velocity_targets_reflect_at_the_map_edge() -> None:
    w = _world(
        'targets=[{id="a", position_m=[5.0, 700.0], velocity_mps=[-5.0, 0.0], motion="constant_velocity"}]'
    )
    w.advance({})
    assert w.state.target_xy[0] == pytest.approx([3.5, 700.0])
    w.advance({})
    w.advance({})
    assert w.state.target_xy[0] == pytest.approx([0.5, 700.0])
    w.advance({})  # 0.5 - 1.5 = -1.0 reflects to 1.0, velocity flips
    assert w.state.target_xy[0] == pytest.approx([1.0, 700.0])
    assert w.state.target_v[0] == pytest.approx([5.0, 0.0])


def test_random_walk_respects_its_speed_cap_and_is_seeded() -> None:
    runs = []
    for _ in range(2):
        w = _world()
        for _ in range(400):
            w.advance({})
            assert np.all(np.hypot(*w.state.target_v.T) <= 5.0 + 1e-9)
        runs.append(w.state.target_xy.copy())
    assert np.array_equal(runs[0], runs[1])
    other = _world("seed=2")
    for _ in range(400):
        other.advance({})
    assert not np.array_equal(runs[0], other.state.target_xy)


def _target_under_uav(*extra: str) -> World:
    return _world(
        "uavs[0].position_m=[600.0, 700.0]",
        'targets=[{id="a", position_m=[610.0, 705.0], motion="constant_velocity"}]',
        *extra,
    )


def test_a_target_in_view_is_detected_with_noise() -> None:
    w = _target_under_uav("sensor.position_sigma_m=2.0")
    obs = w.observe()["uav-1"]
    assert obs.truth_ids == ("a",)
    assert np.hypot(*(obs.detections[0] - [610.0, 705.0])) < 10.0
    assert w.observe()["uav-2"].truth_ids == ()  # uav-2 is still at home


def test_detection_probability_is_alpha() -> None:
    w = _target_under_uav("sensor.alpha=0.7")
    hits = sum(len(w.observe()["uav-1"].truth_ids) for _ in range(2000))
    # binomial(2000, 0.7): sd = 20.5; 4 sd bound
    assert abs(hits - 1400) < 82


def test_false_alarm_rate_is_beta_per_seen_empty_cell() -> None:
    w = _world("uavs[0].position_m=[600.0, 700.0]", "targets=[]", "sensor.beta=0.01")
    from swarm.core.camera import footprint_cells

    body = w.state.uavs["uav-1"]
    n_cells = len(footprint_cells(w.grid, body.camera(), math.radians(56), 300.0))
    counts = [len(w.observe()["uav-1"].detections) for _ in range(400)]
    expected = 0.01 * n_cells * 400
    assert abs(sum(counts) - expected) < 4 * math.sqrt(expected)
