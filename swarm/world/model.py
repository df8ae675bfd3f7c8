"""The world: targets, airframes, gimbals and cameras, as a pure state machine.

Theory of operation. The world holds its state at step k. ``observe()``
gives every live UAV its onboard observation for k (own pose and gimbal,
and the detections of the targets its camera sees); ``advance(commands)``
applies every UAV's command for k and moves everything to k + 1.

- The targets are the scenario's ``[[targets]]`` and those ``[target_draw]``
  draws from the seed (``swarm.world.targets``).
- Targets move at constant velocity or by a random walk on their velocity
  (Ornstein-Uhlenbeck: ``dv = -v dt / tau + sigma_a dW`` per axis, speed
  capped), reflecting at the map edges.
- An airframe flies at constant speed and turns toward its commanded heading
  at no more than ``speed / min_turn_radius``.
- A gimbal slews toward its commanded pan and tilt at no more than its slew
  rate; tilt stays within ``[0, max_tilt]``.
- A target the camera sees is detected with probability alpha, with
  Gaussian position noise; each seen cell without a target gives a false
  alarm with probability beta, at a uniform point of the cell.

Every random draw comes from a generator named after its purpose and owner
(``rng_for(seed, "target", id)``, ``rng_for(seed, "detect", uav)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm.config.rng import rng_for
from swarm.config.types import Scenario
from swarm.core.camera import CameraPose, footprint_cells, seen
from swarm.core.grid import Grid
from swarm.core.guidance import limit_turn, wrap_angle
from swarm.protocol.records import Command, Gimbal, Pose
from swarm.world.targets import scenario_targets


@dataclass(frozen=True, eq=False)
class UavObservation:
    """What the world sends one UAV for one step (the onboard link)."""

    step: int
    pose: Pose
    gimbal: Gimbal
    detections: np.ndarray  # (N, 2)
    truth_ids: tuple[str | None, ...]  # the target behind each detection; never sent to the UAV's brain


@dataclass
class UavBody:
    id: str
    xy: np.ndarray
    h_m: float
    heading_rad: float
    pan_rad: float = 0.0
    tilt_rad: float = 0.0
    alive: bool = True

    def pose(self) -> Pose:
        return Pose(float(self.xy[0]), float(self.xy[1]), self.h_m, self.heading_rad)

    def camera(self) -> CameraPose:
        return CameraPose(
            float(self.xy[0]), float(self.xy[1]), self.h_m, self.heading_rad, self.pan_rad, self.tilt_rad
        )


@dataclass
class WorldState:
    step: int
    target_xy: np.ndarray  # (T, 2)
    target_v: np.ndarray  # (T, 2)
    uavs: dict[str, UavBody] = field(default_factory=dict)


def _slew(current: float, wanted: float, max_step: float) -> float:
    return current + min(max(wanted - current, -max_step), max_step)


class World:
    def __init__(self, scenario: Scenario) -> None:
        self.sc = scenario
        m = scenario.mission
        self.grid = Grid(m.size_m, m.cell_m)
        self.dt_s = m.dt_s
        self.targets = scenario_targets(scenario)  # explicit, then drawn from the seed
        self.target_ids = tuple(t.id for t in self.targets)
        self._target_rng = [rng_for(scenario.seed, "target", t.id) for t in self.targets]
        self._detect_rng = {u.id: rng_for(scenario.seed, "detect", u.id) for u in scenario.uavs}
        self.specs = {u.id: u for u in scenario.uavs}
        self.state = WorldState(
            step=0,
            target_xy=np.array([t.position_m for t in self.targets], dtype=float).reshape(-1, 2),
            target_v=np.array([t.velocity_mps for t in self.targets], dtype=float).reshape(-1, 2),
            uavs={
                u.id: UavBody(u.id, np.array(u.position_m, dtype=float), u.altitude_m, math.radians(u.heading_deg))
                for u in scenario.uavs
            },
        )

    # --- observation -------------------------------------------------------
    def observe(self) -> dict[str, UavObservation]:
        """Observations of step ``state.step`` for every live UAV, in id order."""
        return {uid: self._observe_one(body) for uid, body in sorted(self.state.uavs.items()) if body.alive}

    def _observe_one(self, body: UavBody) -> UavObservation:
        spec = self.specs[body.id]
        fov = math.radians(spec.camera.fov_deg)
        rng = self._detect_rng[body.id]
        cam = body.camera()
        visible = seen(self.state.target_xy, cam, fov, spec.camera.range_m)
        hit = rng.random(len(visible)) < self.sc.sensor.alpha
        idx = np.flatnonzero(visible & hit)
        noise = rng.normal(0.0, self.sc.sensor.position_sigma_m, size=(len(idx), 2))
        points = self.state.target_xy[idx] + noise
        ids: list[str | None] = [self.target_ids[i] for i in idx]
        false_xy = self._false_alarms(cam, fov, spec.camera.range_m, rng)
        if len(false_xy):
            points = np.vstack([points, false_xy])
            ids += [None] * len(false_xy)
        return UavObservation(
            self.state.step, body.pose(), Gimbal(body.pan_rad, body.tilt_rad), points.reshape(-1, 2), tuple(ids)
        )

    def _false_alarms(self, cam: CameraPose, fov: float, range_m: float, rng: np.random.Generator) -> np.ndarray:
        beta = self.sc.sensor.beta
        if beta <= 0.0:
            return np.zeros((0, 2))
        cells = footprint_cells(self.grid, cam, fov, range_m)
        occupied = set(np.ravel_multi_index(self.grid.index_of(*self.state.target_xy.T), self.grid.shape).tolist())
        empty = np.array([c for c in cells.tolist() if c not in occupied], dtype=np.int64)
        fired = empty[rng.random(len(empty)) < beta]
        iy, ix = np.unravel_index(fired, self.grid.shape)
        offsets = rng.random((len(fired), 2))
        return np.stack([(ix + offsets[:, 0]) * self.grid.cell_m, (iy + offsets[:, 1]) * self.grid.cell_m], axis=1)

    # --- dynamics ------------------------------------------------------------
    def advance(self, commands: dict[str, Command]) -> None:
        """Apply the commands of step k (a live UAV without one holds course) and move to k + 1."""
        for uid, body in sorted(self.state.uavs.items()):
            if body.alive:
                self._fly(body, commands.get(uid))
        self._move_targets()
        self.state.step += 1

    def _fly(self, body: UavBody, cmd: Command | None) -> None:
        spec = self.specs[body.id]
        if cmd is not None:
            body.heading_rad = limit_turn(body.heading_rad, cmd.heading_rad, spec.max_turn_rate_rps, self.dt_s)
            slew = math.radians(spec.camera.slew_dps) * self.dt_s
            body.pan_rad = wrap_angle(body.pan_rad + _slew(0.0, wrap_angle(cmd.pan_rad - body.pan_rad), slew))
            tilt_max = math.radians(spec.camera.max_tilt_deg)
            body.tilt_rad = _slew(body.tilt_rad, min(max(cmd.tilt_rad, 0.0), tilt_max), slew)
        body.xy = body.xy + spec.speed_mps * self.dt_s * np.array([math.cos(body.heading_rad), math.sin(body.heading_rad)])

    def _move_targets(self) -> None:
        st, dt = self.state, self.dt_s
        for i, t in enumerate(self.targets):
            if t.motion == "random_walk":
                kick = self._target_rng[i].normal(0.0, t.accel_sigma_mps2 * math.sqrt(dt), size=2)
                v = st.target_v[i] * (1.0 - dt / t.velocity_tau_s) + kick
                speed = float(np.hypot(v[0], v[1]))
                st.target_v[i] = v * (t.max_speed_mps / speed) if speed > t.max_speed_mps else v
        st.target_xy, st.target_v = reflect_at_edges(st.target_xy + st.target_v * dt, st.target_v, self.grid.size_m)

    def kill(self, uav_id: str) -> None:
        """Take a UAV out of the world (its process died or froze): it is not
        observed, and its airframe holds where it is until :meth:`revive`."""
        self.state.uavs[uav_id].alive = False

    def revive(self, uav_id: str) -> None:
        """A UAV back in the world (restarted or thawed), where its airframe was."""
        self.state.uavs[uav_id].alive = True


def reflect_at_edges(xy: np.ndarray, v: np.ndarray, size_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Points (..., 2) moved to ``xy`` with velocities ``v``, reflected at the
    map's edges: a coordinate past an edge is mirrored back, its velocity
    reversed."""
    size = np.asarray(size_m, dtype=float)
    low, high = xy < 0.0, xy > size
    return np.where(low, -xy, np.where(high, 2 * size - xy, xy)), np.where(low | high, -v, v)
