"""From a scenario's ``[network]`` section to netem's :class:`NetemConfig`.

A link's parameters: the profile's, then the keys set in ``[network]``, then
(for one pair) the keys set in its ``[[network.links]]`` entry.
"""

from __future__ import annotations

from dataclasses import replace

from netem.model import PROFILES, LinkParams, NetemConfig, Outage, Partition
from swarm.scenario import Scenario


def netem_config(sc: Scenario) -> NetemConfig:
    net = sc.network
    default = replace(PROFILES[net.profile], **net.given())
    links: dict[tuple[str, str], LinkParams] = {}
    for link in net.links:
        a, b = sorted((str(link.a), str(link.b)))
        links[(a, b)] = replace(default, **link.given())
    return NetemConfig(
        seed=sc.seed,
        default=default,
        links=links,
        partitions=tuple(Partition(p.start_s, p.end_s, frozenset(p.a), frozenset(p.b)) for p in net.partitions),
        outages=tuple(Outage(o.start_s, o.end_s, o.uav) for o in net.outages),
    )
