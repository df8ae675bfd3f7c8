"""Bounded tables for the memos of the fold's hot path (footprints, track
imprints): a dict in insertion order, whose oldest entry goes
when it is full. A table that moves an entry to the end on a hit (pop, then
put back) evicts the least recently used one instead."""

from __future__ import annotations

from collections import OrderedDict
from typing import TypeVar

K = TypeVar("K")
V = TypeVar("V")


def keep(table: dict[K, V], key: K, value: V, limit: int) -> V:
    """Store ``value`` under ``key``, first dropping the oldest entry if
    ``table`` holds ``limit`` already; returns ``value``. An ``OrderedDict``
    drops it in constant time (a plain dict's first entry is found past the
    slots its earlier evictions left: thousands in a big swarm's tables)."""
    if len(table) >= limit:
        if isinstance(table, OrderedDict):
            table.popitem(last=False)
        else:
            del table[next(iter(table))]
    table[key] = value
    return value
