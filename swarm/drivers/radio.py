"""The emulated radio: netem's link model behind the drivers' ``Radio`` interface.

``send(step, bundle, receivers)`` asks the link model about each receiver
(``receivers`` maps a receiver to its position at that step; range is the
distance from the bundle's sender pose to it) and files the bundle for the
step it is due: in lockstep ``step + steps_for(latency, dt)`` (at least the
next step), in realtime the wall time ``sent + latency`` (``due_wall``).
``deliver(step, receiver)`` hands over what is due, in canonical order
(sender, then step). The in-process driver calls ``send`` once per bundle for
all receivers; an agent process calls it for itself on every bundle it
hears: the link model makes the same decisions either way.

A bundle's size is its encoded size on the wire (``wire.encode_radio``), the
same in both drivers.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any, Mapping

from netem.latency import LatencyTally
from netem.model import Decision, LinkCounters, LinkModel, LinkTally, NetemConfig, steps_for
from swarm.protocol import wire
from swarm.protocol.records import CANONICAL_ORDER, RadioBundle


def bundle_size_bytes(bundle: RadioBundle) -> int:
    return len(wire.encode_radio(bundle, 0.0))



class NetemRadio:
    def __init__(self, config: NetemConfig, dt_s: float) -> None:
        self.model = LinkModel(config)
        self.dt_s = dt_s
        self._due: dict[str, dict[int, list[RadioBundle]]] = defaultdict(dict)  # receiver -> step due -> bundles
        self._due_wall: list[tuple[float, str, RadioBundle]] = []
        self._steps_of: dict[float, int] = {}

    def send(
        self,
        step: int,
        bundle: RadioBundle,
        receivers: Mapping[str, tuple[float, float]],
        sent_wall_s: float | None = None,
        size_bytes: int | None = None,
    ) -> int:
        """File ``bundle`` (sent at ``step``) for each receiver netem lets it
        reach; with ``sent_wall_s`` (realtime) it is due at that wall time plus
        the latency, else ``steps_for(latency)`` steps later. Returns the
        bundle's size in bytes: ``size_bytes`` if given (a receiver that has
        the payload, ``wire.radio_size``), else encoded again."""
        size = bundle_size_bytes(bundle) if size_bytes is None else size_bytes
        t_s, sender, x0, y0 = step * self.dt_s, bundle.sender, bundle.pose.x_m, bundle.pose.y_m
        due, hypot = self._due, math.hypot
        to = [r for r in sorted(receivers) if r != sender]
        distances_m = [hypot(x0 - receivers[r][0], y0 - receivers[r][1]) for r in to]
        last: Decision | None = None  # a fixed link's decision repeats: its step is looked up once
        for r, d in zip(to, self.model.decide_many(sender, to, bundle.step, t_s, size, distances_m)):
            if not d.delivered:
                continue
            if sent_wall_s is not None:
                for latency_s in (d.latency_s,) if d.copies == 1 else (d.latency_s, d.duplicate_latency_s):
                    self._due_wall.append((sent_wall_s + latency_s, r, bundle))
                continue
            if d is not last:
                last, at = d, step + self._steps(d.latency_s)
            box = due[r]
            got = box.get(at)
            if got is None:
                box[at] = [bundle]
            else:
                got.append(bundle)
            if d.copies == 2:
                box.setdefault(step + self._steps(d.duplicate_latency_s), []).append(bundle)
        return size

    def _steps(self, latency_s: float) -> int:
        """``steps_for(latency_s, dt_s)``, memoised (a fixed link's latency repeats every step)."""
        k = self._steps_of.get(latency_s)
        if k is None:
            k = self._steps_of[latency_s] = steps_for(latency_s, self.dt_s)
            if len(self._steps_of) > 4096:  # random jitter: every latency new; keep the table small
                self._steps_of.clear()
        return k

    def deliver(self, step: int, receiver: str, now_wall_s: float | None = None) -> list[RadioBundle]:
        """Everything due to ``receiver`` at ``step`` (or by ``now_wall_s``), not
        yet delivered, in canonical order."""
        mine = self._due.get(receiver, {})
        got = [b for k in sorted(k for k in mine if k <= step) for b in mine.pop(k)]
        if now_wall_s is not None and self._due_wall:
            ready = [x for x in self._due_wall if x[1] == receiver and x[0] <= now_wall_s]
            self._due_wall = [x for x in self._due_wall if not (x[1] == receiver and x[0] <= now_wall_s)]
            got += [b for _, _, b in ready]
        return sorted(got, key=CANONICAL_ORDER)

    def forget_receiver(self, receiver: str) -> None:
        """The receiver's process died: what was due to it and its links' state go."""
        self._due.pop(receiver, None)
        self._due_wall = [x for x in self._due_wall if x[1] != receiver]
        self.model.forget_receiver(receiver)

    @property
    def counters(self) -> LinkCounters:
        return self.model.counters


# --- the counters on the wire (an agent's final message) --------------------
def counters_to_wire(c: LinkCounters) -> dict[str, Any]:
    return {
        name: {**t.counts(), "lat": [[b, n] for b, n in sorted(t.latency.counts.items())]} for name, t in sorted(c.links.items())
    }


def counters_from_wire(raw: Mapping[str, Any]) -> LinkCounters:
    out = LinkCounters()
    for name, t in raw.items():
        tally = LinkTally(
            sent=int(t["sent"]),
            delivered=int(t["delivered"]),
            duplicated=int(t["duplicated"]),
            bytes_sent=int(t["bytes_sent"]),
            latency=LatencyTally({int(b): int(n) for b, n in t["lat"]}),
        )
        for cause, n in t["dropped"].items():
            tally.dropped[str(cause)] = int(n)
        out.links[str(name)] = tally
    return out
