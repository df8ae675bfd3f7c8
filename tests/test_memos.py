"""The imprint memo on the fold's hot path changes no bit, and the sweep's
lean in-process run gives the same summary as a full one."""

from __future__ import annotations

import numpy as np
import pytest

from agents.belief import BeliefModel
from swarm.config import loader as scn
from swarm.config.rng import rng_for
from swarm.core import probmap
from swarm.drivers.lockstep import run_inproc


def test_memoised_imprint_equals_the_direct_one() -> None:
    sc = scn.load(None)
    model = BeliefModel.from_scenario(sc)
    rng = rng_for(5, "test", "imprint")
    a, b = probmap.new_map(model.grid), probmap.new_map(model.grid)
    a[:] = b[:] = rng.random(a.shape)
    for _ in range(30):
        centre = (float(rng.uniform(-50, 2600)), float(rng.uniform(-50, 1600)))
        sigma = float(rng.uniform(2.0, 60.0))
        for _ in range(2):  # computed, then from the memo
            probmap.imprint(a, model.grid, centre, sigma)
            model.imprint(b, centre, sigma)
    assert a.tobytes() == b.tobytes() and np.any(a != a.flat[0])


@pytest.mark.parametrize("overrides", [[], ["network.loss=0.3", "seed=4"]])
def test_the_lean_run_has_the_full_runs_summary(overrides: list[str]) -> None:
    sc = scn.load(None, overrides + ["mission.duration_s=150"])
    full, lean = run_inproc(sc), run_inproc(sc, timeline=False)
    a, b = full.summary(), lean.summary()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b and a["steps"] == len(full.recorder.rows) == lean.recorder.steps > 0
    assert lean.recorder.rows == []
