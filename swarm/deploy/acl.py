"""The access-control list of a secured bus: deny by default; each process,
known by its certificate's common name, may put only on its own keys and
subscribe only to what it needs (the keys of :mod:`swarm.protocol.keys`,
for any run id):

- a UAV (or a process hosting several): put its ``radio``, ``cmd`` and
  ``final`` keys, declare its ``alive`` and ``scenario`` tokens; subscribe
  to its own ``obs``, every ``radio`` and ``ctl``;
- the world: put every ``obs``, ``ctl`` and ``progress``; subscribe to every
  ``cmd``, ``final`` and ``ctl``;
- the launcher: put ``ctl``, subscribe to ``progress`` and ``ctl`` (the world asks it for scheduled faults);
- a router linked to this one (a router per host): everything under ``swarm``.

Everyone may watch the liveliness tokens. What leaves the router (egress) is
allowed on ``swarm/**``: a process gets only what its allowed subscriptions
match. Zenoh applies the list on the router, to each link, by the subject's
certificate (``transport/link/tls`` with mTLS), before anything reaches a
subscriber; the denials are logged by Zenoh at trace level
(``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace``)."""

from __future__ import annotations

from typing import Any, Iterable

from swarm.protocol import keys

WORLD, LAUNCHER = "world", "launcher"
_WATCH = ["declare_liveliness_subscriber", "liveliness_query"]
EVERY_MESSAGE = [
    "put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
    "liveliness_token", "liveliness_query", "declare_liveliness_subscriber",
]


def _rule(rule_id: str, messages: list[str], key_exprs: list[str], flow: str = "ingress") -> dict[str, Any]:
    return {"id": rule_id, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": key_exprs}


def _watching(name: str) -> dict[str, Any]:
    return _rule(f"{name}/watch", _WATCH, [keys.any_run("alive", "*"), keys.any_run("scenario", "**")])


def _speaks(name: str, as_names: Iterable[str]) -> list[dict[str, Any]]:
    """The liveliness tokens of ``name``: one alive and one scenario token per name it speaks for."""
    tokens = [k for u in as_names for k in (keys.any_run("alive", u), keys.any_run("scenario", u) + "/*")]
    return [_rule(f"{name}/tokens", ["liveliness_token"], tokens), _watching(name)]


def agent_rules(name: str, uavs: list[str]) -> list[dict[str, Any]]:
    own = [keys.any_run(kind, u) for u in uavs for kind in ("radio", "cmd", "final")]
    hears = [keys.any_run("obs", u) for u in uavs] + [keys.any_run("radio", "*"), keys.any_run("ctl")]
    return [_rule(f"{name}/put", ["put"], own), _rule(f"{name}/sub", ["declare_subscriber"], hears), *_speaks(name, uavs)]


def world_rules() -> list[dict[str, Any]]:
    ctl = keys.any_run("ctl")
    puts = [keys.any_run("obs", "*"), ctl, keys.any_run("progress")]
    subs = [keys.any_run("cmd", "*"), keys.any_run("final", "*"), ctl]
    return [_rule("world/put", ["put"], puts), _rule("world/sub", ["declare_subscriber"], subs), *_speaks(WORLD, [WORLD])]


def launcher_rules() -> list[dict[str, Any]]:
    return [
        _rule("launcher/put", ["put"], [keys.any_run("ctl")]),
        _rule("launcher/sub", ["declare_subscriber"], [keys.any_run("progress"), keys.any_run("ctl")]),  # ctl: faults
        *_speaks(LAUNCHER, [LAUNCHER]),
    ]


def router_rules(name: str) -> list[dict[str, Any]]:
    return [_rule(f"{name}/all", EVERY_MESSAGE, [f"{keys.ROOT}/**"])]


def access_control(agents: dict[str, list[str]], routers: Iterable[str] = ()) -> dict[str, Any]:
    """Zenoh's ``access_control`` section for a swarm: ``agents`` maps each
    agent process's name (its certificate's common name) to the UAVs it
    hosts; ``routers`` names the routers linked to this one."""
    per_subject = {WORLD: world_rules(), LAUNCHER: launcher_rules()}
    per_subject |= {name: agent_rules(name, uavs) for name, uavs in agents.items()}
    per_subject |= {name: router_rules(name) for name in routers}
    egress = _rule("egress", EVERY_MESSAGE, [f"{keys.ROOT}/**"], flow="egress")
    rules = [egress] + [r for rs in per_subject.values() for r in rs]
    subjects = [{"id": name, "cert_common_names": [name]} for name in per_subject]
    policies = [{"rules": ["egress"] + [r["id"] for r in rs], "subjects": [name]} for name, rs in per_subject.items()]
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}
