"""Open-loop routes over the whole-area case, scored by ``track_mc`` (REPORT.md).

Usage: python experiments/search/routes.py [--cases N]

In the pure search with the benchmark's camera (alpha 1, beta 0: no false
alarm), a UAV learns nothing until a detection, and a found target needs no
more search; so a strategy's flight is, in effect, a route fixed in advance,
and the best route bounds what any strategy, map or no map, can find within
the mission. This flies a few families of routes (waypoints flown by the
lawnmower's rule, ``agents.search.follow``, at the airframe's speed and
turn rate, ``swarm.core.guidance.limit_turn``) for the two UAVs of the
whole-area case from the origin and scores each against the same drawn target sets:

- ``halves``: lanes along the short side, each UAV its half of them, the
  two from opposite corners;
- ``band``: the same lanes, the two UAVs on neighbouring lanes (every other
  lane each), stepping two lanes at each end, so the line between swept and
  unswept ground moves about twice as fast;
- ``band-abreast``: ``band`` with the second UAV already at its first lane,
  level with the first (no lag from the flight in);
- ``band-edges``: ``band`` with the outer lanes on the area's edges (the
  lawnmower's rule: seeing half a footprint beyond) instead of half a
  footprint inside.
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import math
from pathlib import Path

import numpy as np

from agents.search import capture_m, follow, footprint_width_m
from swarm.config import loader
from swarm.config.types import Scenario, UavSpec
from swarm.core.guidance import limit_turn

log = logging.getLogger("routes")
HERE = Path(__file__).resolve().parent
CASE = ['search_areas=[{kind="rect", min_m=[100, 100], max_m=[2460, 1420]}]', "targets=[]", "target_draw.count=3",
        'target_draw.motion="constant_velocity"', "target_draw.speed_mps=[0, 6]", 'target_draw.within="flying_zone"',
        "mission.duration_s=600"]
Route = list[tuple[float, float]]


def _track_mc():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("track_mc", HERE / "track_mc.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fly(sc: Scenario, uav: UavSpec, route: Route, start: tuple[float, float, float]) -> np.ndarray:
    """(steps, 3) x, y, heading flying ``route`` (then back, and on) as the
    lawnmower flies its lanes (``agents.search.follow``), turning at most at
    the airframe's rate, as the world flies it."""
    dt, steps = sc.mission.dt_s, int(round(sc.mission.duration_s / sc.mission.dt_s))
    points, capture = [np.array(p, dtype=float) for p in route], capture_m(uav)
    x, y, h = start
    out, i = [], 0
    for _ in range(steps):
        out.append((x, y, h))
        wanted, points, i = follow(points, i, np.array([x, y]), h, capture)
        h = limit_turn(h, wanted, uav.max_turn_rate_rps, dt)
        x, y = x + uav.speed_mps * dt * math.cos(h), y + uav.speed_mps * dt * math.sin(h)
    return np.array(out)


def lanes_x(sc: Scenario, width_m: float, inset: bool) -> list[float]:
    """Lane abscissas across the zone at most ``width_m`` apart, an even count."""
    (x0, _), (x1, _) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    pad = width_m / 2.0 if inset else 0.0
    n = math.ceil((x1 - x0 - 2 * pad) / width_m) + 1
    n += n % 2
    return [x0 + pad + (x1 - x0 - 2 * pad) * j / (n - 1) for j in range(n)]


def boustrophedon(sc: Scenario, xs: list[float]) -> Route:
    (_, y0), (_, y1) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    route: Route = []
    for j, x in enumerate(xs):
        route += [(x, y0), (x, y1)] if j % 2 == 0 else [(x, y1), (x, y0)]
    return route


def routes(sc: Scenario) -> dict[str, dict[str, np.ndarray]]:
    a, b = sc.uavs[0], sc.uavs[1]
    width = min(footprint_width_m(a), footprint_width_m(b))
    home = (a.position_m[0], a.position_m[1], math.radians(a.heading_deg))
    xs, edges = lanes_x(sc, width, inset=True), lanes_x(sc, width, inset=False)
    far = (sc.mission.flying_zone_max_m[0], sc.mission.flying_zone_min_m[1], math.pi / 2)
    half = len(xs) // 2
    y0 = sc.mission.flying_zone_min_m[1]
    def pair(ra: Route, rb: Route, sa: tuple[float, float, float], sb: tuple[float, float, float]) -> dict[str, np.ndarray]:
        return {a.id: fly(sc, a, ra, sa), b.id: fly(sc, b, rb, sb)}

    level = ((xs[0], y0, math.pi / 2), (xs[1], y0, math.pi / 2))
    return {
        "halves": pair(boustrophedon(sc, xs[:half]), boustrophedon(sc, xs[half:][::-1]), home, far),
        "band": pair(boustrophedon(sc, xs[0::2]), boustrophedon(sc, xs[1::2]), home, home),
        "band-abreast": pair(boustrophedon(sc, xs[0::2]), boustrophedon(sc, xs[1::2]), *level),
        "band-edges": pair(boustrophedon(sc, edges[0::2]), boustrophedon(sc, edges[1::2]), home, home),
    }


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc, mc = loader.load(None, CASE), _track_mc()
    xy, v = mc.draw(sc, args.cases, args.seed)
    for name, track in routes(sc).items():
        got = mc.figures(mc.first_seen(sc, track, xy, v).reshape(args.cases, sc.target_draw.count), sc.mission.duration_s)
        log.info("%-12s found all %.1f %%, time to find all %.1f s, first detection %.1f s", name,
                 100 * got["found_all"], got["time_to_find_all_mean_s"], got["first_detection_mean_s"])


if __name__ == "__main__":
    main()
