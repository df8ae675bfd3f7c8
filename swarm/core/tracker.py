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
  ``(I - L C) P-`` for the optimal gain and numerically symmetric), in one
  compiled call each, with an arithmetic order of our own that gives the
  same bits on every machine (:mod:`swarm.core.kalman`).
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

import math
from dataclasses import dataclass, field
from operator import attrgetter
from typing import cast

import numpy as np

from swarm.core.kalman import Kalman, frozen
from swarm.core.lsap import linear_sum_assignment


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
        var = max(self.P.item(0), self.P.item(5))  # P[0, 0], P[1, 1] as Python floats
        # IEEE sqrt is correctly rounded, so math.sqrt equals np.sqrt bit for bit;
        # np.sqrt's nan for a negative variance is kept (math.sqrt would raise).
        return math.sqrt(var) if not var < 0.0 else math.nan

    def copy(self) -> Track:
        # the tracker's x and P are read-only values, replaced and never written: shared
        x = self.x.copy() if self.x.flags.writeable else self.x
        P = self.P.copy() if self.P.flags.writeable else self.P
        return Track(self.id, x, P, self.step, self.born_step, self.hits, self.confirmed, self.last_hit_step)


_BY_ID = attrgetter("id")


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


def _line_pick(costs: list[float], gate_chi2: float) -> int | None:
    """What :func:`gated_assignment` keeps of a single row (or column), for a
    finite gate: -1 if no entry is inside the gate (whatever the solver
    picks is dropped), else the index of the smallest admissible entry when
    it is unique and finite (then it is the one optimum: gated-out entries
    cost ``big`` > gate). None when that is not certain (a tie, or -inf):
    the solver's own tie-breaking (or error) must decide."""
    pick, best, tied = -1, math.inf, False
    for i, d in enumerate(costs):
        if d <= gate_chi2:  # admissible: never nan, and < inf as the gate is finite
            if d < best:
                pick, best, tied = i, d, False
            elif d == best:
                tied = True
    if pick == -1:
        return -1
    return None if tied or not math.isfinite(best) else pick


def _assign(d2: list[list[float]], n_det: int, gate_chi2: float) -> list[tuple[int, int]]:
    """:func:`gated_assignment` over rows of floats; one track or one
    detection is settled without the solver when :func:`_line_pick` is sure."""
    if not d2 or n_det == 0:
        return []
    if (len(d2) == 1 or n_det == 1) and math.isfinite(gate_chi2):  # (an infinite gate makes ``big`` inf)
        line = d2[0] if len(d2) == 1 else [row[0] for row in d2]
        pick = _line_pick(line, gate_chi2)
        if pick == -1:
            return []
        if pick is not None:
            return [(0, pick)] if len(d2) == 1 else [(pick, 0)]
    return gated_assignment(np.array(d2), gate_chi2)


def _strength(t: Track) -> tuple[int, str]:
    """Merge order: more hits first, then the earlier id."""
    return -t.hits, t.id


def _merge_key(t: Track) -> tuple[float, float, float, float, float]:
    """(px, py, P00, P01, P11) as Python floats, for :meth:`Tracker._same_target`."""
    x, P = t.x, t.P
    return x.item(0), x.item(1), P.item(0), P.item(1), P.item(5)


