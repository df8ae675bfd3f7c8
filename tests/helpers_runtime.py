"""Helpers for the tests that run real swarms: reading a run folder, and
sending bad input onto a run's keys while counting who must see it."""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path
from typing import Any, Callable

import msgpack
import numpy as np

from swarm.bus.base import Bus
from swarm.protocol import keys, wire
from swarm.protocol.messages import AgentReport, CmdMessage, FinalMessage
from swarm.protocol.records import Command, Gimbal, ObsRecord, Pose, RadioBundle

DROPPED_RE = re.compile(r"dropped a bad (\w+) message \((\w+)\)")
NOT_COMPARED = ("wall_time_s", "runtime", "bad_input", "version", "commit")  # the last two: summary.json's only (write_run)


# ------------------------------------------------------------ run folders
def timeline(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / "timeline.jsonl").read_text().splitlines()]


def summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "summary.json").read_text())


def comparable(s: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in s.items() if k not in NOT_COMPARED}


def logs(folder: Path) -> dict[str, str]:
    """Each swarm process's log text, by process name (world, uav-1, ...;
    not the fork server's, which only forks the agents)."""
    return {p.stem: p.read_text(errors="replace") for p in sorted((folder / "logs").glob("*.log"))
            if p.stem != "forkserver"}


def dropped_warnings(log_text: str) -> Counter[str]:
    """How many times the log says "dropped a bad <kind> message (<cause>)", per "kind/cause"."""
    return Counter(f"{kind}/{cause}" for kind, cause in DROPPED_RE.findall(log_text))


# ------------------------------------------------------------ messages
def mutate(payload: bytes, change: Callable[[dict[str, Any]], Any]) -> bytes:
    """Unpack a valid message, change its msgpack map in place, pack it again."""
    m = msgpack.unpackb(payload, raw=False)
    change(m)
    return msgpack.packb(m, use_bin_type=True)


def radio_bundle(sender: str, step: int) -> RadioBundle:
    """A plausible bundle: it would change its receiver's map if it were accepted."""
    rec = ObsRecord(sender, step, step, Pose(900.0, 800.0, 120.0, 0.31), Gimbal(0.0, 0.4), np.array([[905.0, 812.0], [1.0, 2.0]]))
    # its pose is not its record's (nor float32-exact), so it travels as numbers the tests can spoil
    return RadioBundle(sender, step, Pose(900.0, 800.0, 120.0, 0.3), "global_search", (rec,))


def cmd_message(uav: str, step: int) -> CmdMessage:
    report = AgentReport(uav, step, "global_search", (("t1", 905.0, 812.0, 3.0),), "0" * 8, 0.5)
    return CmdMessage(Command(uav, step, 1.0, 0.2, 0.3), report)


def final_message(uav: str, step: int) -> FinalMessage:
    return FinalMessage(uav, step, np.full((4, 4), 0.5), {"obs/stale": 1000}, {"radio_latency_n": 1.0})


# ------------------------------------------------------------ injection
def receivers(kind: str, agents: list[str], name: str | None) -> list[str]:
    """Which processes subscribe to a key of ``kind`` (``name``: the key's last segment)."""
    if kind == "obs":
        return [name] if name in agents else []
    if kind == "radio":
        return [a for a in agents if a != name]  # each agent subscribes to its peers' radio keys
    if kind in ("cmd", "final"):
        return ["world"]
    if kind == "ctl":
        return ["world", *agents]
    raise ValueError(kind)


class Injector:
    """Puts bad messages on a run's keys, after checking locally that each one is
    bad for the reason it is meant to be, and counts per receiving process the
    "kind/cause" it must count."""

    KEY = {"obs": keys.obs, "cmd": keys.cmd, "radio": keys.radio, "final": keys.final}
    CLAIMED: dict[str, Callable[[Any], str]] = {
        "obs": lambda m: m.uav,
        "cmd": lambda m: m.command.uav,
        "radio": lambda m: m[0].sender,
        "final": lambda m: m.uav,
    }

    def __init__(self, bus: Bus, run_id: str, agents: list[str]) -> None:
        self.bus, self.run, self.agents = bus, run_id, agents
        self.expected: dict[str, Counter[str]] = {p: Counter() for p in ["world", *agents]}
        self.sent = 0

    def send(self, kind: str, name: str | None, payload: bytes, cause: str) -> None:
        key = keys.ctl(self.run) if kind == "ctl" else self.KEY[kind](self.run, name)
        self._check(kind, key, payload, cause)
        self.bus.put(key, payload)
        self.sent += 1
        for p in receivers(kind, self.agents, name):
            self.expected[p][f"{kind}/{cause}"] += 1

    SEMANTIC = {"ahead", "stranger", "shape", "outside", "replayed"}  # well-formed, but nonsense in the run

    @classmethod
    def _check(cls, kind: str, key: str, payload: bytes, cause: str) -> None:
        if cause in cls.SEMANTIC:
            wire.decode(kind, payload)  # it decodes: only what it says cannot be
            return
        if cause == "spoofed":
            msg = wire.decode(kind, payload)  # valid: only the name it claims is wrong
            assert cls.CLAIMED[kind](msg) != keys.last_segment(key), key
            return
        try:
            wire.decode(kind, payload)
        except wire.WireError as e:
            if e.cause != cause:
                raise AssertionError(f"the {cause} message for {key} is rejected as {e.cause}: {e}") from e
        else:
            raise AssertionError(f"the {cause} message for {key} decodes")

    def total(self) -> Counter[str]:
        out: Counter[str] = Counter()
        for c in self.expected.values():
            out.update(c)
        return out
