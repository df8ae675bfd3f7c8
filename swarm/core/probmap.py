"""The probability map (chapter section 14.3).

Each cell holds ``q = P(target in cell)`` in ``[0, 1]``; ``0.5`` means
"unknown". Between observations the unknown spreads (the target may have
moved) by one of two laws chosen from ``R_sp = V_max * Ts`` and the cell side
``l``; an observation that sees no target lowers ``q`` by Bayes' rule; a
confirmed track overwrites the cells around its estimate.

All map functions work IN PLACE on a C-contiguous float64 array of shape
``grid.shape`` and return None; the caller copies when it needs to keep a
state. :func:`propagate` is the hot path: it works in blocks of rows so its
temporaries stay in cache, and never loops over cells in Python. A direct
cell-by-cell transcription lives in :mod:`swarm.core.probmap_reference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .grid import Grid

UNKNOWN = 0.5
# Relative slack on R_sp when comparing it with cell distances, so that
# V_max * Ts rounding (e.g. 2.9999999999999996 for 3) does not drop a ring.
REL_TOL = 1e-9
# Cells per block of rows in law B: 32768 float64 = 256 KiB, fits L2.
BLOCK_CELLS = 32768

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


class Scratch:
    """Reusable work buffers for :func:`propagate`, keyed by block shape.

    Owned by the caller (never module state). Every buffer cell that is read
    is written first in the same call (the separator column is re-cleared),
    so results do not depend on whether a scratch is passed or what it held.
    """

    def __init__(self) -> None:
        self._bufs: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

    def get(self, rows: int, nx: int) -> tuple[np.ndarray, ...]:
        """Buffers for blocks of ``rows`` rows: "== 0.5" with a halo row above
        and below and a False separator column (rows + 2, nx + 1), the
        dilated mask (rows, nx + 1), the step (rows, nx), and the carried row."""
        key = (rows, nx)
        if key not in self._bufs:
            self._bufs[key] = (
                np.zeros((rows + 2, nx + 1), dtype=bool),
                np.empty((rows, nx + 1), dtype=bool),
                np.empty((rows, nx), dtype=np.float64),
                np.empty(nx, dtype=bool),
            )
        return self._bufs[key]


def new_map(grid: Grid) -> np.ndarray:
    """A map of ``grid.shape`` where every cell is unknown (0.5)."""
    return np.full(grid.shape, UNKNOWN, dtype=np.float64)


def _check_map(q: np.ndarray) -> None:
    if q.dtype != np.float64 or q.ndim != 2 or not q.flags.c_contiguous:
        raise ValueError("the map must be a 2-D C-contiguous float64 array")


def propagate(q: np.ndarray, prop: Propagation, scratch: Scratch | None = None) -> None:
    """One time step of the unknown's spread, in place (eq. 14.2 / 14.5)."""
    _check_map(q)
    if prop.law == "A":
        _propagate_a(q, prop)
    else:
        _propagate_b(q, prop.p_unit, scratch if scratch is not None else Scratch())


def _propagate_a(q: np.ndarray, prop: Propagation) -> None:
    """Law A: every cell within R_sp of a 0.5 cell becomes 0.5."""
    reached = ndimage.binary_dilation(q == UNKNOWN, structure=prop.structure())
    q[reached] = UNKNOWN  # eq. 14.2


def _cross_mask(eq_flat: np.ndarray, w: int, mask_flat: np.ndarray) -> None:
    """Dilate "== 0.5" by the 5-cell cross on the flattened separator layout.

    Row i of the block is row i + 1 of the eq buffer, of width ``w = nx + 1``;
    the separator column (always False) stops the left/right shifts from
    wrapping onto the next row, so all four shifts are contiguous 1-D ORs.
    """
    k = mask_flat.size
    np.logical_or(eq_flat[w : w + k], eq_flat[:k], out=mask_flat)  # self, up
    np.logical_or(mask_flat, eq_flat[2 * w : 2 * w + k], out=mask_flat)  # down
    np.logical_or(mask_flat, eq_flat[w - 1 : w - 1 + k], out=mask_flat)  # left
    np.logical_or(mask_flat, eq_flat[w + 1 : w + 1 + k], out=mask_flat)  # right


