"""A direct, cell-by-cell transcription of the chapter's map equations.

Deliberately plain Python over lists of lists (``q[iy][ix]``): it is the
benchmark baseline for :mod:`swarm.core.probmap` and the oracle its tests
compare against. It does not share code with that module on purpose; only
the tolerance on R_sp (:data:`probmap.REL_TOL`) is the same.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from swarm.core.camera import CameraPose
from swarm.core.grid import Grid
from swarm.core.probmap import REL_TOL, Propagation

Map = list[list[float]]


def _near_unknown_b(q: Map, iy: int, ix: int) -> bool:
    """Law B: is the cell, or one of its 4 edge neighbours, exactly 0.5?"""
    ny, nx = len(q), len(q[0])
    for dy, dx in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)):
        jy, jx = iy + dy, ix + dx
        if 0 <= jy < ny and 0 <= jx < nx and q[jy][jx] == 0.5:
            return True
    return False


def _near_unknown_a(q: Map, iy: int, ix: int, r_sp_m: float, cell_m: float) -> bool:
    """Law A: does a 0.5 cell's centre lie within R_sp of this cell's centre?"""
    ny, nx = len(q), len(q[0])
    n = int(r_sp_m / cell_m) + 1
    for jy in range(max(iy - n, 0), min(iy + n + 1, ny)):
        for jx in range(max(ix - n, 0), min(ix + n + 1, nx)):
            dist = cell_m * math.hypot(jy - iy, jx - ix)
            if dist <= r_sp_m * (1.0 + REL_TOL) and q[jy][jx] == 0.5:
                return True
    return False


def transcription_propagate(q: Map, prop: Propagation) -> Map:
    """One step of eq. 14.2 (law A) or eq. 14.5 (law B); returns a new map."""
    ny, nx = len(q), len(q[0])
    out = [row[:] for row in q]
    for iy in range(ny):
        for ix in range(nx):
            if prop.law == "A":
                if _near_unknown_a(q, iy, ix, prop.r_sp_m, prop.cell_m):
                    out[iy][ix] = 0.5  # eq. 14.2
            elif _near_unknown_b(q, iy, ix):
                step = min(max(0.5 - q[iy][ix], -prop.p_unit), prop.p_unit)
                out[iy][ix] = q[iy][ix] + step  # eq. 14.5
    return out


def _bayes_cell(v: float, alpha: float, beta: float) -> float:
    """Section 14.3.2, no detection; 0/0 gives 0.5."""
    num = (1.0 - alpha) * v
    den = num + (1.0 - beta) * (1.0 - v)
    return num / den if den != 0.0 else 0.5


def transcription_bayes(q: Map, flat_cells: Iterable[int], alpha: float, beta: float) -> Map:
    """Bayes no-detection update of the listed cells (section 14.3.2);
    0/0 gives 0.5. Returns a new map."""
    nx = len(q[0])
    out = [row[:] for row in q]
    for k in set(int(c) for c in flat_cells):
        iy, ix = divmod(k, nx)
        out[iy][ix] = _bayes_cell(q[iy][ix], alpha, beta)
    return out


def _sees(pose: CameraPose, fov_rad: float, range_m: float, px: float, py: float) -> bool:
    """Section 14.2 as written: the point is in the view pyramid and in range."""
    phi = pose.heading_rad + pose.pan_rad
    tau = pose.tilt_rad
    a = (math.sin(tau) * math.cos(phi), math.sin(tau) * math.sin(phi), -math.cos(tau))
    u = (math.cos(tau) * math.cos(phi), math.cos(tau) * math.sin(phi), math.sin(tau))
    r = (math.sin(phi), -math.cos(phi), 0.0)
    d = (px - pose.x_m, py - pose.y_m, -pose.h_m)
    da = d[0] * a[0] + d[1] * a[1] + d[2] * a[2]
    du = d[0] * u[0] + d[1] * u[1] + d[2] * u[2]
    dr = d[0] * r[0] + d[1] * r[1] + d[2] * r[2]
    t = math.tan(fov_rad / 2.0)
    in_range = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2) <= range_m
    return da > 0.0 and abs(dr) <= t * da and abs(du) <= t * da and in_range


def transcription_footprint_update(
    q: Map, grid: Grid, pose: CameraPose, fov_rad: float, range_m: float, alpha: float, beta: float
) -> None:
    """For every cell of the map: if the camera sees its centre, apply the
    no-detection Bayes update. In place."""
    for iy in range(len(q)):
        for ix in range(len(q[0])):
            cx, cy = (ix + 0.5) * grid.cell_m, (iy + 0.5) * grid.cell_m
            if _sees(pose, fov_rad, range_m, cx, cy):
                q[iy][ix] = _bayes_cell(q[iy][ix], alpha, beta)
