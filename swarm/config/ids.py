"""Ids as a person reads them: ``uav-2`` before ``uav-10``.

For presentation only (summaries, figures, messages). Anything that decides
a result (stepping order, canonical message order, random draw order, metric
accumulation) keeps plain string order, so that every bit stays the same.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable

_DIGITS = re.compile(r"(\d+)")


@functools.lru_cache(maxsize=4096)  # a run's ids, sorted again every step (the world's snapshots of 64 UAVs)
def natural_key(s: str) -> tuple[tuple[str | int, ...], str]:
    """A sort key that orders the digit runs of ``s`` by value.

    ``re.split`` with a capturing group puts text at even and digit runs at
    odd positions, so two keys compare str with str and int with int; the
    string itself breaks ties (``uav-02`` and ``uav-2``)."""
    parts = tuple(int(p) if i % 2 else p for i, p in enumerate(_DIGITS.split(s)))
    return parts, s


def natural_sorted(ids: Iterable[str]) -> list[str]:
    """``ids`` in natural order."""
    return sorted(ids, key=natural_key)
