"""Scenarios: the packaged default, a file merged over it, and ``KEY=VALUE`` overrides.

:data:`SCHEMA` is the one place for key paths, types and bounds (``[]`` marks an
item of an array of tables); default values live only in ``default_scenario.toml``.
Everything is checked before anything runs: the first problem raises
:class:`ScenarioError` naming its dotted key path.
"""

from __future__ import annotations

import copy
import logging
import math
import re
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import MISSING, dataclass, fields, is_dataclass
from importlib import resources
from typing import Any, get_args, get_origin, get_type_hints

import tomli_w

from agents.fusion import STRATEGIES
from netem.model import JITTERS, PROFILES

from swarm.scenario_types import (  # noqa: F401  (re-exported: the scenario's public types)
    LINK_KEYS,
    CameraSpec,
    FusionSpec,
    GuidanceSpec,
    LinkSpec,
    MetricsSpec,
    Mission,
    NetworkSpec,
    OutageSpec,
    PairLinkSpec,
    PartitionSpec,
    Scenario,
    SearchArea,
    SensorSpec,
    TargetSpec,
    TrackingSpec,
    UavSpec,
    Vec2,
)

log = logging.getLogger(__name__)

Raw = dict[str, Any]


class ScenarioError(ValueError):
    """A bad scenario; ``path`` is the dotted key path ('' for the whole file)."""

    def __init__(self, path: str, message: str) -> None:
        self.path, self.message = path, message
        super().__init__(f"scenario error{f' at {path}' if path else ''}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (self.path, self.message))


# ---------------------------------------------------------------- the schema

@dataclass(frozen=True)
class Field:
    """A key: ``type`` is "float" | "int" | "str" | "strs" (array of strings) | "tables"
    (array of tables) | "table"."""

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
    "motion": Field("str", choices=("random_walk", "constant_velocity")),
    "accel_sigma_mps2": NONNEG,
    "velocity_tau_s": POS,
    "max_speed_mps": NONNEG,
}


