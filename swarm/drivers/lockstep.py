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
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from agents.belief import BeliefModel
from agents.brain import AgentBrain
from netem.model import LinkCounters
from netem.profiles import netem_config
from swarm.config.types import Scenario
from swarm.core.camera import footprint_polygon
from swarm.drivers.live import Pacer
from swarm.drivers.radio import NetemRadio
from swarm.drivers.recording import open_recording
from swarm.outputs.recording import RecordLevel
from swarm.protocol import wire
from swarm.protocol.messages import AgentReport, report_of
from swarm.protocol.records import Command, RadioBundle
from swarm.world.model import World
from swarm.world.recorder import Recorder, StepSink
from swarm.world.side import WorldSide

log = logging.getLogger(__name__)


class Radio(Protocol):
    """Carries radio bundles between UAVs (``swarm.drivers.radio.NetemRadio``)."""

    def send(self, step: int, bundle: RadioBundle, receivers: Mapping[str, tuple[float, float]]) -> int:
        """File the bundle for its receivers; its size in bytes."""
        ...

    def deliver(self, step: int, receiver: str) -> list[RadioBundle]: ...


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

    def final_maps_and_footprints(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Each UAV's final map and each live UAV's camera footprint, for the figure."""
        maps = {uid: b.belief.q for uid, b in self.brains.items()}
        footprints = {}
        for uid, body in self.world.state.uavs.items():
            if body.alive:
                cam = self.world.specs[uid].camera
                footprints[uid] = footprint_polygon(body.camera(), math.radians(cam.fov_deg), cam.range_m)
        return maps, footprints


def run_inproc(
    scenario: Scenario,
    radio: Radio | None = None,
    on_step: Callable[[int, Recorder], None] | None = None,
    watch: Callable[[int, Mapping[str, AgentBrain]], None] | None = None,
    timeline: bool = True,
    record: RecordLevel = "none",
    record_dir: Path | None = None,
    sinks: Sequence[StepSink] = (),
    pace: float | None = None,
) -> RunResult:
    """Run the whole mission in this process; deterministic for a scenario.
    ``on_step`` sees the recorder and ``watch`` the brains after each step.
    ``timeline=False`` keeps no per-step rows and takes no per-step map
    digests: the same summary, for less work (a sweep keeps only that).
    ``record`` (not ``none``) writes ``record_dir/mission.mcap``
    (:mod:`swarm.drivers.recording`); ``sinks`` see each step too (a live
    view, :mod:`swarm.drivers.live`); ``pace``: at most this many times
    real time (None: as fast as it goes)."""
    started = time.perf_counter()
    model = BeliefModel.from_scenario(scenario)
    side = WorldSide(scenario, "inproc", model, timeline)
    brains = {u.id: AgentBrain(scenario, u.id, model) for u in sorted(scenario.uavs, key=lambda u: u.id)}
    radio = radio or NetemRadio(netem_config(scenario), scenario.mission.dt_s)
    if record != "none" and record_dir is None:
        raise ValueError(f"record={record!r} needs a record_dir")
    sink = open_recording(scenario, record_dir, record, side.recorder) if record_dir is not None else None
    side.recorder.sinks.extend(sinks)
    pacer = Pacer(scenario.mission.dt_s, pace)
    interrupted = False
    try:
        while not side.done():
            k = side.step
            time.sleep(pacer.delay_s(k, time.perf_counter()))
            _faults(side, brains, radio, model)
            _one_step(k, side, brains, radio)
            if on_step is not None:
                on_step(k, side.recorder)
            if watch is not None:
                watch(k, brains)
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted at step %d", side.step)
    side.recorder.close_snapshots({uid: b.belief.q for uid, b in brains.items()})
    comm = radio.counters if isinstance(radio, NetemRadio) else LinkCounters()
    if sink is not None:
        sink.close(comm.as_dict())
    wall_s = time.perf_counter() - started
    return RunResult(side.recorder, side.world, brains, wall_s, comm, side.oracle.q, interrupted)


def _faults(side: WorldSide, brains: dict[str, AgentBrain], radio: Radio, model: BeliefModel) -> None:
    """The schedule's faults of the step: a crashed UAV's brain (and its
    radio's state) is gone, a restarted one starts empty; a frozen one keeps
    its brain and is not stepped (swarm.config.faults)."""
    for e in side.begin():
        if e.event in ("crash", "restart"):
            brains.pop(e.uav, None)
            if isinstance(radio, NetemRadio):
                radio.forget_receiver(e.uav)
        if e.event == "restart":
            brains[e.uav] = AgentBrain(side.recorder.scenario, e.uav, model)


def _one_step(k: int, side: WorldSide, brains: dict[str, AgentBrain], radio: Radio) -> None:
    observations = side.observe()
    live = sorted(observations)
    commands: dict[str, Command] = {}
    reports: dict[str, AgentReport] = {}
    positions = {uid: (o.pose.x_m, o.pose.y_m) for uid, o in observations.items()}
    for uid in live:
        obs = observations[uid]
        brain = brains[uid]
        cmd, bundle = brain.step(k, obs.pose, obs.gimbal, obs.detections, radio.deliver(k, uid), side.seq_of(uid))
        size = radio.send(k, bundle, positions)
        commands[uid] = cmd
        with_map = side.recorder.metric_step(k)
        kinds = wire.radio_parts(bundle) if with_map else None
        reports[uid] = report_of(uid, k, brain.mode, brain.confirmed_tracks(), brain.belief.q, size, with_map, kinds,
                                 digest=side.recorder.timeline)
    side.measure(side.settle(observations, commands, reports))
