"""The probability map (chapter section 14.3): spreading laws, Bayes update,
track imprint, entropy; the vectorised code against the transcription."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.bench.transcription import transcription_bayes, transcription_propagate
from swarm.core.grid import Grid
from swarm.core.metrics import binary_entropy_bits as entropy_bits
from swarm.core.probmap import (
    Propagation,
    bayes_no_detection,
    imprint,
    new_map,
    p_unit,
    propagate,
)

CHAPTER = Propagation.for_mission(10.0, 0.3, 20.0)  # V_max, Ts, l of section 14.5


def _field(shape: tuple[int, int], value: float, centre: float = 0.5) -> np.ndarray:
    """A map of ``value`` with one cell at the middle holding ``centre``."""
    q = np.full(shape, value)
    q[shape[0] // 2, shape[1] // 2] = centre
    return q


def _random_map(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Random values in [0, 1] with many exact 0.5 cells, and some 0 and 1."""
    q = rng.random(shape)
    u = rng.random(shape)
    q[u < 0.3] = 0.5
    q[(u >= 0.3) & (u < 0.35)] = 0.0
    q[(u >= 0.35) & (u < 0.4)] = 1.0
    near = (u >= 0.4) & (u < 0.45)  # within P_unit of 0.5, on either side
    q[near] = 0.5 + 0.03 * rng.choice([-1.0, 1.0], size=int(near.sum()))
    return q


# --- choice of law and P_unit ----------------------------------------------


def test_chapter_p_unit_and_law_b() -> None:
    assert p_unit(10.0, 0.3, 20.0) == 0.075  # eq. 14.4 corrected: 0.5 * 3 / 20
    assert CHAPTER.law == "B"
    assert CHAPTER.p_unit == 0.075
    assert CHAPTER.r_sp_m == pytest.approx(3.0)
    assert sorted(map(tuple, CHAPTER.offsets.tolist())) == [(-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)]


@pytest.mark.parametrize(
    "v_max, dt, cell, law",
    [
        (10.0, 0.3, 20.0, "B"),  # R_sp = 3 < 20
        (19.9, 1.0, 20.0, "B"),  # just below l
        (20.0, 1.0, 20.0, "A"),  # R_sp == l
        (10.0, 2.0, 20.0, "A"),  # R_sp == l from a product
        (50.0, 1.0, 20.0, "A"),
    ],
)
def test_law_is_chosen_from_r_sp_and_l(v_max: float, dt: float, cell: float, law: str) -> None:
    assert Propagation.for_mission(v_max, dt, cell).law == law


# --- law A -------------------------------------------------------------------

# Hand counts of integer offsets with di^2 + dj^2 <= (R_sp / l)^2:
#   r = 1   : centre + 4 edge                          = 5
#   r = 1.5 : + 4 diagonals (d^2 = 2)                  = 9
#   r = 2.5 : + 4 at (2, 0) (4) + 8 at (2, 1) (5)      = 21
#   r = 3   : + 4 at (2, 2) (8) + 4 at (3, 0) (9)      = 29
@pytest.mark.parametrize("r_cells, count", [(1.0, 5), (1.5, 9), (2.5, 21), (3.0, 29)])
def test_law_a_spreads_over_exactly_the_disk(r_cells: float, count: int) -> None:
    prop = Propagation.for_mission(r_cells * 20.0, 1.0, 20.0)
    assert prop.law == "A"
    q = _field((15, 17), 0.0)
    propagate(q, prop)
    assert int((q == 0.5).sum()) == count
    assert set(np.unique(q)) <= {0.0, 0.5}
    iy, ix = np.nonzero(q == 0.5)
    d2 = (iy - 7) ** 2 + (ix - 8) ** 2
    assert d2.max() <= r_cells**2
    assert len(prop.offsets) == count


def test_law_a_sets_unknown_over_any_value_and_keeps_far_cells() -> None:
    prop = Propagation.for_mission(50.0, 1.0, 20.0)  # 2.5 cells
    q = _field((11, 11), 0.9)
    propagate(q, prop)
    # (R_sp / l)^2 = 6.25; the 0.5 cell is (5, 5)
    assert q[5, 7] == q[6, 7] == q[7, 6] == q[6, 6] == 0.5  # d^2 = 4, 5, 5, 2
    assert q[5, 8] == q[8, 5] == q[7, 7] == 0.9  # d^2 = 9, 9, 8


# --- law B -------------------------------------------------------------------


