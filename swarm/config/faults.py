"""Faults on a schedule: the ``[[faults]]`` table as steps, the same for both runners.

Each entry happens at the step ``round(at_s / dt_s)`` to one UAV:

- ``crash``: its process dies. From that step on the world does not observe
  it (its airframe holds where it is: CHOICE, the vehicle's autopilot
  loiters when the companion computer is gone) and nobody waits for it.
  Over Zenoh the process is killed with SIGKILL, after the step's commands
  are in (its radio bundle of the step before has reached every peer, as in
  process).
- ``restart``: a crashed UAV comes back with an empty brain (a new process
  over Zenoh, the same id and run), observed again from that step.
- ``freeze`` for ``for_s``: the process stops (SIGSTOP over Zenoh) and is not
  observed for ``round(for_s / dt_s)`` steps (at least one), then goes on
  (SIGCONT) with the brain it had: the steps between are a gap in its life.
- ``byzantine``: from that step on the UAV lies in what it sends (its own
  records and pose, see ``agents/byzantine.py``): ``false_detections`` (a
  phantom target it reports seeing) or ``wrong_pose`` (its position shifted).

:class:`FaultPlan` answers, for a step, what happens and who is away; the
world side applies it (``swarm.world.side``), the agents read it to know
when not to work ahead. Pure: a function of the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass

from swarm.config.types import Scenario
from swarm.config.vocab import Lie

PROCESS_FAULTS = ("crash", "restart", "freeze")  # those that act on a process (not byzantine)


def fault_step(at_s: float, dt_s: float) -> int:
    return int(round(at_s / dt_s))


def freeze_steps(for_s: float, dt_s: float) -> int:
    return max(1, int(round(for_s / dt_s)))


@dataclass(frozen=True)
class FaultEvent:
    step: int
    uav: str
    event: str  # crash | restart | freeze | thaw | byzantine


class FaultPlan:
    def __init__(self, sc: Scenario) -> None:
        dt = sc.mission.dt_s
        events: list[FaultEvent] = []
        self.lies: dict[str, tuple[int, Lie]] = {}  # uav -> (from step, how)
        for f in sc.faults:
            k = fault_step(f.at_s, dt)
            events.append(FaultEvent(k, f.uav, f.kind))
            if f.kind == "freeze" and f.for_s is not None:
                events.append(FaultEvent(k + freeze_steps(f.for_s, dt), f.uav, "thaw"))
            if f.kind == "byzantine" and f.what is not None:
                self.lies[f.uav] = (k, f.what)
        order = {"crash": 0, "freeze": 1, "thaw": 2, "restart": 3, "byzantine": 4}
        self.events = sorted(events, key=lambda e: (e.step, e.uav, order[e.event]))
        self._at: dict[int, list[FaultEvent]] = {}
        for e in self.events:
            self._at.setdefault(e.step, []).append(e)
        self._away: dict[str, list[tuple[int, int]]] = {}  # uav -> [from, to) steps not observed
        start: dict[str, int] = {}
        for e in self.events:
            if e.event in ("crash", "freeze"):
                start[e.uav] = e.step
            elif e.event in ("restart", "thaw") and e.uav in start:
                self._away.setdefault(e.uav, []).append((start.pop(e.uav), e.step))
        for uav, k in start.items():
            self._away.setdefault(uav, []).append((k, 1 << 62))

    def __bool__(self) -> bool:
        return bool(self.events)

    def at(self, step: int) -> list[FaultEvent]:
        """What happens at the start of ``step`` (in a fixed order)."""
        return self._at.get(step, [])

    def away(self, uav: str, step: int) -> bool:
        """Whether the schedule keeps ``uav`` out of ``step`` (crashed or frozen)."""
        return any(a <= step < b for a, b in self._away.get(uav, ()))

    def lie(self, uav: str, step: int) -> Lie | None:
        """How ``uav`` lies at ``step``, if it does."""
        got = self.lies.get(uav)
        return got[1] if got is not None and step >= got[0] else None

    def process_faults(self) -> bool:
        return any(e.event in PROCESS_FAULTS for e in self.events)
