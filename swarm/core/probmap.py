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
from typing import NamedTuple

import numpy as np

from .grid import Grid

UNKNOWN = 0.5
# Relative slack on R_sp when comparing it with cell distances, so that
# V_max * Ts rounding (e.g. 2.9999999999999996 for 3) does not drop a ring.
REL_TOL = 1e-9
# Cells per block of rows in law B: 32768 float64 = 256 KiB, fits L2.
BLOCK_CELLS = 32768
# Law B updates the moving cells alone (fancy indexing) when at most one in
# SPARSE_SHARE of a block's cells moves, else whole rows (the same values).
SPARSE_SHARE = 16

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


class _Views(NamedTuple):
    """Views into one block's buffers, for blocks of n rows and nx columns.

    ``eq`` is (rows + 2, nx + 1): row i + 1 holds "== 0.5" of the block's row
    i, rows 0 and n + 1 are the halo rows, and column nx is a separator that
    stays False (no view writes it), so the four neighbour shifts of the
    flattened buffer are contiguous and never wrap onto the next row.
    """

    eq_top: np.ndarray  # halo row above (cells only)
    eq_mid: np.ndarray  # the block's rows (cells only)
    eq_bottom: np.ndarray  # halo row below (cells only)
    eq_last: np.ndarray  # the block's last row, to carry to the next block
    centre: np.ndarray  # flat shifts of eq aligned with mask_flat
    up: np.ndarray
    down: np.ndarray
    left: np.ndarray
    right: np.ndarray
    mask_flat: np.ndarray  # (n * (nx + 1),) the cells that move
    mask_sep: np.ndarray  # the mask's separator column
    mask_cells: np.ndarray  # (n, nx) view without the separator
    words_rev: np.ndarray  # mask_flat as uint64 words, reversed: finds the last row fast
    width: int  # nx + 1
    tmp: np.ndarray  # (n, nx) the step
    carry: np.ndarray  # (nx,) "== 0.5" of the row above, before its update


