"""filterpy's Kalman predict and update, memoised on the bits of their inputs.

Theory of operation. ``predict`` and ``update`` are pure functions of the
state ``(x, P)`` (and the measurement ``z``), the matrices being fixed per
tracker. The same filter steps recur on the same bits all the time: in one
process the UAVs and the oracle fold the same records; a rollback replays
steps already folded, and every track a late record does not touch goes
through exactly the steps it went through before. So each result is kept,
keyed by the bytes of the inputs, and a repeat costs a dictionary lookup
instead of filterpy's dozen numpy calls. The result is the same object for
every caller, so it is returned read-only: tracks replace their ``x`` and
``P``, they never write into them (a write raises).

The cache is bounded (``entries``); when full, the oldest entry goes.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update

KF_MEMO_ENTRIES = 8192  # a few thousand states: a replay window's worth for dozens of tracks


def frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (in place), for sharing."""
    a.setflags(write=False)
    return a


class KalmanMemo:
    """``predict(x, P)`` with ``F``, ``Q`` and ``update(x, P, z)`` with ``R``,
    ``H`` fixed, as filterpy computes them, memoised (see the module)."""

    def __init__(self, F: np.ndarray, Q: np.ndarray, R: np.ndarray, H: np.ndarray,
                 entries: int = KF_MEMO_ENTRIES) -> None:
        self.F, self.Q, self.R, self.H = F, Q, R, H
        self.entries = entries
        self._predicted: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._updated: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.hits = self.misses = 0

    def predict(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes() + P.tobytes()
        out = self._predicted.get(key)
        if out is None:
            xp, Pp = kf_predict(x, P, F=self.F, Q=self.Q)  # x- = A x+,  P- = A P+ A' + Q
            out = self._keep(self._predicted, key, xp, Pp)
        else:
            self.hits += 1
        return out

    def update(self, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes() + P.tobytes() + np.asarray(z, dtype=np.float64).tobytes()
        out = self._updated.get(key)
        if out is None:
            # L = P- C'(C P- C' + R)^-1,  x+ = x- + L (z - C x-),  P+ = (I - L C) P- (Joseph form)
            xu, Pu = kf_update(x, P, z, self.R, H=self.H)
            out = self._keep(self._updated, key, xu, Pu)
        else:
            self.hits += 1
        return out

    def _keep(self, table: dict[bytes, tuple[np.ndarray, np.ndarray]], key: bytes,
              x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.misses += 1
        if len(table) >= self.entries:
            del table[next(iter(table))]  # the oldest
        out = table[key] = (frozen(x), frozen(P))
        return out
