"""Tracker: Kalman maths against hand formulas, life cycle, association,
determinism, and a Monte Carlo consistency (NEES) test."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import ArrayLike
from scipy.stats import chi2

from swarm.core.tracker import (
    Track,
    Tracker,
    TrackerParams,
    TrackerState,
    gated_assignment,
)

PARAMS = TrackerParams(
    dt_s=0.3,
    process_noise_mps2=0.05,
    meas_sigma_m=3.0,
    gate_chi2=11.8,  # 2 dof, ~99.7 %
    confirm_hits=3,
    confirm_window=5,
    lost_sigma_m=20.0,
    init_speed_sigma_mps=10.0,
)
C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])


def A_of(ts: float) -> np.ndarray:
    """Independent construction: per-axis [[1, Ts], [0, 1]] in (px, py, vx, vy)."""
    return np.kron(np.array([[1.0, ts], [0.0, 1.0]]), np.eye(2))


def Q_of(ts: float, q: float) -> np.ndarray:
    return np.kron(q * np.array([[ts**3 / 3, ts**2 / 2], [ts**2 / 2, ts]]), np.eye(2))


def hand_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """L = P C'(C P C' + R)^-1, x + L (z - C x), (I - L C) P."""
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    return x + L @ (z - C @ x), (np.eye(4) - L @ C) @ P


def feed(
    tracker: Tracker, state: TrackerState, step: int, z: ArrayLike, origin: str = "u1"
) -> tuple[list[Track], list[str]]:
    """predict_to(step), then one batch of detections."""
    lost = tracker.predict_to(state, step)
    return lost, tracker.update(state, step, np.array(z, dtype=float).reshape(-1, 2), origin)


def confirmed_track_at(tracker: Tracker, xy: tuple[float, float] = (100.0, 200.0)) -> TrackerState:
    """A state with one confirmed track, fed the same point at steps 0, 1, 2."""
    state = TrackerState()
    for k in range(3):
        feed(tracker, state, k, [xy])
    assert len(state.tracks) == 1 and state.tracks[0].confirmed
    return state


# -- Kalman maths -------------------------------------------------------------


def test_q_matrix_entries_equal_formula() -> None:
    ts, q = 0.5, 0.2
    Q = Tracker(replace(PARAMS, dt_s=ts, process_noise_mps2=q)).Q
    for pos, vel in ((0, 2), (1, 3)):
        assert Q[pos, pos] == pytest.approx(q * ts**3 / 3, abs=1e-15)
        assert Q[pos, vel] == Q[vel, pos] == pytest.approx(q * ts**2 / 2, abs=1e-15)
        assert Q[vel, vel] == pytest.approx(q * ts, abs=1e-15)
    for i, j in ((0, 1), (0, 3), (1, 2), (2, 3)):  # no cross-axis terms
        assert Q[i, j] == Q[j, i] == 0.0
    np.testing.assert_allclose(Q, Q_of(ts, q), rtol=0, atol=1e-15)


def test_one_predict_and_update_match_hand_computation() -> None:
    ts, q, sigma = 0.5, 0.2, 0.5
    tracker = Tracker(replace(PARAMS, dt_s=ts, process_noise_mps2=q, meas_sigma_m=sigma))
    A = np.array([[1, 0, ts, 0], [0, 1, 0, ts], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    a, b, c = q * ts**3 / 3, q * ts**2 / 2, q * ts
    Q = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
    R = sigma**2 * np.eye(2)
    x = np.array([1.0, 2.0, 0.5, -1.0])
    P = np.array([[1.0, 0, 0.1, 0], [0, 2.0, 0, 0.2], [0.1, 0, 0.3, 0], [0, 0.2, 0, 0.4]])
    z = np.array([1.4, 1.3])
    track = Track("t", x.copy(), P.copy(), step=0, born_step=0, hits=3, confirmed=True,
                  last_hit_step=0)
    state = TrackerState([track])

    x_pred, P_pred = A @ x, A @ P @ A.T + Q  # x- = A x+, P- = A P+ A' + Q
    assert tracker.predict_to(state, 1) == []
    np.testing.assert_allclose(state.tracks[0].x, x_pred, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.tracks[0].P, P_pred, rtol=0, atol=1e-12)

    L = P_pred @ C.T @ np.linalg.inv(C @ P_pred @ C.T + R)
    x_post = x_pred + L @ (z - C @ x_pred)
    P_post = (np.eye(4) - L @ C) @ P_pred
    assert tracker.update(state, 1, z[None], "u1") == ["t"]
    np.testing.assert_allclose(state.tracks[0].x, x_post, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.tracks[0].P, P_post, rtol=0, atol=1e-12)
    assert state.tracks[0].hits == 4 and state.tracks[0].last_hit_step == 1


def test_predict_over_several_steps_equals_one_step_at_a_time() -> None:
    tracker = Tracker(PARAMS)
    jump, stepwise = confirmed_track_at(tracker), confirmed_track_at(tracker)
    tracker.predict_to(jump, 6)
    for k in range(3, 7):
        tracker.predict_to(stepwise, k)
    assert np.array_equal(jump.tracks[0].x, stepwise.tracks[0].x)
    assert np.array_equal(jump.tracks[0].P, stepwise.tracks[0].P)
    assert jump.tracks[0].step == 6


def test_two_batches_at_one_step_are_sequential_updates() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    tracker.predict_to(state, 3)
    x0, P0 = state.tracks[0].x.copy(), state.tracks[0].P.copy()
    z1, z2 = np.array([101.0, 199.0]), np.array([99.0, 202.0])
    once = state.copy()
    tracker.update(once, 3, z1[None], "u1")
    assert tracker.update(state, 3, z1[None], "u1") == [state.tracks[0].id]
    assert tracker.update(state, 3, z2[None], "u2") == [state.tracks[0].id]
    R = PARAMS.meas_sigma_m**2 * np.eye(2)
    x_hand, P_hand = hand_update(*hand_update(x0, P0, z1, R), z2, R)
    np.testing.assert_allclose(state.tracks[0].x, x_hand, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.tracks[0].P, P_hand, rtol=0, atol=1e-12)
    assert state.tracks[0].P[0, 0] < once.tracks[0].P[0, 0]
    assert np.trace(state.tracks[0].P) < np.trace(once.tracks[0].P)
    assert len(state.tracks) == 1 and state.tracks[0].hits == 5


# -- tracking scenarios -------------------------------------------------------


def test_constant_velocity_target_is_tracked() -> None:
    rng = np.random.default_rng(7)
    tracker, state = Tracker(PARAMS), TrackerState()
    p0, v = np.array([100.0, 200.0]), np.array([4.0, -3.0])
    for k in range(200):
        truth = p0 + v * k * PARAMS.dt_s
        feed(tracker, state, k, [truth + rng.normal(0.0, PARAMS.meas_sigma_m, 2)])
        assert len(state.tracks) == 1
        assert state.tracks[0].confirmed == (k >= PARAMS.confirm_hits - 1)
    track = state.tracks[0]
    assert track.id == "u1:0:0" and track.hits == 200
    assert np.linalg.norm(track.position - truth) < 3 * track.sigma_m
    assert np.linalg.norm(track.x[2:] - v) < 0.5


def two_target_run(seed: int) -> tuple[TrackerState, list[dict[str, int]]]:
    """Two targets 100 m apart moving in parallel; detections shuffled each
    step. Returns the final state and, per step, id -> nearest target."""
    rng = np.random.default_rng(seed)
    tracker, state = Tracker(PARAMS), TrackerState()
    p0, v = np.array([[0.0, 0.0], [0.0, 100.0]]), np.array([5.0, 1.0])
    owners = []
    for k in range(50):
        truth = p0 + v * k * PARAMS.dt_s
        z = truth + rng.normal(0.0, PARAMS.meas_sigma_m, truth.shape)
        feed(tracker, state, k, z[rng.permutation(2)])
        owners.append({t.id: int(np.argmin(np.linalg.norm(truth - t.position, axis=1)))
                       for t in state.tracks})
    return state, owners


def test_two_targets_keep_two_tracks_with_stable_ids() -> None:
    state, owners = two_target_run(seed=3)
    assert len(state.tracks) == 2 and all(t.confirmed for t in state.tracks)
    assert all(o == owners[0] for o in owners)  # same ids, same targets, every step
    assert sorted(owners[0].values()) == [0, 1]
    assert all(t.id.startswith("u1:0:") and t.hits == 50 for t in state.tracks)


def test_far_detection_starts_tentative_track_instead_of_updating() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    tracker.predict_to(state, 3)
    old = state.tracks[0].copy()
    assert tracker.update(state, 3, np.array([[600.0, 200.0]]), "a2") == []
    kept = next(t for t in state.tracks if t.id == old.id)
    assert np.array_equal(kept.x, old.x) and np.array_equal(kept.P, old.P)
    assert kept.hits == 3 and kept.last_hit_step == 2
    new = next(t for t in state.tracks if t.id == "a2:3:0")
    assert not new.confirmed and new.hits == 1 and new.born_step == 3
    assert np.array_equal(new.x, [600.0, 200.0, 0.0, 0.0])
    assert np.array_equal(new.P, np.diag([9.0, 9.0, 100.0, 100.0]))
    assert [t.id for t in state.tracks] == ["a2:3:0", "u1:0:0"]  # kept in id order


def test_assignment_never_keeps_gated_out_pairs() -> None:
    # Unconstrained, (0,0)+(1,1) = 12 is cheapest, but (1,1) is outside the
    # gate: the admissible pairing (0,1)+(1,0) must win.
    d2 = np.array([[1.0, 9.0], [9.0, 11.0]])
    assert gated_assignment(d2, gate_chi2=10.0) == [(0, 1), (1, 0)]
    # Column 1 is gated out of every row: only (0, 0) survives.
    assert gated_assignment(np.array([[1.0, 50.0], [5.0, 50.0]]), 10.0) == [(0, 0)]
    assert gated_assignment(np.zeros((0, 3)), 10.0) == []


def test_tentative_track_is_deleted_after_its_window() -> None:
    tracker, state = Tracker(PARAMS), TrackerState()
    feed(tracker, state, 0, [[10.0, 10.0]])
    for k in range(1, PARAMS.confirm_window):
        assert tracker.predict_to(state, k) == []
        assert [t.id for t in state.tracks] == ["u1:0:0"]
    assert tracker.predict_to(state, PARAMS.confirm_window) == []  # not reported
    assert state.tracks == []


def test_hits_confirm_only_inside_the_window() -> None:
    tracker, state = Tracker(PARAMS), TrackerState()
    feed(tracker, state, 0, [[10.0, 10.0]])
    feed(tracker, state, 3, [[10.0, 10.0]])
    assert not state.tracks[0].confirmed
    feed(tracker, state, 4, [[10.0, 10.0]])  # 3rd hit, last step of the window
    assert state.tracks[0].confirmed and state.tracks[0].id == "u1:0:0"

    late = TrackerState()
    feed(tracker, late, 0, [[10.0, 10.0]])
    feed(tracker, late, 4, [[10.0, 10.0]])  # 2nd hit, last step of the window
    feed(tracker, late, 5, [[10.0, 10.0]])  # window over: the old track is gone
    assert [(t.id, t.confirmed) for t in late.tracks] == [("u1:5:0", False)]


def test_lost_tentative_track_is_deleted_but_not_reported() -> None:
    tracker, state = Tracker(replace(PARAMS, lost_sigma_m=5.0)), TrackerState()
    feed(tracker, state, 0, [[10.0, 10.0]])
    # P00 at step 1: 9 + (0.3 * 10)^2 + q Ts^3 / 3 = 18.00045 -> 4.24 m
    assert tracker.predict_to(state, 1) == [] and len(state.tracks) == 1
    # P00 at step 2: 9 + (0.6 * 10)^2 + ... = 45.0 -> 6.7 m > 5 m
    assert tracker.predict_to(state, 2) == [] and state.tracks == []


def test_confirmed_track_is_lost_exactly_when_sigma_exceeds_limit() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    P = state.tracks[0].P.copy()
    A, Q = A_of(PARAMS.dt_s), Q_of(PARAMS.dt_s, PARAMS.process_noise_mps2)
    k_lost = 2
    while np.sqrt(max(P[0, 0], P[1, 1])) <= PARAMS.lost_sigma_m:
        P, k_lost = A @ P @ A.T + Q, k_lost + 1
    assert k_lost > 10  # the test exercises a real coast
    track_id = state.tracks[0].id
    for k in range(3, k_lost):
        assert tracker.predict_to(state, k) == []
        assert state.tracks[0].sigma_m <= PARAMS.lost_sigma_m
    lost = tracker.predict_to(state, k_lost)
    assert [t.id for t in lost] == [track_id] and state.tracks == []
    np.testing.assert_allclose(lost[0].P, P, rtol=1e-12, atol=0)


@pytest.mark.parametrize("offset_m, k_expected", [(-1e-9, 8), (1e-9, 9)])
def test_lost_threshold_is_sharp(offset_m: float, k_expected: int) -> None:
    """With the limit a hair below / above the coasted sigma at step 8, the
    track is lost at step 8 / 9."""
    P = confirmed_track_at(Tracker(PARAMS)).tracks[0].P
    A, Q = A_of(PARAMS.dt_s), Q_of(PARAMS.dt_s, PARAMS.process_noise_mps2)
    for _ in range(3, 9):
        P = A @ P @ A.T + Q
    limit = float(np.sqrt(max(P[0, 0], P[1, 1]))) + offset_m
    tracker = Tracker(replace(PARAMS, lost_sigma_m=limit))
    state = confirmed_track_at(tracker)
    reports = {k: tracker.predict_to(state, k) for k in range(3, 10)}
    assert [k for k, lost in reports.items() if lost] == [k_expected]


# -- value semantics and determinism -----------------------------------------


def test_track_position_and_sigma() -> None:
    P = np.diag([4.0, 9.0, 1.0, 1.0])
    track = Track("t", np.array([1.0, 2.0, 3.0, 4.0]), P, 0, 0, 1, False, 0)
    assert np.array_equal(track.position, [1.0, 2.0]) and track.sigma_m == 3.0
    track.P = np.diag([16.0, 9.0, 1.0, 1.0])
    assert track.sigma_m == 4.0


def test_two_runs_are_bit_identical() -> None:
    (s1, o1), (s2, o2) = two_target_run(seed=5), two_target_run(seed=5)
    assert o1 == o2
    assert [t.id for t in s1.tracks] == [t.id for t in s2.tracks]
    for a, b in zip(s1.tracks, s2.tracks):
        assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


def test_copy_is_deep() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    x_before, P_before = np.array(state.tracks[0].x), np.array(state.tracks[0].P)
    clone = state.copy()
    # the tracker's x and P are read-only values, shared by copies
    with pytest.raises(ValueError, match=r"assignment destination is read-only"):
        clone.tracks[0].x[0] += 5.0
    with pytest.raises(ValueError, match=r"assignment destination is read-only"):
        clone.tracks[0].P[1, 1] = -1.0
    clone.tracks[0].x = clone.tracks[0].x + 5.0  # replaced, as the tracker does
    clone.tracks[0].hits = 99
    tracker.predict_to(clone, 4)
    tracker.update(clone, 4, np.array([[0.0, 0.0]]), "u9")
    assert len(state.tracks) == 1 and len(clone.tracks) == 2
    t = state.tracks[0]
    assert np.array_equal(t.x, x_before) and np.array_equal(t.P, P_before)
    assert (t.hits, t.step) == (3, 2)
    single = state.tracks[0].copy()
    single.x, single.P = single.x * 0.0, single.P * 0.0
    assert np.array_equal(t.x, x_before) and np.array_equal(t.P, P_before)
    writable = Track("w", np.zeros(4), np.eye(4), 0, 0, 1, False, 0).copy()  # made outside the tracker: copied
    writable.x[0] = 1.0
    assert writable.x.flags.writeable


def test_update_requires_tracks_at_the_step() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    with pytest.raises(ValueError, match=r"track \S+ is at step 2, not 3"):
        tracker.update(state, 3, np.array([[100.0, 200.0]]), "u1")
    with pytest.raises(ValueError, match=r"track \S+ is at step 2 > 1"):
        tracker.predict_to(state, 1)  # no going back


def test_confirmed_lists_only_confirmed_tracks() -> None:
    tracker = Tracker(PARAMS)
    state = confirmed_track_at(tracker)
    feed(tracker, state, 3, [[100.0, 200.0], [900.0, 900.0]])
    assert [t.id for t in tracker.confirmed(state)] == ["u1:0:0"]
    assert len(state.tracks) == 2


# -- statistical consistency --------------------------------------------------

NEES_RUNS, NEES_STEPS = 500, 30
MC = replace(PARAMS, process_noise_mps2=2.0, gate_chi2=1e12, lost_sigma_m=1e9)


@pytest.fixture(scope="module")
def mc_truth() -> tuple[np.ndarray, np.ndarray]:
    """Trajectories drawn from the filter's own model: initial velocity
    ~ N(0, v0^2 I), white-acceleration noise ~ N(0, Q), detections ~ N(p, sigma^2 I).
    Returns states (runs, steps, 4) and detections (runs, steps, 2)."""
    rng = np.random.default_rng(2024)
    A, Q = A_of(MC.dt_s), Q_of(MC.dt_s, MC.process_noise_mps2)
    w = rng.standard_normal((NEES_RUNS, NEES_STEPS, 4)) @ np.linalg.cholesky(Q).T
    x = np.zeros((NEES_RUNS, NEES_STEPS, 4))
    x[:, 0, :2] = [300.0, 400.0]
    x[:, 0, 2:] = rng.normal(0.0, MC.init_speed_sigma_mps, (NEES_RUNS, 2))
    for k in range(1, NEES_STEPS):
        x[:, k] = x[:, k - 1] @ A.T + w[:, k]
    z = x[:, :, :2] + rng.normal(0.0, MC.meas_sigma_m, (NEES_RUNS, NEES_STEPS, 2))
    return x, z


def mean_position_nees(params: TrackerParams, truth: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Per step, the mean over runs of e' P_pos^-1 e after the update."""
    tracker = Tracker(params)
    nees = np.zeros(NEES_STEPS)
    for run in range(NEES_RUNS):
        state = TrackerState()
        for k in range(NEES_STEPS):
            feed(tracker, state, k, [z[run, k]])
            (track,) = state.tracks
            e = truth[run, k, :2] - track.position
            nees[k] += e @ np.linalg.solve(track.P[:2, :2], e)
    return nees / NEES_RUNS


NEES_LO, NEES_HI = chi2.ppf([0.025, 0.975], 2 * NEES_RUNS) / NEES_RUNS


def test_position_nees_is_consistent(mc_truth: tuple[np.ndarray, np.ndarray]) -> None:
    nees = mean_position_nees(MC, *mc_truth)
    inside = (nees >= NEES_LO) & (nees <= NEES_HI)
    assert inside[-1], nees[-1]
    assert inside.mean() >= 0.8, nees  # ~95 % expected per step


@pytest.mark.parametrize(
    "wrong",
    [
        {"process_noise_mps2": MC.process_noise_mps2 / 5},  # Q too small
        {"meas_sigma_m": MC.meas_sigma_m / 2},  # R too small
    ],
)
def test_position_nees_rejects_a_mismatched_filter(
    mc_truth: tuple[np.ndarray, np.ndarray], wrong: dict[str, float]
) -> None:
    nees = mean_position_nees(replace(MC, **wrong), *mc_truth)
    assert not NEES_LO <= nees[-1] <= NEES_HI, nees[-1]
