"""The memos on the fold's hot path change no bit, and the sweep's lean
in-process run gives the same summary as a full one."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update

from agents.belief import BeliefModel
from swarm import scenario as scn
from swarm.core import probmap
from swarm.core import kfmemo
from swarm.core.kfmemo import KalmanMemo
from swarm.core.rng import rng_for
from swarm.core.tracker import cv_transition, position_measurement, white_accel_noise
from swarm.lockstep import run_inproc

A, Q, R, H = cv_transition(0.5), white_accel_noise(0.5, 0.4), 9.0 * np.eye(2), position_measurement()


def _state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    m = rng.normal(size=(4, 4))
    return rng.normal(0.0, 100.0, size=4), m @ m.T + np.eye(4)


@pytest.fixture(params=["lapack", "numpy.linalg.inv"])
def inverse(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The memo's inverse: numpy's LAPACK call itself, or (were it gone) numpy.linalg.inv."""
    if request.param != "lapack":
        monkeypatch.setattr(kfmemo, "_inv", None)
    return str(request.param)


def test_kalman_memo_equals_filterpy_bit_for_bit_and_hits_on_repeats(inverse: str) -> None:
    rng = rng_for(3, "test", "kfmemo")
    memo = KalmanMemo(A, Q, R, H)
    for _ in range(50):
        x, P = _state(rng)
        z = rng.normal(0.0, 100.0, size=2)
        xp, Pp = kf_predict(x, P, F=A, Q=Q)
        xu, Pu = kf_update(x, P, z, R, H=H)
        for _ in range(2):  # the second time from the memo
            got_p, got_u = memo.predict(x.copy(), P.copy()), memo.update(x.copy(), P.copy(), z.copy())
            for got, want in zip(got_p + got_u, (xp, Pp, xu, Pu)):
                assert got.tobytes() == want.tobytes()
                assert not got.flags.writeable
    assert memo.misses == 100 and memo.hits == 100


def test_kalman_memo_is_bounded_and_keys_on_every_input() -> None:
    rng = rng_for(4, "test", "kfmemo")
    memo = KalmanMemo(A, Q, R, H, entries=8)
    x, P = _state(rng)
    z = np.array([1.0, 2.0])
    memo.update(x, P, z)
    memo.update(x, P, z + np.array([0.0, 1e-12]))  # another measurement: another entry
    x2 = x.copy()
    x2[3] = np.nextafter(x2[3], np.inf)  # one ulp off: another state
    memo.update(x2, P, z)
    assert (memo.hits, memo.misses) == (0, 3)
    for _ in range(20):
        memo.predict(*_state(rng))
    assert len(memo._predicted) == 8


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


def test_a_singular_innovation_covariance_takes_filterpys_own_path(inverse: str) -> None:
    memo = KalmanMemo(A, Q, np.zeros((2, 2)), H)
    x, P, z = np.array([1.0, 2.0, 0.5, 0.5]), np.diag([0.0, 0.0, 1.0, 1.0]), np.array([1.5, 2.5])
    with np.errstate(all="ignore"):
        want = kf_update(x, P, z, np.zeros((2, 2)), H=H)  # numpy refuses the inverse: filterpy divides
        got = memo.update(x, P, z)
    assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want))
    assert not np.all(np.isfinite(got[1]))
