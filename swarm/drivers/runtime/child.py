"""The mains of the processes a swarm is made of, each connected to a router:
the world, an agent (or several hosted together), the viewer, and a router
alone. Kept apart from the launcher's side (:mod:`.run`), which imports
much an agent never uses: a fork server's child imports only this.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import logging
import os
import time
from pathlib import Path
from typing import Sequence

from swarm.bus.zenoh_bus import SessionError, ZenohBus, listen_endpoints, make_config
from swarm.config.types import Scenario
from swarm.drivers.runtime.common import CONNECT_TIMEOUT_MS, install_stop_signals

log = logging.getLogger(__name__)


PROFILE_ENV = "SWARM_PROFILE_DIR"  # set to a folder: each world and agent process writes <name>.prof there


async def serve_child(kind: str, args: argparse.Namespace, sc: Scenario) -> int:
    """The world or one agent, connected to a router; under cProfile if
    ``SWARM_PROFILE_DIR`` names a folder (read with ``python -m pstats``)."""
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        return await _serve_child(kind, args, sc)
    profiler = cProfile.Profile()
    profiler.enable()
    try:
        return await _serve_child(kind, args, sc)
    finally:
        profiler.disable()
        Path(folder).mkdir(parents=True, exist_ok=True)  # noqa: ASYNC240 (once, at the end)
        profiler.dump_stats(str(Path(folder) / f"{args.id[0] if kind == 'agent' else kind}.prof"))


async def _serve_child(kind: str, args: argparse.Namespace, sc: Scenario) -> int:
    from swarm.drivers.runtime.agent_proc import run_agents
    from swarm.drivers.runtime.world_proc import run_world

    if kind == "agent":  # bad input stops before the session opens
        unknown = sorted(set(args.id) - {u.id for u in sc.uavs})
        if unknown or len(set(args.id)) != len(args.id):
            log.error("no UAV %s in the scenario" if unknown else "a UAV named twice: %s", unknown or args.id)
            return 2
    connect = [args.connect] if args.connect else []
    listen = [args.listen] if getattr(args, "listen", None) else []
    mode = "router" if listen else None  # without --listen: the file's mode, or a client
    conf = make_config(mode, connect, listen, args.zenoh_config, CONNECT_TIMEOUT_MS if connect else None)
    log.debug("%s: connect %s, listen %s, config file %s", kind, connect or "-", listen or "-", args.zenoh_config or "-")
    try:
        bus = await ZenohBus.open_async(conf)
    except SessionError as e:  # no router there, or refused (TLS)
        where = f"connect {connect[0]}" if connect else f"listen {listen[0]}" if listen else args.zenoh_config
        log.error("could not open a Zenoh session (%s): %s", where, str(e).split(" at /")[0])
        return 1
    log.info("%s: session open, %.2f s of CPU since the interpreter started", kind, time.process_time())
    try:
        if kind == "world":
            from swarm.outputs.run_folder import default_run_dir

            out = Path(args.out) if args.out else default_run_dir(sc)
            return await run_world(sc, args.run_id, bus, args.mode, out, args.t0, args.watch_launcher, args.launcher_pid,
                                   args.record, args.pace)
        if kind == "view":
            from swarm.drivers.runtime.viewer_proc import run_viewer

            return await run_viewer(sc, args.run_id, bus, args.host, args.port, args.watch_launcher)
        return await run_agents(sc, args.id, args.run_id, bus, args.mode, args.watch_launcher)
    finally:
        await bus.aclose()


DEFAULT_ROUTER_LISTEN = "tcp/127.0.0.1:7447"  # without --listen and without a config file


async def serve_router(listen: str | None, zenoh_config: str | None, connect: Sequence[str] = ()) -> int:
    """A Zenoh router until SIGINT or SIGTERM, linked to the routers at
    ``connect``; ``--listen`` and ``--connect``, when given, win over the
    config file's endpoints."""
    stop = asyncio.Event()
    install_stop_signals(stop)
    given = [listen] if listen else ([] if zenoh_config else [DEFAULT_ROUTER_LISTEN])
    conf = make_config("router", connect, given, zenoh_config)
    try:
        bus = ZenohBus.open(conf)
    except SessionError as e:
        log.error("could not start the router: %s", str(e).split(" at /")[0])
        return 1
    log.info("router listening on %s", ", ".join(listen_endpoints(conf)) or "zenoh's default endpoints")
    try:
        await stop.wait()
    finally:
        await bus.aclose()
    return 0
