"""The contract of a fusion strategy, and the two simplest ones.

A strategy owns one UAV's :class:`Belief` (map and tracks). Each step k the
brain calls, in this order:

1. ``ingest(bundle)`` for every radio bundle delivered at k (canonical
   order: sender, then step; a duplicate may come twice);
2. ``observe(k, own)``: the belief moves to step k and takes the UAV's own
   record of k;
3. ``outgoing(k, pose, mode)``: the one bundle the UAV sends at k.

``belief`` is then the UAV's map and tracks at k. ``poses()`` gives the
newest pose known of every UAV (for repulsion and allocation).
``prepare(k)``, called after the ingests of step k and before
``observe(k, ...)``, may fold in ahead what they brought (``replay`` does;
the others have nothing to do). ``shared_view(k, timeout)`` is the view
that target groups are assigned from when the strategy keeps one that every
UAV holding the same records shares (``replay``); None: each UAV's own.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from agents.belief import Belief, BeliefModel
from swarm.config.vocab import UavMode
from swarm.core.tracker import Track
from swarm.protocol.records import ObsRecord, Pose, RadioBundle

SharedView = tuple[list[Track], list[tuple[str, Pose]]]  # confirmed tracks; live UAVs, sorted, at their poses


class Fusion(Protocol):
    name: str
    belief: Belief

    def ingest(self, bundle: RadioBundle) -> None: ...

    def ingest_all(self, bundles: Sequence[RadioBundle]) -> None:
        """:meth:`ingest` of each bundle in turn (a step's inbox, in canonical order)."""
        ...

    def observe(self, step: int, own: ObsRecord) -> list[str]:
        """Move to ``step`` and fold ``own`` in; the ids of confirmed tracks lost."""
        ...

    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle: ...

    def poses(self) -> dict[str, tuple[int, Pose]]:
        """UAV id -> (step, pose) of the newest pose known, this UAV's included."""
        ...

    def prepare(self, step: int) -> None:
        """Ahead of ``observe(step)``: fold in what the ingests of ``step`` brought, if it can."""
        ...

    def shared_view(self, step: int, timeout_steps: int) -> SharedView | None:
        """The assignment's view at ``step``, if the strategy keeps a shared one."""
        ...


class Broadcast:
    """The chapter's scheme: each step's own record is sent once; a record
    heard is applied when it arrives (at the belief's current step, see
    :class:`Belief`); what is lost stays lost."""

    name = "broadcast"

    def __init__(self, model: BeliefModel, uav_id: str) -> None:
        self.model, self.id = model, uav_id
        self.belief = Belief.initial(model)
        self._poses: dict[str, tuple[int, Pose]] = {}
        self._heard: set[tuple[str, int]] = set()  # (origin, seq) applied: duplicates once
        self._own: ObsRecord | None = None

    def ingest(self, bundle: RadioBundle) -> None:
        self._note_pose(bundle.sender, bundle.step, bundle.pose)
        for rec in bundle.records:
            if rec.origin != self.id and (rec.origin, rec.seq) not in self._heard:
                self._heard.add((rec.origin, rec.seq))
                self.use(rec)

    def ingest_all(self, bundles: Sequence[RadioBundle]) -> None:
        for bundle in bundles:
            self.ingest(bundle)

    def use(self, rec: ObsRecord) -> None:
        """What a heard record does to the belief."""
        self.belief.apply(self.model, rec)

    def observe(self, step: int, own: ObsRecord) -> list[str]:
        self._note_pose(self.id, step, own.pose)
        lost = self.belief.advance(self.model, step)
        self.belief.apply(self.model, own)
        self._own = own
        return lost

    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle:
        records = (self._own,) if self._own is not None and self._own.step == step else ()
        return RadioBundle(self.id, step, pose, mode, records)

    def poses(self) -> dict[str, tuple[int, Pose]]:
        return dict(self._poses)

    def prepare(self, step: int) -> None:
        return None  # a heard record is applied when it is ingested: nothing left to fold

    def shared_view(self, step: int, timeout_steps: int) -> SharedView | None:
        return None  # each UAV assigns from its own tracks and the poses it heard

    def _note_pose(self, uav: str, step: int, pose: Pose) -> None:
        if step >= self._poses.get(uav, (-1, pose))[0]:
            self._poses[uav] = (step, pose)


class OwnOnly(Broadcast):
    """``none``: the UAV's own observations only; peers' poses still arrive
    (with the bundles, which carry no records) for collision avoidance."""

    name = "none"

    def use(self, rec: ObsRecord) -> None:
        return None

    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle:
        return RadioBundle(self.id, step, pose, mode, ())
