"""What an ideal sweep would give on the search benchmark's cases (REPORT.md).

Usage: python experiments/search/bound.py

The ideal: the default scenario's UAVs sweep the flying zone with their
nadir footprints side by side, never overlapping, never turning, from the
first step, and a target is found the moment a footprint passes over it
(targets standing still: moving ones, uniform in heading, gain nothing on
average). With ``n`` targets uniform in a zone of area ``A`` swept at
``rate`` m^2/s, the first is found after ``T / (n + 1)`` on average,
``T = A / rate`` (the expected minimum of ``n`` uniform times on [0, T]),
and all after ``n T / (n + 1)``. The chapter's measure ends when every UAV
tracks, so it is at least the first detection.
"""

from __future__ import annotations

import logging

from agents.search import footprint_width_m
from swarm.config import loader

TARGETS = 3


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    sc = loader.load(None, [])
    (x0, y0), (x1, y1) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    area_m2 = (x1 - x0) * (y1 - y0)
    sides = [footprint_width_m(u) for u in sc.uavs]
    rate = sum(u.speed_mps * w for u, w in zip(sc.uavs, sides))
    sweep_s = area_m2 / rate
    logging.info("footprints %s m, zone %.0f m^2, one sweep %.1f s", [round(w, 1) for w in sides], area_m2, sweep_s)
    logging.info("ideal: first of %d targets %.1f s, all %.1f s", TARGETS, sweep_s / (TARGETS + 1),
                 TARGETS * sweep_s / (TARGETS + 1))


if __name__ == "__main__":
    main()
