"""Reading and checking a sweep file (the format is in the package docstring).

Everything is checked here, before any run starts: the file's own keys and
values first, then every point's scenario (``jobs.build_jobs``). A problem
raises :class:`SweepError`, which names the file and the key.

Choices: keys may be quoted dotted paths (``"network.loss" = [...]``) or TOML
nested tables (``[grid.network] loss = [...]``): nested tables are flattened
into dotted paths, so a table is never a value. ``seed`` cannot be swept or
set (``seeds`` says which seeds run); a key cannot be both in ``[set]`` and
swept; a list of values may not hold the same value twice (two points would
be the same runs).
"""

from __future__ import annotations

import itertools
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

TOP_KEYS = ("name", "base", "seeds", "set", "grid", "points")
NAME = re.compile(r"[A-Za-z0-9_.-]+")


class SweepError(ValueError):
    """A bad sweep: ``file`` is the sweep file, ``path`` the key in it ('' for the whole file)."""

    def __init__(self, file: str, path: str, message: str) -> None:
        super().__init__(f"sweep error in {file}{f' at {path}' if path else ''}: {message}")
        self.file, self.path, self.message = file, path, message

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:
        return (type(self), (self.file, self.path, self.message))


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file. ``points`` are in run order: the grid's cartesian
    product with the last key varying fastest, or the ``[[points]]`` as listed."""

    name: str
    file: str
    base: str | None  # the base scenario's path, resolved against the sweep file's folder
    seeds: tuple[int, ...]
    fixed: dict[str, Any]  # [set]
    keys: tuple[str, ...]  # the swept keys, in the file's order
    points: tuple[dict[str, Any], ...]
    spec: dict[str, Any]  # the file's table as read, for sweep.json


def _show(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted key paths: ``{"a": {"b": 1}}`` -> ``{"a.b": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _read(file: str) -> dict[str, Any]:
    try:
        with open(file, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise SweepError(file, "", f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(file, "", f"invalid TOML: {exc}") from None


def _name(file: str, raw: dict[str, Any]) -> str:
    name = raw.get("name", Path(file).stem)
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise SweepError(file, "name", f"must be a string of letters, digits, '_', '-', '.', got {_show(name)}")
    return name


def _base(file: str, raw: dict[str, Any]) -> str | None:
    if "base" not in raw:
        return None
    base = raw["base"]
    if not isinstance(base, str) or not base:
        raise SweepError(file, "base", f"expected a scenario file's path, got {_show(base)}")
    return str(Path(file).parent / base)


def _seeds(file: str, raw: dict[str, Any]) -> tuple[int, ...]:
    if "seeds" not in raw:
        raise SweepError(file, "seeds", "missing key: an int n (seeds 1..n) or a list of seeds")
    seeds = raw["seeds"]
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise SweepError(file, "seeds", f"must be >= 1, got {seeds}")
        return tuple(range(1, seeds + 1))
    if not isinstance(seeds, list) or not seeds:
        raise SweepError(file, "seeds", f"expected an int >= 1 or a non-empty list of ints, got {_show(seeds)}")
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise SweepError(file, f"seeds[{i}]", f"expected an int >= 0, got {_show(s)}")
    if len(set(seeds)) != len(seeds):
        raise SweepError(file, "seeds", f"a seed appears twice in {seeds}")
    return tuple(seeds)


def _table(file: str, raw: dict[str, Any], key: str) -> dict[str, Any]:
    table = raw.get(key, {})
    if not isinstance(table, dict):
        raise SweepError(file, key, f"expected a table, got {_show(table)}")
    flat = flatten(table)
    if "seed" in flat:
        raise SweepError(file, f"{key}.seed", "the seed is not set here: use the top-level seeds")
    return flat


def _grid(file: str, grid: dict[str, Any]) -> list[dict[str, Any]]:
    if not grid:
        raise SweepError(file, "grid", "empty: it needs at least one key with a list of values")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(file, f"grid.{key}", f"expected a non-empty list of values, got {_show(values)}")
        for i, v in enumerate(values):
            if v in values[:i]:
                raise SweepError(file, f"grid.{key}", f"the value {v!r} appears twice")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*grid.values())]


def _points(file: str, points: Any) -> list[dict[str, Any]]:
    if not isinstance(points, list) or not points:
        raise SweepError(file, "points", f"expected a non-empty array of tables, got {_show(points)}")
    out: list[dict[str, Any]] = []
    for i, point in enumerate(points):
        if not isinstance(point, dict) or not point:
            raise SweepError(file, f"points[{i}]", f"expected a non-empty table, got {_show(point)}")
        flat = flatten(point)
        if "seed" in flat:
            raise SweepError(file, f"points[{i}].seed", "the seed is not set here: use the top-level seeds")
        if out and set(flat) != set(out[0]):
            raise SweepError(file, f"points[{i}]", f"sets keys {sorted(flat)}, but points[0] sets {sorted(out[0])}")
        if flat in out:
            raise SweepError(file, f"points[{i}]", f"the same point as points[{out.index(flat)}]")
        out.append({k: flat[k] for k in out[0]} if out else flat)
    return out


def _swept(file: str, raw: dict[str, Any]) -> list[dict[str, Any]]:
    if "grid" in raw and "points" in raw:
        raise SweepError(file, "points", "a sweep has either [grid] or [[points]], not both")
    if "grid" in raw:
        return _grid(file, _table(file, raw, "grid"))
    if "points" in raw:
        return _points(file, raw["points"])
    raise SweepError(file, "grid", "missing: a sweep needs a [grid] table or [[points]]")


def load_sweep(file: str | Path) -> Sweep:
    """Read and check the sweep file (but not its points' scenarios: ``build_jobs`` does)."""
    file = str(file)
    raw = _read(file)
    for key in raw:
        if key not in TOP_KEYS:
            raise SweepError(file, key, f"unknown key; allowed keys: {', '.join(TOP_KEYS)}")
    fixed, points = _table(file, raw, "set"), _swept(file, raw)
    keys = tuple(points[0])
    for key in keys:
        if key in fixed:
            raise SweepError(file, f"set.{key}", "set in [set] and swept too")
    return Sweep(_name(file, raw), file, _base(file, raw), _seeds(file, raw), fixed, keys, tuple(points), raw)
