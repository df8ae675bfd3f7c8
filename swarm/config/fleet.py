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

Raw = dict[str, Any]


def _grid(n: int, x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    """``n`` cell centres of a grid over the box, its cells as square as the box allows."""
    cols = max(1, min(n, round(math.sqrt(n * (x1 - x0) / max(y1 - y0, 1e-9)))))
    rows = math.ceil(n / cols)
    return [(x0 + (x1 - x0) * (i % cols + 0.5) / cols, y0 + (y1 - y0) * (i // cols + 0.5) / rows) for i in range(n)]


def _zone(raw: Raw) -> tuple[tuple[float, float], tuple[float, float]]:
    """The flying zone's corners, or the origin's if they are malformed (the check reports them)."""
    zone = raw.get("mission", {}).get("flying_zone", {}) if isinstance(raw.get("mission"), dict) else {}
    corners = [zone.get(k) if isinstance(zone, dict) else None for k in ("min_m", "max_m")]
    if all(isinstance(c, list) and len(c) == 2 and all(isinstance(v, int | float) for v in c) for c in corners):
        (a, b), (c, d) = corners  # type: ignore[misc]
        return (float(a), float(b)), (float(c), float(d))
    return (0.0, 0.0), (0.0, 0.0)


def _poses(raw: Raw, fleet: Raw, n: int) -> list[tuple[float, float, float]]:
    """(x, y, heading) of each of the ``n`` UAVs."""
    (x0, y0), (x1, y1) = _zone(raw)
    layout, heading = fleet.get("layout", "origin"), float(fleet.get("heading_deg", 45.0))
    if layout == "origin":
        px, py = fleet.get("position_m", (0.0, 0.0))
        return [(float(px), float(py), heading)] * n
    if layout == "line":
        (ax, ay), (bx, by) = fleet.get("start_m", (x0, y0)), fleet.get("end_m", (x1, y0))
        ts = [i / (n - 1) if n > 1 else 0.5 for i in range(n)]
        return [(ax + (bx - ax) * t, ay + (by - ay) * t, heading) for t in ts]
    if layout == "grid":
        return [(x, y, heading) for x, y in _grid(n, x0, y0, x1, y1)]
    if layout == "circle":
        cx, cy = fleet.get("center_m", ((x0 + x1) / 2, (y0 + y1) / 2))
        r = float(fleet.get("radius_m", min(x1 - x0, y1 - y0) / 4))
        angles = [2 * math.pi * i / n for i in range(n)]
        return [(cx + r * math.cos(a), cy + r * math.sin(a), math.degrees(a) + 90.0) for a in angles]
    seed = raw.get("seed", 0)
    rng = rng_for(seed if isinstance(seed, int) else 0, "fleet")  # "random"; a bad seed is reported by the check
    xy = rng.uniform([x0, y0], [x1, y1], size=(n, 2))
    hd = rng.uniform(0.0, 360.0, size=n)
    return [(float(x), float(y), float(h)) for (x, y), h in zip(xy, hd)]


def expand(raw: Raw, fleet: Raw) -> Raw:
    """A copy of ``raw`` whose ``[[uavs]]`` are the fleet's (``fleet``: its
    checked table), with no ``[fleet]``."""
    if "count" not in fleet:
        raise ScenarioError("fleet.count", "missing key: how many UAVs the fleet has")
    count, prefix = int(fleet["count"]), str(fleet.get("id_prefix", "uav-"))
    alts, width = list(fleet.get("altitudes_m", ())), len(str(count))
    uavs = []
    for i, (x, y, h) in enumerate(_poses(raw, fleet, count)):
        uav: Raw = {"id": f"{prefix}{i + 1:0{width}d}", "position_m": [x, y], "heading_deg": h}
        if alts:
            uav["altitude_m"] = float(alts[i % len(alts)])
        uavs.append(uav)
    out = {k: v for k, v in raw.items() if k != "fleet"}
    out["uavs"] = uavs
    return out
