"""The scenario's schema: every key path, its type and bounds, in one table.

:data:`SCHEMA` is the one place for key paths, types and bounds (``[]`` marks
an item of an array of tables); default values live only in
``default_scenario.toml``; the link parameters' entries come from
:class:`swarm.config.links.LinkParams`. :class:`ScenarioError` names the
dotted key path of the first problem found.
"""

from __future__ import annotations

from swarm.config.field import NONNEG, NUM, POS, UAV_ID, UNIT, VEC, Field
from swarm.config.links import LINK_SCHEMA
from swarm.config.vocab import (
    AREA_KINDS,
    CONSENSUS_CELLS,
    DRAW_WITHIN,
    FAULT_KINDS,
    LAYOUTS,
    LIES,
    MOTIONS,
    PROFILES,
    SEARCHES,
    STOPS,
    STRATEGIES,
    SWITCHES,
)


def show(value: object) -> str:
    """A value and its type, for an error message."""
    return f"{value!r} ({type(value).__name__})"


def join(path: str, key: str) -> str:
    """The dotted key path of ``key`` inside the table at ``path``."""
    return f"{path}.{key}" if path else key


class ScenarioError(ValueError):
    """A bad scenario; ``path`` is the dotted key path ('' for the whole file)."""

    def __init__(self, path: str, message: str) -> None:
        self.path, self.message = path, message
        super().__init__(f"scenario error{f' at {path}' if path else ''}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (self.path, self.message))


_UAV = {
    "id": Field("str", pattern=r"[A-Za-z0-9_-]+"),
    "position_m": VEC,
    "heading_deg": NUM,
    "altitude_m": POS,
    "speed_mps": POS,
    "min_turn_radius_m": POS,
    "camera.fov_deg": Field("float", 0, 180, lo_open=True, hi_open=True),
    "camera.range_m": POS,
    "camera.slew_dps": POS,
    "camera.max_tilt_deg": Field("float", 0, 90, hi_open=True),
}
_TARGET = {
    "id": Field("str"),
    "position_m": VEC,
    "velocity_mps": VEC,
    "motion": Field("str", choices=MOTIONS),
    "accel_sigma_mps2": NONNEG,
    "velocity_tau_s": POS,
    "max_speed_mps": NONNEG,
}




def _under(prefix: str, table: dict[str, Field], skip: str = "") -> dict[str, Field]:
    return {f"{prefix}.{k}": f for k, f in table.items() if k != skip}


SCHEMA: dict[str, Field] = {
    "seed": Field("int", 0),
    "name": Field("str"),
    "mission.size_m": Field("float", 0, lo_open=True, length=2),
    "mission.cell_m": POS,
    "mission.dt_s": POS,
    "mission.duration_s": POS,
    "mission.stop": Field("str", choices=STOPS),
    "mission.target_max_speed_mps": POS,
    "mission.flying_zone.min_m": VEC,
    "mission.flying_zone.max_m": VEC,
    "search_areas": Field("tables", 1),
    "search_areas[].kind": Field("str", choices=AREA_KINDS),
    "search_areas[].center_m": Field("float", length=2, variant=("circle",)),
    "search_areas[].radius_m": Field("float", 0, lo_open=True, variant=("circle",)),
    "search_areas[].min_m": Field("float", length=2, variant=("rect",)),
    "search_areas[].max_m": Field("float", length=2, variant=("rect",)),
    "uav_defaults": Field("table", required=False),
    **_under("uav_defaults", _UAV, skip="id"),
    "uavs": Field("tables", 1),
    **_under("uavs[]", _UAV),
    "target_defaults": Field("table", required=False),
    **_under("target_defaults", _TARGET, skip="id"),
    "targets": Field("tables", 0),
    **_under("targets[]", _TARGET),
    "fleet": Field("table", required=False),  # swarm/config/fleet.py: expanded into [[uavs]]
    "fleet.count": Field("int", 1, 4096),
    "fleet.id_prefix": Field("str", pattern=r"[A-Za-z0-9_-]*[A-Za-z_-]"),  # not ending in a digit
    "fleet.layout": Field("str", choices=LAYOUTS),
    "fleet.altitudes_m": Field("floats", 0, lo_open=True),
    "fleet.heading_deg": NUM,
    "fleet.position_m": VEC,
    "fleet.start_m": VEC,
    "fleet.end_m": VEC,
    "fleet.center_m": VEC,
    "fleet.radius_m": NONNEG,
    "target_draw.count": Field("int", 0),
    "target_draw.motion": Field("str", choices=MOTIONS),
    "target_draw.speed_mps": Field("float", 0, length=2),  # [lo, hi]; hi <= mission.target_max_speed_mps
    "target_draw.within": Field("str", choices=DRAW_WITHIN),
    "target_draw.accel_sigma_mps2": NONNEG,
    "target_draw.velocity_tau_s": POS,
    "sensor.alpha": UNIT,
    "sensor.beta": UNIT,
    "sensor.position_sigma_m": NONNEG,
    "guidance.search": Field("str", choices=SEARCHES),
    "guidance.coverage_diffusion_m2ps": POS,
    "guidance.weights": Field("float", 0, length=4),
    "guidance.segment_width_deg": POS,
    "guidance.lookahead_s": POS,
    "guidance.uav_comfort_m": POS,
    "guidance.boundary_comfort_m": POS,
    "tracking.switch": Field("str", choices=SWITCHES),
    "tracking.min_searchers": Field("int", 0),
    "tracking.accel_psd_m2ps3": NONNEG,
    "tracking.gate_chi2": POS,
    "tracking.confirm_hits": Field("int", 1),
    "tracking.confirm_window": Field("int", 1),
    "tracking.lost_sigma_m": POS,
    "tracking.imprint_min_sigma_m": POS,
    "tracking.dwell_s": NONNEG,
    "metrics.every_steps": Field("int", 1),
    "fusion.strategy": Field("str", choices=STRATEGIES),
    "fusion.budget_bytes_per_step": Field("int", 1),
    "fusion.consensus_cells": Field("str", choices=CONSENSUS_CELLS),
    "fusion.consensus_full_every": Field("int", 1),
    "network": Field("table", required=False),  # optional keys: the profile fills the rest
    "network.profile": Field("str", choices=PROFILES),
    **_under("network", LINK_SCHEMA),
    "network.links": Field("tables", 0),
    "network.links[].a": UAV_ID,
    "network.links[].b": UAV_ID,
    **_under("network.links[]", LINK_SCHEMA),
    "network.partitions": Field("tables", 0),
    "network.partitions[].start_s": NONNEG,
    "network.partitions[].end_s": NONNEG,
    "network.partitions[].a": Field("strs", pattern=UAV_ID.pattern),
    "network.partitions[].b": Field("strs", pattern=UAV_ID.pattern),
    "network.outages": Field("tables", 0),
    "network.outages[].start_s": NONNEG,
    "network.outages[].end_s": NONNEG,
    "network.outages[].uav": UAV_ID,
    "faults": Field("tables", 0, required=False),  # swarm/config/faults.py
    "faults[].at_s": NONNEG,
    "faults[].kind": Field("str", choices=FAULT_KINDS),
    "faults[].uav": UAV_ID,
    "faults[].for_s": Field("float", 0, lo_open=True, required=False),  # freeze: how long
    "faults[].what": Field("str", choices=LIES, required=False),  # byzantine: how it lies
}
DEFAULTS = {"uav_defaults": "uavs", "target_defaults": "targets"}  # defaults table -> its items


def _children(schema: dict[str, Field]) -> dict[str, dict[str, None]]:
    """Schema path of each table ('' the top level, 'uavs[]' an item) -> its keys, in order."""
    out: dict[str, dict[str, None]] = {}
    for path in schema:
        parts = path.split(".")
        for i, part in enumerate(parts):
            out.setdefault(".".join(parts[:i]), {})[part.removesuffix("[]")] = None
    return out


CHILDREN = _children(SCHEMA)
