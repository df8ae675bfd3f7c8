"""Bad input on the keys of a live run, on real processes and a real Zenoh router.

The claim: bad input on any key of a run is counted per kind and cause in the
summary, logged once per kind and cause by each process that saw it, and
changes nothing: in lockstep the run's map digests equal a clean run's.

A clean run and a dirty run of the same scenario; during the dirty one a
Zenoh client of our own puts garbage, wrong versions, wrong schemas,
non-finite numbers, oversize payloads and valid but spoofed messages on the
run's obs, radio, cmd, ctl and final keys, a few rounds over several steps.

Why every message sent is counted (no race with the end of the run): within
one subscription Zenoh delivers in order, and each of our rounds is put on
the router many steps before the messages the run needs to end (the
bundles, observations and commands of its last step, the world's stop), on
the same subscriptions; so each process has drained our messages before it
can take its last step.
"""

from __future__ import annotations

import asyncio
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import helpers_runtime as h
import numpy as np
import pytest

from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.drivers.runtime.launcher import open_swarm
from swarm.protocol import wire

# 600 steps of 0.3 s: a round takes well under 0.1 s, the run over 2 s, so the
# last round lands long before the end even on a loaded machine (with 200
# steps, a fast run on a loaded machine once ended before the third round)
OVERRIDES = ["mission.duration_s=180"]
STEPS = 600
MARGIN_STEPS = 200  # the last round is sent at least this many steps before the end (checked)
ROUNDS_AT = (5, 9, 13)  # the steps (at least) at which a round of bad input is sent
AGENTS = ["uav-1", "uav-2"]
R = len(ROUNDS_AT)
TEN_MB = 10 * 1024 * 1024
# The valid bundles are for a step the receivers have not reached yet (the
# progress we see lags the run by a few steps): accepted, they would change the maps.
AHEAD = 20

# What each process must count, for R rounds of Injector traffic (see _inject_round):
# radio/<uav> reaches the other agent only, obs/uav-1 only uav-1, cmd/* and
# final/* only the world, ctl everyone. The bad radio messages go on
# radio/uav-2 (undecodable, spoofed: heard by uav-1) and radio/uav-1 (the
# others: heard by uav-2).
RADIO = {f"radio/{c}": R for c in ("undecodable", "version", "schema", "nonfinite", "oversize", "spoofed")}
EXPECTED = {
    "world": {**{f"cmd/{c}": R for c in ("undecodable", "version", "schema", "nonfinite", "spoofed")},
              "ctl/undecodable": R, "final/undecodable": R, "final/spoofed": R},
    "uav-1": {"obs/undecodable": R, "radio/undecodable": R, "radio/spoofed": R, "ctl/undecodable": R},
    "uav-2": {f"radio/{c}": R for c in ("version", "schema", "nonfinite", "oversize")} | {"ctl/undecodable": R},
}
EXPECTED_SUMMARY = {
    "cmd/nonfinite": R, "cmd/schema": R, "cmd/spoofed": R, "cmd/undecodable": R, "cmd/version": R,
    "ctl/undecodable": 3 * R,
    "final/spoofed": R, "final/undecodable": R,
    "obs/undecodable": R,
    **RADIO,
}


@dataclass
class Runs:
    clean: Path
    dirty: Path
    injector: h.Injector
    steps_seen: list[int]  # the progress step at each round


def _random_bytes(rng: np.random.Generator) -> bytes:
    return rng.bytes(int(rng.integers(16, 400)))


def _inject_round(inj: h.Injector, r: int, step: int) -> None:
    rng = np.random.default_rng(1000 + r)
    # garbage
    inj.send("obs", "uav-1", _random_bytes(rng), "undecodable")
    inj.send("radio", "uav-2", _random_bytes(rng), "undecodable")
    inj.send("cmd", "uav-1", _random_bytes(rng), "undecodable")
    inj.send("ctl", None, _random_bytes(rng), "undecodable")
    inj.send("final", "uav-1", _random_bytes(rng), "undecodable")
    # a wrong version and a wrong schema (a missing field, a string, a bool where a number goes)
    radio1 = wire.encode_radio(h.radio_bundle("uav-1", step + AHEAD), 1.0)
    cmd2 = wire.encode_cmd(h.cmd_message("uav-2", step))
    v2 = lambda m: m.update(v=wire.VERSION + 1)  # noqa: E731
    inj.send("radio", "uav-1", h.mutate(radio1, v2), "version")
    inj.send("cmd", "uav-2", h.mutate(cmd2, v2), "version")
    radio_schema = [lambda m: m.pop("s"), lambda m: m.update(p="north"), lambda m: m["p"].__setitem__(0, True)][r % 3]
    cmd_schema = [lambda m: m.pop("r"), lambda m: m["c"].__setitem__(0, "left"), lambda m: m.update(s=True)][r % 3]
    inj.send("radio", "uav-1", h.mutate(radio1, radio_schema), "schema")
    inj.send("cmd", "uav-2", h.mutate(cmd2, cmd_schema), "schema")
    # non-finite numbers
    inj.send("radio", "uav-1", h.mutate(radio1, lambda m: m["p"].__setitem__(r % 4, float("nan"))), "nonfinite")
    cmd1 = wire.encode_cmd(h.cmd_message("uav-1", step))
    inj.send("cmd", "uav-1", h.mutate(cmd1, lambda m: m["c"].__setitem__(r % 3, float("inf"))), "nonfinite")
    # 10 MB: a valid bundle but for its size (padding the decoder would ignore)
    inj.send("radio", "uav-1", h.mutate(radio1, lambda m: m.update(pad=bytes(TEN_MB))), "oversize")
    # valid messages on the wrong key: each claims another sender than its key's
    inj.send("radio", "uav-2", wire.encode_radio(h.radio_bundle("uav-1", step + AHEAD), 1.0), "spoofed")
    inj.send("cmd", "uav-1", wire.encode_cmd(h.cmd_message("uav-2", step)), "spoofed")
    inj.send("final", "uav-1", wire.encode_final(h.final_message("uav-2", step)), "spoofed")


