"""The run's recording fed from the recorder: truth and reports to frames.

Both drivers hang a :class:`RecordingSink` on the recorder
(``Recorder.sinks``), which hands it each step's truth and reports once
measured; its :class:`FrameMaker` makes a :class:`~swarm.protocol.frame.Frame`
of them (the cameras' footprints, the step's events: the live view's
frames too, :mod:`swarm.drivers.live`) and the writer
(:mod:`swarm.outputs.mcap_writer`) writes it. The same calls in the same
order in either runner: the same file.

Events: a UAV's mode change, the first detection of each target, and a UAV
starting to see a target it did not see the step before.

The sink writes in batches of ``BATCH_STEPS`` steps: the truth and the
reports are frozen values, so a step can wait, and a batch's scenes are
built and encoded in one tight loop, at half the cost of one a step
between the agents' work, which leaves the caches cold for it. The file
is the same (the same frames in the same order).

Footprints for the scene come from :class:`Footprints`, which computes a
camera's ground polygon once per tilt (to 10 mrad) and turns it by the
camera's azimuth: the exact polygon of the core costs 0.3 ms, more than a
lockstep step's recording may take.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from swarm.config.types import Scenario
from swarm.core.camera import CameraPose, footprint_polygon
from swarm.outputs.mcap_writer import McapWriter
from swarm.outputs.recording import RECORDING, RecordLevel
from swarm.protocol.frame import Frame
from swarm.protocol.messages import AgentReport
from swarm.world.recorder import Recorder
from swarm.world.truth import Truth


class FrameMaker:
    """Each step's truth and reports as a :class:`Frame`: what the recording
    and the live view show (the events need every step, shown or not)."""

    def __init__(self, sc: Scenario, with_maps: bool) -> None:
        self.with_maps = with_maps
        self.dt_s = sc.mission.dt_s
        self.footprints = Footprints(sc)
        self.modes: dict[str, str] = {}
        self.seeing: dict[str, tuple[str, ...]] = {}
        self.found: set[str] = set()
        self.radio_totals: dict[str, int] = {}

    def frame(self, truth: Truth, reports: Mapping[str, AgentReport]) -> Frame:
        t_s = truth.step * self.dt_s
        ordered = sorted(reports.items())  # the Zenoh world hears them in any order
        maps = {u: r.q for u, r in ordered if r.q is not None} if self.with_maps else {}
        return Frame(
            step=truth.step, t_s=t_s, uavs=dict(sorted(truth.uavs.items())), footprints=self.footprints.of(truth),
            gimbals=truth.gimbals, target_xy=truth.target_xy, tracks={u: r.tracks for u, r in ordered},
            modes={u: r.mode for u, r in ordered}, detected=truth.detected,
            radio_bytes={u: r.radio_bytes for u, r in ordered}, events=self.events(truth, ordered, t_s), maps=maps,
            radio_bytes_total=dict(self.radio_totals),
        )

    def skip(self, truth: Truth, reports: Mapping[str, AgentReport]) -> None:
        """A step nobody is shown: only the state the next frame is told from is kept."""
        self.events(truth, sorted(reports.items()), truth.step * self.dt_s)

    def events(self, truth: Truth, ordered: list[tuple[str, AgentReport]], t_s: float) -> tuple[str, ...]:
        """The step's events; the state they are told from and the radio's totals, kept."""
        for uid, rep in ordered:
            self.radio_totals[uid] = self.radio_totals.get(uid, 0) + rep.radio_bytes
        out = []
        for uid, rep in ordered:
            mode, before = rep.mode, self.modes.get(uid)
            if before is not None and mode != before:
                out.append(f"{uid}: {before} -> {mode} at {t_s:.1f} s")
            self.modes[uid] = mode
        for uid in sorted(truth.detected):
            now = truth.detected[uid]
            for tid in now:
                if tid not in self.found:
                    self.found.add(tid)
                    out.append(f"{tid} first detected by {uid} at {t_s:.1f} s")
                elif tid not in self.seeing.get(uid, ()):
                    out.append(f"{uid} detects {tid} at {t_s:.1f} s")
            self.seeing[uid] = now
        return tuple(out)


class RecordingSink:
    """Turns each step's truth and reports into a frame of the recording."""

    def __init__(self, sc: Scenario, path: Path, level: RecordLevel) -> None:
        self.writer = McapWriter(path, sc, level)
        self.maker = FrameMaker(sc, with_maps=level == "full")
        self.closed = False
        self.pending: list[tuple[Truth, Mapping[str, AgentReport]]] = []
        self.pending_bytes = 0

    def __call__(self, truth: Truth, reports: Mapping[str, AgentReport]) -> None:
        """Keep the step; every ``BATCH_STEPS`` steps (or ``BATCH_BYTES`` of maps held) write the batch."""
        self.pending.append((truth, reports))
        self.pending_bytes += sum(r.q.nbytes for r in reports.values() if r.q is not None)
        if len(self.pending) >= BATCH_STEPS or self.pending_bytes >= BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        """Write the steps held."""
        for truth, reports in self.pending:
            self.writer.frame(self.maker.frame(truth, reports))
        self.pending, self.pending_bytes = [], 0

    def close(self, links: Mapping[str, Any] | None) -> None:
        """Finish the file (again: nothing), with the run's per-link counters if given."""
        if not self.closed:
            self.closed = True
            self.flush()
            self.writer.close(links)


