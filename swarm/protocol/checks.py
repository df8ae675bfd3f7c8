"""What a decoded message must make sense of, against what its receiver knows.

The wire (:mod:`swarm.protocol.wire`) checks that a payload is a well-formed
message; these checks take a well-formed one and ask whether it can be true
in this run, as h11 does for protocol errors: a sender or origin that is a
UAV of the run, a step inside the mission and not far ahead of the
receiver's, a map of the scenario's shape, positions inside the map (with a
margin). A failure raises :class:`~swarm.protocol.wire.WireError` with a
cause (``stranger``, ``ahead``, ``shape``, ``outside``), so the boundary
counts and drops it like a malformed payload. Pure functions of their
arguments: no clock, no state (the receiver's own bookkeeping, such as the
newest step heard from each peer, is the receiver's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.config.types import Scenario
from swarm.core.grid import Grid
from swarm.protocol.messages import CmdMessage, CtlMessage, FinalMessage, ObsMessage
from swarm.protocol.records import Digest, ObsRecord, Pose, RadioBundle
from swarm.protocol.wire import WireError

AHEAD_STEPS = 100  # a message of a step further ahead than this of the receiver's (30 s at 0.3 s) is nonsense
MARGIN_M = 1000.0  # positions may leave the map by this much (a UAV turning at the flying zone's edge)


@dataclass(frozen=True)
class RunFacts:
    """What every process of a run knows from the scenario."""

    uavs: frozenset[str]
    shape: tuple[int, int]  # the maps' (ny, nx)
    size_m: tuple[float, float]
    steps: int  # the mission's steps: 0 .. steps - 1

    @classmethod
    def of(cls, sc: Scenario) -> "RunFacts":
        grid = Grid(sc.mission.size_m, sc.mission.cell_m)
        return cls(frozenset(u.id for u in sc.uavs), grid.shape, sc.mission.size_m, sc.mission.steps)


def _member(facts: RunFacts, name: str, what: str) -> None:
    if name not in facts.uavs:
        raise WireError("stranger", f"{what} {name!r} is not a UAV of the run")


def _step(facts: RunFacts, step: int, now: int, what: str) -> None:
    """``step`` inside the mission and at most ``AHEAD_STEPS`` past ``now``."""
    if step >= facts.steps:
        raise WireError("ahead", f"{what} step {step}: the mission has {facts.steps} steps")
    if step > now + AHEAD_STEPS:
        raise WireError("ahead", f"{what} step {step} while at step {now}")


def _within(facts: RunFacts, x_m: float, y_m: float) -> bool:
    bx, by = facts.size_m
    return -MARGIN_M <= x_m <= bx + MARGIN_M and -MARGIN_M <= y_m <= by + MARGIN_M


def _inside(facts: RunFacts, xy: np.ndarray, what: str) -> None:
    """Every row of ``xy`` (metres) inside the map, give or take ``MARGIN_M``
    (a few rows at most: plain floats are faster than array operations here)."""
    if not len(xy):  # (most records saw nothing)
        return
    if not all(_within(facts, x, y) for x, y in xy.reshape(-1, 2).tolist()):
        raise WireError("outside", f"{what} outside the {facts.size_m[0]:g} x {facts.size_m[1]:g} m map")


def check_points(facts: RunFacts, xy: np.ndarray, what: str) -> None:
    """Every row of ``xy`` (metres) inside the map, give or take ``MARGIN_M``."""
    _inside(facts, xy, what)


def _pose(facts: RunFacts, pose: Pose, owner: str, what: str) -> None:
    """``owner``'s pose inside the map, give or take ``MARGIN_M`` (the message,
    ``owner`` then ``what``, is written only for a failure)."""
    if not _within(facts, pose.x_m, pose.y_m):
        raise WireError("outside", f"{owner}{what} outside the {facts.size_m[0]:g} x {facts.size_m[1]:g} m map")


def _shape(facts: RunFacts, shape: tuple[int, ...], what: str) -> None:
    if tuple(shape) != facts.shape:
        raise WireError("shape", f"{what} of shape {tuple(shape)}; the run's maps are {facts.shape}")


def check_obs(msg: ObsMessage, facts: RunFacts, now: int) -> None:
    _member(facts, msg.uav, "observation for")
    _step(facts, msg.step, now, "observation of")
    _pose(facts, msg.pose, msg.uav, "'s pose")
    _inside(facts, msg.detections, "a detection")
    for u in msg.live:
        _member(facts, u, "live")


def _record(rec: ObsRecord, facts: RunFacts, bundle_step: int) -> None:
    _member(facts, rec.origin, "a record's origin")
    if rec.step > bundle_step or rec.seq > bundle_step:
        raise WireError("ahead", f"a record of {rec.origin} step {rec.step} (seq {rec.seq}) in a bundle of step {bundle_step}")
    _pose(facts, rec.pose, rec.origin, "'s record's pose")
    _inside(facts, rec.detections, "a record's detection")


def _digest(digest: Digest, facts: RunFacts, bundle_step: int) -> None:
    if not facts.uavs.issuperset(digest.origins):  # (a swarm's digest has an entry per UAV: one C-level pass)
        for origin in digest.origins:
            _member(facts, origin, "a digest's origin")
    if digest.top > bundle_step:
        raise WireError("ahead", f"a digest holds seq {digest.top} in a bundle of step {bundle_step}")


def check_bundle(bundle: RadioBundle, facts: RunFacts, now: int) -> None:
    """A radio bundle heard at step ``now``: its sender and step
    (:func:`check_bundle_head`), then its pose, records, digest and map
    cells (:func:`check_bundle_body`, which ``now`` does not enter: agents
    hosted in one process check a bundle's body once for them all)."""
    check_bundle_head(bundle, facts, now)
    check_bundle_body(bundle, facts)


def check_bundle_head(bundle: RadioBundle, facts: RunFacts, now: int) -> None:
    _member(facts, bundle.sender, "sender")
    _step(facts, bundle.step, now, "bundle of")


def check_bundle_body(bundle: RadioBundle, facts: RunFacts) -> None:
    _pose(facts, bundle.pose, bundle.sender, "'s pose")
    for rec in bundle.records:
        _record(rec, facts, bundle.step)
    _digest(bundle.digest, facts, bundle.step)
    if bundle.cells is not None:
        _shape(facts, bundle.cells.shape, "map cells")
        cells = facts.shape[0] * facts.shape[1]
        if bundle.cells.index.size and (int(bundle.cells.index.min()) < 0 or int(bundle.cells.index.max()) >= cells):
            raise WireError("shape", f"a cell index outside the {cells} cells of the map")


def check_cmd(msg: CmdMessage, facts: RunFacts, now: int) -> None:
    _member(facts, msg.command.uav, "command of")
    _step(facts, msg.command.step, now, "command of")
    if msg.report.q is not None:
        _shape(facts, msg.report.q.shape, "the report's map")


def check_final(msg: FinalMessage, facts: RunFacts, now: int) -> None:
    _member(facts, msg.uav, "final map of")
    _step(facts, msg.step, now, "final map of")
    _shape(facts, msg.q.shape, "the final map")


def check_ctl(msg: CtlMessage, facts: RunFacts) -> None:
    if msg.step > facts.steps:  # "stop at step k": k may be the mission's end
        raise WireError("ahead", f"a stop at step {msg.step}: the mission has {facts.steps} steps")
