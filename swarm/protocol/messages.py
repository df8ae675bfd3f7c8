"""The messages between the world and the UAVs, as the wire carries them.

An :class:`ObsMessage` goes from the world to one UAV each step (the onboard
link), a :class:`CmdMessage` back (the command, with the agent's
:class:`AgentReport` for the recorder); :class:`CtlMessage` stops a run;
:class:`FinalMessage` carries an agent's final map and counters. The radio
bundle between UAVs is :class:`swarm.protocol.records.RadioBundle`. The codec
is :mod:`swarm.protocol.wire`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.config.vocab import UavMode
from swarm.core.digests import map_crc32
from swarm.core.metrics import binary_entropy_bits
from swarm.core.tracker import Track
from swarm.protocol.records import Command, Gimbal, Pose

RADIO_KINDS = ("header", "own_records", "relayed_records", "digest", "map_cells")


@dataclass(frozen=True)
class AgentReport:
    """One agent's state after its step k, as the recorder needs it."""

    id: str
    step: int
    mode: UavMode
    tracks: tuple[tuple[str, float, float, float], ...]  # confirmed: (id, x_m, y_m, sigma_m)
    map_crc32: str | None  # None when no timeline is kept (the in-process driver's ``timeline=False``)
    map_entropy_bits: float | None  # on the steps metrics are taken (None between them)
    radio_bytes: int = 0  # the encoded size of the radio bundle it sent at this step
    radio_kinds: tuple[int, int, int, int] | None = None  # of those: own records, relayed, digest, map cells (metric steps)
    q: np.ndarray | None = field(default=None, compare=False)  # its map, on the steps metrics are taken
    seq: int | None = None  # the number of its record of the step (over Zenoh; not in the timeline)

    def as_row(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "tracks": [list(t) for t in self.tracks],
            "map_crc32": self.map_crc32,
            "map_entropy_bits": self.map_entropy_bits,
            "radio_bytes": self.radio_bytes,
            **({"radio_bytes_by_kind": bytes_by_kind(self.radio_bytes, self.radio_kinds)} if self.radio_kinds else {}),
        }


@dataclass(frozen=True, eq=False)
class ObsMessage:
    uav: str
    step: int
    pose: Pose
    gimbal: Gimbal
    detections: np.ndarray  # (N, 2)
    live: tuple[str, ...]  # the UAVs that stepped at this UAV's last step: whose bundles of it this step waits for
    seq: int | None = None  # the number of its record of this step (None: the step), see WorldSide.seq_of


@dataclass(frozen=True)
class CmdMessage:
    command: Command
    report: AgentReport


@dataclass(frozen=True)
class Hello:
    """A UAV's greeting on its radio key at start-up: that it reached a peer
    proves the path from it (DESIGN.md section 2; ``swarm.drivers.runtime.agent_proc``)."""

    uav: str


@dataclass(frozen=True)
class CtlMessage:
    op: str  # "stop"
    step: int
    reason: str


@dataclass(frozen=True, eq=False)
class FinalMessage:
    uav: str
    step: int
    q: np.ndarray
    bad_input: dict[str, int]
    stats: dict[str, float]  # the agent's own counters (radio latency and such)
    # netem's counters of the links into this agent (swarm.drivers.radio.counters_to_wire)
    comm: dict[str, Any] = field(default_factory=dict)
    held: dict[str, list[tuple[int, int]]] | None = None  # realtime, replay: the records it got (Replay.got)


def bytes_by_kind(total: int, parts: tuple[int, ...]) -> dict[str, int]:
    """A radio bundle's bytes by what they carry (RADIO_KINDS); the header is the rest."""
    return dict(zip(RADIO_KINDS, (total - sum(parts), *parts)))


def report_of(
    uid: str, step: int, mode: UavMode, tracks: Sequence[Track], q: np.ndarray, radio_bytes: int, with_map: bool,
    radio_kinds: tuple[int, int, int, int] | None = None, digest: bool = True, seq: int | None = None,
) -> AgentReport:
    """An AgentReport from a brain's state (tracks: the confirmed ``Track``
    objects; ``with_map``: a metric step, the map goes along; ``radio_kinds``:
    ``swarm.protocol.wire.radio_parts`` of the bundle sent; ``digest``: the map's CRC
    for the timeline)."""
    rows = tuple((t.id, float(t.x[0]), float(t.x[1]), float(t.sigma_m)) for t in tracks)
    q_copy = q.copy() if with_map else None
    entropy = binary_entropy_bits(q) if with_map else None
    crc = map_crc32(q) if digest else None
    return AgentReport(uid, step, mode, rows, crc, entropy, radio_bytes, radio_kinds, q_copy, seq)
