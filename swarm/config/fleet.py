"""``[fleet]``: a swarm declared in one table, expanded into ``[[uavs]]``.

A scenario with a ``[fleet]`` table gets its UAVs from it, and the fleet
replaces any ``[[uavs]]`` (the default scenario's two included); the
resolved scenario (``scenario.toml`` in a run folder) lists the UAVs it
made, with no fleet table. The keys::

    [fleet]
    count = 64                 # how many UAVs
    id_prefix = "uav-"         # ids uav-01 .. uav-64: numbers padded to the count's width,
                               # so plain and natural order agree (areas go out in that order)
    layout = "line"            # origin | line | grid | circle | random
    altitudes_m = [239, 234]   # handed out in turn
    heading_deg = 45           # origin, line, grid: every UAV's heading

- ``origin``: all at ``position_m`` (default [0, 0], the chapter's home);
- ``line``: evenly from ``start_m`` to ``end_m`` (default: along the flying
  zone's lower edge);
- ``grid``: rows and columns as square as the zone's shape allows, evenly
  over the flying zone (cell centres);
- ``circle``: evenly on a circle (``center_m``, default the zone's centre;
  ``radius_m``, default a quarter of the zone's smaller side), each heading
  along the circle, counter-clockwise;
- ``random``: uniform over the flying zone, headings uniform, from the
  scenario's seed (``rng_for(seed, "fleet")``).

Search areas go out in turn, as for any UAVs: UAV number i (ids sorted)
searches area i mod the number of areas (``agents/brain.py``). Every other
key of a UAV comes from ``[uav_defaults]``.
"""

from __future__ import annotations

import math
from typing import Any

from swarm.config.rng import rng_for
from swarm.config.schema import ScenarioError
from swarm.config.vocab import LAYOUTS

Raw = dict[str, Any]
KEYS = ("count", "id_prefix", "layout", "altitudes_m", "heading_deg", "position_m", "start_m", "end_m",
        "center_m", "radius_m")
MAX_COUNT = 4096


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _point(fleet: Raw, key: str, default: tuple[float, float]) -> tuple[float, float]:
    v = fleet.get(key, list(default))
    if not (isinstance(v, list) and len(v) == 2 and all(_num(x) for x in v)):
        raise ScenarioError(f"fleet.{key}", f"must be [x, y] in metres, got {v!r}")
    return float(v[0]), float(v[1])


def _checked(fleet: Any) -> tuple[int, str, str, list[float], float]:
    if not isinstance(fleet, dict):
        raise ScenarioError("fleet", f"must be a table, got {fleet!r}")
    unknown = sorted(set(fleet) - set(KEYS))
    if unknown:
        raise ScenarioError(f"fleet.{unknown[0]}", f"unknown key (known: {', '.join(KEYS)})")
    count = fleet.get("count")
    if not (isinstance(count, int) and not isinstance(count, bool) and 1 <= count <= MAX_COUNT):
        raise ScenarioError("fleet.count", f"must be an integer in [1, {MAX_COUNT}], got {count!r}")
    prefix = fleet.get("id_prefix", "uav-")
    if not (isinstance(prefix, str) and prefix and prefix.strip() == prefix and not prefix[-1].isdigit()):
        raise ScenarioError("fleet.id_prefix", f"must be a non-empty string not ending in a digit, got {prefix!r}")
    layout = fleet.get("layout", "origin")
    if layout not in LAYOUTS:
        raise ScenarioError("fleet.layout", f"must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    alts = fleet.get("altitudes_m")
    if alts is not None and not (isinstance(alts, list) and alts and all(_num(a) and a > 0 for a in alts)):
        raise ScenarioError("fleet.altitudes_m", f"must be a non-empty list of altitudes > 0, got {alts!r}")
    heading = fleet.get("heading_deg", 45.0)
    if not _num(heading):
        raise ScenarioError("fleet.heading_deg", f"must be a number, got {heading!r}")
    return count, prefix, layout, [float(a) for a in alts] if alts else [], float(heading)


def _grid(n: int, x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    cols = max(1, min(n, round(math.sqrt(n * (x1 - x0) / max(y1 - y0, 1e-9)))))
    rows = math.ceil(n / cols)
    return [(x0 + (x1 - x0) * (i % cols + 0.5) / cols, y0 + (y1 - y0) * (i // cols + 0.5) / rows) for i in range(n)]


def _poses(raw: Raw, fleet: Raw, n: int, layout: str, heading: float) -> list[tuple[float, float, float]]:
    zone = raw.get("mission", {}).get("flying_zone", {})
    (x0, y0), (x1, y1) = zone.get("min_m", [0.0, 0.0]), zone.get("max_m", [0.0, 0.0])
    if layout == "origin":
        p = _point(fleet, "position_m", (0.0, 0.0))
        return [(p[0], p[1], heading)] * n
    if layout == "line":
        a, b = _point(fleet, "start_m", (x0, y0)), _point(fleet, "end_m", (x1, y0))
        f = [i / (n - 1) if n > 1 else 0.5 for i in range(n)]
        return [(a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, heading) for t in f]
    if layout == "grid":
        return [(x, y, heading) for x, y in _grid(n, x0, y0, x1, y1)]
    if layout == "circle":
        c = _point(fleet, "center_m", ((x0 + x1) / 2, (y0 + y1) / 2))
        r = fleet.get("radius_m", min(x1 - x0, y1 - y0) / 4)
        if not (_num(r) and r >= 0):
            raise ScenarioError("fleet.radius_m", f"must be a number >= 0, got {r!r}")
        angles = [2 * math.pi * i / n for i in range(n)]
        return [(c[0] + r * math.cos(a), c[1] + r * math.sin(a), math.degrees(a) + 90.0) for a in angles]
    rng = rng_for(int(raw.get("seed", 0)), "fleet")
    xy = rng.uniform([x0, y0], [x1, y1], size=(n, 2))
    hd = rng.uniform(0.0, 360.0, size=n)
    return [(float(x), float(y), float(h)) for (x, y), h in zip(xy, hd)]


def expand(raw: Raw) -> Raw:
    """``raw`` with ``[fleet]`` turned into ``[[uavs]]`` (a copy; ``raw`` as it is without one)."""
    if "fleet" not in raw:
        return raw
    count, prefix, layout, alts, heading = _checked(raw["fleet"])
    width = len(str(count))
    uavs = []
    for i, (x, y, h) in enumerate(_poses(raw, raw["fleet"], count, layout, heading)):
        uav: Raw = {"id": f"{prefix}{i + 1:0{width}d}", "position_m": [x, y], "heading_deg": h}
        if alts:
            uav["altitude_m"] = alts[i % len(alts)]
        uavs.append(uav)
    out = {k: v for k, v in raw.items() if k != "fleet"}
    out["uavs"] = uavs
    return out
