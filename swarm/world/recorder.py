"""What a run records, and the summary it reduces to (pure).

Both drivers feed a :class:`Recorder` the same two things each step: the
world's truth and each agent's :class:`AgentReport`. The recorder keeps the
per-step timeline, notices when targets are first detected and when the
search is done (PAPER.md section 9), computes the summary's metrics, and
keeps the snapshots of the run's events (:mod:`swarm.world.snapshots`).
Its ``sinks`` (the run's recording and live view, ``swarm.drivers.recording``
and ``swarm.drivers.live``) see each step's truth and reports after the
recorder has measured them: both drivers feed them through here, so both
write the same recording and show the same view.
Ids are listed in natural order (uav-2 before uav-10) in the summary only:
every sum over the UAVs keeps plain id order, and so every bit.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.config.ids import natural_key
from swarm.config.types import Scenario
from swarm.config.vocab import Runner, TimeMode
from swarm.core.digests import map_sha256
from swarm.core.metrics import binary_entropy_bits, mean_abs_differences, ospa, pairwise_mean_abs_differences
from swarm.protocol.messages import RADIO_KINDS, AgentReport
from swarm.world.snapshots import Snapshot, SnapshotStrip
from swarm.world.targets import scenario_targets
from swarm.world.truth import Truth

OSPA_CUTOFF_M = 100.0
OSPA_P = 2.0
# what a recording takes each step, after the recorder (swarm.drivers.recording): the truth and the reports
StepSink = Callable[[Truth, Mapping[str, AgentReport]], None]


@dataclass
class Recorder:
    scenario: Scenario
    runner: Runner
    mode: TimeMode = "lockstep"
    timeline: bool = True  # keep a row per step (False: the summary only, as a sweep needs)
    rows: list[dict[str, Any]] = field(default_factory=list)
    steps: int = 0  # steps recorded
    first_detection: dict[str, tuple[int, str]] = field(default_factory=dict)
    all_found_step: int | None = None
    search_done_step: int | None = None
    died: dict[str, int] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)  # faults, deaths and rejoins: {step, uav, event}
    _ospa: list[float] = field(default_factory=list)
    _tracked: list[float] = field(default_factory=list)
    _bytes: list[int] = field(default_factory=list)  # radio bytes, per UAV per step
    _kinds: list[tuple[int, ...]] = field(default_factory=list)  # on metric steps: total, then its parts (radio_kinds)
    _disagreement: list[float] = field(default_factory=list)
    _oracle_error: list[float] = field(default_factory=list)
    last_reports: dict[str, AgentReport] = field(default_factory=dict)
    sinks: list[StepSink] = field(default_factory=list)  # see each step's truth and reports once measured
    strip: SnapshotStrip = field(init=False)  # the snapshots at the run's events (with a timeline only)
    _target_ids: list[str] = field(init=False)

    def __post_init__(self) -> None:
        self.strip = SnapshotStrip(self.scenario, enabled=self.timeline)
        self._target_ids = [t.id for t in scenario_targets(self.scenario)]

    def metric_step(self, step: int) -> bool:
        """The steps whose reports carry maps for the map metrics."""
        return step % self.scenario.metrics.every_steps == 0

    @property
    def target_ids(self) -> list[str]:
        return self._target_ids

    @property
    def snapshots(self) -> list[Snapshot]:
        """The snapshots taken so far; the last is the end once :meth:`close_snapshots` ran."""
        return self.strip.taken

    def close_snapshots(self, final_maps: dict[str, np.ndarray]) -> None:
        """Add the end snapshot, with each UAV's final map."""
        self.strip.close(final_maps, {u: r.mode for u, r in self.last_reports.items()})

    def note(self, truth: Truth, reports: dict[str, AgentReport]) -> None:
        """Step k's truth and reports, the part that decides whether the run
        stops (what was found, the search done); :meth:`measure` the rest,
        which a driver may do while the agents compute the next step."""
        k = truth.step
        for uav in sorted(truth.detected):
            for tid in truth.detected[uav]:
                self.first_detection.setdefault(tid, (k, uav))
        if self.all_found_step is None and len(self.first_detection) == len(self.target_ids) > 0:
            self.all_found_step = k
        tracking_all = bool(reports) and all(r.mode == "target_tracking" for r in reports.values())
        if self.search_done_step is None and (self.all_found_step is not None or tracking_all):
            self.search_done_step = k

    def measure(self, truth: Truth, reports: dict[str, AgentReport], oracle_q: np.ndarray | None = None) -> None:
        """Step k's metrics and timeline row (after :meth:`note` of the step);
        on metric steps the reports carry maps and ``oracle_q`` is the
        oracle's map (the fold of every observation)."""
        for _uid, rep in sorted(reports.items()):  # in id order
            est = np.array([[t[1], t[2]] for t in rep.tracks]).reshape(-1, 2)
            self._ospa.append(ospa(est, truth.target_xy, OSPA_CUTOFF_M, OSPA_P))
            self._tracked.append(_tracked_fraction(est, truth.target_xy))
            self._bytes.append(rep.radio_bytes)
            if rep.radio_kinds is not None:  # measured on metric steps
                self._kinds.append((rep.radio_bytes, *rep.radio_kinds))
        self.last_reports.update(reports)
        self.steps += 1
        maps = {u: r.q for u, r in sorted(reports.items()) if r.q is not None}
        metrics = self._map_metrics(maps, oracle_q) if maps and oracle_q is not None else None
        if self.timeline:
            row = _row(truth, reports, self.scenario.mission.dt_s)
            if metrics is not None:
                row["metrics"] = metrics
            self.rows.append(row)
        self.strip.see(truth, reports)
        for sink in self.sinks:  # the recording, the live view
            sink(truth, reports)

    def _map_metrics(self, maps: dict[str, np.ndarray], oracle_q: np.ndarray) -> dict[str, float]:
        qs = list(maps.values())
        pairs = pairwise_mean_abs_differences(qs)
        out = {
            "map_disagreement": float(np.mean(pairs)) if len(pairs) else 0.0,
            "map_oracle_error": float(np.mean(mean_abs_differences(oracle_q, qs))),
        }
        self._disagreement.append(out["map_disagreement"])
        self._oracle_error.append(out["map_oracle_error"])
        return out

    def _mean_kinds(self) -> dict[str, float | None]:
        """Mean radio bytes per UAV per step, by what they carry
        (``bytes_per_uav_step_<kind>``, RADIO_KINDS), over the metric steps
        (the drivers measure the parts on those steps only)."""
        keys = [f"bytes_per_uav_step_{kind}" for kind in RADIO_KINDS]
        if not self._kinds:
            return dict.fromkeys(keys)
        total, *parts = np.mean(np.array(self._kinds, dtype=float), axis=0)
        header = float(total) - float(sum(parts))
        return dict(zip(keys, (round(header, 6), *(round(float(x), 6) for x in parts))))

    def stop_reached(self) -> bool:
        stop = self.scenario.mission.stop
        if stop == "search_done":
            return self.search_done_step is not None
        if stop == "all_found":
            return self.all_found_step is not None
        return False

    def summary(
        self,
        wall_time_s: float,
        interrupted: bool = False,
        final_maps: dict[str, np.ndarray] | None = None,
        oracle_q: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """The summary; ``final_maps`` (each UAV's map at the end) give the
        agents' sha256 and, with the oracle's map, the final map error."""
        maps = final_maps or {}
        dt = self.scenario.mission.dt_s
        steps = self.steps
        return {
            "scenario": self.scenario.name,
            "seed": self.scenario.seed,
            "runner": self.runner,
            "fusion": self.scenario.fusion.strategy,
            "mode": self.mode,
            "steps": steps,
            "sim_time_s": round(steps * dt, 9),
            "wall_time_s": wall_time_s,
            "interrupted": interrupted,
            "search_time_s": _time(self.search_done_step, dt),
            "all_found": self.all_found_step is not None,
            "time_to_find_all_s": _time(self.all_found_step, dt),
            "targets": [self._target_entry(tid, dt) for tid in self.target_ids],
            "agents": [self._agent_entry(uid, maps.get(uid)) for uid in sorted(self.last_reports, key=natural_key)],
            "died": [{"id": uid, "step": k} for uid, k in sorted(self.died.items(), key=lambda d: natural_key(d[0]))],
            "faults": list(self.events),
            "metrics": self._metrics(maps, oracle_q),
        }

    def _target_entry(self, tid: str, dt: float) -> dict[str, Any]:
        hit = self.first_detection.get(tid)
        return {
            "id": tid,
            "first_detected_s": _time(hit[0], dt) if hit else None,
            "first_detected_by": hit[1] if hit else None,
        }

    def _agent_entry(self, uid: str, q: np.ndarray | None) -> dict[str, Any]:
        rep = self.last_reports[uid]
        digest = map_sha256(q) if q is not None else None
        return {"id": uid, "final_mode": rep.mode, "tracks": len(rep.tracks), "map_sha256": digest}

    def _metrics(self, final_maps: dict[str, np.ndarray], oracle_q: np.ndarray | None) -> dict[str, Any]:
        reps = self.last_reports.values()
        final_error = None
        if final_maps and oracle_q is not None:
            final_error = float(np.mean(mean_abs_differences(oracle_q, [q for _, q in sorted(final_maps.items())])))
        return {
            "map_disagreement_mean": _mean(self._disagreement),
            "map_oracle_error_mean": _mean(self._oracle_error),
            "map_oracle_error_final": final_error,
            "bytes_per_uav_step_median": float(np.median(self._bytes)) if self._bytes else None,
            **self._mean_kinds(),
            "ospa_mean_m": float(np.mean(self._ospa)) if self._ospa else None,
            "ospa_cutoff_m": OSPA_CUTOFF_M,
            # the share of the targets some UAV detected at least once
            "targets_found_fraction": len(self.first_detection) / len(self.target_ids) if self.target_ids else None,
            "tracked_fraction_mean": float(np.mean(self._tracked)) if self._tracked else None,
            "map_entropy_final": _final_entropy(final_maps, reps),
        }


def _final_entropy(final_maps: dict[str, np.ndarray], reports: Any) -> float | None:
    """Mean map entropy over the UAVs at the end (from the last reports with one if no maps)."""
    if final_maps:
        return float(np.mean([binary_entropy_bits(q) for _, q in sorted(final_maps.items())]))
    values = [r.map_entropy_bits for r in reports if r.map_entropy_bits is not None]
    return float(np.mean(values)) if values else None


def _mean(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None


def _tracked_fraction(est: np.ndarray, truth_xy: np.ndarray) -> float:
    """Share of targets with a confirmed track within the OSPA cut-off."""
    if len(truth_xy) == 0:
        return 1.0
    if len(est) == 0:
        return 0.0
    d = np.hypot(*(truth_xy[:, None, :] - est[None, :, :]).transpose(2, 0, 1))
    return float(np.mean(d.min(axis=1) < OSPA_CUTOFF_M))


def _time(step: int | None, dt_s: float) -> float | None:
    return None if step is None else round(step * dt_s, 9)


def _row(truth: Truth, reports: dict[str, AgentReport], dt_s: float) -> dict[str, Any]:
    return {
        "step": truth.step,
        "t_s": round(truth.step * dt_s, 9),
        "targets": [[round(float(x), 3), round(float(y), 3)] for x, y in truth.target_xy],
        "uavs": {uid: [round(v, 3) for v in pose] for uid, pose in sorted(truth.uavs.items())},
        "detected": {uid: list(ids) for uid, ids in sorted(truth.detected.items())},
        "agents": {uid: rep.as_row() for uid, rep in sorted(reports.items())},
    }
