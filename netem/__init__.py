"""Radio link emulation.

:mod:`netem.model` is the pure link model: for each radio message and each
receiver it decides deliver-after-a-latency or drop-with-a-cause, from range,
independent and bursty (Gilbert-Elliott) loss, delay with jitter, duplication,
a per-sender token bucket and scheduled partitions / outages. Decisions are
keyed by ``(seed, sender, receiver, seq)``, so every process reaches the same
ones; every decision is counted per link and per cause. Like ``swarm.core`` it
does no I/O, reads no clock and draws from no global random state
(``tests/test_purity.py``). With every impairment off (``PROFILES["ideal"]``)
it is the chapter's perfect communication. :mod:`netem.profiles` names
link profiles and turns a scenario's ``[network]`` into the model's config.
The glue that carries radio bundles through the model is a driver's
(``swarm.drivers.radio``).
"""
