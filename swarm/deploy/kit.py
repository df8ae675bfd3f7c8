"""The lab kit: ``swarm deploy certs`` and ``swarm deploy acl`` (deploy/README.md).

``certs DIR --uavs ...`` writes a CA, a certificate and key per process (the
world, the launcher, each UAV, each router) and each process's client config
``<name>.json5`` (mutual TLS to ``--router``); ``acl DIR --uavs ...`` writes
a router's config ``<router>.json5``: where it listens, the routers it links
to, mutual TLS with its certificate, and the access-control list of
:mod:`swarm.deploy.acl`. Copy DIR to the same path on every host (the
configs name their files by absolute path), or at least each process's own
three files and ``ca.pem``; ``ca.key`` stays with whoever issues
certificates."""

from __future__ import annotations

import logging
from pathlib import Path

from swarm.deploy.acl import LAUNCHER, WORLD, access_control
from swarm.deploy.certs import LOCAL_HOSTS, Credentials, write_credentials
from swarm.deploy.tls import client_file, router_file, write_private_json
from swarm.protocol import keys

log = logging.getLogger(__name__)
DEFAULT_ROUTER = "tls/127.0.0.1:7447"
DEFAULT_LISTEN = "tls/0.0.0.0:7447"


def write_certs(folder: Path, uavs: list[str], routers: list[str], hosts: list[str], router: str) -> list[Path]:
    """Credentials for every process, and a client config for each that is not a router."""
    clients = [keys.checked_name(n) for n in (WORLD, LAUNCHER, *uavs)]
    routers = [keys.checked_name(r) for r in routers]
    creds = write_credentials(folder, clients + routers, tuple(dict.fromkeys([*LOCAL_HOSTS, *hosts])))
    written = []
    for name in clients:
        path = folder / f"{name}.json5"
        write_private_json(path, client_file(creds, name, router), f"{name}: connects to the router at {router}")
        written.append(path)
    log.info("wrote a CA and the certificates of %d processes in %s", len(clients) + len(routers), folder)
    return written


def write_router_config(folder: Path, name: str, uavs: list[str], listen: list[str], links: list[str],
                        routers: list[str]) -> Path:
    """``<name>.json5``: the router ``name`` (certificate from ``write_certs``)."""
    creds = Credentials(folder)
    if not creds.cert(name).exists():
        raise FileNotFoundError(f"no certificate {creds.cert(name)}: run `swarm deploy certs` with --routers {name}")
    acl = access_control({u: [u] for u in uavs}, [r for r in routers if r != name])
    path = folder / f"{name}.json5"
    doc = router_file(creds, name, listen, acl, links)
    write_private_json(path, doc, f"router {name}: mutual TLS, access control (swarm deploy acl)")
    log.info("wrote %s: listening on %s%s", path, ", ".join(listen), f", linked to {', '.join(links)}" if links else "")
    return path
