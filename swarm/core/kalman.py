"""The Kalman filter's predict and update, in one compiled call each.

Theory of operation. The equations are filterpy's ``predict`` and
``update`` (the update writes P+ in the Joseph form)::

    x- = F x+,  P- = (F P+) F' + Q
    y = z - H x-,  S = (H P-) H' + R,  K = (P- H') S^-1,  x+ = x- + K y
    P+ = ((I - K H) P-) (I - K H)' + (K R) K'

with our own arithmetic, fixed so that it gives the same bits on every
machine: each matrix product entry is ``a0 b0 + a1 b1 + ...`` summed left
to right in plain IEEE double (no fused multiply-add), and the 2 x 2
``S^-1`` is ``[[d, -b], [-c, a]] / (a d - b c)``. numpy's ``dot`` hands the
same products to BLAS, whose kernels sum in an order (and with fused
multiply-adds) that depends on the CPU, so filterpy's bits do too; ours
agree with filterpy's to 1e-12 or better (``tests/test_kalman.py``).

The C kernels (``_kernels.c``, see :mod:`swarm.core.kernels`) do it in one
call each: a filter step costs about a microsecond instead of filterpy's
dozen numpy calls. Without the extension, :func:`_predict` and
:func:`_update` do the same operations in numpy (elementwise, so the same
bits). Measurements are 2-D (the camera's ground position). A singular
``S`` (det 0 or not finite) goes to filterpy's own ``update``, whose
handling of that case is kept as it is.

Results are read-only arrays: tracks replace their ``x`` and ``P``, never
write into them, so a copied track shares them.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from swarm.core import kernels


def frozen(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only (in place), for sharing."""
    a.setflags(write=False)
    return a


def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b, each entry summed left to right from the first product."""
    s = a[:, :1] * b[:1, :]
    for t in range(1, a.shape[1]):
        s = s + a[:, t : t + 1] * b[t : t + 1, :]
    return cast(np.ndarray, s)


def _predict(F: np.ndarray, Q: np.ndarray, x: np.ndarray, P: np.ndarray, xo: np.ndarray, Po: np.ndarray) -> None:
    xo[:] = _mm(F, x.reshape(-1, 1)).reshape(-1)  # x- = A x+
    Po[:] = _mm(_mm(F, P), F.T) + Q  # P- = A P+ A' + Q


def _update(H: np.ndarray, R: np.ndarray, x: np.ndarray, P: np.ndarray, z: np.ndarray,
            xo: np.ndarray, Po: np.ndarray) -> bool:
    y = z - _mm(H, x.reshape(-1, 1)).reshape(-1)  # the innovation z - C x-
    S = _mm(_mm(H, P), H.T) + R
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    if not (det != 0.0 and np.isfinite(det)):
        return False
    S_inv = np.array([[S[1, 1], -S[0, 1]], [-S[1, 0], S[0, 0]]]) / det
    K = _mm(_mm(P, H.T), S_inv)  # L = P- C' S^-1
    xo[:] = x + _mm(K, y.reshape(-1, 1)).reshape(-1)  # x+ = x- + L y
    I_KH = np.eye(len(x)) - _mm(K, H)
    Po[:] = _mm(_mm(I_KH, P), I_KH.T) + _mm(_mm(K, R), K.T)  # P+ (Joseph form)
    return True


_lib = kernels._kernels  # what the filter calls: compiled when built, else the numpy versions above
_c_predict = _lib.kf_predict if _lib is not None else _predict
_c_update = _lib.kf_update if _lib is not None else _update


class Kalman:
    """``predict(x, P)`` with ``F``, ``Q`` and ``update(x, P, z)`` with ``R``,
    ``H`` fixed (see the module)."""

    def __init__(self, F: np.ndarray, Q: np.ndarray, R: np.ndarray, H: np.ndarray) -> None:
        F, Q, R, H = (frozen(np.array(m, dtype=np.float64, order="C")) for m in (F, Q, R, H))
        n = F.shape[0]
        if F.shape != (n, n) or Q.shape != (n, n) or H.shape != (2, n) or R.shape != (2, 2) or n > 8:
            raise ValueError(f"Kalman: F, Q must be n x n (n <= 8), H 2 x n, R 2 x 2; got "
                             f"{F.shape}, {Q.shape}, {H.shape}, {R.shape}")
        self.F, self.Q, self.R, self.H, self.n = F, Q, R, H, n

    def predict(self, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xo, Po = np.empty(self.n), np.empty((self.n, self.n))
        _c_predict(self.F, self.Q, x, P, xo, Po)
        return frozen(xo), frozen(Po)

    def update(self, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, dtype=np.float64)
        xo, Po = np.empty(self.n), np.empty((self.n, self.n))
        if not _c_update(self.H, self.R, x, P, z, xo, Po):
            # rare: imported here, as filterpy.kalman pulls in scipy.stats (0.3 s at every process start)
            from filterpy.kalman import update as kf_update

            xo, Po = (np.array(a, dtype=np.float64) for a in kf_update(x, P, z, self.R, H=self.H))
        return frozen(xo), frozen(Po)
