"""The lockstep's messaging floor (``swarm bench``'s ``zenoh_floor_s``) runs
its processes over a real router and leaves none behind."""

from __future__ import annotations

import asyncio
import os

import pytest

from swarm.bench import floor


def _children() -> set[int]:
    me = str(os.getpid())
    found = set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[1] == me:
                    found.add(int(pid))
        except OSError:
            continue
    return found


@pytest.mark.parametrize("zenoh_mode", ["client", "peer"])
def test_the_floor_steps_every_uav_and_leaves_no_process(zenoh_mode: str) -> None:
    before = _children()
    seconds = asyncio.run(floor.measure(["uav-1", "uav-2", "uav-3"], 60, zenoh_mode))
    assert 0.0 < seconds < 60.0
    assert _children() <= before


def test_payloads_carry_their_step() -> None:
    for step, size in ((0, floor.OBS_B), (999, floor.CMD_B), (2**31 - 1, floor.RADIO_B)):
        p = floor._payload(step, size)
        assert len(p) == size and floor._step_of(p) == step
