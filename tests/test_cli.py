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
