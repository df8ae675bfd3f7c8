"""The compiled Kalman steps: filterpy's equations to 1e-12 or better, the same
bits as their numpy version (and so on every machine), filterpy's own path
for a singular S, and bad shapes refused by name."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update

from swarm.config.rng import rng_for
from swarm.core import kalman, kernels
from swarm.core.kalman import Kalman
from swarm.core.tracker import cv_transition, position_measurement, white_accel_noise

A, Q, R, H = cv_transition(0.5), white_accel_noise(0.5, 0.4), 9.0 * np.eye(2), position_measurement()


def _state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    m = rng.normal(size=(4, 4))
    return rng.normal(0.0, 100.0, size=4), m @ m.T + np.eye(4) * rng.uniform(0.01, 100.0)


COMPILED = pytest.mark.skipif(not kernels.COMPILED, reason="the compiled kernels are not built (no C compiler)")


@pytest.fixture(params=[pytest.param("compiled", marks=COMPILED), "numpy"])
def kf(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Kalman:
    if request.param == "numpy":
        monkeypatch.setattr(kalman, "_c_predict", kalman._predict)
        monkeypatch.setattr(kalman, "_c_update", kalman._update)
    return Kalman(A, Q, R, H)


def test_the_steps_agree_with_filterpy(kf: Kalman) -> None:
    rng = rng_for(3, "test", "kalman")
    worst = 0.0
    for _ in range(500):
        x, P = _state(rng)
        z = rng.normal(0.0, 100.0, size=2)
        got = kf.predict(x, P) + kf.update(x, P, z)
        want = kf_predict(x, P, F=A, Q=Q) + kf_update(x, P, z, R, H=H)
        for g, w in zip(got, want):
            assert not g.flags.writeable and g.shape == w.shape
            worst = max(worst, float(np.max(np.abs(g - w) / (np.abs(w) + 1e-9))))
    assert worst < 1e-12


@COMPILED
def test_compiled_and_numpy_steps_give_the_same_bits() -> None:
    rng = rng_for(4, "test", "kalman")
    F8 = np.eye(8) + np.diag(np.full(7, 0.3), 1)  # another size too
    for F, Qm, Hm in ((A, Q, H), (F8, np.eye(8) * 0.01, np.eye(2, 8))):
        n = F.shape[0]
        for _ in range(300):
            m = rng.normal(size=(n, n))
            x, P, z = rng.normal(0.0, 100.0, size=n), m @ m.T + np.eye(n), rng.normal(0.0, 100.0, size=2)
            for c, py, args in ((kernels._kernels.kf_predict, kalman._predict, (F, Qm, x, P)),
                                (kernels._kernels.kf_update, kalman._update, (Hm, R, x, P, z))):
                outs = [(np.empty(n), np.empty((n, n))) for _ in range(2)]
                assert c(*args, *outs[0]) in (None, True) and py(*args, *outs[1]) in (None, True)
                assert outs[0][0].tobytes() == outs[1][0].tobytes() and outs[0][1].tobytes() == outs[1][1].tobytes()


def test_a_singular_innovation_covariance_takes_filterpys_own_path(kf: Kalman) -> None:
    kf0 = Kalman(A, Q, np.zeros((2, 2)), H)
    x, P, z = np.array([1.0, 2.0, 0.5, 0.5]), np.diag([0.0, 0.0, 1.0, 1.0]), np.array([1.5, 2.5])
    with np.errstate(all="ignore"):
        want = kf_update(x, P, z, np.zeros((2, 2)), H=H)  # numpy refuses the inverse: filterpy divides
        got = kf0.update(x, P, z)
    assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want))
    assert not np.all(np.isfinite(got[1]))


def test_bad_shapes_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="H 2 x n"):
        Kalman(A, Q, R, np.eye(3, 4))


@COMPILED
def test_the_compiled_steps_refuse_bad_arrays_by_name() -> None:
    with pytest.raises(ValueError, match="F: expected a square matrix"):
        kernels._kernels.kf_predict(np.eye(4, 3), Q, np.zeros(4), np.eye(4), np.empty(4), np.empty((4, 4)))
    with pytest.raises(ValueError, match="x: expected 4 numbers"):
        kernels._kernels.kf_predict(A, Q, np.zeros(3), np.eye(4), np.empty(4), np.empty((4, 4)))
    with pytest.raises(TypeError, match="P_out: expected"):
        kernels._kernels.kf_update(H, R, np.zeros(4), np.eye(4), np.zeros(2), np.empty(4), np.empty((4, 4), dtype=np.float32))
