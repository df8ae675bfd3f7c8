"""Multi-target tracker: constant-velocity Kalman filters with GNN association.

Theory of operation (PAPER.md section 4, the chapter's §14.3.2):

* Each track is a constant-velocity Kalman filter over the state
  ``x = (px, py, vx, vy)`` in metres and m/s, with time step ``Ts``::

      A = [[1,0,Ts,0],[0,1,0,Ts],[0,0,1,0],[0,0,0,1]],  C = [[1,0,0,0],[0,1,0,0]]
      predict:  x- = A x+,  P- = A P+ A' + Q
      update:   L = P- C' (C P- C' + R)^-1,  P+ = (I - L C) P-,  x+ = x- + L (z - C x-)

  ``Q`` is the discretised continuous white-noise-acceleration model with
  spectral density ``q`` (m^2/s^3), per axis ``q [[Ts^3/3, Ts^2/2], [Ts^2/2, Ts]]``;
  ``R = sigma_m^2 I``. The filter maths is filterpy's ``predict`` / ``update``
  (its update writes P+ in the Joseph form, algebraically equal to
  ``(I - L C) P-`` for the optimal gain and numerically symmetric).
* Detections carry no identity. A batch is associated to the tracks by global
  nearest neighbour on the Mahalanobis distance ``d^2 = y' S^-1 y`` (innovation
  ``y = z - C x-``, ``S = C P- C' + R``), gated by ``d^2 <= gate_chi2`` and
  solved as an assignment (``scipy.optimize.linear_sum_assignment``).
* Life cycle: an unassigned detection starts a tentative track; it is
  confirmed after ``confirm_hits`` updates (its birth counts as the first)
  at steps ``born_step .. born_step + confirm_window - 1``, and deleted if still
  tentative at step ``born_step + confirm_window``. Any track whose position
  sigma exceeds ``lost_sigma_m`` is deleted; confirmed ones are reported lost.
* Duplicates: a detection left unassigned but within ``birth_chi2`` of a
  track (it missed the gate by a little, or another detection took the track)
  starts no track; after each batch, two tracks whose positions lie within
  ``merge_chi2`` of each other (``d^2`` under the sum of their position
  covariances) are one target: the one with fewer hits (then the later id)
  is dropped.
* Determinism: the state is a plain value (:class:`TrackerState`), tracks are
  kept sorted by id, detections are taken in the given order, and a track's id
  ``"{origin}:{step}:{index}"`` depends only on the detection that created it,
  so every UAV folding the same records in the same order gets bit-identical
  tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class TrackerParams:
    dt_s: float  # Ts, the step
    process_noise_mps2: float  # q, white-acceleration spectral density, m^2/s^3
    meas_sigma_m: float  # sigma of each measured coordinate
    gate_chi2: float  # gate on the squared Mahalanobis distance (2 dof)
    confirm_hits: int  # updates needed to confirm (birth included)
    confirm_window: int  # steps after birth in which they must arrive
    lost_sigma_m: float  # position sigma above which a track is lost
    init_speed_sigma_mps: float  # velocity sigma of a new track (target top speed)
    birth_chi2: float = 25.0  # no birth from a detection this close (d^2) to a track
    merge_chi2: float = 9.21  # two tracks this close (d^2 of positions) are one


@dataclass
class Track:
    id: str
    x: np.ndarray  # (4,) state (px, py, vx, vy)
    P: np.ndarray  # (4, 4) covariance
    step: int  # the step x and P refer to
    born_step: int
    hits: int
    confirmed: bool
    last_hit_step: int

    @property
    def position(self) -> np.ndarray:
        """(2,) estimated position (px, py)."""
        return self.x[:2].copy()

    @property
    def sigma_m(self) -> float:
        """sqrt of the larger of the two position variances."""
        return float(np.sqrt(max(self.P[0, 0], self.P[1, 1])))

    def copy(self) -> Track:
        return Track(
            id=self.id,
            x=self.x.copy(),
            P=self.P.copy(),
            step=self.step,
            born_step=self.born_step,
            hits=self.hits,
            confirmed=self.confirmed,
            last_hit_step=self.last_hit_step,
        )


@dataclass
class TrackerState:
    tracks: list[Track] = field(default_factory=list)  # sorted by id

    def copy(self) -> TrackerState:
        return TrackerState(tracks=[t.copy() for t in self.tracks])


def cv_transition(dt_s: float) -> np.ndarray:
    """A, the constant-velocity transition over one step (§14.3.2)."""
    A = np.eye(4)
    A[0, 2] = A[1, 3] = dt_s
    return A


def white_accel_noise(dt_s: float, q: float) -> np.ndarray:
    """Q for (px, py, vx, vy): per axis q [[Ts^3/3, Ts^2/2], [Ts^2/2, Ts]]."""
    Q = np.zeros((4, 4))
    for pos, vel in ((0, 2), (1, 3)):
        Q[pos, pos] = dt_s**3 / 3.0 * q
        Q[pos, vel] = Q[vel, pos] = dt_s**2 / 2.0 * q
        Q[vel, vel] = dt_s * q
    return Q


def position_measurement() -> np.ndarray:
    """C, which measures (px, py)."""
    return np.eye(2, 4)


def gated_assignment(d2: np.ndarray, gate_chi2: float) -> list[tuple[int, int]]:
    """(row, col) pairs of a min-cost assignment over ``d2`` with every pair
    above the gate excluded. Gated-out pairs cost more than any set of
    admissible pairs could sum to, so the solver first maximises the number
    of admissible pairs; those left on a gated-out pair are dropped."""
    if d2.size == 0:
        return []
    if d2.shape == (1, 1):  # one track, one detection: the pair if it is inside the gate
        return [(0, 0)] if d2[0, 0] <= gate_chi2 else []
    admissible = d2 <= gate_chi2
    big = 2.0 * (min(d2.shape) + 1) * max(float(gate_chi2), 1.0) + 1.0
    cost = np.where(admissible, d2, big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if admissible[r, c]]


class Tracker:
    """Operations over a :class:`TrackerState`; holds only parameters and
    the precomputed matrices ``A``, ``Q``, ``R``, ``C``."""

    def __init__(self, params: TrackerParams) -> None:
        self.params = params
        self.A = cv_transition(params.dt_s)
        self.Q = white_accel_noise(params.dt_s, params.process_noise_mps2)
        self.R = params.meas_sigma_m**2 * np.eye(2)
        self.C = position_measurement()

    # -- prediction and deletion -------------------------------------------

    def predict_to(self, state: TrackerState, step: int) -> list[Track]:
        """Predict every track older than ``step`` forward to it, one KF
        predict per step; then delete lost tracks (sigma > lost_sigma_m) and
        tentative tracks whose confirmation window has passed. Returns the
        deleted confirmed tracks (lost), in id order."""
        for track in state.tracks:
            if track.step > step:
                raise ValueError(f"track {track.id} is at step {track.step} > {step}")
        for track in state.tracks:
            while track.step < step:
                # x- = A x+,  P- = A P+ A' + Q
                track.x, track.P = kf_predict(track.x, track.P, F=self.A, Q=self.Q)
                track.step += 1
        lost = [t for t in state.tracks if t.confirmed and self._is_lost(t)]
        state.tracks = [t for t in state.tracks if not self._is_dead(t, step)]
        return lost

    def _is_lost(self, track: Track) -> bool:
        return track.sigma_m > self.params.lost_sigma_m

    def _is_dead(self, track: Track, step: int) -> bool:
        expired = step - track.born_step >= self.params.confirm_window
        return self._is_lost(track) or (not track.confirmed and expired)

    # -- measurement update --------------------------------------------------

    def update(
        self, state: TrackerState, step: int, detections: np.ndarray, origin: str
    ) -> list[str]:
        """Apply one batch of detections (N, 2) taken at ``step`` by
        ``origin``. Tracks must already be at ``step`` (see :meth:`predict_to`).
        Associated detections update their tracks (sequential KF updates if
        several batches arrive at one step); the others start tentative
        tracks. Returns the ids of the tracks this batch updated, in id order."""
        z_all = np.asarray(detections, dtype=float).reshape(-1, 2)
        self._require_at(state, step)
        d2 = self.mahalanobis2(state.tracks, z_all)
        pairs = gated_assignment(d2, self.params.gate_chi2)
        assigned = {di for _, di in pairs}
        near = (d2 <= self.params.birth_chi2).any(axis=0) if len(state.tracks) else np.zeros(len(z_all), bool)
        births = [
            self._new_track(f"{origin}:{step}:{i}", z_all[i], step)
            for i in range(len(z_all))
            if i not in assigned and not near[i]
        ]
        self._check_unique(state, births)
        for ti, di in pairs:
            self._correct(state.tracks[ti], z_all[di], step)
        updated = {state.tracks[ti].id for ti, _ in pairs}
        state.tracks = self._merge(sorted(state.tracks + births, key=lambda t: t.id))
        alive = {t.id for t in state.tracks}
        return sorted(updated & alive)

    def _merge(self, tracks: list[Track]) -> list[Track]:
        """Drop tracks that duplicate a stronger one (more hits, then earlier id)."""
        if len(tracks) < 2:
            return tracks
        order = sorted(tracks, key=lambda t: (-t.hits, t.id))
        kept: list[Track] = []
        for t in order:
            if not any(self._same_target(t, k) for k in kept):
                kept.append(t)
        return sorted(kept, key=lambda t: t.id)

    def _same_target(self, a: Track, b: Track) -> bool:
        """d^2 of the two positions under the sum of their covariances (2 x 2, written out)."""
        y0, y1 = float(a.x[0] - b.x[0]), float(a.x[1] - b.x[1])
        s00, s01, s11 = float(a.P[0, 0] + b.P[0, 0]), float(a.P[0, 1] + b.P[0, 1]), float(a.P[1, 1] + b.P[1, 1])
        d2 = (s11 * y0 * y0 - 2.0 * s01 * y0 * y1 + s00 * y1 * y1) / (s00 * s11 - s01 * s01)
        return d2 <= self.params.merge_chi2

    def mahalanobis2(self, tracks: list[Track], z: np.ndarray) -> np.ndarray:
        """(n_tracks, n_detections) squared Mahalanobis distances y' S^-1 y,
        with S = C P- C' + R, the 2 x 2 inverse written out."""
        d2 = np.empty((len(tracks), len(z)))
        r = self.params.meas_sigma_m**2
        for i, track in enumerate(tracks):
            y = z - track.x[:2]  # innovations z - C x-, one per row
            a, b, c = track.P[0, 0] + r, track.P[0, 1], track.P[1, 1] + r  # S = C P- C' + R
            det = a * c - b * b
            d2[i] = (c * y[:, 0] ** 2 - 2.0 * b * y[:, 0] * y[:, 1] + a * y[:, 1] ** 2) / det
        return d2

    def _correct(self, track: Track, z: np.ndarray, step: int) -> None:
        # L = P- C'(C P- C' + R)^-1,  x+ = x- + L (z - C x-),  P+ = (I - L C) P-
        track.x, track.P = kf_update(track.x, track.P, z, self.R, H=self.C)
        track.hits += 1
        track.last_hit_step = step
        # A tentative track reaching this point is inside its window:
        # predict_to deletes it at step born_step + confirm_window.
        if track.hits >= self.params.confirm_hits:
            track.confirmed = True

    @staticmethod
    def _require_at(state: TrackerState, step: int) -> None:
        for track in state.tracks:
            if track.step != step:
                raise ValueError(f"track {track.id} is at step {track.step}, not {step}")

    @staticmethod
    def _check_unique(state: TrackerState, births: list[Track]) -> None:
        """A new id already in use means a batch was applied twice."""
        taken = {t.id for t in state.tracks}
        for track in births:
            if track.id in taken:
                raise ValueError(f"duplicate track id {track.id}: batch applied twice?")

    def _new_track(self, track_id: str, z: np.ndarray, step: int) -> Track:
        """x = (z, 0, 0), P = diag(sigma_m^2, sigma_m^2, v0^2, v0^2)."""
        p = self.params
        var = [p.meas_sigma_m**2] * 2 + [p.init_speed_sigma_mps**2] * 2
        return Track(
            id=track_id,
            x=np.array([z[0], z[1], 0.0, 0.0]),
            P=np.diag(var),
            step=step,
            born_step=step,
            hits=1,
            confirmed=p.confirm_hits <= 1,
            last_hit_step=step,
        )

    def confirmed(self, state: TrackerState) -> list[Track]:
        """The confirmed tracks, in id order (the state's own objects)."""
        return [t for t in state.tracks if t.confirmed]
