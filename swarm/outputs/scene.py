"""The recording's 3D scene as Foxglove messages (``foxglove.messages``).

All in the mission area's frame (:data:`~swarm.outputs.recording.FRAME_ID`,
metres, z up). :func:`areas_update` is the static part (the map's edge, the
flying zone, the search areas, and a labelled outline where each UAV's map
grid lies); :class:`SceneBuilder` makes each step's update (the trails,
on their own topic, every ``TRAIL_EVERY_STEPS`` steps), which first
deletes the topic's entities and then lists them all again, so a step's
message is the whole scene of that step whatever came before (a seek in
Foxglove shows the right one; a dead UAV's arrow goes away).

The UAVs' maps (``/maps/<uav>``) are laid out beside the area as in the
mission figure: two to a column, left to right in natural id order
(:func:`map_origin`).

Cheap on purpose (a step of the default mission takes about a millisecond):
a trail keeps one point every ``TRAIL_EVERY_STEPS`` steps, made once and
reused, and is sent only then; colours and constants are built once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.outputs.recording import FRAME_ID
from swarm.protocol.frame import Frame

TRAIL_EVERY_STEPS = 5
TRAIL_POINTS = 120  # of the last 600 steps (3 min of the default mission)
MAP_GAP_M = 200.0  # between the area and the maps, and between maps
CIRCLE_SIDES = 48
TARGET_RADIUS_M = 15.0
ARROW_M = 60.0
# the mission figure's colours (swarm.outputs.figures.UAV_COLOURS: matplotlib's tab: palette)
UAV_RGB = ((0.122, 0.467, 0.706), (1.0, 0.498, 0.055), (0.173, 0.627, 0.173),
           (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761))
IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
ORIGIN = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=IDENTITY)
RED = Color(r=0.85, g=0.1, b=0.1, a=1.0)
GRAY = Color(r=0.5, g=0.5, b=0.5, a=1.0)
BLACK = Color(r=0.0, g=0.0, b=0.0, a=1.0)
KHAKI = Color(r=0.5, g=0.5, b=0.0, a=1.0)


def timestamp(t_s: float) -> Timestamp:
    ns = int(round(t_s * 1e9))
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def pose_at(x_m: float, y_m: float, z_m: float = 0.0, heading_rad: float = 0.0) -> Pose:
    q = Quaternion(x=0.0, y=0.0, z=math.sin(heading_rad / 2), w=math.cos(heading_rad / 2)) if heading_rad else IDENTITY
    return Pose(position=Vector3(x=x_m, y=y_m, z=z_m), orientation=q)


def map_origin(sc: Scenario, index: int) -> tuple[float, float]:
    """Where UAV number ``index`` (natural order) has its map grid's corner."""
    bx, by = sc.mission.size_m
    return (1 + index // 2) * (bx + MAP_GAP_M), -(index % 2) * (by + MAP_GAP_M)


def _loop(points: Sequence[tuple[float, float]], colour: Color, z_m: float = 0.0, thickness: float = 2.0) -> LinePrimitive:
    pts = [Point3(x=x, y=y, z=z_m) for x, y in points]
    return LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=ORIGIN, thickness=thickness,
                         scale_invariant=True, points=pts, color=colour)


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _circle(cx: float, cy: float, r: float) -> list[tuple[float, float]]:
    a = np.linspace(0.0, 2 * math.pi, CIRCLE_SIDES, endpoint=False)
    return list(zip((cx + r * np.cos(a)).tolist(), (cy + r * np.sin(a)).tolist()))


def uav_colours(sc: Scenario, alpha: float = 1.0) -> dict[str, Color]:
    """Each UAV's colour, in natural id order (the mission figure's)."""
    ids = natural_sorted(u.id for u in sc.uavs)
    rgb = (UAV_RGB[i % len(UAV_RGB)] for i in range(len(ids)))
    return {u: Color(r=r, g=g, b=b, a=alpha) for u, (r, g, b) in zip(ids, rgb)}


def areas_update(sc: Scenario) -> SceneUpdate:
    """The static scene: the area, the flying zone, the search areas, the map panels' outlines."""
    bx, by = sc.mission.size_m
    (zx0, zy0), (zx1, zy1) = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    lines = [_loop(_rect(0.0, 0.0, bx, by), BLACK), _loop(_rect(zx0, zy0, zx1, zy1), GRAY, thickness=1.0)]
    for area in sc.search_areas:
        if area.kind == "circle":
            cx, cy, r = area.circle()
            lines.append(_loop(_circle(cx, cy, r), KHAKI))
        else:
            (x0, y0), (x1, y1) = area.rect()
            lines.append(_loop(_rect(x0, y0, x1, y1), KHAKI))
    texts = []
    for i, uid in enumerate(natural_sorted(u.id for u in sc.uavs)):
        ox, oy = map_origin(sc, i)
        lines.append(_loop(_rect(ox, oy, ox + bx, oy + by), GRAY, thickness=1.0))
        texts.append(TextPrimitive(pose=pose_at(ox + bx / 2, oy + by + 60.0), billboard=True, font_size=14.0,
                                   scale_invariant=True, color=BLACK, text=f"{uid}: map"))
    entity = SceneEntity(timestamp=timestamp(0.0), frame_id=FRAME_ID, id="areas", lines=lines, texts=texts)
    return SceneUpdate(entities=[entity])


