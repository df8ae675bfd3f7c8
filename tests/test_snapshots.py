"""The strip of snapshots (Figs. 14.6-14.8): what the recorder keeps, and snapshots.png."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from swarm.cli import main
from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.config.vocab import UavMode
from swarm.drivers.lockstep import run_inproc
from swarm.outputs.run_folder import SNAPSHOTS, write_run
from swarm.protocol.messages import AgentReport
from swarm.world.snapshots import SnapshotStrip
from swarm.world.truth import Truth

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return scn.load(None, ["mission.duration_s=120"])


def test_a_run_keeps_the_first_detection_and_ends_with_the_end(scenario: Scenario, tmp_path: Path) -> None:
    result = run_inproc(scenario)
    snaps = result.recorder.snapshots
    assert 2 <= len(snaps) <= 9
    assert snaps[-1].end and snaps[-1].events[-1] == "end" and not any(s.end for s in snaps[:-1])
    hit = result.recorder.first_detection["t1"]  # (step, uav): the default's first find, at 99.6 s
    detection = [s for s in snaps if any("first detected" in e for e in s.events)]
    assert len(detection) == 1
    every = scenario.metrics.every_steps
    assert detection[0].step == -(-hit[0] // every) * every  # the first metric step at or after it
    assert f"t1 first detected by {hit[1]} at {hit[0] * scenario.mission.dt_s:.1f} s" in detection[0].events
    end = snaps[-1]
    for uid, brain in result.brains.items():
        assert np.array_equal(end.maps[uid], brain.belief.q)  # the final maps
        assert end.maps[uid] is not brain.belief.q  # copies
    assert all(s.step % every == 0 for s in snaps[:-1])
    assert [s.step for s in snaps] == sorted(s.step for s in snaps)
    maps, footprints = result.final_maps_and_footprints()
    rec = result.recorder
    write_run(tmp_path, scenario, result.summary(), rec.rows, maps, footprints, rec.snapshots, rec.strip.dropped)
    width, height = _png_size(tmp_path / SNAPSHOTS)
    assert width > 300 * len(snaps) and 500 < height < 3000
    assert (tmp_path / SNAPSHOTS).stat().st_size > 30_000
    assert not list(tmp_path.glob("*.tmp*"))  # written atomically


def test_the_cli_writes_snapshots_png(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = main(["run", "--runner", "inproc", "--out", str(out), "--set", "mission.duration_s=120"])
    assert code == 0
    width, height = _png_size(out / SNAPSHOTS)
    assert width > 1000 and height > 500


def test_a_sweep_run_keeps_no_snapshots() -> None:
    result = run_inproc(scn.load(None, ["mission.duration_s=3"]), timeline=False)
    assert result.recorder.snapshots == []


# ---------------------------------------------------------------- the strip's rules, step by step

def _report(uid: str, step: int, mode: UavMode, with_map: bool) -> AgentReport:
    q = np.full((4, 4), 0.5) if with_map else None
    return AgentReport(uid, step, mode, (), None, None, q=q)


def _truth(step: int, detected: tuple[str, ...] = ()) -> Truth:
    return Truth(step, np.zeros((1, 2)), {"uav-1": (0.0, 0.0, 0.0)}, {"uav-1": detected}, {"uav-1": (0.0, 0.0)})


def _feed(strip: SnapshotStrip, modes: list[UavMode], every: int, detect_at: int = -1) -> None:
    for k, mode in enumerate(modes):
        detected = ("t1",) if k >= detect_at >= 0 else ()
        strip.see(_truth(k, detected), {"uav-1": _report("uav-1", k, mode, k % every == 0)})


def test_an_event_waits_for_the_next_metric_step(scenario: Scenario) -> None:
    strip = SnapshotStrip(scenario)
    modes: list[UavMode] = ["fly_to_search_area"] * 3 + ["global_search"] * 8
    _feed(strip, modes, every=5, detect_at=4)
    assert [(s.step, s.events) for s in strip.taken] == [
        (5, ("uav-1: global_search at 0.9 s", "t1 first detected by uav-1 at 1.2 s"))]
    strip.close({"uav-1": np.zeros((4, 4))}, {"uav-1": "global_search"})
    strip.close({"uav-1": np.ones((4, 4))}, {"uav-1": "global_search"})  # again: the end is replaced
    assert [s.end for s in strip.taken] == [False, True]
    assert strip.taken[-1].step == 10 and strip.taken[-1].maps["uav-1"].max() == 1.0


def test_past_the_cap_events_are_named_as_dropped(scenario: Scenario) -> None:
    strip = SnapshotStrip(scenario, max_events=2)
    flip: list[UavMode] = ["global_search", "target_tracking"]
    _feed(strip, [flip[k % 2] for k in range(6)], every=1, detect_at=4)
    assert [s.step for s in strip.taken] == [1, 2, 4]  # the first detection still gets its column
    assert strip.dropped == ["uav-1: target_tracking at 0.9 s", "uav-1: global_search at 1.2 s",
                             "uav-1: target_tracking at 1.5 s"]


def test_no_snapshots_without_a_timeline(scenario: Scenario) -> None:
    strip = SnapshotStrip(scenario, enabled=False)
    _feed(strip, ["fly_to_search_area", "global_search"], every=1, detect_at=0)
    strip.close({}, {})
    assert strip.taken == [] and strip.dropped == []
