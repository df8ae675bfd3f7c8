"""OSPA / GOSPA / entropy / disagreement against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.core import metrics
from swarm.core.metrics import (
    binary_entropy_bits,
    gospa,
    mean_abs_difference,
    mean_abs_differences,
    ospa,
    pairwise_mean_abs_differences,
)

EMPTY = np.zeros((0, 2))
# Two estimates near two of three targets; the third target is missed.
EST = np.array([[0.0, 0.0], [10.0, 0.0]])
TRUTH = np.array([[10.0, 4.0], [500.0, 500.0], [0.0, 3.0]])


def test_ospa_both_empty_is_zero() -> None:
    assert ospa(EMPTY, EMPTY) == 0.0


@pytest.mark.parametrize("est, truth", [(EMPTY, TRUTH), (EST, EMPTY)])
def test_ospa_one_empty_is_cutoff(est: np.ndarray, truth: np.ndarray) -> None:
    assert ospa(est, truth, cutoff_m=70.0) == 70.0


def test_ospa_identical_sets_is_zero() -> None:
    assert ospa(TRUTH, TRUTH[::-1].copy()) == 0.0


def test_ospa_hand_case_two_matched_one_missing() -> None:
    # best pairing (0,0)-(0,3): 3 m, (10,0)-(10,4): 4 m; one missing at c = 100:
    # sqrt((3^2 + 4^2 + 100^2) / 3) = sqrt(10025 / 3)
    assert ospa(EST, TRUTH, cutoff_m=100.0, p=2.0) == pytest.approx(57.80715065341542, abs=1e-9)
    assert ospa(TRUTH, EST) == pytest.approx(57.80715065341542, abs=1e-9)  # symmetric


def test_ospa_p1_hand_case() -> None:
    # p = 1: (3 + 4 + 100) / 3
    assert ospa(EST, TRUTH, cutoff_m=100.0, p=1.0) == pytest.approx(107.0 / 3.0, abs=1e-12)


def test_ospa_saturates_at_cutoff() -> None:
    far = EST + 1.0e4
    assert ospa(far, EST, cutoff_m=50.0) == pytest.approx(50.0, abs=1e-12)
    assert ospa(far, TRUTH, cutoff_m=50.0) == pytest.approx(50.0, abs=1e-12)


def test_gospa_hand_case() -> None:
    # 3^2 + 4^2 for the pairs, c^2 / 2 for the one missed target:
    # sqrt(25 + 5000)
    assert gospa(EST, TRUTH, cutoff_m=100.0) == pytest.approx(70.88723439378913, abs=1e-9)


def test_gospa_far_pair_counts_as_miss_plus_false() -> None:
    # 300 m apart with c = 100: one miss and one false, sqrt(2 * 100^2 / 2) = 100
    assert gospa(np.array([[0.0, 0.0]]), np.array([[300.0, 0.0]])) == pytest.approx(100.0)


def test_gospa_empty_sets() -> None:
    assert gospa(EMPTY, EMPTY) == 0.0
    # three missed targets: sqrt(3 * 100^2 / 2)
    assert gospa(EMPTY, TRUTH) == pytest.approx(math.sqrt(15000.0))


def test_gospa_rejects_alpha_above_two() -> None:
    with pytest.raises(ValueError, match=r"GOSPA needs 0 < alpha <= 2, got 3\.0"):
        gospa(EST, TRUTH, alpha=3.0)


def test_entropy_of_half_is_one_bit() -> None:
    assert binary_entropy_bits(np.full((4, 5), 0.5)) == pytest.approx(1.0, abs=1e-15)


def test_entropy_of_certain_cells_is_zero() -> None:
    assert binary_entropy_bits(np.array([[0.0, 1.0], [1.0, 0.0]])) == 0.0


def test_entropy_of_quarter_matches_formula() -> None:
    expected = -0.25 * math.log2(0.25) - 0.75 * math.log2(0.75)  # 0.8112781244591328
    assert binary_entropy_bits(np.array([0.25])) == pytest.approx(expected, abs=1e-15)
    assert binary_entropy_bits(np.array([0.25, 0.0])) == pytest.approx(expected / 2, abs=1e-15)


def test_entropy_rejects_non_probabilities() -> None:
    with pytest.raises(ValueError, match=r"cell probabilities must lie in \[0, 1\]"):
        binary_entropy_bits(np.array([1.5]))


def test_mean_abs_difference() -> None:
    a = np.array([[0.5, 0.0], [1.0, 0.25]])
    b = np.array([[0.5, 1.0], [0.0, 0.75]])
    assert mean_abs_difference(a, b) == pytest.approx((0 + 1 + 1 + 0.5) / 4)
    with pytest.raises(ValueError, match=r"shapes differ: \(2, 2\) vs \(1, 2\)"):
        mean_abs_difference(a, b[:1])


@pytest.mark.parametrize("shape", [(76, 128), (3, 5), (1, 1), (129, 257)])
def test_mean_abs_differences_has_the_bits_of_one_pair_at_a_time(shape: tuple[int, int], monkeypatch: pytest.MonkeyPatch) -> None:
    """The swarm's disagreement, vectorised, against the pair-by-pair loop it
    replaced: equal bits (not approx), in chunks too (a small ROWS_BYTES)."""
    rng = np.random.default_rng(7)
    maps = [rng.random(shape) ** k for k in range(1, 12)]  # skewed values: rounding shows if the order changes
    a = maps[0]
    want = [mean_abs_difference(a, b) for b in maps[1:]]
    assert mean_abs_differences(a, maps[1:]).tolist() == want
    monkeypatch.setattr(metrics, "ROWS_BYTES", 8 * a.size * 3)  # three maps a pass, the last pass short
    assert mean_abs_differences(a, maps[1:]).tolist() == want
    assert mean_abs_differences(a, []).shape == (0,)
    pairs = [mean_abs_difference(p, q) for i, p in enumerate(maps) for q in maps[i + 1 :]]
    monkeypatch.undo()
    assert pairwise_mean_abs_differences(maps).tolist() == pairs  # stacked once
    monkeypatch.setattr(metrics, "ROWS_BYTES", 8 * a.size)
    assert pairwise_mean_abs_differences(maps).tolist() == pairs  # map by map
    assert pairwise_mean_abs_differences(maps[:1]).shape == (0,)


def test_mean_abs_differences_refuses_another_shape() -> None:
    with pytest.raises(ValueError, match=r"shapes differ: \(2, 2\) vs \(2, 3\)"):
        mean_abs_differences(np.zeros((2, 2)), [np.zeros((2, 2)), np.zeros((2, 3))])
    with pytest.raises(ValueError, match=r"shapes differ: \(2, 2\) vs \(2, 3\)"):
        pairwise_mean_abs_differences([np.zeros((2, 2)), np.zeros((2, 3))])
