"""The map's hot loops: one compiled call each, or numpy giving the same bits.

Theory of operation. A fold step is a handful of small array operations
(propagation, a Bayes update per record, a track imprint). In numpy each is
several calls of a microsecond or so of overhead before any work, and the
late-record replay of ``swarm bench`` spent most of its map time there. So
each is one call into a small C extension (``_kernels.c``, built by ``pip
install`` where a C compiler is found; the build is optional). The C does
plain IEEE double arithmetic, the same operations on the same operands in
the same order as the numpy below, with no fused multiply-add
(``-ffp-contract=off``), so it gives the same bits: ``tests/test_kernels.py``
checks the two against each other and the cell-by-cell transcriptions of
:mod:`swarm.bench.transcription`. ``exp`` stays numpy's in both (numpy's
SIMD ``exp`` and libm's differ in the last bit), so the imprint is two
kernels around one ``np.exp``. The goal vector's reductions
(:func:`segment_sums`) are one more: numpy's pairwise summation of each
segment's samples, reproduced in C (its blocks of eight, its halving), and
the points' sums one after the other, as numpy reduces a ``(points, 2)``
array.

Without the extension (no compiler at install), the numpy versions run: the
same results, slower. ``COMPILED`` says which is in use. An editable install
builds the extension into the source tree: after editing ``_kernels.c``, run
``pip install -e .`` again (the tests compare the two, so a stale build
fails them).
"""

from __future__ import annotations

import numpy as np

from swarm.core.grid import cell_indices

try:
    from swarm.core import _kernels as _kernels  # "as": kalman takes its Kalman steps from here too
except ImportError:  # built without a C compiler: numpy, the same bits
    _kernels = None  # type: ignore[assignment]

COMPILED = _kernels is not None


def _law_b(q: np.ndarray, p: float) -> None:
    """Law B in place (eq. 14.5): every cell that is not 0.5 with a 0.5 cell
    in its cross, taken before the step, moves toward 0.5 by at most ``p``."""
    eq = q == 0.5
    pad = np.pad(eq, 1)
    near = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
    step = np.minimum(np.maximum(np.subtract(0.5, q), -p), p)
    np.add(q, step, out=q, where=near & ~eq)  # eq. 14.5


def _bayes_no_detection(flat: np.ndarray, idx: np.ndarray, alpha: float, beta: float) -> None:
    """Bayes after seeing nothing over the cells ``idx`` of the map (section
    14.3.2); every value is read before any is written."""
    flat = flat.reshape(-1)
    v = flat[idx]
    if alpha == 1.0 and beta == 0.0:  # the chapter's sensor: 0 / (1 - q) is exactly 0, and 0 / 0 -> 0.5
        flat[idx] = np.where(v == 1.0, 0.5, 0.0)
        return
    num = (1.0 - alpha) * v
    den = num + (1.0 - beta) * (1.0 - v)
    out = np.full_like(v, 0.5)  # 0/0: contradiction -> unknown
    np.divide(num, den, out=out, where=den != 0.0)
    flat[idx] = out


def _imprint_exponent(cy: np.ndarray, cx: np.ndarray, y0: float, x0: float, r2: float, two_s2: float,
                      v: np.ndarray, inside: np.ndarray) -> None:
    """Over the window of cell centres ``cy`` x ``cx`` around (x0, y0):
    ``v = -d^2 / two_s2`` and ``inside = d^2 <= r2``."""
    dy, dx = cy - y0, cx - x0
    d2 = np.add.outer(dy * dy, dx * dx)
    np.less_equal(d2, r2, out=inside)
    np.divide(np.negative(d2), two_s2, out=v)


def _imprint_rescale(g: np.ndarray, g_rim: float) -> None:
    """In place: clip(0.5 + 0.5 (g - g_rim) / (1 - g_rim), 0.5, 1)."""
    g -= g_rim
    g *= 0.5
    g /= 1.0 - g_rim
    g += 0.5
    np.maximum(g, 0.5, out=g)
    np.minimum(g, 1.0, out=g)


