"""Named link profiles, and a scenario's ``[network]`` as netem's :class:`NetemConfig`.

A link's parameters: the profile's, then the keys set in ``[network]``, then
(for one pair) the keys set in its ``[[network.links]]`` entry. The profile
names are the scenario vocabulary's (``swarm.config.vocab.Profile``;
``tests/test_vocab.py`` ties the two).
"""

from __future__ import annotations

from netem.model import NetemConfig
from swarm.config.links import LinkParams
from swarm.config.types import Scenario
from swarm.config.vocab import Profile

PROFILES: dict[Profile, LinkParams] = {
    # Perfect links: everything delivered at once (the chapter's assumption).
    "ideal": LinkParams(),
    # A poor but unlimited link: 30 % independent loss, 0.1 s delay plus U[0, 0.05] s jitter.
    "lossy": LinkParams(loss=0.3, delay_s=0.1, jitter_s=0.05, jitter="uniform"),
    # A contested channel: 600 m sure / 900 m cut-off, 10 % loss plus fades (bursts of
    # mean 1 / 0.3 = 3.3 messages, 14 % of the time), 0.3 s + Exp(0.2 s) delay, 2 %
    # duplicates, 4000 B/s per sender with an 8000 B queue (two seconds of backlog).
    "contested": LinkParams(range_m=900.0, range_soft_m=600.0, loss=0.1, burst_enter=0.05, burst_leave=0.3,
                            delay_s=0.3, jitter_s=0.2, jitter="exponential", duplicate=0.02,
                            bandwidth_Bps=4000.0, queue_bytes=8000.0),
}


def netem_config(sc: Scenario) -> NetemConfig:
    """The link model's configuration for a scenario."""
    net = sc.network
    default = net.params.over(PROFILES[net.profile])
    links: dict[tuple[str, str], LinkParams] = {}
    for link in net.links:
        a, b = sorted((link.a, link.b))
        links[(a, b)] = link.params.over(default)
    return NetemConfig(seed=sc.seed, default=default, links=links, partitions=net.partitions, outages=net.outages)
