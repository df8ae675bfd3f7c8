"""``swarm sweep`` and ``swarm plot``: results, Dask, resume, failures, bad files."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from scipy import stats

from swarm.cli import main
from swarm.sweep import Options, build_jobs, load_sweep, run_sweep

SMALL = """
name = "small"
seeds = 2
[set]
"mission.duration_s" = 15
[grid]
"network.loss" = [0.0, 0.5]
"fusion.strategy" = ["none", "broadcast"]
"""
SLOW = """
seeds = 3
[set]
"mission.duration_s" = 90
[grid]
"network.loss" = [0.0, 0.3]
"""
FAULTY = """
seeds = 2
[grid]
"mission.duration_s" = [15, 18]
"""


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _number(cell: str) -> float:
    return {"true": 1.0, "false": 0.0}[cell] if cell in ("true", "false") else float(cell)


def _mtimes(runs: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in runs.glob("*.json")}


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path, Path]:
    """The small grid (2 keys x 2 values, 2 seeds) swept once through the CLI."""
    folder = tmp_path_factory.mktemp("small")
    file = _write(folder, "small.toml", SMALL)
    out = folder / "out"
    return main(["sweep", str(file), "--out", str(out), "--jobs", "2"]), file, out


def test_the_results_have_a_row_per_run_in_grid_then_seed_order(small: tuple[int, Path, Path]) -> None:
    rc, _, out = small
    assert rc == 0
    rows = _rows(out / "results.csv")
    got = [(r["network.loss"], r["fusion.strategy"], r["seed"]) for r in rows]
    assert got == [(loss, s, seed) for loss in ("0.0", "0.5") for s in ("none", "broadcast") for seed in ("1", "2")]
    assert all(r["status"] == "ok" and r["steps"] == "50" and r["all_found"] in ("true", "false") for r in rows)
    assert {"ospa_mean_m", "map_oracle_error_mean", "bytes_per_uav_step_median"} <= set(rows[0])
    assert not any("wall" in column for column in rows[0])
    records = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    assert len(records) == 8 and all(r["status"] == "ok" and r["error"] is None for r in records)
    assert {(r["point"]["network.loss"], r["point"]["fusion.strategy"], r["seed"]) for r in records} == {
        (float(a), b, int(c)) for a, b, c in got}
    assert all(r["summary"]["wall_time_s"] > 0 and r["summary"]["fusion"] == r["point"]["fusion.strategy"]
               for r in records)
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["runs"] == {"total": 8, "ok": 8, "failed": 0, "missing": 0} and sweep["points"] == 4


def test_the_aggregate_gives_each_point_its_mean_and_t_interval(small: tuple[int, Path, Path]) -> None:
    _, _, out = small
    results, agg = _rows(out / "results.csv"), _rows(out / "aggregate.csv")
    points = {(r["network.loss"], r["fusion.strategy"]) for r in agg}
    assert len(points) == 4
    widths = []
    for a in agg:
        point = (a["network.loss"], a["fusion.strategy"])
        runs = [r for r in results if (r["network.loss"], r["fusion.strategy"]) == point]
        assert a["runs"] == "2"
        if a["metric"] in ("search_time_s", "time_to_find_all_s"):  # a 15 s mission finds nothing
            assert (a["n"], a["mean"], a["ci95_low"]) == ("0", "", "")
            continue
        values = [_number(r[a["metric"]]) for r in runs]
        mean, lo, hi = float(a["mean"]), float(a["ci95_low"]), float(a["ci95_high"])
        half = stats.t.ppf(0.975, 1) * statistics.stdev(values) / math.sqrt(2)
        assert a["n"] == "2" and mean == pytest.approx(statistics.mean(values), rel=1e-12, abs=1e-15)
        assert (lo, hi) == (pytest.approx(mean - half, abs=1e-12), pytest.approx(mean + half, abs=1e-12))
        assert lo <= mean <= hi
        widths.append(hi - lo)
    assert any(w > 0 for w in widths)  # on the lossy points the seeds differ


def test_plots_are_drawn_per_metric_and_swept_key(small: tuple[int, Path, Path]) -> None:
    _, _, out = small
    names = {p.name for p in (out / "plots").glob("*.png")}
    for metric in ("map_disagreement_mean", "bytes_per_uav_step_median"):
        assert {f"{metric}__vs__network.loss.png", f"{metric}__vs__fusion.strategy.png"} <= names
    assert not any(n.startswith("search_time_s") for n in names)  # no values: no figure
    assert not any(n.startswith(("ospa_cutoff_m", "steps__")) for n in names)  # constants: no figure
    with open(out / "aggregate.csv", newline="") as fh:
        means: dict[str, set[str]] = {}
        for row in csv.DictReader(fh):
            means.setdefault(row["metric"], set()).add(row["mean"])
    for metric, values in means.items():  # a figure exactly where the means differ
        assert (f"{metric}__vs__fusion.strategy.png" in names) == (len(values - {""}) > 1), metric
    assert all((out / "plots" / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)
    (out / "plots" / "map_disagreement_mean__vs__network.loss.png").unlink()
    assert main(["plot", str(out)]) == 0
    assert {p.name for p in (out / "plots").glob("*.png")} == names


def test_a_panel_puts_several_measures_against_one_key(small: tuple[int, Path, Path],
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    _, _, out = small
    assert main(["plot", str(out), "--panel", "network.loss=map_disagreement_mean,bytes_per_uav_step_median"]) == 0
    panel = out / "plots" / "panel__vs__network.loss.png"
    assert panel.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(out), "--panel", "network.loss=no_such_measure"]) == 2
    assert "no_such_measure" in capsys.readouterr().err
    assert main(["plot", str(out), "--panel", "mission.dt_s=steps"]) == 2
    assert "'mission.dt_s' is not a swept key" in capsys.readouterr().err
    assert panel.exists()  # a later plain plot keeps it


def test_a_dask_cluster_gives_the_same_results(small: tuple[int, Path, Path], tmp_path: Path) -> None:
    from distributed import LocalCluster

    _, file, local = small
    out = tmp_path / "dask"
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        rc = main(["sweep", str(file), "--out", str(out), "--scheduler", cluster.scheduler_address])
    assert rc == 0
    assert (out / "results.csv").read_bytes() == (local / "results.csv").read_bytes()
    assert (out / "aggregate.csv").read_bytes() == (local / "aggregate.csv").read_bytes()
    assert _mtimes(out / "runs").keys() == _mtimes(local / "runs").keys()


def test_a_killed_sweep_resumes_with_the_missing_runs_only(tmp_path: Path) -> None:
    file = _write(tmp_path, "slow.toml", SLOW)
    out, runs = tmp_path / "resumed", tmp_path / "resumed" / "runs"
    cmd = [sys.executable, "-m", "swarm.cli", "sweep", str(file), "--out", str(out), "--jobs", "1"]
    with open(tmp_path / "first.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list(runs.glob("*.json")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers: the group we started
        proc.wait()
    before = _mtimes(runs)
    assert 1 <= len(before) < 6, (tmp_path / "first.log").read_text()
    assert not (out / "results.csv").exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"6 runs, {len(before)} done before, {6 - len(before)} to run" in again.stderr
    after = _mtimes(runs)
    assert len(after) == 6 and all(after[name] == t for name, t in before.items())
    whole = tmp_path / "whole"
    assert run_sweep(file, Options(out=str(whole), jobs=2, plots=False)).ok == 6
    assert (out / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()
    assert (out / "aggregate.csv").read_bytes() == (whole / "aggregate.csv").read_bytes()


def test_a_failing_run_is_recorded_and_retried_the_others_go_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    file = _write(tmp_path, "faulty.toml", FAULTY)
    out = tmp_path / "out"
    args = ["sweep", str(file), "--out", str(out), "--jobs", "2", "--execute", "sweep_faults:fail_one"]
    monkeypatch.setenv("SWARM_TEST_FAIL", "2:18")
    assert main(args) == 1
    assert "1 of 4 runs failed" in capsys.readouterr().out
    rows = _rows(out / "results.csv")
    assert [(r["mission.duration_s"], r["seed"], r["status"]) for r in rows] == [
        ("15", "1", "ok"), ("15", "2", "ok"), ("18", "1", "ok"), ("18", "2", "failed")]
    assert rows[3]["ospa_mean_m"] == "" and rows[2]["ospa_mean_m"] != ""
    records = {(r["point"]["mission.duration_s"], r["seed"]): r
               for r in (json.loads(p.read_text()) for p in (out / "runs").glob("*.json"))}
    bad = records[(18, 2)]
    assert bad["summary"] is None and bad["error"]["message"] == "RuntimeError: injected failure: seed 2, 18 s"
    assert "sweep_faults.py" in bad["error"]["traceback"]
    steps = [a for a in _rows(out / "aggregate.csv") if a["metric"] == "steps"]
    assert [(a["runs"], a["n"]) for a in steps] == [("2", "2"), ("1", "1")]
    assert steps[1]["mean"] == steps[1]["ci95_low"] == steps[1]["ci95_high"] == "60.0"  # n = 1: the mean
    monkeypatch.delenv("SWARM_TEST_FAIL")
    before = _mtimes(out / "runs")
    assert main(args) == 0  # the failed run is run again, and passes; the others are kept
    assert "4 runs (1 run now), 4 ok, 0 failed" in capsys.readouterr().out
    changed = {n for n, t in _mtimes(out / "runs").items() if before[n] != t}
    assert changed == {f"{bad['key']}.json"}


GRID = '[grid]\n"network.loss" = [0.0]\n'


@pytest.mark.parametrize("text, where", [
    ("seeds = 2\nrepeats = 3\n" + GRID, "at repeats: unknown key"),
    ('seeds = 2\n[grid]\n"network.losss" = [0.0, 0.1]\n',
     "at grid: point network.losss=0.0: scenario error at network.losss: unknown key"),
    ('seeds = 2\n[grid]\n"network.loss" = []\n', "at grid.network.loss: expected a non-empty list"),
    ('seeds = 2\n[grid]\n"network.loss" = [0.0, 1.5]\n',
     "at grid: point network.loss=1.5: scenario error at network.loss: must be in [0, 1]"),
    ('seeds = 2\n[set]\n"mission.dt_s" = 0\n' + GRID, "at set: scenario error at mission.dt_s"),
    ("seeds = 0\n" + GRID, "at seeds: must be >= 1"),
    ("seeds = 2\n", "at grid: missing"),
    ('seeds = 2\n[[points]]\n"network.loss" = 0.1\n[[points]]\n"network.range_m" = 9\n', "at points[1]: sets keys"),
])
def test_a_bad_sweep_file_exits_2_naming_the_key_and_writes_nothing(
        text: str, where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    file = _write(tmp_path, "bad.toml", text)
    out = tmp_path / "out"
    assert main(["sweep", str(file), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"sweep error in {file} {where}" in err, err
    assert not out.exists()


def test_points_run_in_order_and_keys_follow_what_runs(tmp_path: Path) -> None:
    text = 'seeds = [3, 1]\n[[points]]\n"network.loss" = 0.2\nfusion = {strategy = "none"}\n' \
           '[[points]]\n"fusion.strategy" = "replay"\n"network.loss" = 0.0\n'
    sweep = load_sweep(_write(tmp_path, "pts.toml", text))
    jobs = build_jobs(sweep, "inproc", tmp_path / "runs")
    assert sweep.keys == ("network.loss", "fusion.strategy")
    first, second = {"network.loss": 0.2, "fusion.strategy": "none"}, {"network.loss": 0.0, "fusion.strategy": "replay"}
    assert [(j.point, j.seed) for j in jobs] == [(first, 3), (first, 1), (second, 3), (second, 1)]
    assert [j.scenario.fusion.strategy for j in jobs] == ["none", "none", "replay", "replay"]
    assert len({j.key for j in jobs}) == 4
    renamed = load_sweep(_write(tmp_path, "other.toml", 'name = "x"\n' + text))
    assert [j.key for j in build_jobs(renamed, "inproc", tmp_path / "runs")] == [j.key for j in jobs]
    _write(tmp_path, "base.toml", "[mission]\nduration_s = 60\n")
    rebased = load_sweep(_write(tmp_path, "rebased.toml", 'base = "base.toml"\n' + text))
    rebased_jobs = build_jobs(rebased, "inproc", tmp_path / "runs")
    assert rebased_jobs[0].scenario.mission.duration_s == 60
    assert not {j.key for j in rebased_jobs} & {j.key for j in jobs}
    assert not {j.key for j in build_jobs(sweep, "zenoh", tmp_path / "runs")} & {j.key for j in jobs}
