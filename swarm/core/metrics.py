"""Performance measures (PAPER.md section 9): multi-target errors and maps.

* OSPA, Schuhmacher, Vo & Vo, IEEE Trans. Signal Process. 56(8), 2008: for
  ``m <= n`` points,
  ``( (1/n) (min_pi sum_i min(d(x_i, y_pi(i)), c)^p + c^p (n - m)) )^(1/p)``,
  0 when both sets are empty and ``c`` when exactly one is.
* GOSPA, Rahmathullah, Garcia-Fernandez & Svensson, FUSION 2017 (the
  definition): for ``m <= n``,
  ``( min_pi sum_i min(d, c)^p + (c^p / alpha) (n - m) )^(1/p)``.
  With ``alpha = 2`` it equals the paper's assignment form
  ``( sum_assigned d^p + (c^p / 2) (#missed + #false) )^(1/p)``, since a pair at
  ``d >= c`` costs ``c^p``, the same as one miss plus one false estimate.
* Map entropy: the mean binary entropy of the cells, in bits.
* Map disagreement: the mean absolute difference of two maps.

Point sets are arrays of shape (k, 2) in metres; k may be 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.special import xlogy

from swarm.core.lsap import linear_sum_assignment


def _points(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=float).reshape(-1, 2)


def _clipped_cost(x: np.ndarray, y: np.ndarray, cutoff_m: float, p: float) -> float:
    """min over assignments of sum min(d, c)^p, pairing min(m, n) points."""
    d = np.linalg.norm(x[:, None, :] - y[None, :, :], axis=2)
    cost = np.minimum(d, cutoff_m) ** p
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum())


def ospa(
    estimates: np.ndarray, truth: np.ndarray, cutoff_m: float = 100.0, p: float = 2.0
) -> float:
    """OSPA distance in metres between two finite point sets (Schuhmacher 2008)."""
    x, y = _points(estimates), _points(truth)
    m, n = len(x), len(y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return float(cutoff_m)
    total = _clipped_cost(x, y, cutoff_m, p) + cutoff_m**p * abs(m - n)
    return float((total / max(m, n)) ** (1.0 / p))


def gospa(
    estimates: np.ndarray,
    truth: np.ndarray,
    cutoff_m: float = 100.0,
    p: float = 2.0,
    alpha: float = 2.0,
) -> float:
    """GOSPA distance in metres (Rahmathullah et al. 2017), 0 < alpha <= 2."""
    if not 0.0 < alpha <= 2.0:
        raise ValueError(f"GOSPA needs 0 < alpha <= 2, got {alpha}")
    x, y = _points(estimates), _points(truth)
    m, n = len(x), len(y)
    paired = _clipped_cost(x, y, cutoff_m, p) if m and n else 0.0
    total = paired + cutoff_m**p / alpha * abs(m - n)
    return float(total ** (1.0 / p))


def binary_entropy_bits(q: np.ndarray) -> float:
    """Mean over cells of -q log2 q - (1 - q) log2 (1 - q), with 0 log 0 = 0.
    An empty map has entropy 0. Cells at exactly 0.5 (most of a map, most
    of the time) count 1 bit each without a logarithm."""
    q = np.asarray(q, dtype=float).ravel()
    if q.size == 0:
        return 0.0
    other = q[q != 0.5]
    if np.any((other < 0.0) | (other > 1.0)) or np.any(np.isnan(other)):
        raise ValueError("cell probabilities must lie in [0, 1]")
    h_nats = -(xlogy(other, other) + xlogy(1.0 - other, 1.0 - other))
    return float((q.size - other.size + h_nats.sum() / np.log(2.0)) / q.size)


def mean_abs_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over cells of |a - b|; the two maps must have the same shape."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    _same_shape(a.shape, [b])
    if a.size == 0:
        return 0.0
    return float(np.mean(np.abs(a - b)))


ROWS_BYTES = 1 << 25  # the scratch of one pass of mean_abs_differences (32 MiB): big maps go a few at a time


def mean_abs_differences(a: np.ndarray, maps: Sequence[np.ndarray]) -> np.ndarray:
    """``mean_abs_difference(a, b)`` for each b in ``maps``, the same bits
    (each row's mean is numpy's pairwise sum of that row, as for one pair),
    in one array pass per ``ROWS_BYTES`` of maps instead of a call per pair:
    a swarm's pairwise disagreement is n (n - 1) / 2 of them every metric step."""
    a = np.asarray(a, dtype=float)
    _same_shape(a.shape, maps)
    if not maps or a.size == 0:
        return np.zeros(len(maps))
    flat, per = a.ravel(), max(1, ROWS_BYTES // (8 * a.size))
    out = []
    for i in range(0, len(maps), per):
        rows = np.stack([np.asarray(b, dtype=float).ravel() for b in maps[i : i + per]])
        out.append(_row_means(rows, rows, flat))
    return np.concatenate(out)


def _same_shape(shape: tuple[int, ...], maps: Sequence[np.ndarray]) -> None:
    for b in maps:
        if np.shape(b) != shape:
            raise ValueError(f"shapes differ: {shape} vs {np.shape(b)}")


def _row_means(rows: np.ndarray, out: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Per row, the mean of |row - flat| (``out`` the scratch, may be ``rows``):
    numpy's pairwise sum of each row, the bits of :func:`mean_abs_difference`."""
    np.subtract(rows, flat, out=out)
    means: np.ndarray = np.abs(out, out=out).mean(axis=1)
    return means


def pairwise_mean_abs_differences(maps: Sequence[np.ndarray]) -> np.ndarray:
    """``mean_abs_difference`` of every pair i < j of ``maps``, in the order
    (0, 1), (0, 2) .. (1, 2) .., the same bits: the maps stacked once, each
    one's differences to those after it one pass into a scratch array (when
    the stack and the scratch fit in ``ROWS_BYTES``, else map by map)."""
    n = len(maps)
    if n < 2:
        return np.zeros(0)
    shape = np.shape(maps[0])
    _same_shape(shape, maps)
    cells = int(np.prod(shape))
    if 16 * n * cells > ROWS_BYTES:
        return np.concatenate([mean_abs_differences(maps[i], maps[i + 1 :]) for i in range(n - 1)])
    stack = np.stack([np.asarray(q, dtype=float).ravel() for q in maps])
    scratch = np.empty((n - 1, cells))
    out = [_row_means(stack[i + 1 :], scratch[: n - 1 - i], stack[i]) for i in range(n - 1)]
    return np.concatenate(out)
