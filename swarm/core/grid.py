"""Geometry of the probability map's grid (PAPER.md section 2).

The area ``0 <= x <= B_x, 0 <= y <= B_y`` is cut into square cells of side
``cell_m``. Arrays over the grid have shape ``(ny, nx)`` and are indexed
``q[iy, ix]``; cell ``(iy, ix)`` has its centre at
``((ix + 0.5) * cell_m, (iy + 0.5) * cell_m)``. Flat indices are
``iy * nx + ix`` (row-major, as numpy's ``ravel``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Grid:
    size_m: tuple[float, float]
    cell_m: float

    @property
    def nx(self) -> int:
        return int(round(self.size_m[0] / self.cell_m))

    @property
    def ny(self) -> int:
        return int(round(self.size_m[1] / self.cell_m))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ny, self.nx)

    @cached_property
    def centres_x(self) -> np.ndarray:
        """x of each column's centre, shape (nx,)."""
        return (np.arange(self.nx) + 0.5) * self.cell_m

    @cached_property
    def centres_y(self) -> np.ndarray:
        """y of each row's centre, shape (ny,)."""
        return (np.arange(self.ny) + 0.5) * self.cell_m

    def index_of(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(iy, ix) of the cells holding the points, clipped onto the grid."""
        return cell_indices(x_m, y_m, self.cell_m, self.nx, self.ny)

    def window(
        self, centre_xy: tuple[float, float], radius_m: float
    ) -> tuple[slice, slice]:
        """Row and column slices of the cells whose centres may lie within
        ``radius_m`` of ``centre_xy`` (a bounding box, clipped to the grid)."""
        cx, cy = float(centre_xy[0]), float(centre_xy[1])
        cell = self.cell_m
        nx, ny = len(self.centres_x), len(self.centres_y)  # (cached) nx and ny without recomputing them
        ix0 = max(math.floor((cx - radius_m) / cell), 0)
        ix1 = min(math.ceil((cx + radius_m) / cell) + 1, nx)
        iy0 = max(math.floor((cy - radius_m) / cell), 0)
        iy1 = min(math.ceil((cy + radius_m) / cell) + 1, ny)
        return slice(iy0, max(iy1, iy0)), slice(ix0, max(ix1, ix0))


def cell_indices(x_m: np.ndarray, y_m: np.ndarray, cell_m: float, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) of the cells of side ``cell_m`` holding the points, clipped
    onto an ``ny`` x ``nx`` grid (:meth:`Grid.index_of`, and the numpy
    version of the goal vector's kernel)."""
    # np.clip's values, without its Python-level wrapper (a hot path of the guidance)
    ix = np.floor(np.asarray(x_m) / cell_m).astype(np.intp)
    np.minimum(np.maximum(ix, 0, out=ix), nx - 1, out=ix)
    iy = np.floor(np.asarray(y_m) / cell_m).astype(np.intp)
    np.minimum(np.maximum(iy, 0, out=iy), ny - 1, out=iy)
    return iy, ix