def _propagate_b(q: np.ndarray, p: float, scratch: Scratch) -> None:
    """Law B, block by block; equals ``where(D, q + clip(0.5 - q, -P, P), q)``
    where D is the "== 0.5" mask dilated by the cross, taken before the step.

    The halo row above a block has already been updated, so its "== 0.5" row
    is carried over from the previous block (computed before the update).
    """
    ny, nx = q.shape
    w = nx + 1
    rows = max(1, min(ny, BLOCK_CELLS // max(nx, 1)))
    eq_buf, mask_buf, tmp_buf, carry = scratch.get(rows, nx)
    eq_buf[:, nx] = False
    carry.fill(False)
    for r0 in range(0, ny, rows):
        r1 = min(r0 + rows, ny)
        n = r1 - r0
        qb, tmp, mask = q[r0:r1], tmp_buf[:n], mask_buf[:n]
        eq_buf[0, :nx] = carry
        np.equal(qb, UNKNOWN, out=eq_buf[1 : n + 1, :nx])
        if r1 < ny:
            np.equal(q[r1], UNKNOWN, out=eq_buf[n + 1, :nx])
        else:
            eq_buf[n + 1, :nx] = False
        carry[:] = eq_buf[n, :nx]
        eq_flat, mask_flat = eq_buf.reshape(-1), mask.reshape(-1)
        _cross_mask(eq_flat, w, mask_flat)
        # D and not 0.5: the cells that move (a 0.5 cell's step is 0 anyway)
        np.greater(mask_flat, eq_flat[w : w + mask_flat.size], out=mask_flat)
        mask[:, nx] = False  # the separator column is no cell
        if not mask_flat.any():
            continue
        np.subtract(UNKNOWN, qb, out=tmp)
        tmp.clip(-p, p, out=tmp)  # eq. 14.5: toward 0.5 by P_unit, never past
        np.multiply(tmp, mask[:, :nx], out=tmp)  # the other cells move by 0
        np.add(qb, tmp, out=qb)  # eq. 14.5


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
    flat = q.reshape(-1)
    idx = np.asarray(flat_cells, dtype=np.intp)
    v = flat[idx]
    num = (1.0 - alpha) * v  # section 14.3.2 (Bayes, no detection)
    den = num + (1.0 - beta) * (1.0 - v)
    ok = den != 0.0
    out = np.full_like(v, UNKNOWN)  # 0/0: contradiction -> unknown
    np.divide(num, den, out=out, where=ok)
    flat[idx] = out


def imprint(
    q: np.ndarray, grid: Grid, centre_xy: tuple[float, float], sigma_m: float
) -> None:
    """Overwrite cells within 3 sigma of a track estimate with its Gaussian
    rescaled to [0.5, 1] (1 at the estimate, 0.5 at the 3-sigma rim)."""
    _check_map(q)
    if not sigma_m > 0.0:
        raise ValueError("sigma_m must be positive")
    radius = 3.0 * sigma_m
    sy, sx = grid.window(centre_xy, radius)
    dx = grid.centres_x[sx] - centre_xy[0]
    dy = grid.centres_y[sy] - centre_xy[1]
    d2 = dy[:, None] ** 2 + dx[None, :] ** 2
    inside = d2 <= radius * radius
    g_rim = math.exp(-4.5)
    g = np.exp(-d2 / (2.0 * sigma_m * sigma_m))
    value = np.clip(0.5 + 0.5 * (g - g_rim) / (1.0 - g_rim), 0.5, 1.0)
    block = q[sy, sx]
    block[inside] = value[inside]


def entropy_bits(q: np.ndarray) -> float:
    """Mean binary entropy per cell, in bits (0 log 0 = 0)."""
    p = np.asarray(q, dtype=np.float64)
    r = 1.0 - p
    h = np.zeros_like(p)
    np.subtract(h, p * np.log2(p, out=np.zeros_like(p), where=p > 0.0), out=h)
    np.subtract(h, r * np.log2(r, out=np.zeros_like(r), where=r > 0.0), out=h)
    return float(h.mean())
