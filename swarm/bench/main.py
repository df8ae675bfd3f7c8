"""``swarm bench``: speed figures measured in one run, printed as one JSON object.

Timings are medians of repeated runs (``time.perf_counter``); ratios are
taken between figures of the same run, since these machines are shared and
noisy. Keys (later work adds its own):

- ``map_step_chapter_s`` / ``map_step_4096_s``: one map step (uncertainty
  propagation + the footprint's Bayes update) on the chapter's 128 x 76 grid
  and on 4096 x 4096 cells;
- ``copy_4096_s``: ``ndarray.copy()`` of that 4096 x 4096 array, the
  memory-bandwidth floor;
- ``transcription_chapter_s``: a direct cell-by-cell transcription of the
  chapter's equations on the chapter's grid;
- ``mission_realtime_factor``: simulated over wall time of the default
  mission in process (``replay``, the default strategy);
  ``mission_realtime_factor_broadcast`` the same with the chapter's
  ``broadcast``;
- ``zenoh_vs_inproc_wall_ratio``: the default mission's wall time in
  lockstep over Zenoh (world and agents as processes, swarm start-up
  excluded) over the in-process driver's, measured back to back;
- ``zenoh_floor_s``: the same lockstep's messages alone, with no work
  (:mod:`swarm.bench.floor`), for as many steps and UAVs;
  ``zenoh_floor_vs_inproc_wall_ratio`` over the in-process mission: the
  least ``zenoh_vs_inproc_wall_ratio`` any work on the processes could reach;
- ``startup_s``: from the launcher's start to the world's first step;
- ``secure_vs_plain_wall_ratio``: the same lockstep on the secured bus
  (``--secure``: mutual TLS on every link, the access-control list on the
  world's router) over the plain one, medians of ``SECURE_PAIRS`` runs of
  each taken in turn; ``secure_lockstep_wall_s`` the secured median;
- ``radio_latency_p50_ms`` / ``radio_latency_p99_ms``: radio bundle latency
  (the sender's put to the bundle's arrival in the receiver's process) from
  the agents' own counters, in realtime mode on a 15 s mission;
- ``netem_decision_us``: one link decision of the ``contested`` profile
  (every impairment on); ``netem_decision_ideal_us`` with every one off;
- ``netem_on_vs_off_wall_ratio``: the default mission in process with the
  ``lossy`` profile over the same with ``ideal`` links, with ``broadcast``
  (whose work does not grow with loss, so the ratio is netem's own cost);
- ``radio_decode_us`` / ``radio_decode_python_us`` and their ratio: one
  64-UAV bundle decoded, the compiled pass and the Python path
  (:mod:`swarm.bench.decode`);
- ``replay_late_record_ms``: the ``replay`` strategy folding in a record 60
  steps late (the step that takes it, rollback and replay included) on the
  chapter's grid, each UAV with its own model as in its own process; the
  median of 9 set-ups (a burst of load on this shared machine moves a median of 5);
- ``replay_bytes_per_uav_step_median`` / ``consensus_bytes_per_uav_step_median``:
  radio bytes per UAV per step on the default mission with 30 % loss;
- ``sweep_missions_per_minute``, ``sweep_startup_s``, ``sweep_1000_missions_min``:
  default missions through ``swarm sweep``'s local pool on every core; the
  rate of a long sweep, with the pool's start-up measured apart
  (``swarm.bench.sweep``);
- ``search_time_chapter_mean_s``, ``time_to_find_all_mean_s`` (per search
  strategy) and their companions: search quality on a fixed 20-case subset
  of the search benchmark (``swarm.bench.search``);
- ``recording_overhead_ratio``: the default mission's wall time in process
  with its recording (``--record full``, ``mission.mcap``) over without,
  the median ratio of ``RECORDING_PAIRS`` pairs of runs;
  ``recording_full_mib`` the recording's size;
- ``scale_*``: the cost of the swarm's size, in process (``swarm.bench.scale``)
  and over Zenoh, lockstep and realtime, with memory (``swarm.bench.scale_zenoh``).
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any, Callable

import numpy as np

from swarm.bench import transcription
from swarm.bench.decode import decode_figures
from swarm.bench.scale import scale_figures
from swarm.bench.scale_zenoh import zenoh_scale_figures
from swarm.bench.search import search_quality
from swarm.bench.sweep import sweep_throughput
from swarm.config import loader as scn
from swarm.config.rng import rng_for
from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode
from swarm.core import probmap
from swarm.core.camera import CameraPose, footprint_cells
from swarm.core.grid import Grid

SECURE_PAIRS = 3
RECORDING_PAIRS = 7


def _median_s(fn: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _searched_map(grid: Grid, seed: int) -> np.ndarray:
    """A map as it looks mid-mission: mostly 0.5, with searched swaths of lower values."""
    rng = rng_for(seed, "bench", "map")
    q = probmap.new_map(grid)
    mask = rng.random(grid.shape) < 0.3
    q[mask] = rng.choice([0.0, 0.075, 0.15, 0.3, 0.8], size=int(mask.sum()))
    return q


def _map_step_fn(grid: Grid, sc: Scenario) -> tuple[Callable[[], None], np.ndarray]:
    m, uav = sc.mission, sc.uavs[0]
    prop = probmap.Propagation.for_mission(m.target_max_speed_mps, m.dt_s, grid.cell_m)
    q = _searched_map(grid, sc.seed)
    fov = math.radians(uav.camera.fov_deg)
    pose = CameraPose(grid.size_m[0] / 2, grid.size_m[1] / 2, uav.altitude_m, 0.3, 0.0, 0.0)

    def step() -> None:
        probmap.propagate(q, prop)  # (14.5)
        cells = footprint_cells(grid, pose, fov, uav.camera.range_m)
        probmap.bayes_no_detection(q, cells, sc.sensor.alpha, sc.sensor.beta)

    return step, q


def bench_map(sc: Scenario, quick: bool) -> dict[str, float]:
    chapter = Grid(sc.mission.size_m, sc.mission.cell_m)
    big = Grid((4096 * sc.mission.cell_m, 4096 * sc.mission.cell_m), sc.mission.cell_m)
    step_chapter, q_chapter = _map_step_fn(chapter, sc)
    step_big, q_big = _map_step_fn(big, sc)
    out = {
        "map_step_chapter_s": _median_s(step_chapter, 50 if quick else 500),
        "map_step_4096_s": _median_s(step_big, 3 if quick else 15),
        "copy_4096_s": _median_s(q_big.copy, 3 if quick else 15),
    }
    out["transcription_chapter_s"] = _median_s(_transcription_fn(chapter, sc, q_chapter), 2 if quick else 5)
    out["map_step_4096_vs_copy"] = out["map_step_4096_s"] / out["copy_4096_s"]
    out["transcription_vs_map_step_chapter"] = out["transcription_chapter_s"] / out["map_step_chapter_s"]
    return out


def _transcription_fn(grid: Grid, sc: Scenario, q: np.ndarray) -> Callable[[], None]:
    m, uav = sc.mission, sc.uavs[0]
    prop = probmap.Propagation.for_mission(m.target_max_speed_mps, m.dt_s, grid.cell_m)
    rows = q.tolist()
    fov = math.radians(uav.camera.fov_deg)
    pose = CameraPose(grid.size_m[0] / 2, grid.size_m[1] / 2, uav.altitude_m, 0.3, 0.0, 0.0)

    def step() -> None:
        new = transcription.transcription_propagate(rows, prop)
        transcription.transcription_footprint_update(new, grid, pose, fov, uav.camera.range_m, sc.sensor.alpha, sc.sensor.beta)

    return step


def bench_mission(sc: Scenario, repeats: int = 3) -> dict[str, float]:
    """The default mission in process: the median wall time of ``repeats`` runs."""
    from swarm.bench.runs import run_whole

    runs = [run_whole(sc) for _ in range(repeats)]
    wall_s = statistics.median(r.wall_time_s for r in runs)
    sim_s = runs[0].recorder.steps * sc.mission.dt_s
    chapter = scn.load(None, ["fusion.strategy=broadcast"])
    broadcast_s = statistics.median(run_whole(chapter).wall_time_s for _ in range(repeats))
    return {"mission_wall_s": wall_s, "mission_realtime_factor": sim_s / wall_s,
            "mission_realtime_factor_broadcast": sim_s / broadcast_s}


def bench_zenoh(sc: Scenario, inproc_wall_s: float) -> dict[str, Any]:
    import asyncio
    import tempfile
    from pathlib import Path

    from swarm.bench import floor
    from swarm.drivers.runtime.launcher import open_swarm

    async def one(scenario: Scenario, mode: TimeMode, out: Path, secure: bool = False) -> dict[str, Any]:
        async with open_swarm(scenario, out, mode, secure=secure) as live:
            await live.wait_finished(600)
            return live.summary()

    with tempfile.TemporaryDirectory() as tmp:
        lock = asyncio.run(one(sc, "lockstep", Path(tmp) / "lockstep"))
        real = asyncio.run(one(scn.load(None, ["mission.duration_s=15"]), "realtime", Path(tmp) / "realtime"))
        # plain and secured runs in turn, SECURE_PAIRS of each: a burst of load on the machine hits both
        walls: dict[bool, list[float]] = {False: [lock["wall_time_s"]], True: []}
        for i in range(2 * SECURE_PAIRS - 1):
            secure = i % 2 == 0
            walls[secure].append(asyncio.run(one(sc, "lockstep", Path(tmp) / f"pair-{i}", secure))["wall_time_s"])
    floor_s = asyncio.run(floor.measure(sorted(u.id for u in sc.uavs), lock["steps"]))
    return {
        "zenoh_lockstep_wall_s": lock["wall_time_s"],
        "zenoh_vs_inproc_wall_ratio": lock["wall_time_s"] / inproc_wall_s,
        "zenoh_floor_s": floor_s,
        "zenoh_floor_vs_inproc_wall_ratio": floor_s / inproc_wall_s,
        "startup_s": lock["runtime"]["startup_s"],
        "secure_lockstep_wall_s": float(np.median(walls[True])),
        "secure_vs_plain_wall_ratio": float(np.median(walls[True]) / np.median(walls[False])),
        "radio_latency_p50_ms": real["runtime"]["radio_latency_p50_ms"],
        "radio_latency_p99_ms": real["runtime"]["radio_latency_p99_ms"],
    }


def bench_netem(sc: Scenario, quick: bool) -> dict[str, float]:
    from netem.model import LinkModel, NetemConfig
    from netem.profiles import PROFILES
    from swarm.bench.runs import run_whole
    from swarm.config.vocab import Profile

    n = 20_000 if quick else 200_000
    out: dict[str, float] = {}
    cases: tuple[tuple[Profile, str], ...] = (("contested", "netem_decision_us"), ("ideal", "netem_decision_ideal_us"))
    for name, key in cases:
        model = LinkModel(NetemConfig(seed=sc.seed, default=PROFILES[name]))
        t0 = time.perf_counter()
        for seq in range(n):
            model.decide("uav-1", "uav-2", seq, seq * 0.3, 300, 700.0)
        out[key] = (time.perf_counter() - t0) / n * 1e6
    off = run_whole(scn.load(None, ["fusion.strategy=broadcast"])).wall_time_s
    on = run_whole(scn.load(None, ["fusion.strategy=broadcast", "network.profile=lossy"])).wall_time_s
    out["netem_on_vs_off_wall_ratio"] = on / off
    return out


def _late_record_ms(sc: Scenario) -> float:
    """One UAV's step that folds in a peer's record 60 steps late (ms)."""
    from agents.belief import BeliefModel
    from agents.fusion.replay import Replay
    from swarm.protocol.records import Gimbal, Pose, RadioBundle, own_record

    ids = [u.id for u in sc.uavs]
    # each its own model, as in its own process: the model's memos (footprints,
    # imprints) are not shared between them
    me = Replay(BeliefModel.from_scenario(sc), ids[0], ids)
    peer = Replay(BeliefModel.from_scenario(sc), ids[1], ids)
    rng = rng_for(sc.seed, "bench", "replay")
    late = None
    for k in range(101):
        for uav, y in ((me, 600.0), (peer, 900.0)):
            pose = Pose(300.0 + 6.0 * k, y, 150.0, 0.0)
            dets = rng.normal([320.0 + 6.0 * k, y], 3.0, size=(1, 2))
            uav.observe(k, own_record(uav.id, k, pose, Gimbal(0.0, 0.0), dets))
        bundle = peer.outgoing(k, Pose(300.0 + 6.0 * k, 900.0, 150.0, 0.0), "global_search")
        # the peer's record of step 40 is held back (from every bundle that
        # would relay it) and arrives 60 steps late
        late = late or next((r for r in bundle.records if r.step == 40), None)
        kept = tuple(r for r in bundle.records if r.step != 40)
        if k < 100:
            me.ingest(RadioBundle(bundle.sender, k, bundle.pose, bundle.mode, kept, bundle.digest))
    assert late is not None
    me.ingest(RadioBundle(peer.id, 100, late.pose, "global_search", (late,)))
    t0 = time.perf_counter()
    me.observe(101, own_record(me.id, 101, Pose(906.0, 600.0, 150.0, 0.0), Gimbal(0.0, 0.0), np.zeros((0, 2))))
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    assert me.stats["rollbacks"] == 1 and me.stats["replayed_steps"] == 61
    return elapsed_ms


def bench_fusion(sc: Scenario, repeats: int = 9) -> dict[str, float]:
    from swarm.bench.runs import run_whole

    out = {"replay_late_record_ms": statistics.median(_late_record_ms(sc) for _ in range(repeats))}
    for name in ("replay", "consensus"):
        lossy = scn.load(None, [f"fusion.strategy={name}", "network.loss=0.3"])
        out[f"{name}_bytes_per_uav_step_median"] = run_whole(lossy).summary()["metrics"]["bytes_per_uav_step_median"]
    return out


def bench_recording(sc: Scenario, pairs: int = RECORDING_PAIRS) -> dict[str, float]:
    """The default mission in process with its recording (``full``) and
    without, ``pairs`` runs of each taken in turn: the median of the pairs'
    ratios (a burst of load on this shared machine moves a run by a third,
    but the two of a pair alike), and the recording's size."""
    import tempfile
    from pathlib import Path

    from swarm.bench.runs import run_whole
    from swarm.outputs.recording import RECORDING

    walls: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(2 * pairs):
            full = i % 2 == 1
            out = Path(tmp) / f"run-{i}"
            walls[full].append(run_whole(sc, record="full" if full else "none", record_dir=out).wall_time_s)
        size = (Path(tmp) / "run-1" / RECORDING).stat().st_size
    ratios = [full / plain for plain, full in zip(walls[False], walls[True])]
    return {"recording_overhead_ratio": statistics.median(ratios), "recording_full_mib": size / 2**20}


def run_bench(quick: bool = False) -> dict[str, Any]:
    sc = scn.load(None)
    out: dict[str, Any] = {}
    out.update(bench_map(sc, quick))
    out.update(bench_mission(sc))
    out.update(bench_recording(sc, 2 if quick else RECORDING_PAIRS))
    out.update(bench_zenoh(sc, out["mission_wall_s"]))
    out.update(bench_netem(sc, quick))
    out.update(bench_fusion(sc))
    out.update(decode_figures(2) if quick else decode_figures())
    out.update(sweep_throughput(quick))
    out.update(search_quality())
    out.update(scale_figures(steps=10 if quick else 100))
    if quick:
        out.update(zenoh_scale_figures(sizes=(2, 4), lockstep_s=3.0, realtime_s=3.0, hosted=2))
    else:
        out.update(zenoh_scale_figures())
    return {k: (round(v, 9) if isinstance(v, float) else v) for k, v in out.items()}