async def _clean_run(sc: Scenario, out: Path) -> None:
    async with open_swarm(sc, out, "lockstep") as live:
        await live.wait_finished(120)


async def _dirty_run(sc: Scenario, out: Path) -> tuple[h.Injector, list[int]]:
    steps_seen = []
    async with open_swarm(sc, out, "lockstep") as live:
        bus = ZenohBus.open(make_config("client", connect=[live.endpoint]))
        try:
            inj = h.Injector(bus, live.run_id, AGENTS)
            for r, at in enumerate(ROUNDS_AT):
                progress = await live.wait_until(lambda p, at=at: p["step"] >= at, timeout_s=90)
                steps_seen.append(progress["step"])
                _inject_round(inj, r, progress["step"])
            await live.wait_finished(120)
        finally:
            await bus.aclose()
    return inj, steps_seen


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Runs:
    root = tmp_path_factory.mktemp("bad_input")
    sc = scn.load(None, OVERRIDES)
    assert sc.mission.steps == STEPS
    asyncio.run(_clean_run(sc, root / "clean"))
    inj, steps_seen = asyncio.run(_dirty_run(sc, root / "dirty"))
    return Runs(root / "clean", root / "dirty", inj, steps_seen)


def test_the_injector_sent_what_the_expected_counts_say(runs: Runs) -> None:
    assert {p: dict(c) for p, c in runs.injector.expected.items()} == EXPECTED
    assert dict(runs.injector.total()) == EXPECTED_SUMMARY
    assert runs.injector.sent == 15 * R
    assert len(runs.steps_seen) == R and runs.steps_seen == sorted(runs.steps_seen)
    assert runs.steps_seen[-1] <= STEPS - MARGIN_STEPS, f"the rounds came too late to be counted: {runs.steps_seen}"


def test_the_clean_run_saw_no_bad_input(runs: Runs) -> None:
    s = h.summary(runs.clean)
    assert s["bad_input"] == {} and s["steps"] == STEPS and not s["interrupted"] and s["died"] == []
    for name, text in h.logs(runs.clean).items():
        assert h.dropped_warnings(text) == Counter(), name


def test_bad_input_changes_no_map_digest(runs: Runs) -> None:
    clean, dirty = h.timeline(runs.clean), h.timeline(runs.dirty)
    assert len(clean) == len(dirty) == STEPS
    for mine, theirs in zip(dirty, clean, strict=True):
        assert mine["step"] == theirs["step"]
        assert sorted(mine["agents"]) == sorted(theirs["agents"]) == AGENTS
        for uav in AGENTS:
            assert mine["agents"][uav]["map_crc32"] == theirs["agents"][uav]["map_crc32"], f"{uav} at step {mine['step']}"
        assert mine == theirs


def test_bad_input_changes_nothing_else_in_the_summary(runs: Runs) -> None:
    dirty, clean = h.summary(runs.dirty), h.summary(runs.clean)
    assert h.comparable(dirty) == h.comparable(clean)
    assert dirty["steps"] == STEPS and not dirty["interrupted"] and dirty["died"] == []


def test_bad_input_is_counted_per_kind_and_cause(runs: Runs) -> None:
    assert h.summary(runs.dirty)["bad_input"] == EXPECTED_SUMMARY


def test_each_process_logs_each_kind_and_cause_it_saw_once(runs: Runs) -> None:
    logs = h.logs(runs.dirty)
    assert sorted(logs) == sorted(EXPECTED)
    for name, expected in EXPECTED.items():
        assert h.dropped_warnings(logs[name]) == Counter(dict.fromkeys(expected, 1)), name
        assert "Traceback" not in logs[name] and " ERROR " not in logs[name], name


def test_the_oversize_payload_was_logged_as_oversize_not_parsed(runs: Runs) -> None:
    logs = h.logs(runs.dirty)
    line = next(x for x in logs["uav-2"].splitlines() if "dropped a bad radio message (oversize)" in x)
    assert f"> {wire.MAX_BYTES}" in line, line
    assert "oversize" not in logs["uav-1"]  # radio/uav-1 is not uav-1's to hear


def _counts_of(summary: dict[str, Any], kind: str) -> int:
    return sum(n for k, n in summary["bad_input"].items() if k.startswith(kind + "/"))


def test_the_counts_add_up_per_kind(runs: Runs) -> None:
    """Per kind: messages sent on it times the processes that receive it."""
    s = h.summary(runs.dirty)
    assert _counts_of(s, "radio") == 6 * R  # 6 bad radio messages a round, each heard by one agent
    assert _counts_of(s, "cmd") == 5 * R
    assert _counts_of(s, "ctl") == 3 * R  # world and both agents
    assert _counts_of(s, "obs") == R
    assert _counts_of(s, "final") == 2 * R
