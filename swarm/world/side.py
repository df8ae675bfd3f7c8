"""The world's side of a step, stepped the same way by both drivers.

:class:`WorldSide` holds the world model, the recorder and the oracle (the
fold of every observation: what perfect fusion would hold). Each step a
driver gives it the UAVs' commands and reports; :meth:`WorldSide.settle`
records the step and moves the world to k + 1 (what the next step waits
for), :meth:`WorldSide.measure` folds the oracle and takes the step's
metrics (which the Zenoh world does while the agents compute k + 1).
"""

from __future__ import annotations

from dataclasses import dataclass

from agents.belief import Belief, BeliefModel
from swarm.config.faults import FaultEvent, FaultPlan
from swarm.config.types import Scenario
from swarm.config.vocab import Runner
from swarm.protocol.messages import AgentReport
from swarm.protocol.records import Command, ObsRecord, own_record
from swarm.world.model import UavObservation, World
from swarm.world.recorder import Recorder
from swarm.world.truth import Truth


@dataclass(frozen=True)
class Settled:
    """A step settled by :meth:`WorldSide.settle`, to be measured."""

    truth: Truth
    reports: dict[str, AgentReport]
    records: list[ObsRecord]  # the step's observations, in id order: the oracle's fold


class WorldSide:
    """The world and the recorder, stepped the same way by both drivers."""

    def __init__(
        self, scenario: Scenario, runner: Runner, model: BeliefModel | None = None, timeline: bool = True
    ) -> None:
        self.world = World(scenario)
        self.recorder = Recorder(scenario, runner, timeline=timeline)
        self.model = model or BeliefModel.from_scenario(scenario)
        self.oracle = Belief.initial(self.model)  # the fold of every observation: what perfect fusion holds
        self.plan = FaultPlan(scenario)
        self._seqs: dict[str, int] = {}  # UAV -> how many of its records the world has settled
        self._step_seqs: dict[str, int] = {}  # the numbers of the current step's records

    @property
    def step(self) -> int:
        return self.world.state.step

    def observe(self) -> dict[str, UavObservation]:
        """The step's observations; each UAV's record of it is numbered now
        (:meth:`seq_of`). Realtime: each observed UAV makes its record (it
        may only be late with its command), so the number is taken at once;
        lockstep: once its command is in (one without died first)."""
        obs = self.world.observe()
        self._step_seqs = {u: self._seqs.get(u, 0) for u in obs}
        if self.recorder.mode == "realtime":
            for u, n in self._step_seqs.items():
                self._seqs[u] = n + 1
        return obs

    def settle(
        self,
        observations: dict[str, UavObservation],
        commands: dict[str, Command],
        reports: dict[str, AgentReport],
    ) -> Settled:
        """Record step k's truth and reports, then apply the commands: k -> k + 1.

        This is what the next step waits for: the step's bookkeeping (what was
        found, whether the run stops) and the commands applied. The rest (the
        oracle's fold, the metrics) is :meth:`measure` of the result, which
        the in-process driver runs at once and the Zenoh world while the
        agents compute step k + 1: the same operations, so the same bits."""
        truth = Truth(
            step=self.step,
            target_xy=self.world.state.target_xy.copy(),
            uavs={uid: (o.pose.x_m, o.pose.y_m, o.pose.heading_rad) for uid, o in observations.items()},
            detected={uid: tuple(sorted({t for t in o.truth_ids if t is not None})) for uid, o in observations.items()},
            gimbals={uid: (o.gimbal.pan_rad, o.gimbal.tilt_rad) for uid, o in observations.items()},
        )
        self.recorder.note(truth, reports)
        # lockstep: a UAV without a command died before making its record; realtime: it was only late
        realtime = self.recorder.mode == "realtime"
        made = observations if realtime else {u: o for u, o in observations.items() if u in commands}
        records = [own_record(u, truth.step, o.pose, o.gimbal, o.detections, self.seq_of(u)) for u, o in sorted(made.items())]
        if not realtime:
            for u in made:
                self._seqs[u] = self.seq_of(u) + 1
        self.world.advance(commands)
        return Settled(truth, reports, records)

    def measure(self, settled: Settled) -> None:
        """The oracle's fold of step k's observations and step k's metrics."""
        k = settled.truth.step
        self.oracle.advance(self.model, k)
        for rec in settled.records:
            self.oracle.apply(self.model, rec)
        self.recorder.measure(settled.truth, settled.reports, self.oracle.q if self.recorder.metric_step(k) else None)


    def seq_of(self, uav_id: str) -> int:
        """The number of ``uav_id``'s record of the current step: how many of its
        records came before, across its faults (CHOICE: the vehicle keeps the
        count, as an autopilot's log does, so a UAV's records are numbered
        without a gap whatever it sat out; the step when it sat nothing out)."""
        return self._step_seqs.get(uav_id, self._seqs.get(uav_id, 0))

    def begin(self) -> list[FaultEvent]:
        """The schedule's faults of the current step (swarm.config.faults),
        applied to the world before it observes the step; the driver does
        the rest (a brain dropped or made anew, a process killed or started)."""
        events = self.plan.at(self.step)
        for e in events:
            if e.event in ("crash", "freeze"):
                self.world.kill(e.uav)
            elif e.event in ("restart", "thaw"):
                self.world.revive(e.uav)
            if e.event == "crash":
                self.recorder.died[e.uav] = self.step
            self._note(e.uav, e.event)
        return events

    def kill(self, uav_id: str) -> None:
        """A UAV's process died: it leaves the world at the current step."""
        if self.world.state.uavs[uav_id].alive:
            self.world.kill(uav_id)
            self.recorder.died[uav_id] = self.step
            self._note(uav_id, "died")

    def rejoin(self, uav_id: str) -> None:
        """A UAV that died (not by the schedule) is back: observed from the current step."""
        self.world.revive(uav_id)
        self._note(uav_id, "rejoined")

    def _note(self, uav_id: str, event: str) -> None:
        self.recorder.events.append({"step": self.step, "uav": uav_id, "event": event})

    def done(self) -> bool:
        return self.step >= self.recorder.scenario.mission.steps or self.recorder.stop_reached()
