"""The probability map (chapter section 14.3).

Each cell holds ``q = P(target in cell)`` in ``[0, 1]``; ``0.5`` means
"unknown". Between observations the unknown spreads (the target may have
moved) by one of two laws chosen from ``R_sp = V_max * Ts`` and the cell side
``l``; an observation that sees no target lowers ``q`` by Bayes' rule; a
confirmed track overwrites the cells around its estimate.

All map functions work IN PLACE on a C-contiguous float64 array of shape
``grid.shape`` and return None; the caller copies when it needs to keep a
state. Law B's step, the Bayes update and the imprint's arithmetic are
compiled kernels (:mod:`swarm.core.kernels`) that do numpy's operations in
numpy's order, so they give the bits of the vectorised numpy they replaced.
A direct cell-by-cell transcription lives in
:mod:`swarm.bench.transcription`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .grid import Grid

UNKNOWN = 0.5
MAP_DTYPE = np.dtype(np.float64)  # a map's cells (what a run's memory is counted in: swarm.drivers.preflight)
# Relative slack on R_sp when comparing it with cell distances, so that
# V_max * Ts rounding (e.g. 2.9999999999999996 for 3) does not drop a ring.
REL_TOL = 1e-9
_CROSS = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.intp)


def p_unit(v_max_mps: float, dt_s: float, cell_m: float) -> float:
    """Law B's step toward 0.5 per time step."""
    return 0.5 * v_max_mps * dt_s / cell_m  # eq. 14.4 (as corrected)


def _disk_offsets(r_sp_m: float, cell_m: float) -> np.ndarray:
    """(K, 2) offsets (di, dj) with ``l * sqrt(di^2 + dj^2) <= R_sp``."""
    n = int(math.floor(r_sp_m / cell_m * (1.0 + REL_TOL)))
    d = np.arange(-n, n + 1, dtype=np.intp)
    di, dj = np.meshgrid(d, d, indexing="ij")
    inside = cell_m * np.hypot(di, dj) <= r_sp_m * (1.0 + REL_TOL)  # eq. 14.2
    return np.stack([di[inside], dj[inside]], axis=1)


@dataclass(frozen=True)
class Propagation:
    """The spreading law of a mission, precomputed.

    ``law`` is ``"A"`` when ``R_sp >= l`` (up to :data:`REL_TOL`), else
    ``"B"``. ``offsets`` are the (row, column) cell offsets reached in one
    step: the law-A disk, or law B's 5-cell cross.
    """

    law: str
    r_sp_m: float
    p_unit: float
    cell_m: float
    offsets: np.ndarray = field(compare=False, repr=False)

    @classmethod
    def for_mission(cls, v_max_mps: float, dt_s: float, cell_m: float) -> "Propagation":
        r_sp = v_max_mps * dt_s  # R_sp = V_max * Ts
        law = "A" if r_sp >= cell_m * (1.0 - REL_TOL) else "B"
        offsets = _disk_offsets(r_sp, cell_m) if law == "A" else _CROSS.copy()
        offsets.setflags(write=False)
        return cls(law, r_sp, p_unit(v_max_mps, dt_s, cell_m), cell_m, offsets)

    def structure(self) -> np.ndarray:
        """The offsets as a boolean structuring element (odd square)."""
        n = int(np.abs(self.offsets).max())
        s = np.zeros((2 * n + 1, 2 * n + 1), dtype=bool)
        s[self.offsets[:, 0] + n, self.offsets[:, 1] + n] = True
        return s


def new_map(grid: Grid) -> np.ndarray:
    """A map of ``grid.shape`` where every cell is unknown (0.5)."""
    return np.full(grid.shape, UNKNOWN, dtype=MAP_DTYPE)


def _check_map(q: np.ndarray) -> None:
    if q.dtype != MAP_DTYPE or q.ndim != 2 or not q.flags.c_contiguous:
        raise ValueError("the map must be a 2-D C-contiguous float64 array")


