"""Scenarios: the packaged default, a file merged over it, and ``KEY=VALUE`` overrides.

Everything is checked before anything runs (:mod:`swarm.config.check`): the
first problem raises :class:`~swarm.config.schema.ScenarioError` naming its
dotted key path. This is the config ring's one module that reads files.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import re
import tomllib
from collections.abc import Sequence
from dataclasses import MISSING, fields, is_dataclass
from importlib import resources
from typing import Any, cast, get_args, get_origin, get_type_hints

import tomli_w

from swarm.config import fleet
from swarm.config.check import check, check_table
from swarm.config.field import NUM
from swarm.config.links import LinkOverrides
from swarm.config.schema import CHILDREN, DEFAULTS, SCHEMA, ScenarioError, join, show
from swarm.config.types import Scenario

log = logging.getLogger(__name__)

Raw = dict[str, Any]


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
        if hint is LinkOverrides:  # the link parameters set in this very table
            value = LinkOverrides.from_table(table)
        elif value is None and f.default is not MISSING:
            continue  # an optional key left out: the dataclass's default
        elif isinstance(hint, type) and is_dataclass(hint):
            value = _build(hint, value if isinstance(value, dict) else {})
        elif get_origin(hint) is tuple and isinstance(value, list):
            value = tuple(_build(get_args(hint)[0], v) for v in value)
        kwargs[f.name] = value
    return cls(**kwargs)


def _to_raw(values: Raw, spath: str) -> Raw:
    out: Raw = {}
    for key in CHILDREN[spath]:
        sub, f = join(spath, key), SCHEMA.get(join(spath, key))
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
    """A dataclass's fields by name, the link parameters it sets among them."""
    out: Raw = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        out.update(value.given() if isinstance(value, LinkOverrides) else {f.name: value})
    return out


def default_text() -> str:
    """The packaged ``default_scenario.toml``, comments included."""
    return (resources.files("swarm.config") / "default_scenario.toml").read_text(encoding="utf-8")


UAVS_FROM, UAVS_TO = "# Both UAVs start at the home position", "# The chapter's first run"


def fleet_text(count: int, layout: str = "line") -> str:
    """The default scenario's text with its two ``[[uavs]]`` replaced by a
    ``[fleet]`` of ``count`` UAVs (``swarm scenario --uavs N``); checked by loading it."""
    text = default_text()
    a, b = text.index(UAVS_FROM), text.index(UAVS_TO)
    table = (
        f"# A fleet of {count} UAVs (swarm/config/fleet.py): it replaces [[uavs]].\n"
        f"[fleet]\ncount = {count}\nid_prefix = \"uav-\"\nlayout = \"{layout}\"      "
        "# origin | line | grid | circle | random\n"
        "altitudes_m = [239, 234]     # handed out in turn\nheading_deg = 90\n\n"
    )
    out = text[:a] + table + text[b:]
    from_dict(tomllib.loads(out))
    return out


def from_dict(raw: Raw) -> Scenario:
    """Check a merged scenario dict (left unmodified) and build the Scenario."""
    if "fleet" in raw:  # its keys checked first, then its UAVs made, then all checked
        raw = fleet.expand(raw, check_table("fleet", raw["fleet"]))
    return cast(Scenario, _build(Scenario, check(_apply_defaults(raw))))


def to_toml(s: Scenario) -> str:
    """The fully resolved scenario as TOML (no ``*_defaults`` tables)."""
    return tomli_w.dumps(_to_raw(_values(s), ""))


def digest(s: Scenario) -> str:
    """16 hex digits of the resolved scenario (overrides applied): processes
    on several hosts prove they run the same mission by comparing these."""
    return hashlib.sha256(to_toml(s).encode()).hexdigest()[:16]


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
    return load_table(_read(path) if path is not None else {}, overrides)


def load_table(table: Raw, overrides: Sequence[str] = ()) -> Scenario:
    """The default scenario, ``table`` (what a scenario file holds, as a dict;
    left unmodified) merged over it, then ``overrides``."""
    raw = _merge(tomllib.loads(default_text()), table)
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
            raise ScenarioError(key, f"cannot set {token!r} inside {show(cur)}")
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
            name.endswith("[]") and SCHEMA.get(join(parent, name[:-2]), NUM).type != "tables"):
        raise ScenarioError(key, f"unknown key; allowed keys there: {', '.join(CHILDREN[parent])}")
    tokens = re.findall(r"\[\d+\]|[^.\[\]]+", key)
    cur: Any = raw
    for token in tokens[:-1]:
        box, k = _slot(cur, token, key)
        cur = box.setdefault(k, {}) if isinstance(box, dict) else box[k]
    box, k = _slot(cur, tokens[-1], key)
    box[k] = value
    log.debug("set %s = %r", key, value)


def with_overrides(sc: Scenario, *items: str) -> Scenario:
    """``sc`` with overrides applied. It is already resolved, so
    ``uav_defaults.*`` and ``target_defaults.*`` overrides change nothing."""
    raw = tomllib.loads(to_toml(sc))
    for item in items:
        apply_override(raw, item)
    return from_dict(raw)
