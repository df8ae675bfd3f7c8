"""The run's recording, mission.mcap: written alike by both runners, read
back to the timeline's bits, replayed and animated."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from PIL import Image

from swarm.cli import main
from swarm.config import loader as scn
from swarm.core.camera import CameraPose, footprint_polygon
from swarm.core.digests import map_crc32
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.recording import Footprints
from swarm.drivers.runtime.launcher import open_swarm
from swarm.outputs import recording as names
from swarm.outputs.replay import grid_array, read_recording
from swarm.world.truth import Truth

EVERY = 5
SHORT = ["mission.duration_s=30", f"metrics.every_steps={EVERY}"]  # 100 steps, a mode switch at 26.1 s


def _sets(items: list[str]) -> list[str]:
    return [a for item in items for a in ("--set", item)]


def _timeline(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / "timeline.jsonl").read_text().splitlines()]


def _decoded(path: Path, topic: str) -> list[tuple[int, Any]]:
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recording") / "run"
    assert main(["run", "--runner", "inproc", "--out", str(out), *_sets(SHORT)]) == 0
    return out


def test_the_maps_read_back_give_the_timelines_digests(run_dir: Path) -> None:
    rows = _timeline(run_dir)
    metric = [r for r in rows if r["step"] % EVERY == 0]
    rep = read_recording(run_dir)
    assert rep.exact and sorted(rep.maps) == [r["step"] for r in metric] and len(metric) == 20
    for r in metric:
        assert sorted(rep.maps[r["step"]]) == sorted(r["agents"]) == ["uav-1", "uav-2"]
        for uid, agent in r["agents"].items():
            assert map_crc32(rep.maps[r["step"]][uid]) == agent["map_crc32"], f"{uid} at step {r['step']}"
    assert rep.maps[0]["uav-1"].shape == (76, 128)


def test_the_byte_grids_are_the_maps_rounded_to_255_levels(run_dir: Path) -> None:
    rep = read_recording(run_dir)
    shown = _decoded(run_dir / names.RECORDING, names.map_topic("uav-2"))
    assert len(shown) == len(rep.maps)
    for (t_ns, grid), step in zip(shown, sorted(rep.maps)):
        assert t_ns == round(step * 0.3 * 1e9)
        assert grid.cell_stride == 1 and grid.column_count == 128 and grid.cell_size.x == 20.0
        assert np.array_equal(grid_array(grid) * 255, np.rint(rep.maps[step]["uav-2"] * 255))


def test_the_states_are_the_timelines_and_stamped_with_mission_time(run_dir: Path) -> None:
    rows = _timeline(run_dir)
    rep = read_recording(run_dir, with_maps=False)
    assert rep.steps == list(range(100))
    for row, st in zip(rows, rep.states):
        assert st["t_s"] == row["t_s"]
        for uid, (x_m, y_m, heading_rad) in row["uavs"].items():
            u = st["uavs"][uid]
            assert (u["x_m"], u["y_m"], u["heading_rad"]) == pytest.approx((x_m, y_m, heading_rad), abs=1e-3)
            assert u["mode"] == row["agents"][uid]["mode"]
            theirs = row["agents"][uid]["tracks"]
            assert [t[0] for t in u["tracks"]] == [t[0] for t in theirs]
            assert np.allclose([t[1:] for t in u["tracks"]], [t[1:] for t in theirs], atol=1e-3)
        assert np.allclose(st["targets"], row["targets"], atol=1e-3)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert rep.links == summary["comm"]
    sent = [st["uavs"]["uav-1"]["radio_bytes"] for st in rep.states]
    assert sent == [row["agents"]["uav-1"]["radio_bytes"] for row in rows]
    assert sum(sent) == rep.states[-1]["uavs"]["uav-1"]["radio_bytes_total"] > 0


def test_a_mode_switch_is_an_event_at_its_step(run_dir: Path) -> None:
    rep = read_recording(run_dir, with_maps=False)
    switches = [(k, text) for k, text in rep.events if "->" in text]
    assert switches, rep.events
    k, text = switches[0]
    uid = text.split(":")[0]
    assert rep.state(k)["uavs"][uid]["mode"] == text.split("-> ")[1].split(" at")[0]
    assert rep.state(k - 1)["uavs"][uid]["mode"] != rep.state(k)["uavs"][uid]["mode"]


def test_the_scene_has_each_uav_at_its_pose(run_dir: Path) -> None:
    scenes = _decoded(run_dir / names.RECORDING, names.TOPIC_SCENE)
    rep = read_recording(run_dir, with_maps=False)
    assert len(scenes) == 100
    _, scene = scenes[40]
    by_id = {e.id: e for e in scene.entities}
    assert {"uav-1", "uav-2", "targets"} <= set(by_id)
    arrow = by_id["uav-1"].arrows[0].pose.position
    assert (arrow.x, arrow.y) == (rep.state(40)["uavs"]["uav-1"]["x_m"], rep.state(40)["uavs"]["uav-1"]["y_m"])
    assert len(by_id["targets"].spheres) == 3 and len(by_id["uav-1"].lines[0].points) >= 4  # the footprint
    trails = _decoded(run_dir / names.RECORDING, names.TOPIC_TRAILS)
    assert len(trails) == 20 and len(trails[-1][1].entities[0].lines[0].points) == 20


def test_a_scenario_gives_the_same_bytes_and_another_seed_others(tmp_path: Path) -> None:
    sc = scn.load(None, ["mission.duration_s=6", "metrics.every_steps=4"])
    for name, scenario in (("a", sc), ("b", sc), ("c", scn.with_overrides(sc, "seed=2"))):
        run_inproc(scenario, record="full", record_dir=tmp_path / name)
    a, b, c = ((tmp_path / n / names.RECORDING).read_bytes() for n in "abc")
    assert a == b and a != c
    assert not list(tmp_path.glob("*/.*"))  # no temporary file left


def test_light_records_no_maps_and_none_no_file(tmp_path: Path) -> None:
    sc = scn.load(None, ["mission.duration_s=6", "metrics.every_steps=4"])
    run_inproc(sc, record="light", record_dir=tmp_path / "light")
    run_inproc(sc, record="none", record_dir=tmp_path / "none")
    rep = read_recording(tmp_path / "light")
    assert rep.maps == {} and len(rep.states) == 20
    assert not (tmp_path / "none").exists()


def test_replay_prints_a_step_and_draws_it(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(run_dir), "--step", "40"]) == 0
    text = capsys.readouterr().out
    st = read_recording(run_dir, with_maps=False).state(40)
    u = st["uavs"]["uav-2"]
    assert "step 40, t = 12.0 s" in text
    assert f"uav-2: ({u['x_m']:.1f}, {u['y_m']:.1f}) m heading {math.degrees(u['heading_rad']):.0f} deg, {u['mode']}" in text
    png = tmp_path / "step.png"
    assert main(["replay", str(run_dir), "--step", "40", "--out", str(png)]) == 0
    with Image.open(png) as im:
        assert im.size[0] > 1000
    assert main(["replay", str(tmp_path)]) == 2  # no recording there
    assert main(["replay", str(run_dir), "--step", "100"]) == 2  # past the end


def test_animate_writes_a_gif_of_the_chosen_steps(run_dir: Path, tmp_path: Path) -> None:
    gif = tmp_path / "mission.gif"
    assert main(["animate", str(run_dir), "--out", str(gif), "--every", "25"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 5  # steps 0, 25, 50, 75 and the last, 99
        assert im.size == (1920, 420)  # the scene and two maps, 6.4 x 4.2 in each at 100 dpi
    assert main(["animate", str(run_dir), "--out", str(tmp_path / "mission.avi")]) == 2


def test_cached_footprints_match_the_exact_polygon() -> None:
    sc = scn.load(None)
    fp = Footprints(sc)
    spec = sc.uavs[0]
    for heading_rad, pan_rad, tilt_rad in ((0.3, 0.0, 0.0), (2.0, 0.4, 0.5), (-1.0, -0.2, 0.9), (0.7, 0.1, 0.334)):
        truth = Truth(0, np.zeros((0, 2)), {spec.id: (500.0, 400.0, heading_rad)}, {}, {spec.id: (pan_rad, tilt_rad)})
        got = np.array(fp.of(truth)[spec.id])
        pose = CameraPose(500.0, 400.0, spec.altitude_m, heading_rad, pan_rad, tilt_rad)
        exact = footprint_polygon(pose, math.radians(spec.camera.fov_deg), spec.camera.range_m)
        assert _area(got) == pytest.approx(_area(exact), rel=0.05)  # its arcs have 16 sides a turn, not 48
        assert _centroid(got) == pytest.approx(_centroid(exact), abs=2.0)


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def _centroid(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    return np.array([np.sum((x + xn) * cross), np.sum((y + yn) * cross)]) / (3 * np.sum(cross))


async def test_the_zenoh_world_writes_the_inproc_recording(tmp_path: Path) -> None:
    sc = scn.load(None, ["mission.duration_s=9", "metrics.every_steps=4"])
    run_inproc(sc, record="full", record_dir=tmp_path / "inproc")
    async with open_swarm(sc, tmp_path / "zenoh", "lockstep", record="full") as live:
        await live.wait_finished(120)
    mine, theirs = ((tmp_path / n / names.RECORDING).read_bytes() for n in ("zenoh", "inproc"))
    assert mine == theirs


def test_the_shipped_foxglove_layout_is_the_default_scenarios_and_names_recorded_topics(run_dir: Path) -> None:
    from swarm.outputs.layout import layout_text

    shipped = Path(__file__).resolve().parents[1] / "deploy" / "foxglove-layout.json"
    assert shipped.read_text() == layout_text([u.id for u in scn.load(None).uavs])
    with open(run_dir / names.RECORDING, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    recorded = {c.topic for c in summary.channels.values()}
    text = shipped.read_text()
    panel_topics = set(json.loads(text)["content"]["items"][0]["content"]["config"]["topics"])
    assert panel_topics <= recorded and names.TOPIC_EVENTS in recorded
    assert '/state.uavs[:]{id==\\"uav-2\\"}.radio_bytes' in text and '/state.uavs[:]{id==\\"uav-1\\"}.mode' in text