def _views(eq: np.ndarray, mask: np.ndarray, tmp: np.ndarray, carry: np.ndarray, n: int) -> _Views:
    """``mask`` is flat, (rows * (nx + 1)) rounded up to whole uint64 words."""
    nx = tmp.shape[1]
    w, k = nx + 1, n * (nx + 1)
    flat = eq.reshape(-1)
    mask_n = mask[:k].reshape(n, w)
    words_rev = mask[: -(-k // 8) * 8].view(np.uint64)[::-1]
    return _Views(
        eq[0, :nx], eq[1 : n + 1, :nx], eq[n + 1, :nx], eq[n, :nx],
        flat[w : w + k], flat[:k], flat[2 * w : 2 * w + k], flat[w - 1 : w - 1 + k], flat[w + 1 : w + 1 + k],
        mask[:k], mask_n[:, nx], mask_n[:, :nx], words_rev, w, tmp[:n], carry,
    )  # fmt: skip


class Scratch:
    """Reusable work buffers for :func:`propagate`, keyed by block shape.

    Owned by the caller or by a :class:`Propagation` (never module state).
    Every buffer cell whose value matters is written first in the same call,
    except the separator column, which is False from allocation and never
    written (stale bytes in the mask's last word can only widen the span of
    rows stepped, where the mask is False); so results do not depend on
    whether a scratch is passed or on what it held. Not for concurrent use.
    """

    def __init__(self) -> None:
        self._bufs: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self._views: dict[tuple[int, int, int], _Views] = {}

    def views(self, rows: int, nx: int, n: int) -> _Views:
        """Views for a block of ``n <= rows`` rows in buffers of ``rows`` rows."""
        key = (rows, nx, n)
        if key not in self._views:
            if (rows, nx) not in self._bufs:
                self._bufs[(rows, nx)] = (
                    np.zeros((rows + 2, nx + 1), dtype=bool),
                    np.zeros(-(-rows * (nx + 1) // 8) * 8, dtype=bool),
                    np.empty((rows, nx), dtype=np.float64),
                    np.empty(nx, dtype=bool),
                )
            self._views[key] = _views(*self._bufs[(rows, nx)], n)
        return self._views[key]


@dataclass(frozen=True)
class Propagation:
    """The spreading law of a mission, precomputed.

    ``law`` is ``"A"`` when ``R_sp >= l`` (up to :data:`REL_TOL`), else
    ``"B"``. ``offsets`` are the (row, column) cell offsets reached in one
    step: the law-A disk, or law B's 5-cell cross. ``scratch`` holds the
    work buffers :func:`propagate` uses when it is given none (so one
    Propagation must not be stepped from two threads at once).
    """

    law: str
    r_sp_m: float
    p_unit: float
    cell_m: float
    offsets: np.ndarray = field(compare=False, repr=False)
    scratch: Scratch = field(default_factory=Scratch, compare=False, repr=False)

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
        _propagate_b(q, prop.p_unit, scratch if scratch is not None else prop.scratch)


def _propagate_a(q: np.ndarray, prop: Propagation) -> None:
    """Law A: every cell within R_sp of a 0.5 cell becomes 0.5."""
    from scipy import ndimage  # here: only law A needs it, and it costs 0.2 s at every process start

    reached = ndimage.binary_dilation(q == UNKNOWN, structure=prop.structure())
    q[reached] = UNKNOWN  # eq. 14.2


def _moving_rows(v: _Views) -> tuple[int, int]:
    """First and one-past-last block rows holding a moving cell ((0, 0) if
    none); the last is found on 8-cell words, so the span may be a row wide."""
    first = int(v.mask_flat.argmax())
    if not v.mask_flat[first]:
        return 0, 0
    last = v.words_rev.size - 1 - int((v.words_rev != 0).argmax())
    return first // v.width, (8 * last + 7) // v.width + 1


def _step_block(qb: np.ndarray, v: _Views, p: float) -> None:
    """Law B on one block whose "== 0.5" rows (with halos) are in ``v``."""
    m = v.mask_flat
    np.logical_or(v.centre, v.up, out=m)  # the 5-cell cross: within l
    np.logical_or(m, v.down, out=m)
    np.logical_or(m, v.left, out=m)
    np.logical_or(m, v.right, out=m)
    np.greater(m, v.centre, out=m)  # and not 0.5 itself: the cells that move
    v.mask_sep.fill(False)
    moving = np.count_nonzero(m)
    if moving == 0:
        return
    if moving * SPARSE_SHARE <= m.size:  # few move (a thin frontier): those alone, the same values
        at = m.nonzero()[0]  # (np.flatnonzero without its wrapper: m is flat)
        at -= at // v.width  # (nx + 1)-wide rows of the mask -> the block's cells
        flat = qb.reshape(-1)  # a view: qb is C-contiguous rows
        old = flat[at]
        step = np.subtract(UNKNOWN, old)
        np.minimum(np.maximum(step, -p, out=step), p, out=step)  # eq. 14.5
        flat[at] = np.add(old, step, out=step)
        return
    r0, r1 = _moving_rows(v)
    if r0 >= r1:
        return
    qs, step = qb[r0:r1], v.tmp[r0:r1]
    np.subtract(UNKNOWN, qs, out=step)
    # eq. 14.5: toward 0.5 by P_unit, never past (np.clip's values, without its Python-level wrapper)
    np.minimum(np.maximum(step, -p, out=step), p, out=step)
    np.multiply(step, v.mask_cells[r0:r1], out=step)  # the other cells move by 0
    np.add(qs, step, out=qs)  # eq. 14.5


def _propagate_b(q: np.ndarray, p: float, scratch: Scratch) -> None:
    """Law B, block by block; equals ``where(D, q + clip(0.5 - q, -P, P), q)``
    where D is the "== 0.5" mask dilated by the cross, taken before the step
    (a 0.5 cell is in D and its step is 0, so only D minus the 0.5 cells is
    touched). The halo row above a block has already been updated, so its
    "== 0.5" row is carried over from the previous block."""
    ny, nx = q.shape
    rows = max(1, min(ny, BLOCK_CELLS // max(nx, 1)))
    full = scratch.views(rows, nx, rows)
    for r0 in range(0, ny, rows):
        r1 = min(r0 + rows, ny)
        v = full if r1 - r0 == rows else scratch.views(rows, nx, r1 - r0)
        qb = q if r1 - r0 == ny else q[r0:r1]
        if r0 == 0:
            v.eq_top.fill(False)
        else:
            np.copyto(v.eq_top, v.carry)
        np.equal(qb, UNKNOWN, out=v.eq_mid)
        if r1 < ny:
            np.equal(q[r1], UNKNOWN, out=v.eq_bottom)
            np.copyto(v.carry, v.eq_last)
        else:
            v.eq_bottom.fill(False)
        _step_block(qb, v, p)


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
    if alpha == 1.0 and beta == 0.0:  # the chapter's sensor: 0 / (1 - q) is exactly 0, and 0 / 0 -> 0.5
        flat[idx] = np.where(v == 1.0, UNKNOWN, 0.0)
        return
    num = (1.0 - alpha) * v  # section 14.3.2 (Bayes, no detection)
    den = num + (1.0 - beta) * (1.0 - v)
    ok = den != 0.0
    out = np.full_like(v, UNKNOWN)  # 0/0: contradiction -> unknown
    np.divide(num, den, out=out, where=ok)
    flat[idx] = out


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
    dx = grid.centres_x[sx] - centre_xy[0]
    dy = grid.centres_y[sy] - centre_xy[1]
    d2 = np.add.outer(dy * dy, dx * dx)  # dy[:, None] ** 2 + dx[None, :] ** 2 (numpy squares as x * x)
    inside = d2 <= radius * radius
    # in place, operation for operation: clip(0.5 + 0.5 (g - g_rim) / (1 - g_rim), 0.5, 1),
    # g = exp(-d2 / (2 sigma^2))
    v = np.negative(d2)
    v /= 2.0 * sigma_m * sigma_m
    np.exp(v, out=v)
    v -= G_RIM
    v *= 0.5
    v /= 1.0 - G_RIM
    v += 0.5
    np.maximum(v, 0.5, out=v)  # the clip, without np.clip's Python-level wrapper: the same values
    np.minimum(v, 1.0, out=v)
    v.setflags(write=False)
    inside.setflags(write=False)
    return sy, sx, v, inside


def apply_imprint(q: np.ndarray, values: Imprint) -> None:
    """Write an :func:`imprint_values` into the map (``q`` unchecked)."""
    sy, sx, v, inside = values
    np.copyto(q[sy, sx], v, where=inside)