class Tracker:
    """Operations over a :class:`TrackerState`; holds only parameters and
    the precomputed matrices ``A``, ``Q``, ``R``, ``C``.

    The hot path works on Python floats (``ndarray.item``) where the problem
    is a handful of scalars: IEEE + - * / and sqrt round the same in Python
    as in numpy, and the operations are written in numpy's order, so the
    bits are the same without numpy's per-call overhead."""

    def __init__(self, params: TrackerParams) -> None:
        self.params = params
        self.A = cv_transition(params.dt_s)
        self.Q = white_accel_noise(params.dt_s, params.process_noise_mps2)
        self.R = params.meas_sigma_m**2 * np.eye(2)
        self.C = position_measurement()
        self._r = params.meas_sigma_m**2  # R's diagonal
        # a new track's P: diag(sigma_m^2, sigma_m^2, v0^2, v0^2), read-only, shared by births
        self._P0 = frozen(np.diag([params.meas_sigma_m**2] * 2 + [params.init_speed_sigma_mps**2] * 2))
        self.kf = Kalman(self.A, self.Q, self.R, self.C)  # filterpy's predict and update, compiled

    # -- prediction and deletion -------------------------------------------

    def predict_to(self, state: TrackerState, step: int) -> list[Track]:
        """Predict every track older than ``step`` forward to it, one KF
        predict per step; then delete lost tracks (sigma > lost_sigma_m) and
        tentative tracks whose confirmation window has passed. Returns the
        deleted confirmed tracks (lost), in id order."""
        for track in state.tracks:
            if track.step > step:
                raise ValueError(f"track {track.id} is at step {track.step} > {step}")
        predict = self.kf.predict
        for track in state.tracks:
            if track.step < step:  # a track already at ``step`` is left alone
                x, P = track.x, track.P
                for _ in range(step - track.step):
                    x, P = predict(x, P)  # x- = A x+,  P- = A P+ A' + Q
                track.x, track.P, track.step = x, P, step
        lost: list[Track] = []
        alive: list[Track] = []
        for track in state.tracks:  # one pass: _is_lost once per track
            is_lost = self._is_lost(track)
            if track.confirmed and is_lost:
                lost.append(track)
            if not (is_lost or self._expired(track, step)):
                alive.append(track)
        state.tracks = alive
        return lost

    def _is_lost(self, track: Track) -> bool:
        return track.sigma_m > self.params.lost_sigma_m

    def _expired(self, track: Track, step: int) -> bool:
        """Still tentative after its confirmation window."""
        return not track.confirmed and step - track.born_step >= self.params.confirm_window

    # -- measurement update --------------------------------------------------

    def update(
        self, state: TrackerState, step: int, detections: np.ndarray, origin: str
    ) -> list[str]:
        """Apply one batch of detections (N, 2) taken at ``step`` by
        ``origin``. Tracks must already be at ``step`` (see :meth:`predict_to`).
        Associated detections update their tracks (sequential KF updates if
        several batches arrive at one step); the others start tentative
        tracks. Returns the ids of the tracks this batch updated, in id order."""
        return [t.id for t in self.update_tracks(state, step, detections, origin)]

    def update_tracks(
        self, state: TrackerState, step: int, detections: np.ndarray, origin: str
    ) -> list[Track]:
        """:meth:`update`, returning the updated tracks themselves (the
        state's objects, in id order) rather than their ids."""
        z_all = np.asarray(detections, dtype=float).reshape(-1, 2)
        self._require_at(state, step)
        tracks = state.tracks
        d2 = self._d2_rows(tracks, z_all)
        pairs = _assign(d2, len(z_all), self.params.gate_chi2)
        assigned = {di for _, di in pairs}
        birth_chi2 = self.params.birth_chi2
        births = [
            self._new_track(f"{origin}:{step}:{i}", z_all[i], step)
            for i in range(len(z_all))
            if i not in assigned and not any(row[i] <= birth_chi2 for row in d2)  # not near a track
        ]
        if births:
            self._check_unique(state, births)
        for ti, di in pairs:
            self._correct(tracks[ti], z_all[di], step)
        updated = {tracks[ti].id for ti, _ in pairs}
        state.tracks = self._merge(sorted(tracks + births, key=_BY_ID))
        return [t for t in state.tracks if t.id in updated] if updated else []

    def _merge(self, tracks: list[Track]) -> list[Track]:
        """Drop tracks that duplicate a stronger one (more hits, then earlier
        id). ``tracks`` is in id order, and so is the result."""
        if len(tracks) < 2:
            return tracks
        kept: list[Track] = []
        kept_keys: list[tuple[float, float, float, float, float]] = []
        for t in sorted(tracks, key=_strength):
            key = _merge_key(t)
            for k in kept_keys:
                if self._same_target(key, k):
                    break
            else:
                kept.append(t)
                kept_keys.append(key)
        if len(kept) == len(tracks):  # none dropped: ``tracks`` is already the id-ordered answer
            return tracks
        return sorted(kept, key=_BY_ID)

    def _same_target(
        self, a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]
    ) -> bool:
        """d^2 of the two positions under the sum of their covariances (2 x 2,
        written out), from two :func:`_merge_key` tuples."""
        y0, y1 = a[0] - b[0], a[1] - b[1]
        s00, s01, s11 = a[2] + b[2], a[3] + b[3], a[4] + b[4]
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

    def _d2_rows(self, tracks: list[Track], z: np.ndarray) -> list[list[float]]:
        """:meth:`mahalanobis2` as rows of Python floats, operation for
        operation (numpy's ``y ** 2`` is ``y * y``). A singular S falls back to
        numpy, whose inf / nan Python's division would raise on."""
        zs = z.tolist()
        r = self._r
        rows = []
        for track in tracks:
            x, P = track.x, track.P
            x0, x1 = x.item(0), x.item(1)
            a, b, c = P.item(0) + r, P.item(1), P.item(5) + r  # S = C P- C' + R
            det = a * c - b * b
            if det == 0.0:
                return cast(list[list[float]], self.mahalanobis2(tracks, z).tolist())
            row = []
            for z0, z1 in zs:
                y0, y1 = z0 - x0, z1 - x1  # the innovation z - C x-
                row.append((c * (y0 * y0) - 2.0 * b * y0 * y1 + a * (y1 * y1)) / det)
            rows.append(row)
        return rows

    def _correct(self, track: Track, z: np.ndarray, step: int) -> None:
        # L = P- C'(C P- C' + R)^-1,  x+ = x- + L (z - C x-),  P+ = (I - L C) P-
        track.x, track.P = self.kf.update(track.x, track.P, z)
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
        return Track(
            id=track_id,
            x=frozen(np.array([z[0], z[1], 0.0, 0.0])),
            P=self._P0,
            step=step,
            born_step=step,
            hits=1,
            confirmed=self.params.confirm_hits <= 1,
            last_hit_step=step,
        )

    def confirmed(self, state: TrackerState) -> list[Track]:
        """The confirmed tracks, in id order (the state's own objects)."""
        return [t for t in state.tracks if t.confirmed]