def test_law_b_reaches_exactly_the_four_edge_neighbours() -> None:
    q = _field((9, 9), 0.0)
    propagate(q, CHAPTER)
    assert q[4, 4] == 0.5
    for iy, ix in [(3, 4), (5, 4), (4, 3), (4, 5)]:
        assert q[iy, ix] == 0.075
    assert q[3, 3] == q[3, 5] == q[5, 3] == q[5, 5] == 0.0
    assert int((q != 0.0).sum()) == 5


@pytest.mark.parametrize(
    "value, expected",
    [
        (0.46, 0.5),  # within P_unit of 0.5: lands exactly on it, no overshoot
        (0.54, 0.5),
        (0.9, 0.825),  # 0.9 - 0.075
        (0.0, 0.075),
        (1.0, 0.925),
        (0.5, 0.5),
    ],
)
def test_law_b_moves_by_p_unit_and_never_past(value: float, expected: float) -> None:
    q = np.full((3, 4), value)
    q[1, 1] = 0.5
    propagate(q, CHAPTER)
    assert q[1, 2] == pytest.approx(expected, abs=1e-15)
    assert (q[1, 2] - 0.5) * (value - 0.5) >= 0.0  # same side of 0.5 (or on it)
    assert q[1, 1] == 0.5


def test_law_b_repeated_steps_converge_to_unknown() -> None:
    q = _field((5, 5), 0.0)
    for _ in range(7):  # 7 * 0.075 > 0.5
        propagate(q, CHAPTER)
    assert q[2, 3] == 0.5 and q[1, 2] == 0.5


def test_cells_without_unknown_nearby_do_not_move() -> None:
    q = np.full((6, 6), 0.2)
    propagate(q, CHAPTER)
    assert np.all(q == 0.2)


# --- vectorised == transcription ----------------------------------------------

_WIDE = 512  # wide maps, as the old blocked law B had them (64 rows a block)
SHAPES = [(1, 1), (1, 7), (7, 1), (2, 3), (76, 128), (65, _WIDE), (64, _WIDE), (131, _WIDE + 3), (200, 97)]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("law_args", [(10.0, 0.3, 20.0), (30.0, 1.0, 20.0), (50.0, 1.0, 20.0)])
def test_propagate_matches_transcription_bit_for_bit(
    shape: tuple[int, int], law_args: tuple[float, float, float]
) -> None:
    prop = Propagation.for_mission(*law_args)
    rng = np.random.default_rng([shape[0], shape[1], int(law_args[0])])
    q = _random_map(rng, shape)
    oracle = np.array(transcription_propagate(q.tolist(), prop))
    propagate(q, prop)
    assert q.tobytes() == oracle.tobytes()


def _where_formula(q: np.ndarray, p: float) -> np.ndarray:
    """The straightforward law B: ``where(D, q + clip(0.5 - q, -P, P), q)``."""
    eq = q == 0.5
    d = eq.copy()
    d[1:] |= eq[:-1]
    d[:-1] |= eq[1:]
    d[:, 1:] |= eq[:, :-1]
    d[:, :-1] |= eq[:, 1:]
    return np.where(d, q + np.clip(0.5 - q, -p, p), q)


def _sparse_map(shape: tuple[int, int], spots: list[tuple[int, int]], base: float, spot: float) -> np.ndarray:
    q = np.full(shape, base)
    for iy, ix in spots:
        q[iy % shape[0], ix % shape[1]] = spot
    return q


_ROWS = 64  # rows per block of the old blocked law B at width _WIDE
SPARSE = [
    # (shape, spots): a few odd cells; negative indices count from the end
    ((76, 128), [(0, 0)]),
    ((76, 128), [(-1, -1)]),
    ((76, 128), [(0, -1), (-1, 0)]),
    ((76, 128), [(37, 64), (38, 64)]),
    ((3 * _ROWS + 5, _WIDE), [(_ROWS - 1, 5)]),  # last row of a block: the halo below
    ((3 * _ROWS + 5, _WIDE), [(_ROWS, 7)]),  # first row of a block: the carried halo
    ((3 * _ROWS + 5, _WIDE), [(-1, -1), (2 * _ROWS, 0)]),  # in the short last block
    ((1, 9), [(0, 4)]),
    ((9, 1), [(4, 0)]),
]


