"""Named random generators derived from a run's seed (in the config ring: the
seed is the scenario's, and a fleet's random layout is drawn at load).

Every random thing in a run draws from a generator made here from the run's
seed and a name (for example ``rng_for(seed, "target", "t1")``), so that one
stream never depends on how many numbers another stream consumed, and the
same name gives the same numbers in any process.
"""

from __future__ import annotations

import hashlib

import numpy as np


def name_key(*names: str | int) -> list[int]:
    """Stable 32-bit words for a name path (Python's ``hash`` is salted)."""
    text = "/".join(str(n) for n in names).encode()
    digest = hashlib.sha256(text).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


def rng_for(seed: int, *names: str | int) -> np.random.Generator:
    """A PCG64 generator keyed by ``(seed, names...)``."""
    seq = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *name_key(*names)])
    return np.random.Generator(np.random.PCG64(seq))