UAV_ID = Field("str", pattern=r"[A-Za-z0-9_-]+")
_LINK = {  # netem's link parameters: all optional, a missing one comes from the profile
    "range_m": NONNEG,
    "range_soft_m": NONNEG,
    "loss": UNIT,
    "burst_enter": UNIT,
    "burst_leave": UNIT,
    "burst_loss_good": UNIT,
    "burst_loss_bad": UNIT,
    "delay_s": NONNEG,
    "jitter_s": NONNEG,
    "jitter": Field("str", choices=JITTERS),
    "duplicate": UNIT,
    "bandwidth_Bps": NONNEG,
    "queue_bytes": POS,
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
    "mission.stop": Field("str", choices=("duration", "search_done", "all_found")),
    "mission.target_max_speed_mps": POS,
    "mission.flying_zone.min_m": VEC,
    "mission.flying_zone.max_m": VEC,
    "search_areas": Field("tables", 1),
    "search_areas[].kind": Field("str", choices=("circle", "rect")),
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
    "sensor.alpha": UNIT,
    "sensor.beta": UNIT,
    "sensor.position_sigma_m": NONNEG,
    "guidance.weights": Field("float", 0, length=4),
    "guidance.segment_width_deg": POS,
    "guidance.lookahead_s": POS,
    "guidance.uav_comfort_m": POS,
    "guidance.boundary_comfort_m": POS,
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
    "fusion.consensus_cells": Field("str", choices=("changed", "full")),
    "fusion.consensus_full_every": Field("int", 1),
    "network": Field("table", required=False),  # optional keys: the profile fills the rest
    "network.profile": Field("str", choices=tuple(PROFILES)),
    **_under("network", _LINK),
    "network.links": Field("tables", 0),
    "network.links[].a": UAV_ID,
    "network.links[].b": UAV_ID,
    **_under("network.links[]", _LINK),
    "network.partitions": Field("tables", 0),
    "network.partitions[].start_s": NONNEG,
    "network.partitions[].end_s": NONNEG,
    "network.partitions[].a": Field("strs", pattern=UAV_ID.pattern),
    "network.partitions[].b": Field("strs", pattern=UAV_ID.pattern),
    "network.outages": Field("tables", 0),
    "network.outages[].start_s": NONNEG,
    "network.outages[].end_s": NONNEG,
    "network.outages[].uav": UAV_ID,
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


# ---------------------------------------------------------------- the dataclasses: swarm.scenario_types

# ---------------------------------------------------------------- checking keys and values

def _show(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _scalar(f: Field, v: Any, path: str, where: str) -> Any:
    if f.type == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"{where}expected a string, got {_show(v)}")
        if f.choices and v not in f.choices:
            choices = ", ".join(map(repr, f.choices))
            raise ScenarioError(path, f"must be one of {choices}; got {v!r}")
        if f.pattern and not re.fullmatch(f.pattern, v):
            raise ScenarioError(path, f"must match {f.pattern}, got {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, int if f.type == "int" else (int, float)):
        wanted = "an integer" if f.type == "int" else "a number"
        raise ScenarioError(path, f"{where}expected {wanted}, got {_show(v)}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ScenarioError(path, f"{where}must be finite, got {v!r}")
    return int(v) if f.type == "int" else float(v)


def _within(f: Field, x: Any) -> bool:
    if f.lo is not None and (x <= f.lo if f.lo_open else x < f.lo):
        return False
    return f.hi is None or (x < f.hi if f.hi_open else x <= f.hi)


def _range_text(f: Field) -> str:
    if f.lo is not None and f.hi is not None:
        return f"in {'(' if f.lo_open else '['}{f.lo:g}, {f.hi:g}{')' if f.hi_open else ']'}"
    if f.lo is not None:
        return f"{'>' if f.lo_open else '>='} {f.lo:g}"
    return f"{'<' if f.hi_open else '<='} {f.hi:g}"


def _check_value(f: Field, value: Any, path: str) -> Any:
    if f.type == "strs":
        if not isinstance(value, list | tuple):
            raise ScenarioError(path, f"expected an array of strings, got {_show(value)}")
        one = Field("str", pattern=f.pattern)
        return tuple(_scalar(one, v, path, f"element {i}: ") for i, v in enumerate(value))
    if f.length and (not isinstance(value, list | tuple) or len(value) != f.length):
        raise ScenarioError(path, f"expected an array of {f.length} numbers, got {_show(value)}")
    if f.length:
        out = tuple(_scalar(f, v, path, f"element {i}: ") for i, v in enumerate(value))
    else:
        out = _scalar(f, value, path, "")
    if f.type != "str" and not all(_within(f, x) for x in (out if f.length else (out,))):
        every = " throughout" if f.length else ""
        raise ScenarioError(path, f"must be {_range_text(f)}{every}, got {out!r}")
    return out


def _check_table(spath: str, raw: Any, path: str, partial: bool) -> Raw:
    """Check the table at schema path ``spath``; return its normalised copy."""
    if not isinstance(raw, dict):
        raise ScenarioError(path, f"expected a table, got {_show(raw)}")
    keys = CHILDREN[spath]
    for key in raw:
        if key not in keys:
            raise ScenarioError(_join(path, key), f"unknown key; allowed keys: {', '.join(keys)}")
    out: Raw = {}
    for key in keys:
        f, sub = SCHEMA.get(_join(spath, key)), _join(path, key)
        if f and f.variant and out.get("kind") not in f.variant:
            if key in raw:
                kind = out["kind"]
                own = ", ".join(k for k in keys
                                if not _variant(spath, k) or kind in _variant(spath, k))
                raise ScenarioError(sub, f"not allowed for kind {kind!r}; its keys: {own}")
        elif key in raw:
            out[key] = _check_node(_join(spath, key), raw[key], sub, partial)
        elif not partial and (f is None or f.required):
            raise ScenarioError(sub, "missing key")
    return out


def _variant(spath: str, key: str) -> tuple[str, ...]:
    f = SCHEMA.get(_join(spath, key))
    return f.variant if f else ()


def _check_node(spath: str, value: Any, path: str, partial: bool) -> Any:
    f = SCHEMA.get(spath)
    if f is not None and f.type == "tables":
        if not isinstance(value, list):
            raise ScenarioError(path, f"expected an array of tables, got {_show(value)}")
        if len(value) < (f.lo or 0):
            raise ScenarioError(path, f"needs at least {f.lo:g} item(s), got {len(value)}")
        return [_check_table(spath + "[]", v, f"{path}[{i}]", partial) for i, v in enumerate(value)]
    if f is None or f.type == "table":
        return _check_table(spath, value, path, partial or (f is not None and not f.required))
    return _check_value(f, value, path)


# ---------------------------------------------------------------- checks across keys

def _inside(d: Raw, p: Vec2, path: str) -> None:
    bx, by = d["mission"]["size_m"]
    if not (0 <= p[0] <= bx and 0 <= p[1] <= by):
        raise ScenarioError(path, f"{p!r} is outside the map {bx:g} x {by:g} m")


def _box(d: Raw, table: Raw, path: str) -> None:
    lo, hi = table["min_m"], table["max_m"]
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise ScenarioError(f"{path}.max_m", f"{hi!r} must exceed min_m {lo!r} in both x and y")
    _inside(d, lo, f"{path}.min_m")
    _inside(d, hi, f"{path}.max_m")


def _check_mission(d: Raw) -> None:
    m, (bx, by) = d["mission"], d["mission"]["size_m"]
    if m["cell_m"] > min(bx, by):
        raise ScenarioError("mission.cell_m",
                            f"{m['cell_m']:g} m is larger than the map {bx:g} x {by:g} m")
    _box(d, m["flying_zone"], "mission.flying_zone")


def _check_areas(d: Raw) -> None:
    for i, a in enumerate(d["search_areas"]):
        if a["kind"] == "rect":
            _box(d, a, f"search_areas[{i}]")
            continue
        (cx, cy), r, (bx, by) = a["center_m"], a["radius_m"], d["mission"]["size_m"]
        if not (r <= cx <= bx - r and r <= cy <= by - r):
            raise ScenarioError(f"search_areas[{i}]", f"circle at {a['center_m']!r} of radius "
                                f"{r:g} m is not inside the map {bx:g} x {by:g} m")


def _check_items(d: Raw, key: str) -> None:
    seen: dict[str, int] = {}
    for i, item in enumerate(d[key]):
        if item["id"] in seen:
            also = f"{key}[{seen[item['id']]}]"
            raise ScenarioError(f"{key}[{i}].id", f"duplicate id {item['id']!r} (also {also})")
        seen[item["id"]] = i
        _inside(d, item["position_m"], f"{key}[{i}].position_m")


def _check_uavs(d: Raw) -> None:
    _check_items(d, "uavs")
    for i, u in enumerate(d["uavs"]):
        r, h = u["camera"]["range_m"], u["altitude_m"]
        if r <= h:
            raise ScenarioError(f"uavs[{i}].camera.range_m", f"{r:g} m must exceed altitude_m "
                                f"{h:g} m, else the camera sees nothing")


def _check_targets(d: Raw) -> None:
    _check_items(d, "targets")
    vmax = d["mission"]["target_max_speed_mps"]
    for i, t in enumerate(d["targets"]):
        if t["max_speed_mps"] > vmax:
            raise ScenarioError(f"targets[{i}].max_speed_mps", f"{t['max_speed_mps']:g} exceeds "
                                f"mission.target_max_speed_mps {vmax:g}")
        speed = math.hypot(*t["velocity_mps"])
        if speed > t["max_speed_mps"]:
            raise ScenarioError(f"targets[{i}].velocity_mps",
                                f"speed {speed:g} m/s exceeds max_speed_mps {t['max_speed_mps']:g}")


def _check_tracking(d: Raw) -> None:
    hits, window = d["tracking"]["confirm_hits"], d["tracking"]["confirm_window"]
    if window < hits:
        raise ScenarioError("tracking.confirm_window", f"{window} is less than confirm_hits {hits}")


def _check_ids(ids: Any, known: set[str], path: str) -> None:
    for x in [ids] if isinstance(ids, str) else ids:
        if x not in known:
            raise ScenarioError(path, f"no UAV {x!r} in the scenario (UAVs: {', '.join(sorted(known))})")


def _check_network(d: Raw) -> None:
    net, known = d.get("network", {}), {u["id"] for u in d["uavs"]}
    for i, link in enumerate(net.get("links", [])):
        for end in ("a", "b"):
            if end not in link:
                raise ScenarioError(f"network.links[{i}].{end}", "missing key")
            _check_ids(link[end], known, f"network.links[{i}].{end}")
        if link["a"] == link["b"]:
            raise ScenarioError(f"network.links[{i}].b", f"a link joins two UAVs, got {link['a']!r} twice")
    for kind, ends in (("partitions", ("a", "b")), ("outages", ("uav",))):
        for i, item in enumerate(net.get(kind, [])):
            path = f"network.{kind}[{i}]"
            for key in ("start_s", "end_s", *ends):
                if key not in item:
                    raise ScenarioError(f"{path}.{key}", "missing key")
            for end in ends:
                _check_ids(item[end], known, f"{path}.{end}")
            if item["end_s"] <= item["start_s"]:
                raise ScenarioError(f"{path}.end_s", f"{item['end_s']:g} must exceed start_s {item['start_s']:g}")
    for i, table in enumerate([net, *net.get("links", [])]):
        soft, hard = table.get("range_soft_m", 0.0), table.get("range_m", 0.0)
        if soft and hard and soft >= hard:
            path = "network" if i == 0 else f"network.links[{i - 1}]"
            raise ScenarioError(f"{path}.range_soft_m", f"{soft:g} must be below range_m {hard:g}")


CHECKS: tuple[Callable[[Raw], None], ...] = (
    _check_mission, _check_areas, _check_uavs, _check_targets, _check_tracking, _check_network)


# ---------------------------------------------------------------- building and writing

def _merge(base: Raw, over: Raw) -> Raw:
    """A deep copy of ``base`` with ``over`` merged in: tables key by key, all else replaced."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        both = isinstance(out.get(k), dict) and isinstance(v, dict)
        out[k] = _merge(out[k], v) if both else copy.deepcopy(v)
    return out


def _apply_defaults(raw: Any) -> Any:
    if not isinstance(raw, dict):
        return raw
    out = dict(raw)
    for dkey, akey in DEFAULTS.items():
        defaults, items = raw.get(dkey), raw.get(akey)
        if isinstance(defaults, dict) and isinstance(items, list):
            out[akey] = [_merge(defaults, it) if isinstance(it, dict) else it for it in items]
    return out


def _build(cls: type, table: Raw) -> Any:
    """``cls`` from a checked table; a nested table ``t`` fills fields named ``t_<key>``."""
    flat = {f"{k}_{kk}": w for k, v in table.items() if isinstance(v, dict) for kk, w in v.items()}
    kwargs, hints = {}, get_type_hints(cls)
    for f in fields(cls):
        value, hint = table.get(f.name, flat.get(f.name)), hints[f.name]
        if value is None and f.default is not MISSING:
            continue  # an optional key left out: the dataclass's default
        if isinstance(hint, type) and is_dataclass(hint):
            value = _build(hint, value)
        elif get_origin(hint) is tuple and isinstance(value, list):
            value = tuple(_build(get_args(hint)[0], v) for v in value)
        kwargs[f.name] = value
    return cls(**kwargs)


def _to_raw(values: Raw, spath: str) -> Raw:
    out: Raw = {}
    for key in CHILDREN[spath]:
        sub, f = _join(spath, key), SCHEMA.get(_join(spath, key))
        value = values.get(key)
        if key not in values and sub in CHILDREN:  # a table flattened into prefixed fields
            prefix = key + "_"
            value = {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)} or None
        if value is None:
            continue
        if f is not None and f.type == "tables":
            out[key] = [_to_raw(_values(v), sub + "[]") for v in value]
        elif sub in CHILDREN:
            out[key] = _to_raw(value if isinstance(value, dict) else _values(value), sub)
        else:
            out[key] = list(value) if isinstance(value, tuple) else value
    return out


def _values(obj: Any) -> Raw:
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


# ---------------------------------------------------------------- the public functions

def default_text() -> str:
    """The packaged ``default_scenario.toml``, comments included."""
    return (resources.files(__package__) / "default_scenario.toml").read_text(encoding="utf-8")


def from_dict(raw: Raw) -> Scenario:
    """Check a merged scenario dict (left unmodified) and build the Scenario."""
    d = _check_table("", _apply_defaults(raw), "", False)
    for check in CHECKS:
        check(d)
    return _build(Scenario, d)


def to_toml(s: Scenario) -> str:
    """The fully resolved scenario as TOML (no ``*_defaults`` tables)."""
    return tomli_w.dumps(_to_raw(_values(s), ""))


def _read(path: str) -> Raw:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ScenarioError("", f"{path}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{path}: invalid TOML: {exc}") from None


def raw_scenario(path: str | None = None) -> Raw:
    """The default scenario's dict with the file at ``path`` merged over it, not yet checked."""
    raw = tomllib.loads(default_text())
    return _merge(raw, _read(path)) if path is not None else raw


def load(path: str | None = None, overrides: Sequence[str] = ()) -> Scenario:
    """The default scenario, the file at ``path`` merged over it, then ``overrides``."""
    raw = raw_scenario(path)
    for item in overrides:
        apply_override(raw, item)
    scenario = from_dict(raw)
    log.debug("scenario %r: %d uavs, %d targets",
              scenario.name, len(scenario.uavs), len(scenario.targets))
    return scenario


_KEY = re.compile(r"[A-Za-z_]\w*(\[\d+\])?(\.[A-Za-z_]\w*(\[\d+\])?)*")


def _slot(cur: Any, token: str, key: str) -> tuple[Any, Any]:
    """The container in ``cur`` and the key or index that ``token`` ('name' or '[i]') names."""
    if not token.startswith("["):
        if not isinstance(cur, dict):
            raise ScenarioError(key, f"cannot set {token!r} inside {_show(cur)}")
        return cur, token
    i, n = int(token[1:-1]), len(cur) if isinstance(cur, list) else 0
    if i >= n:
        raise ScenarioError(key, f"index {i} out of range: there are {n} item(s)")
    return cur, i


def apply_override(raw: Raw, item: str) -> None:
    """Apply one ``KEY=VALUE`` override to ``raw`` in place (VALUE is TOML, else a bare string)."""
    key, sep, text = (part.strip() for part in item.partition("="))
    if not sep or not _KEY.fullmatch(key):
        raise ScenarioError(key, f"an override is KEY=VALUE with KEY like a.b[0].c, got {item!r}")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    set_value(raw, key, value)


def set_value(raw: Raw, key: str, value: Any) -> None:
    """Set ``key`` (a path like a.b[0].c, checked against the schema) to ``value`` in ``raw``,
    in place; the value itself is checked later, by :func:`from_dict`."""
    if not _KEY.fullmatch(key):
        raise ScenarioError(key, f"a key is like a.b[0].c, got {key!r}")
    spath = re.sub(r"\[\d+\]", "[]", key)
    parent, _, name = spath.rpartition(".")
    if parent not in CHILDREN:
        raise ScenarioError(key, f"unknown key: no table {parent!r} in the schema")
    if name.removesuffix("[]") not in CHILDREN[parent] or (
            name.endswith("[]") and SCHEMA.get(_join(parent, name[:-2]), NUM).type != "tables"):
        raise ScenarioError(key, f"unknown key; allowed keys there: {', '.join(CHILDREN[parent])}")
    tokens = re.findall(r"\[\d+\]|[^.\[\]]+", key)
    cur: Any = raw
    for token in tokens[:-1]:
        box, k = _slot(cur, token, key)
        cur = box.setdefault(k, {}) if isinstance(box, dict) else box[k]
    box, k = _slot(cur, tokens[-1], key)
    box[k] = value
    log.debug("set %s = %r", key, value)
