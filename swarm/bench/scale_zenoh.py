"""The cost of a swarm's size over Zenoh, for ``swarm bench``.

A fleet of n UAVs (``[fleet]``, a line along the flying zone's lower edge,
the default mission otherwise) runs as processes, as ``swarm run --runner
zenoh`` starts them: the world (the router) and the agents, each UAV its
own process (``--agents-per-process 1``, as on a real UAV) or ``HOSTED``
of them in each (``--agents-per-process 8``). Per n in ``SIZES``, one UAV a
process, a lockstep mission of ``LOCKSTEP_S`` simulated seconds gives:

- ``scale_zenoh_lockstep_realtime_factor``: simulated over wall time of the
  stepping (start-up left out);
- ``scale_zenoh_startup_s``: from the launcher's start to the world's
  first step (every agent alive);

and the largest n, ``HOSTED`` UAVs a process, the same two figures
(``..._hosted``). Memory, at the largest n, for both layouts:
``scale_zenoh_agent_max_rss_mib`` (the largest agent process's peak
resident size) and ``scale_zenoh_total_max_rss_mib`` (every process's peak,
the world's included, summed: an upper bound of what they held at once),
and ``..._hosted`` the same.

Then the largest n in realtime mode for ``REALTIME_S`` seconds, ``HOSTED``
UAVs a process, gives ``scale_realtime_radio_latency_p50_ms`` / ``_p99_ms``
(the worst agent's, a bundle's put to its arrival in the receiver's
process), ``scale_realtime_radio_wait_p50_ms`` / ``_p99_ms`` (the worst
agent's, from that arrival to the receiving agent's taking it: the time it
waits while the process runs its hosted agents' steps) and
``scale_realtime_tick_lateness_p99_ms`` (how late the world's ticks began
against their schedule), with ``scale_realtime_ticks`` run of the
``scale_realtime_ticks_due`` due, and ``scale_realtime_radio_unheard``, the
bundles lost on the way (put, never reaching a peer's netem: 0 when the bus
loses nothing), beside ``scale_realtime_radio_netem_dropped``, those netem
dropped on purpose (none on this mission's ideal links).
"""

from __future__ import annotations

import asyncio
import tempfile
from pathlib import Path
from typing import Any

from swarm.config import loader
from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode

SIZES = (4, 16, 64)
HOSTED = 8  # agents a process in the hosted layout
LOCKSTEP_S = 30.0
REALTIME_S = 60.0
RUN_TIMEOUT_S = 900.0


def fleet(n: int, duration_s: float) -> Scenario:
    return loader.load(None, [f"fleet.count={n}", 'fleet.layout="line"', "fleet.altitudes_m=[239, 234]",
                              f"mission.duration_s={duration_s:.17g}"])


def _summary(sc: Scenario, mode: TimeMode, out: Path, per_process: int) -> dict[str, Any]:
    from swarm.drivers.runtime.launcher import open_swarm

    async def one() -> dict[str, Any]:
        async with open_swarm(sc, out, mode, agents_per_process=per_process) as live:
            await live.wait_finished(RUN_TIMEOUT_S)
            return live.summary()

    return asyncio.run(one())


def _memory(summary: dict[str, Any], per_process: int) -> tuple[float, float]:
    """(the largest agent process's peak RSS, every process's summed), MiB."""
    from swarm.drivers.runtime.launcher import agent_hosts

    rt = summary["runtime"]
    rss = rt["agent_max_rss_mib"]
    hosts = agent_hosts(natural_sorted(rss), per_process).values()
    per_host = [max(rss[u] for u in ids if rss[u] is not None) for ids in hosts]
    return max(per_host), sum(per_host) + rt["world_max_rss_mib"]


def _unheard(summary: dict[str, Any], n: int) -> int | None:
    """Bundles put that no peer's netem heard of: every agent's puts to each
    of its n - 1 peers, less the arrivals netem decided on (its ``sent``,
    counted where the bundle arrives). None when a UAV died (its peers' share
    of its puts is then not n - 1)."""
    if summary["died"]:
        return None
    return int(summary["runtime"]["radio_bundles_put"]) * (n - 1) - int(summary["comm"]["sent"])


def zenoh_scale_figures(sizes: tuple[int, ...] = SIZES, lockstep_s: float = LOCKSTEP_S,
                        realtime_s: float = REALTIME_S, hosted: int = HOSTED) -> dict[str, Any]:
    """The figures of the module's docstring."""
    factor: dict[str, float] = {}
    startup: dict[str, float] = {}
    out: dict[str, Any] = {}
    big = max(sizes)
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            s = _summary(fleet(n, lockstep_s), "lockstep", Path(tmp) / f"lockstep-{n}", 1)
            factor[str(n)] = s["sim_time_s"] / s["wall_time_s"]
            startup[str(n)] = s["runtime"]["startup_s"]
            if n == big:
                out["scale_zenoh_agent_max_rss_mib"], out["scale_zenoh_total_max_rss_mib"] = _memory(s, 1)
        h = _summary(fleet(big, lockstep_s), "lockstep", Path(tmp) / "lockstep-hosted", hosted)
        out["scale_zenoh_agent_max_rss_mib_hosted"], out["scale_zenoh_total_max_rss_mib_hosted"] = _memory(h, hosted)
        sc = fleet(big, realtime_s)
        rs = _summary(sc, "realtime", Path(tmp) / "realtime", hosted)
        r = rs["runtime"]
    out.update({
        "scale_zenoh_lockstep_realtime_factor": factor,
        "scale_zenoh_startup_s": startup,
        "scale_zenoh_hosted_agents_per_process": hosted,
        "scale_zenoh_lockstep_realtime_factor_hosted": h["sim_time_s"] / h["wall_time_s"],
        "scale_zenoh_startup_s_hosted": h["runtime"]["startup_s"],
        "scale_realtime_radio_latency_p50_ms": r["radio_latency_p50_ms"],
        "scale_realtime_radio_latency_p99_ms": r["radio_latency_p99_ms"],
        "scale_realtime_radio_wait_p50_ms": r["radio_wait_p50_ms"],
        "scale_realtime_radio_wait_p99_ms": r["radio_wait_p99_ms"],
        "scale_realtime_tick_lateness_p99_ms": r.get("tick_lateness_p99_ms"),
        "scale_realtime_ticks": r.get("ticks"),
        "scale_realtime_ticks_due": int(round(realtime_s / sc.mission.dt_s)),
        "scale_realtime_radio_unheard": _unheard(rs, big),
        "scale_realtime_radio_netem_dropped": sum(rs["comm"]["dropped"].values()),
    })
    return out