def propagate(q: np.ndarray, prop: Propagation) -> None:
    """One time step of the unknown's spread, in place (eq. 14.2 / 14.5)."""
    _check_map(q)
    if prop.law == "A":
        _propagate_a(q, prop)
    else:
        kernels.law_b(q, prop.p_unit)  # law B (eq. 14.5), one compiled pass


def _propagate_a(q: np.ndarray, prop: Propagation) -> None:
    """Law A: every cell within R_sp of a 0.5 cell becomes 0.5."""
    from scipy import (
        ndimage,  # here: only law A needs it, and it costs 0.2 s at every process start
    )

    reached = ndimage.binary_dilation(q == UNKNOWN, structure=prop.structure())
    q[reached] = UNKNOWN  # eq. 14.2


def bayes_no_detection(
    q: np.ndarray, flat_cells: np.ndarray, alpha: float, beta: float
) -> None:
    """Bayes update after looking at ``flat_cells`` and seeing nothing.

    ``alpha = P(detect | target)``, ``beta = P(detect | no target)``:
    ``q+ = (1-alpha) q / ((1-alpha) q + (1-beta)(1-q))``, i.e. the log-odds
    grow by ``ln((1-alpha)/(1-beta))``. With alpha=1, beta=0 a seen cell
    becomes exactly 0.

    The 0/0 case (q=1 with alpha=1, q=0 with beta=1, or alpha=beta=1): the
    observation contradicts the prior, and the cell is set to 0.5 (unknown).
    ``flat_cells`` are indices into ``q.ravel()``; a cell listed twice is
    updated once.
    """
    _check_map(q)
    kernels.bayes_no_detection(q, np.asarray(flat_cells, dtype=np.intp), alpha, beta)


G_RIM = math.exp(-4.5)  # the Gaussian at 3 sigma


def imprint(
    q: np.ndarray, grid: Grid, centre_xy: tuple[float, float], sigma_m: float
) -> None:
    """Overwrite cells within 3 sigma of a track estimate with its Gaussian
    rescaled to [0.5, 1] (1 at the estimate, 0.5 at the 3-sigma rim)."""
    _check_map(q)
    apply_imprint(q, imprint_values(grid, centre_xy, sigma_m))


Imprint = tuple[slice, slice, np.ndarray, np.ndarray]  # rows, columns, values, where to write


def imprint_values(grid: Grid, centre_xy: tuple[float, float], sigma_m: float) -> Imprint:
    """What :func:`imprint` writes: the window, its values and the mask of the
    cells within 3 sigma (a pure function of its arguments, so it can be kept)."""
    if not sigma_m > 0.0:
        raise ValueError("sigma_m must be positive")
    radius = 3.0 * sigma_m
    sy, sx = grid.window(centre_xy, radius)
    # clip(0.5 + 0.5 (g - g_rim) / (1 - g_rim), 0.5, 1), g = exp(-d2 / (2 sigma^2)), d2 the
    # squared distance of a cell centre: numpy's operations in numpy's order, exp numpy's own
    cy, cx = grid.centres_y[sy], grid.centres_x[sx]
    v, inside = np.empty((cy.size, cx.size)), np.empty((cy.size, cx.size), dtype=bool)
    kernels.imprint_exponent(cy, cx, float(centre_xy[1]), float(centre_xy[0]), radius * radius,
                             2.0 * sigma_m * sigma_m, v, inside)
    np.exp(v, out=v)
    kernels.imprint_rescale(v, G_RIM)
    v.setflags(write=False)
    inside.setflags(write=False)
    return sy, sx, v, inside


def apply_imprint(q: np.ndarray, values: Imprint) -> None:
    """Write an :func:`imprint_values` into the map (``q`` unchecked)."""
    sy, sx, v, inside = values
    np.copyto(q[sy, sx], v, where=inside)
