"""The UAV agent's brain: observation and radio in, command and radio out.

Sans-IO, like h11's ``Connection``: :meth:`AgentBrain.step` takes the
onboard observation of step k and the radio bundles delivered at step k (the
driver hands them in canonical order, but the brain sorts them again by
sender and step), and returns the command for k and the one radio bundle of
step k. No clock, no sockets, no global random state.

Per step:
1-3. the fusion strategy (``[fusion] strategy``, agents/fusion/) takes the
   bundles delivered at k, moves the belief to k (uncertainty propagation,
   track prediction) and folds the UAV's own record of k in;
4. decide: confirmed tracks are split into as many groups as there are live
   UAVs and assigned to the nearest UAVs (section 14.4.2), from the
   strategy's shared view where it has one (``replay``: the fold of step
   k - 1 and the UAVs' poses in their records, the same on every UAV that
   holds the same records, so no two UAVs chase one group while another
   goes unwatched), else from this UAV's own tracks and newest poses; a UAV with a
   group is in "target_tracking" (standoff orbit, gimbal on the group), the
   others search by eq. 14.6 with the gimbal straight down, in
   "fly_to_search_area" until they first reach their search area and
   "global_search" after.

CHOICE: UAV number i (ids sorted) searches area i mod (number of areas);
``v_c`` keeps the UAV in that area and in the flying zone (the sum of both
pushes, normalised); a
peer is live while its bundles keep arriving (heard within ``PEER_TIMEOUT_S``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from agents.belief import Belief, BeliefModel
from agents.byzantine import Liar
from agents.fusion import make_fusion
from agents.fusion.base import Fusion
from agents.search import Peers, Search, Where, make_search
from swarm.config.types import Scenario, SearchArea
from swarm.config.vocab import UavMode
from swarm.core import guidance as gd
from swarm.core.allocation import assign_groups, group_targets
from swarm.core.camera import CameraPose, ground_radius_m, look_angles, seen
from swarm.core.tracker import Track
from swarm.protocol.records import CANONICAL_ORDER, Command, Gimbal, Pose, RadioBundle, own_record

PEER_TIMEOUT_S = 5.0
# replay: a UAV with a record held this recent counts in the assignment. CHOICE,
# from the study (experiments/REPORT.md): with 5 s, under an 800 m radio range
# a peer out of reach for a while counted as gone, and UAVs flew after groups
# that peer was watching, leaving their own areas unsearched (all targets
# found in 4 runs of 10, against 8 with 30 s). A UAV that really died is
# still counted for this long.
SHARED_VIEW_TIMEOUT_S = 30.0
ORBIT_RANGE_FRACTION = 0.8  # the orbit stays within this share of the camera's ground radius
DETECTED_NEAR_M = 60.0  # on_detection: a confirmed track this close to an own detection is a target it detected


def _where(sc: Scenario, uav_id: str) -> Where:
    """CHOICE: UAV number i (ids sorted) searches area i mod (number of areas)."""
    order = sorted(u.id for u in sc.uavs)
    n_areas = len(sc.search_areas)
    mine = order.index(uav_id) % n_areas
    sharers = [u for i, u in enumerate(order) if i % n_areas == mine]
    m = sc.mission
    zone = SearchArea("rect", min_m=m.flying_zone_min_m, max_m=m.flying_zone_max_m)
    return Where(sc.search_areas[mine], zone, sharers.index(uav_id), len(sharers), tuple(sharers))


def _trackers(n_uavs: int, min_searchers: int) -> int:
    """How many target groups (so UAVs tracking) there may be among ``n_uavs``
    when ``min_searchers`` of them keep searching (none: a pure search)."""
    return max(n_uavs - min_searchers, 0)


@dataclass
class Aim:
    track_id: str | None = None
    since_step: int = 0


class AgentBrain:
    def __init__(self, scenario: Scenario, uav_id: str, model: BeliefModel | None = None) -> None:
        self.sc = scenario
        self.id = uav_id
        self.spec = next(u for u in scenario.uavs if u.id == uav_id)
        self.model = model or BeliefModel.from_scenario(scenario)
        self.where = _where(scenario, uav_id)
        self.area, self.zone = self.where.area, self.where.zone
        self.fov_rad = math.radians(self.spec.camera.fov_deg)
        self.search: Search = make_search(scenario, self.spec, self.where, self.model.grid)
        self.fusion: Fusion = make_fusion(scenario, uav_id, self.model)
        self.peer_modes: dict[str, tuple[int, UavMode]] = {}  # newest (step, mode) heard of each peer
        self.tracked: tuple[str, ...] = ()  # on_detection: the ids of the tracks this UAV chose to track
        self.mode: UavMode = "fly_to_search_area"
        self.entered_area = False
        self.aim = Aim()
        self.lost: list[tuple[int, str]] = []
        self.assignment: dict[str, tuple[str, ...]] = {}  # UAV id -> track ids of its group, this step
        self._known: list[tuple[str, int, Pose]] = []  # (id, step, pose) of each peer, newest known, this step
        self.liar = Liar(scenario, uav_id)  # a [[faults]] byzantine entry makes it lie from its step on

    # --- the step ----------------------------------------------------------
    def step(
        self, step: int, pose: Pose, gimbal: Gimbal, detections: np.ndarray, inbox: Sequence[RadioBundle],
        seq: int | None = None,
    ) -> tuple[Command, RadioBundle]:
        """``seq``: the number of this step's own record (the world's count; None: the step)."""
        self.hear(inbox)
        own = own_record(self.id, step, pose, gimbal, detections, seq)
        self.lost += [(step, tid) for tid in self.fusion.observe(step, own)]
        self._known = self._peers()  # the poses move only with the radio and the fold: once a step
        self.search.note(step, [(self.id, step, own.pose), *self._known])
        command = self._decide(step, pose, own.detections)
        return command, self.liar.lie(step, self.fusion.outgoing(step, own.pose, self.mode))

    def hear(self, inbox: Sequence[RadioBundle]) -> None:
        """Hand the strategy the bundles delivered (canonical order: sender, step)."""
        heard = [b for b in sorted(inbox, key=CANONICAL_ORDER) if b.sender != self.id]
        self.fusion.ingest_all(heard)
        for bundle in heard:
            if bundle.step >= self.peer_modes.get(bundle.sender, (-1, bundle.mode))[0]:
                self.peer_modes[bundle.sender] = (bundle.step, bundle.mode)

    def prepare(self, step: int, inbox: Sequence[RadioBundle]) -> None:
        """What :meth:`step` does first, done ahead (the runtime's agents
        call it while they wait for the world): :meth:`hear` the bundles
        delivered at ``step``, and let the strategy fold them in if it can
        (``replay``'s ``prepare``). :meth:`step` then gives the same bits."""
        self.hear(inbox)
        self.fusion.prepare(step)

    @property
    def belief(self) -> Belief:
        return self.fusion.belief

    def confirmed_tracks(self) -> list[Track]:
        return self.model.tracker.confirmed(self.belief.tracks)

    # --- decisions ---------------------------------------------------------
    def _peers(self) -> list[tuple[str, int, Pose]]:
        return [(uid, k, p) for uid, (k, p) in sorted(self.fusion.poses().items()) if uid != self.id]

    def _live_uavs(self, step: int, pose: Pose) -> list[tuple[str, Pose]]:
        timeout = int(round(PEER_TIMEOUT_S / self.sc.mission.dt_s))
        live = [(uid, p) for uid, k, p in self._known if step - k <= timeout]
        return sorted(live + [(self.id, pose)], key=lambda item: item[0])

    def _view(self, step: int, pose: Pose) -> tuple[list[Track], list[tuple[str, Pose]]]:
        """The confirmed tracks and live UAVs (sorted, with their poses) that
        the assignment is computed from: the strategy's shared view if it has
        one (``replay``), else this UAV's own tracks and newest poses."""
        shared = self.fusion.shared_view(step, int(round(SHARED_VIEW_TIMEOUT_S / self.sc.mission.dt_s)))
        if shared is not None:
            return shared
        return self.confirmed_tracks(), self._live_uavs(step, pose)

    def _decide(self, step: int, pose: Pose, detections: np.ndarray) -> Command:
        if self.sc.tracking.switch == "on_detection":
            return self._decide_on_detection(step, pose, detections)
        tracks, uavs = self._view(step, pose)
        self.assignment = {}
        n_groups = _trackers(len(uavs), self.sc.tracking.min_searchers)
        ids = [uid for uid, _ in uavs] if tracks and n_groups > 0 else []  # (none: nothing to assign)
        if self.id in ids:
            groups = group_targets(np.array([t.x[:2] for t in tracks]), n_groups)
            chosen = assign_groups(_xy([p for _, p in uavs]), groups)
            self.assignment = {ids[u]: tuple(tracks[i].id for i in groups[g].members) for u, g in sorted(chosen.items())}
            mine = self.assignment.get(self.id)
            if mine is not None:
                self.mode = "target_tracking"
                fresh = {t.id: t for t in self.confirmed_tracks()}
                by_id = {t.id: t for t in tracks}
                return self._track(step, pose, [fresh.get(tid, by_id[tid]) for tid in mine])
        self.aim = Aim()
        return self._search(step, pose)

    def _decide_on_detection(self, step: int, pose: Pose, detections: np.ndarray) -> Command:
        """The chapter's rule (section 14.5): a UAV that detects a target tracks
        it, whoever else does; it searches again once all it tracks are lost."""
        confirmed = {t.id: t for t in self.confirmed_tracks()}
        mine = [tid for tid in self.tracked if tid in confirmed]
        for t in confirmed.values():  # confirmed tracks of targets it sees now join its group
            near = len(detections) and float(np.min(np.hypot(*(detections - t.x[:2]).T))) <= DETECTED_NEAR_M
            if near and t.id not in mine:
                mine.append(t.id)
        self.tracked = tuple(sorted(mine))
        if mine:
            self.mode = "target_tracking"
            return self._track(step, pose, [confirmed[tid] for tid in self.tracked])
        self.aim = Aim()
        return self._search(step, pose)

    def _search(self, step: int, pose: Pose) -> Command:
        xy = pose.xy
        if not self.entered_area and bool(self.area.contains(np.array([xy[0]]), np.array([xy[1]]))[0]):
            self.entered_area = True
        self.mode = "global_search" if self.entered_area else "fly_to_search_area"
        heading = self.search.heading(step, pose, self.belief.q, self._peer_view(step))
        return Command(self.id, step, heading, 0.0, 0.0)

    def _peer_view(self, step: int) -> Peers:
        """Every peer's newest position; those heard searching within ``PEER_TIMEOUT_S``."""
        timeout = int(round(PEER_TIMEOUT_S / self.sc.mission.dt_s))
        peers, modes = self._known, self.peer_modes

        def searching() -> tuple[tuple[str, Pose], ...]:
            return tuple((uid, p) for uid, k, p in peers if step - k <= timeout
                         and modes.get(uid, (k, "global_search"))[1] != "target_tracking")

        return Peers(_xy([p for _, _, p in peers]), searching)

    def _track(self, step: int, pose: Pose, members: list[Track]) -> Command:
        if len(members) == 1:  # the mean of one row is the row, bit for bit
            centre, velocity = members[0].x[:2].copy(), members[0].x[2:].copy()
        else:
            centre = np.mean([t.x[:2] for t in members], axis=0)
            velocity = np.mean([t.x[2:] for t in members], axis=0)
        speed = max(float(np.hypot(t.x[2], t.x[3])) for t in members)
        spec = self.spec
        max_r = ORBIT_RANGE_FRACTION * ground_radius_m(spec.altitude_m, spec.camera.range_m)
        radius = gd.orbit_radius_m(spec.min_turn_radius_m, speed, spec.speed_mps, max_r)
        heading = gd.orbit_heading(pose.xy, centre, velocity, radius, spec.speed_mps)
        pan, tilt = self._point(step, pose, members, centre)
        return Command(self.id, step, heading, pan, tilt)

    def _point(self, step: int, pose: Pose, members: list[Track], centre: np.ndarray) -> tuple[float, float]:
        """Gimbal on the group's centre when all fit in view, else on the most
        uncertain member, held for at least ``dwell_s``."""
        xyh = (pose.x_m, pose.y_m, pose.h_m)
        pan, tilt = look_angles(xyh, pose.heading_rad, (float(centre[0]), float(centre[1])))
        cam = CameraPose(pose.x_m, pose.y_m, pose.h_m, pose.heading_rad, pan, tilt)
        points = np.array([t.x[:2] for t in members])
        if bool(seen(points, cam, self.fov_rad, self.spec.camera.range_m).all()):
            self.aim = Aim()
            return pan, tilt
        dwell_steps = int(round(self.sc.tracking.dwell_s / self.sc.mission.dt_s))
        ids = [t.id for t in members]
        if self.aim.track_id not in ids or step - self.aim.since_step >= dwell_steps:
            worst = max(members, key=lambda t: (t.sigma_m, t.id))
            if worst.id != self.aim.track_id:
                self.aim = Aim(worst.id, step)
        target = next(t for t in members if t.id == self.aim.track_id)
        return look_angles(xyh, pose.heading_rad, (float(target.x[0]), float(target.x[1])))



def _xy(poses: Sequence[Pose]) -> np.ndarray:
    """(n, 2): the poses' positions; filled by column, twice as fast as an
    array of n pairs at 64 peers and more (a UAV does this every step)."""
    out = np.empty((len(poses), 2))
    out[:, 0] = [p.x_m for p in poses]
    out[:, 1] = [p.y_m for p in poses]
    return out
