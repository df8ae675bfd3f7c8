"""The Zenoh settings of a secured process, as ``path -> value`` pairs of
Zenoh's config (applied with ``zenoh.Config.insert_json5``), and the config
files of the lab kit: mutual TLS on every link, with the process's own
certificate on both sides of a link (it may listen and connect), and on a
router the access-control list."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from swarm.deploy.certs import Credentials

TLS = "transport/link/tls"
LEASE_MS = 2000  # a frozen (SIGSTOP) process is declared dead after this lease
CONNECT_TIMEOUT_MS = 60_000  # a process started before its router keeps trying this long (every 50-200 ms)


def tls_settings(creds: Credentials, name: str) -> dict[str, Any]:
    """Mutual TLS with ``name``'s certificate, trusting only the kit's CA."""
    cert, key = str(creds.cert(name).resolve()), str(creds.key(name).resolve())
    return {
        f"{TLS}/root_ca_certificate": str(creds.ca.resolve()),
        f"{TLS}/enable_mtls": True,
        f"{TLS}/listen_certificate": cert,
        f"{TLS}/listen_private_key": key,
        f"{TLS}/connect_certificate": cert,
        f"{TLS}/connect_private_key": key,
    }


def uses_tls(settings: dict[str, Any]) -> bool:
    return bool(settings.get(f"{TLS}/listen_certificate"))


def nested(settings: dict[str, Any]) -> dict[str, Any]:
    """``{"a/b": 1}`` -> ``{"a": {"b": 1}}``: a config file's shape."""
    out: dict[str, Any] = {}
    for path, value in settings.items():
        node = out
        *parents, leaf = path.split("/")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def write_private_json(path: Path, doc: dict[str, Any], header: str = "") -> None:
    """``doc`` as a json5 file (JSON is json5), mode 0600, written atomically."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write("".join(f"// {line}\n" for line in header.splitlines()) + json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, path)


def client_file(creds: Credentials, name: str, router: str) -> dict[str, Any]:
    """The config of a process that connects to the router at ``router``."""
    return nested({
        "mode": "client",
        "connect/endpoints": [router],
        "connect/timeout_ms": CONNECT_TIMEOUT_MS,
        "scouting/multicast/enabled": False,
        "transport/link/tx/lease": LEASE_MS,
        **tls_settings(creds, name),
    })


def router_file(
    creds: Credentials, name: str, listen: list[str], acl: dict[str, Any], connect: list[str] | None = None
) -> dict[str, Any]:
    """The config of a router listening on ``listen`` (and linked to the
    routers at ``connect``), applying ``acl``."""
    settings: dict[str, Any] = {
        "mode": "router",
        "listen/endpoints": listen,
        "scouting/multicast/enabled": False,
        "scouting/delay": 0,
        "transport/link/tx/lease": LEASE_MS,
        **tls_settings(creds, name),
        "access_control": acl,
    }
    if connect:
        settings["connect/endpoints"] = connect
    return nested(settings)
