"""The in-process lockstep driver: world, brains and radio in one process.

It steps as DESIGN.md section 2 says, with no sockets and no waiting:

1. the world gives each live UAV its observation of step k;
2. each UAV's brain takes it and the radio bundles delivered at k (in
   canonical order: sender, then step) and returns its command for k and its
   one radio bundle of k;
3. the radio (netem's link model) delivers a bundle sent at k at k + d,
   d >= 1, or drops it; with the chapter's perfect links d = 1;
4. the world applies the commands and moves to k + 1.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol

import numpy as np

from agents.belief import Belief, BeliefModel
from agents.brain import AgentBrain, own_record
from agents.records import Command, ObsRecord, RadioBundle
from agents.world_model import UavObservation, World
from netem.config import netem_config
from netem.model import LinkCounters
from netem.radio import NetemRadio
from swarm.recorder import AgentReport, Recorder, Truth, report_of
from swarm import wire
from swarm.scenario import Scenario

log = logging.getLogger(__name__)


class Radio(Protocol):
    """Carries radio bundles between UAVs (``netem.radio.NetemRadio``)."""

    def send(self, step: int, bundle: RadioBundle, receivers: Mapping[str, tuple[float, float]]) -> int:
        """File the bundle for its receivers; its size in bytes."""
        ...

    def deliver(self, step: int, receiver: str) -> list[RadioBundle]: ...


@dataclass(frozen=True)
class Settled:
    """A step settled by :meth:`WorldSide.settle`, to be measured."""

    truth: Truth
    reports: dict[str, AgentReport]
    records: list[ObsRecord]  # the step's observations, in id order: the oracle's fold


class WorldSide:
    """The world and the recorder, stepped the same way by both drivers."""

    def __init__(
        self, scenario: Scenario, runner: str, model: BeliefModel | None = None, timeline: bool = True
    ) -> None:
        self.world = World(scenario)
        self.recorder = Recorder(scenario, runner, timeline=timeline)
        self.model = model or BeliefModel.from_scenario(scenario)
        self.oracle = Belief.initial(self.model)  # the fold of every observation: what perfect fusion holds

    @property
    def step(self) -> int:
        return self.world.state.step

    def observe(self) -> dict[str, UavObservation]:
        return self.world.observe()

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
        )
        self.recorder.note(truth, reports)
        records = [own_record(u, truth.step, o.pose, o.gimbal, o.detections)
                   for u, o in sorted(observations.items()) if u in commands]
        self.world.advance(commands)
        return Settled(truth, reports, records)

    def measure(self, settled: Settled) -> None:
        """The oracle's fold of step k's observations and step k's metrics."""
        k = settled.truth.step
        self.oracle.advance(self.model, k)
        for rec in settled.records:
            self.oracle.apply(self.model, rec)
        self.recorder.measure(settled.truth, settled.reports, self.oracle.q if self.recorder.metric_step(k) else None)

    def kill(self, uav_id: str) -> None:
        """A UAV's process died: it leaves the world at the current step."""
        if self.world.state.uavs[uav_id].alive:
            self.world.kill(uav_id)
            self.recorder.died[uav_id] = self.step

    def done(self) -> bool:
        return self.step >= self.recorder.scenario.mission.steps or self.recorder.stop_reached()


@dataclass
class RunResult:
    recorder: Recorder
    world: World
    brains: dict[str, AgentBrain]
    wall_time_s: float
    comm: LinkCounters
    oracle_q: np.ndarray
    interrupted: bool = False

    def summary(self) -> dict[str, Any]:
        maps = {uid: b.belief.q for uid, b in self.brains.items()}
        out = self.recorder.summary(self.wall_time_s, self.interrupted, maps, self.oracle_q)
        out["comm"] = self.comm.as_dict()
        out["bad_input"] = {}  # nothing crosses a wire in process
        return out


def run_inproc(
    scenario: Scenario,
    radio: Radio | None = None,
    on_step: Callable[[int, Recorder], None] | None = None,
    watch: Callable[[int, Mapping[str, AgentBrain]], None] | None = None,
    timeline: bool = True,
) -> RunResult:
    """Run the whole mission in this process; deterministic for a scenario.
    ``on_step`` sees the recorder and ``watch`` the brains after each step.
    ``timeline=False`` keeps no per-step rows and takes no per-step map
    digests: the same summary, for less work (a sweep keeps only that)."""
    started = time.perf_counter()
    model = BeliefModel.from_scenario(scenario)
    side = WorldSide(scenario, "inproc", model, timeline)
    brains = {u.id: AgentBrain(scenario, u.id, model) for u in sorted(scenario.uavs, key=lambda u: u.id)}
    radio = radio or NetemRadio(netem_config(scenario), scenario.mission.dt_s)
    interrupted = False
    try:
        while not side.done():
            k = side.step
            _one_step(k, side, brains, radio)
            if on_step is not None:
                on_step(k, side.recorder)
            if watch is not None:
                watch(k, brains)
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted at step %d", side.step)
    comm = radio.counters if isinstance(radio, NetemRadio) else LinkCounters()
    wall_s = time.perf_counter() - started
    return RunResult(side.recorder, side.world, brains, wall_s, comm, side.oracle.q, interrupted)


def _one_step(k: int, side: WorldSide, brains: dict[str, AgentBrain], radio: Radio) -> None:
    observations = side.observe()
    live = sorted(observations)
    commands: dict[str, Command] = {}
    reports: dict[str, AgentReport] = {}
    positions = {uid: (o.pose.x_m, o.pose.y_m) for uid, o in observations.items()}
    for uid in live:
        obs = observations[uid]
        brain = brains[uid]
        cmd, bundle = brain.step(k, obs.pose, obs.gimbal, obs.detections, radio.deliver(k, uid))
        size = radio.send(k, bundle, positions)
        commands[uid] = cmd
        with_map = side.recorder.metric_step(k)
        kinds = wire.radio_parts(bundle) if with_map else None
        reports[uid] = report_of(uid, k, brain.mode, brain.confirmed_tracks(), brain.belief.q, size, with_map, kinds,
                                 digest=side.recorder.timeline)
    side.measure(side.settle(observations, commands, reports))
