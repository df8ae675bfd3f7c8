"""Realtime: the records the agents really made, and each agent's map against them.

In realtime a UAV's command may come late (after its tick) or never (its
process died while stepping), so the world's oracle (``WorldSide.oracle``,
every observation it gave out) is not what the swarm can hold.
:class:`Confirmed` keeps the record of each observation whose command came,
whenever it came. At the end each ``replay`` agent says which records it got
(``Replay.got``: received or made, not those a floor only counts as held);
:meth:`Confirmed.check` folds, from scratch, the records of that list and
compares the fold with the agent's final map, bit for bit, and counts the
records it lacks that another agent got (older than ``TIP_STEPS``, which
may still be in flight): the chaos test's measures (``tests/test_chaos.py``).
"""

from __future__ import annotations

import logging
from typing import Any

from agents.belief import BeliefModel
from agents.fusion.replay import fold
from swarm.core.digests import map_crc32
from swarm.protocol.messages import FinalMessage
from swarm.protocol.records import ObsRecord, own_record
from swarm.world.model import UavObservation

log = logging.getLogger(__name__)
KEPT_STEPS = 256  # observations kept for a command that comes late
TIP_STEPS = 100  # records this recent may still be on their way (relays back off to 40 steps): not lacking
MAX_RECORDS = 50_000  # a longer or bigger run is not checked (each agent's fold from scratch), nor kept

Held = dict[str, list[tuple[int, int]]]


def _holds(held: Held, origin: str, seq: int) -> bool:
    return any(lo <= seq <= hi for lo, hi in held.get(origin, ()))


class Confirmed:
    def __init__(self, model: BeliefModel) -> None:
        self.model = model
        self.records: dict[tuple[str, int], ObsRecord] = {}
        self.given: dict[int, dict[str, UavObservation]] = {}  # step -> uav -> its observation
        self.overflowed = False  # past MAX_RECORDS: nothing more is kept (the world's memory stays flat)

    def gave(self, step: int, obs: dict[str, UavObservation]) -> None:
        """The world gave out these observations at ``step``."""
        if self.overflowed:
            return
        self.given[step] = dict(obs)
        self.given.pop(step - KEPT_STEPS, None)

    def commanded(self, uav: str, step: int, seq: int) -> None:
        """``uav``'s command of ``step`` came: it made its record of ``step``, numbered ``seq``."""
        o = self.given.get(step, {}).pop(uav, None)
        if o is not None:
            self.records[(uav, seq)] = own_record(uav, step, o.pose, o.gimbal, o.detections, seq)
        if len(self.records) > MAX_RECORDS:
            log.info("more than %d records: the agents' maps will not be checked (held_check {})", MAX_RECORDS)
            self.records, self.given, self.overflowed = {}, {}, True

    def check(self, finals: dict[str, FinalMessage]) -> dict[str, dict[str, Any]]:
        """Per agent that says what it got: whether its final map is the fold
        of those records, and how many records another agent got that it lacks."""
        helds = {u: f.held for u, f in finals.items() if f.held is not None}
        out: dict[str, dict[str, Any]] = {}
        if self.overflowed:
            return out
        for uid, held in sorted(helds.items()):
            k = finals[uid].step
            mine = [r for (o, s), r in self.records.items() if r.step <= k and _holds(held, o, s)]
            others = {key for key, r in self.records.items() if r.step <= k - TIP_STEPS
                      and any(_holds(h, *key) for u, h in helds.items() if u != uid)}
            lacks = sum(1 for o, s in others if not _holds(held, o, s))
            same = map_crc32(fold(self.model, mine, k).q) == map_crc32(finals[uid].q)
            out[uid] = {"step": k, "records": len(mine), "equals_fold_of_held": same, "lacks": lacks}
        return out
