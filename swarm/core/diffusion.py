"""Diffusion of a mass over the grid's cells, within a region, none lost.

The ``coverage`` search keeps a map of where a target may be and lets it
spread as targets walk (agents/search.py). The spread is the heat equation
``dm/dt = D (d2m/dx2 + d2m/dy2)``, integrated with the explicit five-point
scheme: between two edge-adjacent cells of the region a flux
``r (m_b - m_a)`` moves per sub-step, ``r = D dt / (l^2 n)`` over ``n``
sub-steps with ``r <= 0.2`` (the scheme is stable for ``r <= 0.25``). Cells
outside the region hold nothing and nothing crosses the region's edge (a
no-flux edge), so the total is kept to rounding.
"""

from __future__ import annotations

import math

import numpy as np

MAX_RATE = 0.2  # r per sub-step


def sub_steps(diffusion_m2ps: float, dt_s: float, cell_m: float) -> tuple[int, float]:
    """``(n, r)``: how many sub-steps one ``dt_s`` takes, and the rate of each."""
    rate = diffusion_m2ps * dt_s / (cell_m * cell_m)
    n = max(math.ceil(rate / MAX_RATE), 1)
    return n, rate / n


class Diffusion:
    """Spreads a mass inside ``region`` (a boolean array of the grid's shape)."""

    def __init__(self, region: np.ndarray, diffusion_m2ps: float, dt_s: float, cell_m: float) -> None:
        self.region = region.astype(bool)
        self.n, self.rate = sub_steps(diffusion_m2ps, dt_s, cell_m)
        self.open_x = self.rate * (self.region[:, 1:] & self.region[:, :-1])  # between columns
        self.open_y = self.rate * (self.region[1:, :] & self.region[:-1, :])  # between rows

    def spread(self, mass: np.ndarray, steps: int = 1) -> None:
        """Advance ``mass`` (in place) by ``steps`` time steps."""
        for _ in range(self.n * steps):
            fx = self.open_x * (mass[:, 1:] - mass[:, :-1])
            fy = self.open_y * (mass[1:, :] - mass[:-1, :])
            mass[:, :-1] += fx
            mass[:, 1:] -= fx
            mass[:-1, :] += fy
            mass[1:, :] -= fy
