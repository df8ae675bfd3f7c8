"""What the schema says of one key: its type, bounds and allowed values."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    """A key: ``type`` is "float" | "int" | "str" | "strs" (array of strings) | "floats"
    (a non-empty array of numbers, each within the bounds) | "tables" (array of
    tables) | "table"."""

    type: str
    lo: float | None = None  # for "tables": the least number of items
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    length: int = 0  # 0: a scalar; n: an array of n numbers
    pattern: str | None = None
    variant: tuple[str, ...] = ()  # allowed, and required, only for these values of `kind`
    required: bool = True  # a "table" that is not required is optional, and so are its keys


POS, NONNEG, UNIT = Field("float", 0, lo_open=True), Field("float", 0), Field("float", 0, 1)
NUM, VEC = Field("float"), Field("float", length=2)
UAV_ID = Field("str", pattern=r"[A-Za-z0-9_-]+")
