"""Final per-UAV maps and footprints of an in-process run, for the figure."""

from __future__ import annotations

import math

import numpy as np

from swarm.core.camera import footprint_polygon
from swarm.lockstep import RunResult


def final_maps_and_footprints(result: RunResult) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    maps = {uid: b.belief.q for uid, b in result.brains.items()}
    footprints = {}
    for uid, body in result.world.state.uavs.items():
        if body.alive:
            spec = result.world.specs[uid]
            footprints[uid] = footprint_polygon(body.camera(), math.radians(spec.camera.fov_deg), spec.camera.range_m)
    return maps, footprints
