"""The scenario's targets: the explicit ``[[targets]]``, then those drawn from the seed.

``[target_draw]`` (:class:`~swarm.config.types.TargetDrawSpec`) asks for
``count`` more targets, ids ``d1``, ``d2``, ... Each draws five uniforms
from ``rng_for(seed, "target-draw")``, in target order, so a draw is a pure
function of (seed, table) and a larger count keeps the first targets:

- ``u0`` picks a search area with probability proportional to its area
  (``within = "search_areas"``; unused for the flying zone);
- ``u1, u2`` the start: uniform in the flying zone's box, in a rectangle,
  or in a circle (radius ``R sqrt(u1)``, angle ``2 pi u2``);
- ``u3`` the heading, uniform in [0, 2 pi); ``u4`` the speed, uniform in
  ``[lo, hi]`` of ``speed_mps``.

A drawn target's speed is capped at the top of ``speed_mps`` (a random
walk's cap; the check keeps it within ``mission.target_max_speed_mps``, the
bound the UAVs know).
"""

from __future__ import annotations

import math

import numpy as np

from swarm.config.rng import rng_for
from swarm.config.types import Scenario, SearchArea, TargetDrawSpec, TargetSpec, Vec2

UNIFORMS_PER_TARGET = 5


def scenario_targets(sc: Scenario) -> tuple[TargetSpec, ...]:
    """Every target of the scenario: the explicit ones, then the drawn ones."""
    return sc.targets + drawn_targets(sc)


def drawn_targets(sc: Scenario) -> tuple[TargetSpec, ...]:
    """The ``[target_draw]`` targets of ``sc`` (none when its count is 0)."""
    draw = sc.target_draw
    if draw.count == 0:
        return ()
    u = rng_for(sc.seed, "target-draw").random((draw.count, UNIFORMS_PER_TARGET))
    return tuple(draw_target(sc, draw, f"d{i + 1}", row) for i, row in enumerate(u))


def draw_target(sc: Scenario, draw: TargetDrawSpec, tid: str, u: np.ndarray) -> TargetSpec:
    """The target ``draw`` makes of five uniforms ``u`` (the module's docstring)."""
    heading_rad = 2.0 * math.pi * float(u[3])
    lo, hi = draw.speed_mps
    speed_mps = lo + (hi - lo) * float(u[4])
    return TargetSpec(
        id=tid,
        position_m=_start(sc, draw, u),
        velocity_mps=(speed_mps * math.cos(heading_rad), speed_mps * math.sin(heading_rad)),
        motion=draw.motion,
        accel_sigma_mps2=draw.accel_sigma_mps2,
        velocity_tau_s=draw.velocity_tau_s,
        max_speed_mps=draw.speed_mps[1],
    )


def _start(sc: Scenario, draw: TargetDrawSpec, u: np.ndarray) -> Vec2:
    if draw.within == "flying_zone":
        return _in_box(sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m, float(u[1]), float(u[2]))
    area = pick_area(sc.search_areas, float(u[0]))
    if area.kind == "circle":
        cx, cy, r = area.circle()
        rho, phi = r * math.sqrt(float(u[1])), 2.0 * math.pi * float(u[2])
        return (cx + rho * math.cos(phi), cy + rho * math.sin(phi))
    lo_m, hi_m = area.rect()
    return _in_box(lo_m, hi_m, float(u[1]), float(u[2]))


def pick_area(areas: tuple[SearchArea, ...], u: float) -> SearchArea:
    """The area that a uniform ``u`` in [0, 1) picks, each with probability
    proportional to its area."""
    cumulative = np.cumsum([a.area_m2 for a in areas])
    i = int(np.searchsorted(cumulative, u * cumulative[-1], side="right"))
    return areas[min(i, len(areas) - 1)]


def _in_box(lo_m: Vec2, hi_m: Vec2, ux: float, uy: float) -> Vec2:
    return (lo_m[0] + (hi_m[0] - lo_m[0]) * ux, lo_m[1] + (hi_m[1] - lo_m[1]) * uy)