@pytest.mark.parametrize("shape, spots", SPARSE)
@pytest.mark.parametrize("base, spot", [(0.5, 0.0), (0.5, 0.9), (0.0, 0.5), (0.3, 0.5)])
def test_propagate_on_sparse_maps_equals_the_where_formula(
    shape: tuple[int, int], spots: list[tuple[int, int]], base: float, spot: float
) -> None:
    q = _sparse_map(shape, spots, base, spot)
    expected = _where_formula(q, CHAPTER.p_unit)
    propagate(_random_map(np.random.default_rng(5), shape), CHAPTER)  # a dense map of the same shape first
    a = q.copy()
    propagate(a, CHAPTER)
    assert a.tobytes() == expected.tobytes()


@pytest.mark.parametrize("unknown_share", [0.0005, 0.002, 0.01, 0.05, 0.3])
def test_law_b_gives_the_transcriptions_bits_at_any_share_of_unknown_cells(unknown_share: float) -> None:
    """From a thin frontier to a third of the map at 0.5, the transcription's
    bits (the chapter's grid)."""
    rng = np.random.default_rng(int(unknown_share * 1e4))
    q = rng.random((76, 128)) * 0.4
    q[rng.random(q.shape) < unknown_share] = 0.5
    eq = q == 0.5
    moving = int((~eq & (np.pad(eq, 1)[:-2, 1:-1] | np.pad(eq, 1)[2:, 1:-1]
                         | np.pad(eq, 1)[1:-1, :-2] | np.pad(eq, 1)[1:-1, 2:])).sum())
    oracle = np.array(transcription_propagate(q.tolist(), CHAPTER))
    propagate(q, CHAPTER)
    assert q.tobytes() == oracle.tobytes()
    assert moving > 0


