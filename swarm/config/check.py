"""Checking a scenario table against the schema, then across keys.

:func:`check` returns the normalised copy of a merged scenario table (ints
and floats as the schema says, arrays as tuples) or raises
:class:`~swarm.config.schema.ScenarioError` naming the first bad key path.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

from swarm.config.field import Field
from swarm.config.ids import natural_sorted
from swarm.config.schema import CHILDREN, SCHEMA, ScenarioError, join, show
from swarm.config.types import Vec2

Raw = dict[str, Any]


def _scalar(f: Field, v: Any, path: str, where: str) -> Any:
    if f.type == "str":
        if not isinstance(v, str):
            raise ScenarioError(path, f"{where}expected a string, got {show(v)}")
        if f.choices and v not in f.choices:
            choices = ", ".join(map(repr, f.choices))
            raise ScenarioError(path, f"must be one of {choices}; got {v!r}")
        if f.pattern and not re.fullmatch(f.pattern, v):
            raise ScenarioError(path, f"must match {f.pattern}, got {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, int if f.type == "int" else (int, float)):
        wanted = "an integer" if f.type == "int" else "a number"
        raise ScenarioError(path, f"{where}expected {wanted}, got {show(v)}")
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
    if f.type == "floats":
        if not isinstance(value, list | tuple) or not value:
            raise ScenarioError(path, f"expected a non-empty array of numbers, got {show(value)}")
        return tuple(_check_value(Field("float", f.lo, f.hi, f.lo_open, f.hi_open), v, f"{path}[{i}]")
                     for i, v in enumerate(value))
    if f.type == "strs":
        if not isinstance(value, list | tuple):
            raise ScenarioError(path, f"expected an array of strings, got {show(value)}")
        one = Field("str", pattern=f.pattern)
        return tuple(_scalar(one, v, path, f"element {i}: ") for i, v in enumerate(value))
    if f.length and (not isinstance(value, list | tuple) or len(value) != f.length):
        raise ScenarioError(path, f"expected an array of {f.length} numbers, got {show(value)}")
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
        raise ScenarioError(path, f"expected a table, got {show(raw)}")
    keys = CHILDREN[spath]
    for key in raw:
        if key not in keys:
            raise ScenarioError(join(path, key), f"unknown key; allowed keys: {', '.join(keys)}")
    out: Raw = {}
    for key in keys:
        f, sub = SCHEMA.get(join(spath, key)), join(path, key)
        if f and f.variant and out.get("kind") not in f.variant:
            if key in raw:
                kind = out["kind"]
                own = ", ".join(k for k in keys
                                if not _variant(spath, k) or kind in _variant(spath, k))
                raise ScenarioError(sub, f"not allowed for kind {kind!r}; its keys: {own}")
        elif key in raw:
            out[key] = _check_node(join(spath, key), raw[key], sub, partial)
        elif not partial and (f is None or f.required):
            raise ScenarioError(sub, "missing key")
    return out


def check_table(spath: str, raw: Any) -> Raw:
    """The table at schema path ``spath`` alone, checked key by key (none required)."""
    return _check_table(spath, raw, spath, partial=True)


def _variant(spath: str, key: str) -> tuple[str, ...]:
    f = SCHEMA.get(join(spath, key))
    return f.variant if f else ()


def _check_node(spath: str, value: Any, path: str, partial: bool) -> Any:
    f = SCHEMA.get(spath)
    if f is not None and f.type == "tables":
        if not isinstance(value, list):
            raise ScenarioError(path, f"expected an array of tables, got {show(value)}")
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


def _check_target_draw(d: Raw) -> None:
    draw, vmax = d["target_draw"], d["mission"]["target_max_speed_mps"]
    lo, hi = draw["speed_mps"]
    if lo > hi:
        raise ScenarioError("target_draw.speed_mps", f"[lo, hi] needs lo <= hi, got {draw['speed_mps']!r}")
    if hi > vmax:
        raise ScenarioError("target_draw.speed_mps", f"{hi:g} exceeds mission.target_max_speed_mps {vmax:g}")
    drawn = {f"d{n}" for n in range(1, draw["count"] + 1)}
    for i, t in enumerate(d["targets"]):
        if t["id"] in drawn:
            raise ScenarioError(f"targets[{i}].id", f"{t['id']!r} is the id of a drawn target "
                                f"(target_draw.count = {draw['count']} draws d1..d{draw['count']})")


def _check_tracking(d: Raw) -> None:
    hits, window = d["tracking"]["confirm_hits"], d["tracking"]["confirm_window"]
    if window < hits:
        raise ScenarioError("tracking.confirm_window", f"{window} is less than confirm_hits {hits}")


def _check_ids(ids: Any, known: set[str], path: str) -> None:
    for x in [ids] if isinstance(ids, str) else ids:
        if x not in known:
            raise ScenarioError(path, f"no UAV {x!r} in the scenario (UAVs: {', '.join(natural_sorted(known))})")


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


def _check_faults(d: Raw) -> None:
    """Each entry names a UAV of the run and the keys its kind needs, inside the
    mission; per UAV the entries make a life: a crash of a live UAV, a restart
    of a crashed one, a freeze of a live one, one byzantine entry."""
    known, dt, steps = {u["id"] for u in d["uavs"]}, d["mission"]["dt_s"], _steps(d)
    state: dict[str, tuple[str, int]] = {}  # uav -> (crashed | frozen | live, until step)
    entries = sorted(enumerate(d.get("faults", [])), key=lambda e: (round(e[1]["at_s"] / dt), e[0]))
    liars: set[str] = set()
    for i, f in entries:
        path, uav, k = f"faults[{i}]", f["uav"], int(round(f["at_s"] / dt))
        _check_ids(uav, known, f"{path}.uav")
        if k >= steps:
            raise ScenarioError(f"{path}.at_s", f"{f['at_s']:g} s is past the mission's end ({d['mission']['duration_s']:g} s)")
        need = {"freeze": "for_s", "byzantine": "what"}.get(f["kind"])
        for key in ("for_s", "what"):
            if key == need and key not in f:
                raise ScenarioError(f"{path}.{key}", f"missing key (a {f['kind']} needs it)")
            if key != need and key in f:
                raise ScenarioError(f"{path}.{key}", f"not allowed for kind {f['kind']!r}")
        now, until = state.get(uav, ("live", 0))
        if now == "frozen" and k >= until:
            now = "live"
        wanted = "crashed" if f["kind"] == "restart" else ("live" if f["kind"] != "byzantine" else now)
        if now != wanted:
            raise ScenarioError(f"{path}.kind", f"{f['kind']} of {uav} at step {k}, when it is {now}")
        if f["kind"] == "byzantine":
            if uav in liars:
                raise ScenarioError(f"{path}.uav", f"{uav} has a byzantine entry already")
            liars.add(uav)
        elif f["kind"] == "freeze":
            state[uav] = ("frozen", k + max(1, int(round(f["for_s"] / dt))))
        else:
            state[uav] = ("crashed" if f["kind"] == "crash" else "live", 0)


def _steps(d: Raw) -> int:
    m = d["mission"]
    return int(round(m["duration_s"] / m["dt_s"]))


CHECKS: tuple[Callable[[Raw], None], ...] = (
    _check_mission, _check_areas, _check_uavs, _check_targets, _check_target_draw, _check_tracking, _check_network,
    _check_faults)


def check(d: Any) -> Raw:
    """The normalised copy of the merged scenario table ``d`` (defaults applied), checked."""
    out = _check_table("", d, "", False)
    for each in CHECKS:
        each(out)
    return out
