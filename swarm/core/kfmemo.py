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

A miss runs filterpy's own sequence of numpy operations (the same ``dot``
calls in the same order, the same LAPACK inverse), without its per-call
argument handling: the same bits, about twice as fast (``tests/test_memos.py``
checks them against filterpy itself). A non-finite inverse (a singular
``S``, which ``numpy.linalg.inv`` would refuse) goes to filterpy's
``update``, whose fallback for that case is kept as it is.

The cache is bounded (``entries``); when full, the oldest entry goes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy import dot

from swarm.core.memo import keep

# the LAPACK inverse ``numpy.linalg.inv`` calls, without its checks (a singular
# matrix gives non-finite values instead of an error; see ``update``)
_inv = getattr(getattr(np.linalg, "_umath_linalg", None), "inv", None)


def _inverse(S: np.ndarray) -> np.ndarray:
    """S^-1; non-finite values for a singular S (which ``update`` hands to filterpy)."""
    if _inv is not None:
        return _inv(S, signature="d->d")
    try:
        return np.linalg.inv(S)
    except np.linalg.LinAlgError:
        return np.full_like(S, np.nan)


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
        self._FT, self._HT, self._I = F.T, H.T, np.eye(F.shape[0])
        self.entries = entries
        self._predicted: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._updated: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self.hits = self.misses = 0

    def predict(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes() + P.tobytes()
        out = self._predicted.get(key)
        if out is None:
            # filterpy's predict, operation for operation (its B u is the integer 0, alpha 1)
            xp = dot(self.F, x) + 0  # x- = A x+
            Pp = 1.0 * dot(dot(self.F, P), self._FT) + self.Q  # P- = A P+ A' + Q
            out = self._keep(self._predicted, key, xp, Pp)
        else:
            self.hits += 1
        return out

    def update(self, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes() + P.tobytes() + np.asarray(z, dtype=np.float64).tobytes()
        out = self._updated.get(key)
        if out is None:
            xu, Pu = self._update(x, P, z)
            out = self._keep(self._updated, key, xu, Pu)
        else:
            self.hits += 1
        return out

    def _update(self, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """filterpy's update, operation for operation:
        L = P- C'(C P- C' + R)^-1,  x+ = x- + L (z - C x-),
        P+ = (I - L C) P- (I - L C)' + L R L' (the Joseph form of (I - L C) P-)."""
        H, R = self.H, self.R
        y = np.asarray(z, dtype=np.float64).reshape(-1) - dot(H, x)
        S = dot(dot(H, P), self._HT) + R
        S_inv = _inverse(S)
        if not all(map(math.isfinite, S_inv.flat)):
            # rare: imported here, as filterpy.kalman pulls in scipy.stats (0.3 s at every process start)
            from filterpy.kalman import update as kf_update

            return kf_update(x, P, z, R, H=H)
        K = dot(dot(P, self._HT), S_inv)
        x = x + dot(K, y)
        I_KH = self._I - dot(K, H)
        return x, dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)

    def _keep(self, table: dict[bytes, tuple[np.ndarray, np.ndarray]], key: bytes,
              x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.misses += 1
        return keep(table, key, (frozen(x), frozen(P)), self.entries)
