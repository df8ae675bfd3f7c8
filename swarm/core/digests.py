"""Fingerprints of a probability map: what the timeline and the summary carry."""

from __future__ import annotations

import hashlib
import zlib

import numpy as np


def map_sha256(q: np.ndarray) -> str:
    """sha256 of the map's float64 bytes (C order): the summary's digest."""
    return hashlib.sha256(np.ascontiguousarray(q, dtype=np.float64).data).hexdigest()


def map_crc32(q: np.ndarray) -> str:
    """CRC-32 of the map's float64 bytes: the per-step digest of the timeline
    (3x cheaper than sha256 on the hot path; any change of a bit shows, and
    the summary's final sha256 backs it)."""
    return f"{zlib.crc32(np.ascontiguousarray(q, dtype=np.float64).data):08x}"