def footprint_terms(coef: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera's seen test (``swarm.core.camera``) split as ``L(dx) <=
    R(dy)``, one row per condition: the four faces, ``-A dx <= B dy + C``,
    and the range, ``dx^2 <= g^2 - dy^2`` (g the ground radius), whose
    factors are 1 and -1 on dx^2 and dy^2; ``coef`` holds the factors,
    shape (3, 5, 1). Shapes (5, len(dx)) and (5, len(dy)). Compared
    elementwise (``camera.seen``) or as an outer comparison (the
    footprint's window), the float operations are the same, so both give
    the same bits."""
    lhs = np.empty((5, dx.size))
    np.multiply(coef[0, :4], dx, out=lhs[:4])
    np.multiply(dx, dx, out=lhs[4])  # times coef[0, 4] = 1
    rhs = np.empty((5, dy.size))
    np.multiply(coef[1, :4], dy, out=rhs[:4])
    np.multiply(dy, dy, out=rhs[4])
    np.multiply(rhs[4], coef[1, 4], out=rhs[4])
    np.add(rhs, coef[2], out=rhs)
    return lhs, rhs


def _footprint_window(coef: np.ndarray, dx: np.ndarray, dy: np.ndarray, base: int, nx: int, out: np.ndarray) -> int:
    """The window cells (``dy`` rows x ``dx`` columns of offsets from the
    camera) that pass every test of :func:`footprint_terms`: their flat
    indices ``base + iy * nx + ix``, sorted, into ``out``; returns how many."""
    lhs, rhs = footprint_terms(coef, dx, dy)
    iy, ix = np.logical_and.reduce(lhs[:, None, :] <= rhs[:, :, None], axis=0).nonzero()
    n = int(iy.size)
    out[:n] = base + iy * nx + ix
    return n


def _footprint_cells_compiled(pose6: tuple[float, float, float, float, float, float], fov_rad: float, range_m: float,
                              radius_m: float, cell_m: float, centres_x: np.ndarray, centres_y: np.ndarray) -> np.ndarray:
    """``camera.footprint_cells`` in one compiled call (``_kernels.footprint_cells``: the same
    window, coefficients and tests, the same float operations): pose6 is the camera's x, y, h,
    heading, pan and tilt (``footprint_cells_compiled``: this where the extension is built, else None)."""
    side = int(2.0 * radius_m / cell_m) + 3  # a window's cells a side, at most
    out = np.empty(min(side, centres_x.size) * min(side, centres_y.size), dtype=np.intp)
    n = _kernels.footprint_cells(*pose6, fov_rad, range_m, radius_m, cell_m, centres_x, centres_y, out)
    if n < 0:
        raise ValueError(f"footprint_cells: a window of more than {out.size} cells")
    return out[:n].copy()


def footprint_indices(coef: np.ndarray, dx: np.ndarray, dy: np.ndarray, base: int, nx: int) -> np.ndarray:
    """:func:`footprint_window`'s indices as a new intp array."""
    out = np.empty(dx.size * dy.size, dtype=np.intp)
    return out[: footprint_window(coef, dx, dy, base, nx, out)].copy()


def _segment_sums(world: np.ndarray, q: np.ndarray, mask: np.ndarray | None, cell_m: float, size_x: float,
                  size_y: float, scores: np.ndarray, sums: np.ndarray) -> None:
    """Per segment of ``world`` (segments x points x (x, y), metres), into
    ``scores`` the sum over its points of the map (times ``mask`` if given)
    at each point on the map, 0 off it; into ``sums`` (segments x 2) the sums
    of its points' x and y: the reductions of ``guidance.goal_vector``."""
    x, y = world[..., 0], world[..., 1]
    on_map = (x >= 0) & (y >= 0) & (x < size_x) & (y < size_y)
    iy, ix = cell_indices(x, y, cell_m, q.shape[1], q.shape[0])
    flat = iy * q.shape[1] + ix  # one flat index: the same cells as q[iy, ix]
    sampled = q.take(flat) if mask is None else q.take(flat) * mask.take(flat)
    np.add.reduce(np.where(on_map, sampled, 0.0), axis=1, out=scores)
    for s in range(len(world)):  # (one segment at a time: the order of a (points, 2) reduction)
        np.add.reduce(world[s], axis=0, out=sums[s])


NUMPY = {"law_b": _law_b, "bayes_no_detection": _bayes_no_detection,
         "imprint_exponent": _imprint_exponent, "imprint_rescale": _imprint_rescale,
         "footprint_window": _footprint_window, "segment_sums": _segment_sums}  # for the tests
law_b = _kernels.law_b if _kernels is not None else _law_b
bayes_no_detection = _kernels.bayes_no_detection if _kernels is not None else _bayes_no_detection
imprint_exponent = _kernels.imprint_exponent if _kernels is not None else _imprint_exponent
imprint_rescale = _kernels.imprint_rescale if _kernels is not None else _imprint_rescale
footprint_window = _kernels.footprint_window if _kernels is not None else _footprint_window
footprint_cells_compiled = _footprint_cells_compiled if _kernels is not None else None
SEGMENT_POINTS_C = 8192  # the C's bound: numpy reduces a longer row in chunks of its buffer, another order


def segment_sums(world: np.ndarray, q: np.ndarray, mask: np.ndarray | None, cell_m: float, size_x: float,
                 size_y: float, scores: np.ndarray, sums: np.ndarray) -> None:
    """:func:`_segment_sums`, in C where it is built and the segments have at most ``SEGMENT_POINTS_C`` points."""
    if _kernels is not None and world.shape[1] <= SEGMENT_POINTS_C:
        _kernels.segment_sums(world, q, mask, cell_m, size_x, size_y, scores, sums)
    else:
        _segment_sums(world, q, mask, cell_m, size_x, size_y, scores, sums)
