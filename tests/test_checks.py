"""The semantic checks of decoded messages (swarm.protocol.checks): a
well-formed message that cannot be true in this run is refused with a cause."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers_runtime import cmd_message, final_message, radio_bundle

from swarm.config import loader as scn
from swarm.protocol import checks
from swarm.protocol.messages import CtlMessage, ObsMessage
from swarm.protocol.records import Digest, Gimbal, MapCells, Pose
from swarm.protocol.wire import WireError

FACTS = checks.RunFacts.of(scn.load(None, []))  # uav-1, uav-2; 76 x 128 cells; 1000 steps


def _cause(fn: object, *args: object) -> str | None:
    try:
        fn(*args)  # type: ignore[operator]
    except WireError as e:
        return e.cause
    return None


def _obs(**change: object) -> ObsMessage:
    base = ObsMessage("uav-1", 11, Pose(900.0, 800.0, 150.0, 0.2), Gimbal(0.0, 0.3), np.array([[905.0, 812.0]]),
                      ("uav-1", "uav-2"))
    return dataclasses.replace(base, **change)


def test_the_facts_come_from_the_scenario() -> None:
    assert FACTS.uavs == {"uav-1", "uav-2"} and FACTS.shape == (76, 128) and FACTS.steps == 1000


def test_sane_messages_pass() -> None:
    checks.check_obs(_obs(), FACTS, 10)
    checks.check_bundle(radio_bundle("uav-2", 10), FACTS, 10)
    checks.check_cmd(cmd_message("uav-1", 10), FACTS, 10)
    checks.check_final(dataclasses.replace(final_message("uav-1", 10), q=np.full(FACTS.shape, 0.5)), FACTS, 10)
    checks.check_ctl(CtlMessage("stop", 1000, "done"), FACTS)


@pytest.mark.parametrize("msg, cause", [
    (_obs(step=2**62), "ahead"),
    (_obs(step=1000), "ahead"),  # the mission's steps are 0..999
    (_obs(uav="uav-9"), "stranger"),
    (_obs(live=("uav-1", "intruder")), "stranger"),
    (_obs(pose=Pose(1e7, 800.0, 150.0, 0.2)), "outside"),
    (_obs(detections=np.array([[905.0, -5e4]])), "outside"),
])
def test_an_observation_that_cannot_be(msg: ObsMessage, cause: str) -> None:
    assert _cause(checks.check_obs, msg, FACTS, 10) == cause


def test_a_bundle_that_cannot_be() -> None:
    ok = radio_bundle("uav-2", 12)
    rec = ok.records[0]
    cases = {
        "a sender not in the run": (dataclasses.replace(ok, sender="uav-7"), "stranger"),
        "a step far ahead": (dataclasses.replace(ok, step=10 + checks.AHEAD_STEPS + 1), "ahead"),
        "a record of an origin not in the run": (dataclasses.replace(ok, records=(dataclasses.replace(rec, origin="x"),)),
                                                 "stranger"),
        "a record from the future": (dataclasses.replace(ok, records=(dataclasses.replace(rec, step=13),)), "ahead"),
        "a digest of a stranger": (dataclasses.replace(ok, digest=Digest.of([("uav-1", 3), ("zz", 1)])), "stranger"),
        "a digest ahead of its bundle": (dataclasses.replace(ok, digest=Digest.of([("uav-1", 99)])), "ahead"),
        "map cells of another shape": (dataclasses.replace(ok, cells=MapCells((3, 3), np.array([0]), np.array([0.1]))),
                                       "shape"),
        "a cell index outside the map": (dataclasses.replace(
            ok, cells=MapCells(FACTS.shape, np.array([76 * 128]), np.array([0.1]))), "shape"),
        "a pose far off the map": (dataclasses.replace(ok, pose=Pose(-9e3, 0.0, 100.0, 0.0)), "outside"),
    }
    got = {name: _cause(checks.check_bundle, b, FACTS, 10) for name, (b, _) in cases.items()}
    assert got == {name: cause for name, (_, cause) in cases.items()}
    _hosted_agents_check_as_if_alone([ok, *(b for b, _ in cases.values())])


def _error(fn: object, *args: object) -> tuple[str, str] | None:
    try:
        fn(*args)  # type: ignore[operator]
    except WireError as e:
        return e.cause, e.detail
    return None


def _hosted_agents_check_as_if_alone(bundles: list) -> None:  # type: ignore[type-arg]
    """Agents hosted in one process check a bundle's body once between them
    (``SharedDecodes.check_bundle``): each still gets check_bundle's verdict
    at its own step, error and detail, every time it asks (the body's
    verdict cached, its error raised afresh)."""
    from swarm.drivers.runtime.common import SharedDecodes
    from swarm.protocol import wire

    shared = SharedDecodes()
    payloads, decoded = [], []
    for b in bundles:
        payload = wire.encode_radio(b, 0.0)
        if _error(wire.decode, "radio", payload) is None:  # (the wire refuses some before any check)
            payloads.append(payload)
            decoded.append(wire.decode("radio", payload)[0])
    verdicts = set()
    for now in (10, 0, 10, checks.AHEAD_STEPS + 30):  # agents at different steps, one asking twice
        for payload, b in zip(payloads, decoded):
            want = _error(checks.check_bundle, b, FACTS, now)
            assert _error(shared.check_bundle, payload, b, FACTS, now) == want
            verdicts.add(None if want is None else want[0])
    assert verdicts == {None, "stranger", "ahead", "shape", "outside"}


def test_a_final_map_or_command_or_stop_that_cannot_be() -> None:
    assert _cause(checks.check_final, final_message("uav-1", 10), FACTS, 10) == "shape"  # 4 x 4
    assert _cause(checks.check_final, dataclasses.replace(final_message("uav-3", 10), q=np.full(FACTS.shape, 0.5)),
                  FACTS, 10) == "stranger"
    assert _cause(checks.check_cmd, cmd_message("uav-1", 5000), FACTS, 10) == "ahead"
    assert _cause(checks.check_ctl, CtlMessage("stop", 2**40, "done"), FACTS) == "ahead"
