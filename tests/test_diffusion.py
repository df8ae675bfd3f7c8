"""The mass diffusion of the coverage search (swarm/core/diffusion.py).

Checked against the heat equation's own solution: a point mass in open
space spreads to a variance of ``2 D t`` per axis; the total is kept; nothing
enters cells outside the region or crosses its edge; the scheme stays
stable (no negative mass, no cell above the start's maximum) at any rate.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm.core.diffusion import MAX_RATE, Diffusion, sub_steps

CELL_M, DT_S = 20.0, 0.3


def _moments(mass: np.ndarray) -> tuple[float, float, float, float]:
    """(mean x, mean y, variance x, variance y) in metres."""
    rows, cols = np.indices(mass.shape)
    total = mass.sum()
    mx, my = (cols * mass).sum() / total, (rows * mass).sum() / total
    vx = (((cols - mx) ** 2) * mass).sum() / total
    vy = (((rows - my) ** 2) * mass).sum() / total
    return mx * CELL_M, my * CELL_M, vx * CELL_M**2, vy * CELL_M**2


@pytest.mark.parametrize(("diffusion_m2ps", "steps"), [(100.0, 100), (1500.0, 50), (6000.0, 15)])
def test_a_point_mass_spreads_as_the_heat_equation_says(diffusion_m2ps: float, steps: int) -> None:
    """After t seconds the variance per axis is 2 D t (within 3 %, the
    scheme's lattice error at one cell), the centre stays put, the total is
    kept. A rate off by a factor (dt or l squared forgotten, one axis only)
    fails."""
    mass = np.zeros((81, 81))
    mass[40, 40] = 1.0  # sigma after ``steps`` at most 11 cells: the edges (40 cells away) play no part
    Diffusion(np.ones_like(mass, dtype=bool), diffusion_m2ps, DT_S, CELL_M).spread(mass, steps)
    mx, my, vx, vy = _moments(mass)
    want = 2.0 * diffusion_m2ps * steps * DT_S
    assert mass.sum() == pytest.approx(1.0, abs=1e-12)
    assert (mx, my) == (pytest.approx(800.0, abs=1e-6), pytest.approx(800.0, abs=1e-6))
    assert vx == pytest.approx(want, rel=0.03) and vy == pytest.approx(want, rel=0.03)
    assert mass.min() >= 0.0


def test_nothing_crosses_the_region_edge_and_the_total_is_kept() -> None:
    """A region of two rooms joined by a one-cell door: the mass starts in
    the left room only. Outside the region stays exactly 0, the total is
    kept, the right room fills through the door, and after a long time the
    region is level (uniform) within 1 %."""
    region = np.zeros((20, 41), dtype=bool)
    region[2:18, 2:20] = True
    region[2:18, 21:39] = True
    region[10, 20] = True  # the door
    mass = np.zeros(region.shape)
    mass[2:18, 2:20] = 1.0
    total = mass.sum()
    d = Diffusion(region, 1500.0, DT_S, CELL_M)
    d.spread(mass, 50)
    assert np.all(mass[~region] == 0.0)
    assert mass.sum() == pytest.approx(total, rel=1e-12)
    assert 0.0 < mass[2:18, 21:39].sum() < mass[2:18, 2:20].sum()
    d.spread(mass, 20_000)
    assert np.all(mass[~region] == 0.0)
    level = total / region.sum()
    assert np.abs(mass[region] - level).max() < 0.01 * level


def test_sub_steps_keep_the_scheme_stable() -> None:
    """Every sub-step's rate is at most MAX_RATE (< 0.25, the five-point
    scheme's bound) and they add up to D dt / l^2; a checkerboard, the
    scheme's worst case, decays without overshoot."""
    for diffusion_m2ps in (1.0, 1500.0, 1e5):
        n, rate = sub_steps(diffusion_m2ps, DT_S, CELL_M)
        assert rate <= MAX_RATE < 0.25
        assert n * rate == pytest.approx(diffusion_m2ps * DT_S / CELL_M**2)
    board = (np.indices((30, 30)).sum(axis=0) % 2).astype(float)
    Diffusion(np.ones((30, 30), dtype=bool), 1e5, DT_S, CELL_M).spread(board, 3)
    assert board.min() >= 0.0 and board.max() <= 1.0
    assert np.abs(board - 0.5).max() < 0.1
