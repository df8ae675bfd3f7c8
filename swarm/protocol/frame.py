"""One step of a run as the recording and the live view show it.

The drivers build it from the world's truth and the agents' reports
(``swarm.drivers.recording``); the recording's writer and the live view log
it (``swarm.outputs.channels``), and over Zenoh it travels from the world to
a viewer (:mod:`swarm.protocol.view`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Frame:
    """One step of a run as the recording needs it (ids in plain order)."""

    step: int
    t_s: float
    uavs: dict[str, tuple[float, float, float]]  # id -> (x_m, y_m, heading_rad)
    footprints: dict[str, list[tuple[float, float]]]  # id -> the camera's ground polygon, (x_m, y_m) vertices
    gimbals: dict[str, tuple[float, float]]  # id -> (pan_rad, tilt_rad)
    target_xy: np.ndarray  # (T, 2) the true targets
    tracks: dict[str, tuple[tuple[str, float, float, float], ...]]  # id -> confirmed (id, x_m, y_m, sigma_m)
    modes: dict[str, str]
    detected: dict[str, tuple[str, ...]]  # id -> the targets it detected at this step
    radio_bytes: dict[str, int]  # id -> bytes of the bundle it sent at this step
    events: tuple[str, ...] = ()
    radio_bytes_total: dict[str, int] = field(default_factory=dict)  # id -> bytes sent so far, this step's included
    maps: dict[str, np.ndarray] = field(default_factory=dict)  # id -> q, on metric steps
