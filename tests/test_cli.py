"""The ``swarm`` command as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from swarm.config import loader as scn


def _swarm(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True, text=True, timeout=timeout_s)


@pytest.mark.parametrize(
    "args, path",
    [
        (["--set", "mission.dt_s=-1"], "mission.dt_s"),
        (["--set", "uavs[0].position_m=[3000, 5]"], "uavs[0].position_m"),
        (["--set", "mission.nope=1"], "mission.nope"),
        (["--set", "network.loss=2"], "network.loss"),
    ],
)
def test_a_bad_scenario_stops_before_the_run_with_status_2(args: list[str], path: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = _swarm("run", "--runner", "inproc", "--out", str(out), *args)
    assert r.returncode == 2
    assert f"scenario error at {path}:" in r.stderr
    assert not out.exists()  # nothing ran, nothing written


def test_malformed_toml_is_reported_with_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\nsize_m = [1,\n")
    r = _swarm("run", str(bad), "--runner", "inproc")
    assert r.returncode == 2 and "bad.toml" in r.stderr and "invalid TOML" in r.stderr


def test_swarm_scenario_prints_the_commented_default() -> None:
    r = _swarm("scenario")
    assert r.returncode == 0 and "# " in r.stdout
    assert scn.from_dict(tomllib.loads(r.stdout)) == scn.load(None)


def test_swarm_run_writes_the_run_folder_and_says_what_happened(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = _swarm("run", "--runner", "inproc", "--seed", "4", "--set", "mission.duration_s=30", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} >= {"scenario.toml", "summary.json", "timeline.jsonl", "mission.png"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 4 and summary["steps"] == 100
    assert "100 steps" in r.stdout and "real time" in r.stdout and str(out) in r.stdout
    assert scn.from_dict(tomllib.loads((out / "scenario.toml").read_text())).seed == 4
    assert len((out / "timeline.jsonl").read_text().splitlines()) == 100


def test_the_result_paragraph_counts_a_swarm_by_mode_and_names_a_pair() -> None:
    """Up to 8 UAVs (and targets) are named one by one; a bigger swarm is
    counted by final mode (the trackers named when few, the tracks in all)
    and a swarm's worth of targets by the first and last seen."""
    from swarm.outputs.run_folder import result_paragraph

    def summary(n_uavs: int, n_targets: int) -> dict:
        agents = [{"id": f"uav-{i:02d}", "final_mode": "target_tracking" if i % 5 == 0 else "global_search",
                   "tracks": i % 3} for i in range(1, n_uavs + 1)]
        targets = [{"id": f"t{i}", "first_detected_s": 10.0 * i if i % 2 else None, "first_detected_by": "uav-01"}
                   for i in range(1, n_targets + 1)]
        return {"search_time_s": None, "targets": targets, "all_found": False, "agents": agents,
                "wall_time_s": 1.0, "sim_time_s": 30.0, "steps": 100, "runner": "inproc"}

    pair = result_paragraph(summary(2, 3))
    assert "uav-01 global_search (1 tracks), uav-02 global_search (2 tracks)" in pair
    assert "t1 first seen at 10.0 s by uav-01." in pair and "t2 never seen." in pair
    swarm = result_paragraph(summary(64, 40))
    trackers = ", ".join(f"uav-{i:02d}" for i in range(5, 65, 5))
    held = sum(i % 3 for i in range(1, 65))
    assert f"At the end: 64 UAVs, 52 global_search, 12 target_tracking; {held} tracks held in all." in swarm
    assert trackers not in swarm  # 12 trackers: counted, not named
    assert "20 of 40 targets found. The first seen at 10.0 s, the last at 390.0 s." in swarm
    assert "uav-07" not in swarm and "t2 " not in swarm
    few = result_paragraph(summary(16, 3))
    assert "16 UAVs, 13 global_search, 3 target_tracking (uav-05, uav-10, uav-15);" in few