BATCH_STEPS = 100
BATCH_BYTES = 32 << 20  # of maps held (the reports' copies): a big grid flushes every metric step
TILT_STEP_RAD = 0.01  # the footprint moves by about a metre a step at the default altitudes
FOOTPRINT_SAMPLES = 16  # of the range circle, a full turn (the exact one: 48)


class Footprints:
    """Each UAV's camera footprint, from cached shapes (one per UAV and tilt)."""

    def __init__(self, sc: Scenario) -> None:
        self.specs = {u.id: u for u in sc.uavs}
        self.shapes: dict[tuple[str, int], list[tuple[float, float]]] = {}

    def of(self, truth: Truth) -> dict[str, list[tuple[float, float]]]:
        out = {}
        for uid, (x_m, y_m, heading_rad) in sorted(truth.uavs.items()):
            if uid in truth.gimbals and uid in self.specs:
                pan_rad, tilt_rad = truth.gimbals[uid]
                shape = self._shape(uid, round(tilt_rad / TILT_STEP_RAD))
                c, s = math.cos(heading_rad + pan_rad), math.sin(heading_rad + pan_rad)
                out[uid] = [(x_m + c * px - s * py, y_m + s * px + c * py) for px, py in shape]  # a few points: plain floats
        return out

    def _shape(self, uid: str, tilt_key: int) -> list[tuple[float, float]]:
        """The footprint at the origin with the camera's azimuth along +x."""
        key = (uid, tilt_key)
        if key not in self.shapes:
            spec = self.specs[uid]
            pose = CameraPose(0.0, 0.0, spec.altitude_m, 0.0, 0.0, tilt_key * TILT_STEP_RAD)
            poly = footprint_polygon(pose, math.radians(spec.camera.fov_deg), spec.camera.range_m, FOOTPRINT_SAMPLES)
            self.shapes[key] = [(float(x), float(y)) for x, y in poly]
        return self.shapes[key]


def open_recording(sc: Scenario, out: Path, level: RecordLevel, recorder: Recorder) -> RecordingSink | None:
    """Start ``out/mission.mcap`` (None for level ``none``) and hang it on the recorder."""
    if level == "none":
        return None
    out.mkdir(parents=True, exist_ok=True)
    sink = RecordingSink(sc, out / RECORDING, level)
    recorder.sinks.append(sink)
    return sink