class SceneBuilder:
    """Each step's scene; keeps the UAVs' trails."""

    def __init__(self, sc: Scenario) -> None:
        self.altitude_m = {u.id: float(u.altitude_m) for u in sc.uavs}
        self.colours = uav_colours(sc)
        self.faint = uav_colours(sc, alpha=0.25)
        self.trails: dict[str, list[Point3]] = {}
        self.target_size = Vector3(x=2 * TARGET_RADIUS_M, y=2 * TARGET_RADIUS_M, z=2 * TARGET_RADIUS_M)
        self.delete_all = [SceneEntityDeletion(timestamp=timestamp(0.0), type=SceneEntityDeletionType.All, id="")]

    def update(self, f: Frame) -> SceneUpdate:
        ts = timestamp(f.t_s)
        entities = [self._uav(uid, pose, f, ts) for uid, pose in f.uavs.items()]
        entities.append(self._targets(f.target_xy, ts))
        entities += [self._tracks(uid, tracks, ts) for uid, tracks in f.tracks.items() if tracks]
        return SceneUpdate(deletions=self.delete_all, entities=entities)

    def trails_update(self, f: Frame) -> SceneUpdate | None:
        """The trails (``/scene/trails``), every ``TRAIL_EVERY_STEPS`` steps (None between)."""
        if f.step % TRAIL_EVERY_STEPS:
            return None
        ts = timestamp(f.t_s)
        entities = []
        for uid, (x_m, y_m, _) in f.uavs.items():
            trail = self.trails.setdefault(uid, [])
            trail.append(Point3(x=x_m, y=y_m, z=self.altitude_m.get(uid, 0.0)))
            del trail[:-TRAIL_POINTS]
            line = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=ORIGIN, thickness=2.0,
                                 scale_invariant=True, points=trail, color=self.colours.get(uid, BLACK))
            entities.append(SceneEntity(timestamp=ts, frame_id=FRAME_ID, id=f"trail/{uid}", lines=[line]))
        return SceneUpdate(deletions=self.delete_all, entities=entities)

    def _uav(self, uid: str, xyh: tuple[float, float, float], f: Frame, ts: Timestamp) -> SceneEntity:
        x_m, y_m, heading_rad = xyh
        z_m = self.altitude_m.get(uid, 0.0)
        colour = self.colours.get(uid, BLACK)
        foot = f.footprints.get(uid, ())
        lines = [_loop(foot, colour, z_m=1.0)] if len(foot) >= 3 else []
        pose = pose_at(x_m, y_m, z_m, heading_rad)  # the label (a billboard) shares the arrow's
        arrow = ArrowPrimitive(pose=pose, shaft_length=ARROW_M * 0.6, shaft_diameter=10.0, head_length=ARROW_M * 0.4,
                               head_diameter=30.0, color=colour)
        label = TextPrimitive(pose=pose, billboard=True, font_size=13.0, scale_invariant=True, color=colour,
                              text=f"  {uid}: {f.modes.get(uid, '?')}")
        return SceneEntity(timestamp=ts, frame_id=FRAME_ID, id=uid, arrows=[arrow], lines=lines, texts=[label])

    def _targets(self, target_xy: np.ndarray, ts: Timestamp) -> SceneEntity:
        spheres = [SpherePrimitive(pose=pose_at(x, y, TARGET_RADIUS_M), size=self.target_size, color=RED)
                   for x, y in target_xy.tolist()]
        return SceneEntity(timestamp=ts, frame_id=FRAME_ID, id="targets", spheres=spheres)

    def _tracks(self, uid: str, tracks: tuple[tuple[str, float, float, float], ...], ts: Timestamp) -> SceneEntity:
        discs = [CylinderPrimitive(pose=pose_at(x_m, y_m, 0.5), size=Vector3(x=6 * s_m, y=6 * s_m, z=1.0),
                                   bottom_scale=1.0, top_scale=1.0, color=self.faint.get(uid, GRAY))
                 for _, x_m, y_m, s_m in tracks]
        return SceneEntity(timestamp=ts, frame_id=FRAME_ID, id=f"tracks/{uid}", cylinders=discs)
