"""What the world knew at one step: the recorder's view of the truth."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Truth:
    step: int
    target_xy: np.ndarray  # (T, 2)
    uavs: dict[str, tuple[float, float, float]]  # id -> (x_m, y_m, heading_rad)
    detected: dict[str, tuple[str, ...]]  # uav id -> ids of the targets it detected this step
    gimbals: dict[str, tuple[float, float]] = field(default_factory=dict)  # id -> (pan_rad, tilt_rad)
