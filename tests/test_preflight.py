"""Input a run cannot be fooled by: an output folder that cannot be written, a
grid too big for the machine's memory or for the wire, refused before the
first step with one line and exit status 2, by both runners and by ``swarm
sweep`` (before any run starts); see swarm/drivers/preflight.py."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.cli import main
from swarm.config import loader as scn
from swarm.config.schema import ScenarioError
from swarm.drivers import preflight
from swarm.protocol import wire

SHORT = ["--set", "mission.duration_s=3"]
HUGE = ["--set", "mission.size_m=[1e6, 1e6]", "--set", "mission.cell_m=1"]  # 7.28 TiB a map
OVER_WIRE = ["--set", "mission.size_m=[4097, 4096]", "--set", "mission.cell_m=1"]  # MAX_CELLS + 4096 cells
SYSFS = Path("/sys/kernel").is_dir()  # Linux: nobody, root included, may make a folder at the top of /sys


def _swarm(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True, text=True, timeout=120)


def _refused(r: subprocess.CompletedProcess[str]) -> str:
    """The one line of a run refused with exit status 2 (nothing ran, nothing printed)."""
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and r.stdout == "", r.stderr[-3000:]
    return lines[0]


def _over_wire_fits_here(runs: int = 1) -> None:
    sc = scn.load(None, [OVER_WIRE[1], OVER_WIRE[3]])
    available = preflight.available_bytes()
    if available is not None and runs * preflight.floor_bytes(sc) > available:
        pytest.skip("this machine's memory cannot hold a map at the wire's limit")


@pytest.mark.parametrize("runner", ["inproc", "zenoh"])
@pytest.mark.parametrize("case", ["a file in the way", "a file among its parents", "no permission"])
def test_a_bad_out_stops_either_runner_before_its_first_step(runner: str, case: str, tmp_path: Path) -> None:
    file = tmp_path / "file"
    file.write_text("not a folder")
    out, reason = {
        "a file in the way": (file, "a file is in the way (not a folder)"),
        "a file among its parents": (file / "run", f"{file} is a file, not a folder"),
        "no permission": (Path(f"/sys/swarm-test-{os.getpid()}/run"), "cannot create or write it: "),
    }[case]
    if case == "no permission" and not SYSFS:
        pytest.skip("needs Linux's /sys")
    line = _refused(_swarm("run", "--runner", runner, "--out", str(out), *SHORT))
    assert line.startswith(f"swarm: --out {out}: {reason}"), line
    assert file.read_text() == "not a folder" and sorted(tmp_path.iterdir()) == [file]  # nothing written


@pytest.mark.parametrize("runner", ["inproc", "zenoh"])
def test_a_grid_too_big_for_the_memory_is_refused_naming_both_figures(runner: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    line = _refused(_swarm("run", "--runner", runner, "--out", str(out), *HUGE))
    assert line.startswith("swarm: scenario error at mission.cell_m: the map of 1000000 x 1000000 cells "
                           "(1e+06 x 1e+06 m in cells of 1 m) takes 7.28 TiB; a run of 2 UAVs holds at least "
                           "9 maps (65.5 TiB), but this machine has "), line
    assert re.search(r"has [\d.]+ [KMGT]?i?B available; use a larger mission\.cell_m", line), line
    assert not out.exists()


def test_a_map_over_the_wire_limit_is_refused_over_zenoh_before_any_process(tmp_path: Path) -> None:
    _over_wire_fits_here()
    out = tmp_path / "run"
    line = _refused(_swarm("run", "--out", str(out), *OVER_WIRE))
    assert line == (f"swarm: scenario error at mission.cell_m: the map of 4097 x 4096 cells (4097 x 4096 m in cells "
                    f"of 1 m) has {4097 * 4096} cells, more than the {wire.MAX_CELLS} a map may have on the wire: "
                    "the zenoh runner cannot carry it; use a larger mission.cell_m, or --runner inproc")
    assert not out.exists()  # no world, no log, no folder


def test_in_process_a_map_over_the_wire_limit_may_run(tmp_path: Path) -> None:
    """No map crosses a wire in process: only the memory decides (the mission itself,
    16.8 M cells a map, is not run here: a few steps of it take a minute)."""
    _over_wire_fits_here()
    sc = scn.load(None, [OVER_WIRE[1], OVER_WIRE[3]])
    preflight.check_run(sc, "inproc", tmp_path / "run")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == []  # made, probed, the probe removed
    with pytest.raises(ScenarioError, match="on the wire"):
        preflight.check_run(sc, "zenoh", tmp_path / "run")


def test_bytes_are_said_to_three_figures() -> None:
    assert [preflight.bytes_text(n) for n in (512, 700416, 8e12, 24.4e9, 1023 * 1024)] == [
        "512 B", "684 KiB", "7.28 TiB", "22.7 GiB", "1.00 MiB"]


def test_the_memory_floor_counts_each_uavs_maps_and_the_oracles() -> None:
    sc = scn.load(None)  # 2560 x 1520 m in 20 m cells: 128 x 76 cells, 2 UAVs
    floor = 128 * 76 * 8 * (4 * 2 + 1)
    assert preflight.floor_bytes(sc) == floor
    assert preflight.memory_problem(sc, floor) is None
    assert preflight.memory_problem(sc, None) is None  # unknown (or a cluster's): not checked
    problem = preflight.memory_problem(sc, floor - 1)
    assert problem is not None and f"holds at least 9 maps ({preflight.bytes_text(floor)})" in problem
    three = preflight.memory_problem(sc, 3 * floor - 1, runs_at_once=3)
    held = "3 runs at once of 2 UAVs, at least 9 maps each, hold 2.00 MiB, but this machine has 2.00 MiB"
    assert three is not None and held in three
    fleet = scn.load(None, ["fleet.count=16"])
    assert preflight.floor_bytes(fleet) == 128 * 76 * 8 * (4 * 16 + 1)


def test_the_wire_takes_a_map_up_to_its_limit_exactly() -> None:
    at = scn.load(None, ["mission.size_m=[4096, 4096]", "mission.cell_m=1"])
    over = scn.load(None, ["mission.size_m=[4096, 4097]", "mission.cell_m=1"])
    assert preflight.map_shape(at)[0] * preflight.map_shape(at)[1] == wire.MAX_CELLS
    assert preflight.wire_problem(at) is None
    assert preflight.wire_problem(over) is not None
    with pytest.raises(ScenarioError, match="on the wire"):
        preflight.check_grid(over, "zenoh", None)  # a cluster's memory is not checked; the wire is
    preflight.check_grid(over, "inproc", None)


def test_more_cells_than_a_float_counts_is_a_scenario_error() -> None:
    sc = scn.load(None, ["mission.size_m=[1e300, 1e300]", "mission.cell_m=1e-10"])
    with pytest.raises(ScenarioError, match="too many to count"):
        preflight.check_run(sc, "inproc", Path("unused"))


@pytest.mark.parametrize("text, args, where", [
    ('seeds = 1\n[grid]\n"network.loss" = [0.0]\n', ["--out", "{file}"], "at --out: {file}/runs: {file} is a file"),
    ('seeds = 1\n[[points]]\n"mission.cell_m" = 20\n"mission.size_m" = [2560, 1520]\n'
     '[[points]]\n"mission.cell_m" = 1\n"mission.size_m" = [1e6, 1e6]\n', [],
     "at points[1]: point mission.cell_m=1, mission.size_m=[1000000.0, 1000000.0]: scenario error at "
     "mission.cell_m: the map of 1000000 x 1000000 cells"),
    ('seeds = 1\n[set]\n"mission.size_m" = [4097, 4096]\n[grid]\n"mission.cell_m" = [20, 1]\n', ["--runner", "zenoh"],
     f"at grid: point mission.cell_m=1: scenario error at mission.cell_m: the map of 4097 x 4096 cells "
     f"(4097 x 4096 m in cells of 1 m) has {4097 * 4096} cells, more than the {wire.MAX_CELLS}"),
])
def test_a_sweep_checks_its_folder_and_every_grid_before_any_run(
        text: str, args: list[str], where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if "4097" in text:
        _over_wire_fits_here(runs=2)
    sweep = tmp_path / "s.toml"
    sweep.write_text(text)
    file, out = tmp_path / "file", tmp_path / "out"
    file.write_text("")
    argv = [a.format(file=file) for a in args]
    assert main(["sweep", str(sweep), "--jobs", "2", *(argv if "--out" in argv else ["--out", str(out), *argv])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"swarm: sweep error in {sweep} {where.format(file=file)}"), err
    assert not out.exists() and file.read_text() == ""  # no run started, nothing written


@pytest.mark.parametrize("flag", [["--secure"], ["--agents-per-process", "4"], ["--zenoh-config", "deploy/client.json5"]])
def test_options_of_the_bus_are_refused_in_process(flag: list[str], tmp_path: Path) -> None:
    out = tmp_path / "run"
    line = _refused(_swarm("run", "--runner", "inproc", "--out", str(out), *flag, *SHORT))
    assert line == f"swarm: {flag[0]}: the in-process runner has no bus and no processes: use --runner zenoh", line
    assert not out.exists()
