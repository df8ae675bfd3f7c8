"""The search benchmark's targets against one flown track, by Monte-Carlo (REPORT.md).

Usage: python experiments/search/track_mc.py RUN_FOLDER [--cases N] [--seed S]

In the pure search a map-free strategy (``lawnmower``, ``random``) flies
the same track whatever the targets do, so its benchmark figures follow
from one run's track (``timeline.jsonl``, run with ``targets=[]`` and
``mission.stop="duration"``) against many target sets drawn as the run's
``[target_draw]`` draws them (``swarm.world.targets.draw_target``: the
same starts, speeds and headings; constant velocity, reflected at the map's
edges as the world reflects them). A target is found at the first step a
camera sees it (``swarm.core.camera.seen``, the gimbal at nadir, as while
searching; ``sensor.alpha`` = 1, the benchmark's). It prints the share of
cases with every target found within the run, the mean time to find all
(the run's duration for a case not done) and the mean first detection: the
sweep's figures in seconds, not a quarter hour, for trying a route before
writing its strategy. A track that depends on the targets (a strategy
using the map, or a rule that tracks) is outside what this estimates.

The lawnmower's track of the whole-area case (seed 1, 600 s) against
20,000 cases gave 71.6 % found and 417.3 s, against 69 % (59-77) and
417.0 s from the sweep's 100 missions.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

import numpy as np

from swarm.config import loader
from swarm.config.types import Scenario
from swarm.core.camera import CameraPose, seen
from swarm.world.model import reflect_at_edges
from swarm.world.targets import draw_target

log = logging.getLogger("track_mc")


def draw(sc: Scenario, cases: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(starts, velocities), each (cases x count, 2): ``cases`` target sets
    drawn as ``[target_draw]`` draws one, from ``seed``."""
    d = sc.target_draw
    if d.motion != "constant_velocity":
        raise ValueError(f"target_draw.motion is {d.motion!r}: only constant_velocity targets are modelled")
    specs = [draw_target(sc, d, "d", row) for row in np.random.default_rng(seed).random((cases * d.count, 5))]
    return np.array([t.position_m for t in specs], dtype=float), np.array([t.velocity_mps for t in specs], dtype=float)


def first_seen(sc: Scenario, track: dict[str, np.ndarray], xy: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The time (s) each target (start ``xy``, constant velocity ``v``) is
    first seen along ``track`` (uav id -> (steps, 3) x, y, heading), inf if
    never: as the world moves it and its cameras see it."""
    if sc.sensor.alpha != 1.0:
        raise ValueError(f"sensor.alpha is {sc.sensor.alpha}: only a camera that never misses is modelled")
    first = np.full(len(xy), np.inf)
    uavs = {u.id: u for u in sc.uavs}
    for k in range(min(len(t) for t in track.values())):
        for uid, rows in sorted(track.items()):
            spec = uavs[uid]
            x, y, heading = (float(c) for c in rows[k])
            cam = CameraPose(x, y, spec.altitude_m, heading, 0.0, 0.0)
            hit = seen(xy, cam, math.radians(spec.camera.fov_deg), spec.camera.range_m) & np.isinf(first)
            first[hit] = k * sc.mission.dt_s
        xy, v = reflect_at_edges(xy + v * sc.mission.dt_s, v, sc.mission.size_m)
    return first


def read_track(run: Path) -> dict[str, np.ndarray]:
    """Every UAV's (steps, 3) x, y, heading from a run folder's timeline."""
    rows = [json.loads(line) for line in (run / "timeline.jsonl").read_text(encoding="utf-8").splitlines()]
    return {uid: np.array([row["uavs"][uid] for row in rows], dtype=float) for uid in sorted(rows[0]["uavs"])}


def figures(first: np.ndarray, horizon_s: float) -> dict[str, float]:
    done = np.isfinite(first).all(axis=1)
    last = np.where(done, first.max(axis=1), horizon_s)
    earliest = first.min(axis=1)
    return {
        "found_all": float(done.mean()),
        "time_to_find_all_mean_s": float(last.mean()),
        "first_detection_mean_s": float(np.where(np.isfinite(earliest), earliest, horizon_s).mean()),
    }


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a run folder (scenario.toml, timeline.jsonl)")
    ap.add_argument("--cases", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc = loader.load(str(args.run / "scenario.toml"))
    track = read_track(args.run)
    first = first_seen(sc, track, *draw(sc, args.cases, args.seed)).reshape(args.cases, sc.target_draw.count)
    horizon_s = min(len(t) for t in track.values()) * sc.mission.dt_s
    got = figures(first, horizon_s)
    log.info("%s: %d cases, found all %.1f %%, time to find all %.1f s, first detection %.1f s", args.run.name,
             args.cases, 100 * got["found_all"], got["time_to_find_all_mean_s"], got["first_detection_mean_s"])


if __name__ == "__main__":
    main()
