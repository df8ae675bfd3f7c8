"""How the processes of a local run (``swarm run --runner zenoh``) reach
each other: where the world listens, and each process's Zenoh config.

- ``--zenoh-config FILE``: every process (world, agents, the launcher's own
  session) loads the file, so its transport settings (TLS, credentials,
  lease) hold everywhere; the run's topology is the launcher's: the world is
  the router, listening on the file's ``listen`` endpoints if it names any,
  else on a free loopback port (``tls/`` if the file gives a listening
  certificate), and everyone else is a client that connects there (each
  process's config, the file with that said over it, is written in
  ``<run>/secrets``, mode 0600: the file may hold credentials).
- ``--secure``: fresh credentials for this run in ``<run>/secrets``
  (mode 0700, never reused): a CA, a certificate per process, mutual TLS on
  every link, and on the world the access-control list of
  :mod:`swarm.deploy.acl`; each process's config file is written there
  (mode 0600), on top of ``FILE`` if one is given.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm.bus.zenoh_bus import config_document, listen_endpoints, make_config
from swarm.deploy.acl import LAUNCHER, WORLD, access_control
from swarm.deploy.certs import Credentials, write_credentials
from swarm.deploy.tls import TLS, tls_settings, write_private_json

SECRETS = "secrets"
_ANY_HOST = re.compile(r"^(\w+)/(0\.0\.0\.0|\[::\])(:\d+.*)$")


def reachable(endpoint: str) -> str:
    """An endpoint to connect to for a listening one: ``0.0.0.0`` -> ``127.0.0.1``, ``[::]`` -> ``[::1]``."""
    m = _ANY_HOST.match(endpoint)
    if not m:
        return endpoint
    return f"{m[1]}/{'127.0.0.1' if m[2] == '0.0.0.0' else '[::1]'}{m[3]}"


@dataclass(frozen=True)
class BusPlan:
    listen: str  # the world's endpoint
    connect: str  # where the others connect
    configs: dict[str, str | None] = field(default_factory=dict)  # process name -> its config file
    secure: bool = False

    def config(self, name: str) -> str | None:
        return self.configs.get(name)


def plan_bus(out: Path, free_port: int, zenoh_config: str | None, secure: bool, agents: dict[str, list[str]]) -> BusPlan:
    """The plan for a run whose agent processes are ``agents`` (name -> UAVs)."""
    names = [WORLD, LAUNCHER, *agents]
    base = make_config(config_file=zenoh_config)
    given = listen_endpoints(base) if zenoh_config else []
    tls = secure or json.loads(base.get_json(f"{TLS}/listen_certificate")) is not None
    listen = given[0] if given else f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_port}"
    if not zenoh_config and not secure:
        return BusPlan(listen, reachable(listen), {})
    creds = write_credentials(out / SECRETS, names) if secure else None
    (out / SECRETS).mkdir(mode=0o700, parents=True, exist_ok=True)
    configs: dict[str, str | None] = {}
    for name in names:
        path = out / SECRETS / f"{name}.json5"
        doc = config_document(make_config(config_file=zenoh_config, settings=_settings(name, creds, agents)))
        write_private_json(path, doc, f"{name}'s Zenoh config for this run only (swarm run)")
        configs[name] = str(path)
    return BusPlan(listen, reachable(listen), configs, secure=secure)


def _settings(name: str, creds: Credentials | None, agents: dict[str, list[str]]) -> dict[str, Any]:
    """What a process's config says over the user's file: only the world
    listens; with credentials, mutual TLS, and the world's ACL."""
    settings: dict[str, Any] = {} if name == WORLD else {"mode": "client", "listen/endpoints": []}
    if creds is not None:
        settings |= tls_settings(creds, name) | ({"access_control": access_control(agents)} if name == WORLD else {})
    return settings