@pytest.mark.parametrize("shape", [(76, 128), (300, 257), (2 * _ROWS + 3, _WIDE)])
def test_propagate_law_b_equals_the_where_formula(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(7)
    prop = Propagation.for_mission(10.0, 0.3, 20.0)
    for _ in range(3):
        q = _random_map(rng, shape)
        expected = _where_formula(q, prop.p_unit)
        propagate(q, prop)
        assert q.tobytes() == expected.tobytes()


def test_repeated_steps_equal_repeated_transcription() -> None:
    rng = np.random.default_rng(9)
    q = _random_map(rng, (40, 33))
    rows = q.tolist()
    for _ in range(12):
        propagate(q, CHAPTER)
        rows = transcription_propagate(rows, CHAPTER)
        assert q.tobytes() == np.array(rows).tobytes()


def test_values_stay_in_unit_interval_over_many_steps() -> None:
    rng = np.random.default_rng(3)
    grid = Grid((400.0, 300.0), 20.0)
    q = _random_map(rng, grid.shape)
    for step in range(200):
        propagate(q, CHAPTER)
        cells = rng.choice(q.size, size=20, replace=False)
        bayes_no_detection(q, cells, alpha=float(rng.uniform(0.5, 1.0)), beta=float(rng.uniform(0, 0.3)))
        if step % 50 == 0:
            imprint(q, grid, (float(rng.uniform(0, 400)), float(rng.uniform(0, 300))), 25.0)
        assert np.all((q >= 0.0) & (q <= 1.0))


# --- Bayes no-detection update ----------------------------------------------


@pytest.mark.parametrize(
    "q0, alpha, beta, expected",
    [
        # (1 - 0.8) 0.5 / ((1 - 0.8) 0.5 + (1 - 0.1)(1 - 0.5)) = 0.1 / 0.55 = 2/11
        (0.5, 0.8, 0.1, 2.0 / 11.0),
        # 0.2 * 0.2 / (0.2 * 0.2 + 0.9 * 0.8) = 0.04 / 0.76 = 1/19
        (0.2, 0.8, 0.1, 1.0 / 19.0),
        (0.5, 1.0, 0.0, 0.0),  # the chapter's perfect sensor clears a seen cell
        (0.9, 1.0, 0.0, 0.0),
        (0.5, 0.0, 0.0, 0.5),  # a blind sensor changes nothing
        (1.0, 1.0, 0.0, 0.5),  # 0/0: contradiction -> unknown
        (0.0, 0.5, 1.0, 0.5),  # 0/0: q = 0, beta = 1
        (0.3, 1.0, 1.0, 0.5),  # 0/0: the denominator vanishes for any q
        (0.0, 0.8, 0.1, 0.0),
    ],
)
def test_bayes_hand_values(q0: float, alpha: float, beta: float, expected: float) -> None:
    q = np.full((2, 3), q0)
    bayes_no_detection(q, np.array([4]), alpha, beta)
    assert q[1, 1] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert np.all(np.delete(q.ravel(), 4) == q0)  # cells outside untouched


def test_bayes_log_odds_are_additive() -> None:
    alpha, beta = 0.7, 0.2
    q = np.linspace(0.05, 0.95, 12).reshape(3, 4)
    logit0 = np.log(q / (1 - q))
    cells = np.arange(q.size)
    bayes_no_detection(q, cells, alpha, beta)
    bayes_no_detection(q, cells, alpha, beta)
    shift = 2.0 * math.log((1 - alpha) / (1 - beta))
    np.testing.assert_allclose(np.log(q / (1 - q)), logit0 + shift, rtol=0, atol=1e-12)


def test_bayes_touches_only_the_footprint_and_matches_transcription() -> None:
    rng = np.random.default_rng(11)
    q = _random_map(rng, (76, 128))
    before = q.copy()
    cells = np.unique(rng.integers(0, q.size, size=300))
    oracle = np.array(transcription_bayes(q.tolist(), cells.tolist(), 0.9, 0.05))
    bayes_no_detection(q, cells, 0.9, 0.05)
    outside = np.setdiff1d(np.arange(q.size), cells)
    assert np.array_equal(q.ravel()[outside], before.ravel()[outside])
    assert q.tobytes() == oracle.tobytes()


def test_bayes_duplicate_cells_update_once() -> None:
    q = np.full((2, 2), 0.5)
    bayes_no_detection(q, np.array([1, 1, 1]), 0.8, 0.1)
    assert q[0, 1] == pytest.approx(2.0 / 11.0)


# --- track imprint -------------------------------------------------------------

GRID = Grid((400.0, 400.0), 20.0)


def test_imprint_profile() -> None:
    q = np.full(GRID.shape, 0.1)
    centre = (210.0, 190.0)  # the centre of cell (iy 9, ix 10)
    sigma = 30.0
    imprint(q, GRID, centre, sigma)
    assert q[9, 10] == 1.0
    yy, xx = np.meshgrid(GRID.centres_y, GRID.centres_x, indexing="ij")
    d = np.hypot(xx - centre[0], yy - centre[1])
    inside = d <= 3 * sigma
    assert np.all(q[~inside] == 0.1)  # beyond 3 sigma: untouched
    assert np.all((q[inside] >= 0.5) & (q[inside] <= 1.0))
    order = np.argsort(d[inside], kind="stable")
    vals, dist = q[inside][order], d[inside][order]
    assert np.all(np.diff(vals) <= 0.0)  # non-increasing with distance
    assert np.all(np.diff(vals)[np.diff(dist) > 1e-9] < 0.0)  # strictly, across rings
    # a cell at distance 60 = 2 sigma: 0.5 + 0.5 (e^-2 - e^-4.5) / (1 - e^-4.5)
    g_rim = math.exp(-4.5)
    assert q[9, 13] == pytest.approx(0.5 + 0.5 * (math.exp(-2) - g_rim) / (1 - g_rim))


def test_imprint_overwrites_and_clips_at_the_edge() -> None:
    q = np.zeros(GRID.shape)
    imprint(q, GRID, (5.0, 5.0), 20.0)  # near the corner: the window is clipped
    assert q[0, 0] > 0.9 and q[0, 2] > 0.5  # d = 7.1, 45.3 <= 60
    assert q[0, 3] == 0.0 and q[3, 3] == 0.0  # d = 65.2, 91.9 > 60
    q2 = np.ones(GRID.shape)
    imprint(q2, GRID, (200.0, 200.0), 20.0)
    assert q2.min() >= 0.5 and (q2 < 1.0).any()  # overwritten, not maxed


# --- map and entropy -----------------------------------------------------------


def test_new_map_and_entropy() -> None:
    q = new_map(GRID)
    assert q.shape == GRID.shape and q.dtype == np.float64 and np.all(q == 0.5)
    assert entropy_bits(q) == 1.0
    assert entropy_bits(np.zeros((4, 5))) == 0.0
    assert entropy_bits(np.ones((4, 5))) == 0.0
    half = np.array([[0.0, 0.5]])
    assert entropy_bits(half) == 0.5
    assert entropy_bits(np.array([[0.25]])) == pytest.approx(0.8112781244591328)


def test_non_contiguous_map_is_rejected() -> None:
    q = np.full((6, 6), 0.5)[:, ::2]
    with pytest.raises(ValueError, match=r"the map must be a 2-D C-contiguous float64 array"):
        propagate(q, CHAPTER)
