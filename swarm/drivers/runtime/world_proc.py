"""The world process: the world model and the recorder behind a bus.

It waits until every UAV of the scenario is alive, then steps. Lockstep:
publish each live UAV's observation of k, wait until it holds the command
of k of every live UAV (a UAV whose liveliness token goes away is dead: it
is not waited for, leaves the world at k, and the summary says so), record,
advance (a UAV's first observation since it came alive is put again while
its command does not come: ``_await_cmds``). Realtime: tick every ``dt_s`` of wall time and use the newest
command of each UAV, waiting for nobody. At the end it tells everyone to
stop, collects the agents' final maps and counters, and writes the run
folder; with ``record`` (not ``none``), the recording ``mission.mcap``,
fed from the recorder as the in-process driver feeds it. While a live
viewer's token is there it publishes each step's frame on the run's
``view`` key (:mod:`swarm.drivers.live`); ``--pace`` holds the lockstep to
a multiple of real time.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from netem.model import LinkCounters
from swarm.bus.base import Bus, Overflow
from swarm.config import loader as scn
from swarm.config.faults import FaultEvent
from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode
from swarm.core.camera import footprint_polygon
from swarm.drivers.live import LiveSink, Pacer
from swarm.drivers.radio import counters_from_wire
from swarm.drivers.recording import RecordingSink, open_recording
from swarm.drivers.runtime.admission import EXTRAS_PER_STEP
from swarm.drivers.runtime.common import (
    HINT_AFTER_S,
    STARTUP_TIMEOUT_S,
    STEP_TIMEOUT_S,
    BadInput,
    Membership,
    Refused,
    RunCheck,
    RuntimeFailure,
    install_stop_signals,
    max_rss_mib,
    run_id_taken,
    wait_for,
)
from swarm.drivers.runtime.confirmed import Confirmed
from swarm.drivers.runtime.repeats import Repeats
from swarm.outputs.recording import RecordLevel
from swarm.outputs.run_folder import write_run
from swarm.protocol import checks, keys, view, wire
from swarm.protocol.frame import Frame
from swarm.protocol.messages import CmdMessage, CtlMessage, FinalMessage, ObsMessage
from swarm.world.side import Settled, WorldSide

log = logging.getLogger(__name__)
PROGRESS_EVERY_S = 0.05  # the launcher's progress line and test conditions need no more
FINAL_TIMEOUT_S = 10.0  # for the final maps: a swarm of processes on a loaded machine takes seconds
REFUSAL_LINGER_S = 0.5
LISTEN_POLL_S = 0.01  # how often the start-up looks whether the agents' subscriptions have reached us
LAUNCHER_POLL_S = 0.5  # how often the start-up looks whether the launcher's process is still there
DONE = "done"  # the reason of the world's own stop message
STEPPED_KEPT = 1 << 16  # steps of "who stepped" kept: a UAV frozen longer than this waits for nobody
REPEAT_AFTER_S = 2.0  # lockstep: a joining UAV's observation is put again if its command has not come by then
REPEAT_MAX_S = 8.0  # (and then after twice as long each time, up to this)
REPEAT_POLL_S = 0.25


class WorldProcess:
    def __init__(
        self, sc: Scenario, run_id: str, bus: Bus, mode: TimeMode, out: Path, t0_wall_s: float, watch_launcher: bool,
        launcher_pid: int | None = None, record: RecordLevel = "none", pace: float | None = None,
    ) -> None:
        self.sc, self.run, self.bus, self.mode, self.out, self.record = sc, run_id, bus, mode, out, record
        self.t0_wall_s, self.watch_launcher, self.launcher_pid = t0_wall_s, watch_launcher, launcher_pid
        self.side = WorldSide(sc, "zenoh")
        self.side.recorder.mode = mode
        self.uavs = sorted(u.id for u in sc.uavs)
        self.bad = BadInput()
        self.notify = asyncio.Event()
        self.stop = asyncio.Event()
        self.interrupted = False
        self.cmds: dict[str, CmdMessage] = {}
        self.stepped: dict[int, tuple[str, ...]] = {}  # step -> the UAVs whose command of it came
        self.last_step: dict[str, int] = {}  # UAV -> the last step it was in
        self.next_seq: dict[str, int] = {}  # realtime: UAV -> one past the newest record number it reported
        self.after_settle: list[FaultEvent] = []  # lockstep: crashes and freezes done once the step is settled
        self.repeats = Repeats(self.uavs)  # lockstep: a joining UAV's observation put again (_await_cmds)
        self.finals: dict[str, FinalMessage] = {}
        n = self.notify
        self.cmd_sub = bus.subscribe(keys.all_of(run_id, "cmd"), 1 << 14, Overflow.DROP_NEWEST, n,
                                     self.bad.gate("cmd", self.uavs, lambda: self.side.step))
        # the finals' gate: a flood of copies cannot push an agent's real final map out of the queue
        self.final_sub = bus.subscribe(keys.all_of(run_id, "final"), len(self.uavs) * (EXTRAS_PER_STEP + 2) + 64,
                                       Overflow.DROP_NEWEST, n, self.bad.gate("final", self.uavs, lambda: self.side.step))
        self.ctl_sub = bus.subscribe(keys.ctl(run_id), 64, Overflow.DROP_OLDEST, n)
        self.members = Membership(bus.watch_alive(keys.all_of(run_id, "alive"), n))
        self.viewers = Membership(bus.watch_alive(keys.all_of(run_id, "viewer")))  # the live view's (swarm.drivers.live)
        self.pacer = Pacer(sc.mission.dt_s, pace)
        self.check = RunCheck(bus, run_id, ["world"], scn.digest(sc), "*", n)
        self.facts = checks.RunFacts.of(sc)  # what a message must make sense of
        self.confirmed = Confirmed(self.side.model) if mode == "realtime" else None  # the agents' maps checked at the end
        self.runtime: dict[str, Any] = {}
        self._rt_start: tuple[float, int] | None = None  # realtime: (loop time, step) of the first tick
        self.tick_lateness_ms: list[float] = []
        self._progress_news: dict[str, Any] = {}
        self._progress_at = -math.inf
        self.recording: RecordingSink | None = None

    # --- inbound -------------------------------------------------------------
    def _pump(self, step: int) -> None:
        self.members.update()
        self.viewers.update()
        if self._launcher_gone() and not self.stop.is_set():
            log.warning("the launcher is gone: stopping")
            self.stop.set()
        for s in self.ctl_sub.drain():
            msg = self.bad.decode("ctl", s)
            if msg is not None and not self.bad.sane("ctl", checks.check_ctl, msg, self.facts):
                continue
            if msg is not None and msg.op == "stop" and msg.reason != DONE and not self.stop.is_set():
                log.info("asked to stop: %s", msg.reason)
                self.interrupted = True
                self.stop.set()
        for s in self.cmd_sub.drain():
            if self.repeats.is_copy(keys.last_segment(s.key), s.payload):  # an answer to a repeat (Repeats)
                continue
            msg = self.bad.decode("cmd", s, claimed=lambda m: m.command.uav)
            if msg is None or not self.bad.sane("cmd", checks.check_cmd, msg, self.facts, max(step, 0)):
                continue
            uid, k = msg.command.uav, msg.command.step
            if self.mode == "lockstep" and k != step:
                self.bad.drop("cmd", "stale", f"{uid} step {k} during step {step}")
            elif uid in self.cmds and self.cmds[uid].command.step >= k:
                self.bad.drop("cmd", "duplicate", f"{uid} step {k}")
            else:
                self.cmds[uid] = msg
                self.repeats.took(uid, s.payload)
                seq = msg.report.seq
                if seq is not None:
                    self.next_seq[uid] = max(self.next_seq.get(uid, 0), seq + 1)
                    if self.confirmed is not None:
                        self.confirmed.commanded(uid, k, seq)
        for s in self.final_sub.drain():
            msg = self.bad.decode("final", s, claimed=lambda m: m.uav)
            if msg is not None and self.bad.sane("final", checks.check_final, msg, self.facts, self.side.step):
                self.finals[msg.uav] = msg

    def _launcher_gone(self) -> bool:
        """The launcher's token was here and is gone, or (before it came: a launcher
        killed at start-up) the launcher's process, our parent, has ended."""
        if not self.watch_launcher:
            return False
        orphaned = self.launcher_pid is not None and os.getppid() != self.launcher_pid
        return "launcher" in self.members.dead or orphaned

    # --- the loop --------------------------------------------------------------
    async def serve(self) -> None:
        token = self.bus.declare_token(keys.alive(self.run, "world"))
        try:
            await self._await_everyone()
            if self._launcher_gone():  # killed at start-up (its fork server ends the agents)
                raise RuntimeFailure("the launcher is gone before the first step: nothing to run")
            self.runtime["startup_s"] = time.time() - self.t0_wall_s if self.t0_wall_s else None
            self.recording = open_recording(self.sc, self.out, self.record, self.side.recorder)
            self.side.recorder.sinks.append(LiveSink(self.sc, self._show, lambda: bool(self.viewers.alive)))
            if self.stop.is_set():
                log.info("stopped before step 0, waiting for %s", sorted(self._expected() - self.members.alive))
            else:
                log.info("all %d agents alive: stepping (%s)", len(self.uavs), self.mode)  # tests wait for this line
            started = time.perf_counter()
            if self.mode == "lockstep":
                await self._lockstep()
            if self.mode == "realtime":
                await self._realtime()
            wall_s = time.perf_counter() - started
            self._publish_progress(force=True)  # the last step, whatever the rate limit held back
            self.interrupted = self.stop.is_set()
            self.bus.put(keys.ctl(self.run), wire.encode_ctl(CtlMessage("stop", self.side.step, DONE)))
            await self._collect_finals()
            self._write(wall_s)
        finally:
            if self.recording is not None:  # a run that failed keeps its recording up to there
                self.recording.close(None)
            token.undeclare()
            self.check.close()

    async def _await_everyone(self) -> None:
        """Until every agent is alive, running this scenario (one that runs
        another is refused, and the run with it: exit status 2)."""
        missing = lambda: sorted(self._expected() - self.members.alive)  # noqa: E731
        hint = asyncio.get_running_loop().call_later(HINT_AFTER_S, lambda: log.warning("%s", self.check.hint(
            ", ".join(missing()))))
        try:
            await wait_for(self.notify, self._everyone_here, STARTUP_TIMEOUT_S, lambda: f"{missing()} to come alive",
                           LAUNCHER_POLL_S)
            await self._await_listening(self.uavs)
        except Refused as e:
            self.bus.put(keys.ctl(self.run), wire.encode_ctl(CtlMessage("stop", 0, f"refused: {e}")))
            await asyncio.sleep(REFUSAL_LINGER_S)  # a session closed at once may drop what it has just put
            raise
        finally:
            hint.cancel()

    async def _await_listening(self, uids: list[str]) -> None:
        """Until the router has told this session of each agent's subscription
        to its observations. An agent subscribes before it declares its token,
        but the two travel apart through linked routers, and an observation
        put before the subscription is known reaches nobody: the lockstep
        would wait for its command until the step's timeout."""
        deaf = lambda: [u for u in uids if not self.bus.has_subscriber(keys.obs(self.run, u))]  # noqa: E731
        await wait_for(self.notify, lambda: not deaf() or self.stop.is_set(), STARTUP_TIMEOUT_S,
                       lambda: f"the subscriptions of {deaf()} to their observations", LISTEN_POLL_S)

    def _expected(self) -> set[str]:
        """Who must be alive before step 0: every agent, and the launcher that started us."""
        return set(self.uavs) | ({"launcher"} if self.watch_launcher else set())

    def _everyone_here(self) -> bool:
        self._pump(-1)
        self.check.check(set(self.uavs))
        return self._expected() <= self.members.alive or self.stop.is_set()

    def _show(self, frame: Frame) -> None:
        """A step's frame to the live viewers (swarm.drivers.live)."""
        self.bus.put(keys.view(self.run), view.encode_frame(frame), droppable=True)  # a stuck viewer never stalls the run

    def _publish_obs(self) -> dict[str, Any]:
        """Each UAV in the world at this step gets its observation, naming the
        UAVs that stepped at its own last step (whose bundles it waits for)."""
        obs = self.side.observe()
        k = self.side.step
        if self.confirmed is not None:
            self.confirmed.gave(k, obs)
        self.repeats.new_step()
        for uid in sorted(obs):
            o = obs[uid]
            waits = self.stepped.get(self.last_step.get(uid, -1), ())
            msg = ObsMessage(uid, k, o.pose, o.gimbal, o.detections, waits, self._seq_of(uid))
            payload = wire.encode_obs(msg)
            self.repeats.put(uid, payload)
            self.bus.put(keys.obs(self.run, uid), payload)
        return obs

    def _seq_of(self, uid: str) -> int:
        """The number a (re)started agent gives its first record (it numbers on
        from there): lockstep, the world's count (``WorldSide.seq_of``);
        realtime, one past the newest its commands reported."""
        return self.side.seq_of(uid) if self.mode == "lockstep" else self.next_seq.get(uid, 0)

    async def _begin_step(self) -> dict[str, Any]:
        """The scheduled faults of the step (swarm.config.faults), a UAV that
        died and is alive again taken back, then the observations. In
        lockstep a restarted UAV is waited for, and a crash or freeze is done
        to the process once the step is settled (its bundle of the step
        before has then reached every peer, as in process); in realtime at once."""
        k = self.side.step
        for uid in natural_sorted(self._dead_and_back(k)):
            log.info("%s is alive again: back in the world at step %d", uid, k)
            self.side.rejoin(uid)
            self.repeats.joined(uid)
        for e in self.side.begin():
            log.info("fault at step %d: %s %s", k, e.event, e.uav)
            if e.event == "restart":
                await self._restart(e.uav)
                if e.uav not in self.members.alive:  # realtime: back in the world once its new process is alive
                    self.side.world.kill(e.uav)
            elif e.event == "thaw":
                self._ask_launcher(e)
            elif self.mode == "lockstep" and e.event in ("crash", "freeze"):
                self.after_settle.append(e)
            elif e.event in ("crash", "freeze"):
                self._ask_launcher(e)
        return self._publish_obs()

    def _dead_and_back(self, k: int) -> list[str]:
        """UAVs out of the world though the schedule has them in, whose token is back."""
        self.members.update()
        bodies = self.side.world.state.uavs
        return [u for u in self.uavs if not bodies[u].alive and not self.side.plan.away(u, k)
                and u in self.members.alive and not any(e.uav == u for e in self.side.plan.at(k))
                and self.bus.has_subscriber(keys.obs(self.run, u))]  # (_await_listening)

    def _ask_launcher(self, e: FaultEvent) -> None:
        """The launcher does to the process what the schedule says (its ``ctl`` op ``fault``)."""
        self.bus.put(keys.ctl(self.run), wire.encode_ctl(CtlMessage("fault", e.step, f"{e.event} {e.uav}")))

    async def _restart(self, uid: str) -> None:
        """Ask for a new process for ``uid`` once the old one's token is gone; in
        lockstep, wait until the new one is alive."""
        def gone() -> bool:
            self._pump(self.side.step)
            return uid not in self.members.alive or self.stop.is_set()

        await wait_for(self.notify, gone, STARTUP_TIMEOUT_S, lambda: f"the crashed {uid}'s process to end")
        self._ask_launcher(FaultEvent(self.side.step, uid, "restart"))
        if self.mode == "lockstep":
            def back() -> bool:
                self._pump(self.side.step)
                return uid in self.members.alive or self.stop.is_set()

            await wait_for(self.notify, back, STARTUP_TIMEOUT_S,
                           lambda: f"{uid} to restart (started by hand? start its agent again)")
            await self._await_listening([uid])
        self.repeats.joined(uid)

    async def _lockstep(self) -> None:
        """The lockstep steps, pipelined: once step k's commands are in and
        applied (:meth:`WorldSide.settle`), step k + 1's observations go out,
        and step k's oracle fold and metrics are computed while the agents
        compute step k + 1 (the same operations as in process, in another
        order with respect to the agents only)."""
        t0 = time.perf_counter()
        obs: dict[str, Any] | None = await self._begin_paced() if not self.side.done() else None
        busy_s = time.perf_counter() - t0
        while obs is not None and not self.stop.is_set():
            k = self.side.step
            t1 = time.perf_counter()
            await self._await_cmds(k, obs)
            t2 = time.perf_counter()
            if self.stop.is_set():
                break
            for uid in sorted(set(obs) - set(self.cmds)):
                log.warning("%s died at step %d", uid, k)
                self.side.kill(uid)
            settled = self._settle(obs)
            self.cmds = {}
            for e in self.after_settle:
                self._ask_launcher(e)
            self.after_settle = []
            obs = await self._begin_paced() if not self.side.done() and not self.stop.is_set() else None
            self._measure(settled)
            # where a lockstep step's wall time goes: the world's own work, and its wait for the commands
            busy_s += time.perf_counter() - t2
            self.runtime["world_wait_s"] = self.runtime.get("world_wait_s", 0.0) + (t2 - t1)
        self.runtime["world_busy_s"] = busy_s

    async def _begin_paced(self) -> dict[str, Any]:
        """:meth:`_begin_step`, no sooner than the pace allows (``--pace``; a live view's)."""
        delay_s = self.pacer.delay_s(self.side.step, time.perf_counter())
        if delay_s > 0:
            await asyncio.sleep(delay_s)
        return await self._begin_step()

    async def _await_cmds(self, k: int, obs: dict[str, Any]) -> None:
        """Until every UAV observed at step ``k`` has sent its command or is
        dead. A joining UAV's observation (its first since it came alive) is
        put again if its command has not come within ``REPEAT_AFTER_S``, then
        after twice as long each time (:mod:`swarm.drivers.runtime.repeats`:
        why, and the copies of commands that answer them)."""
        loop = asyncio.get_running_loop()
        put_at = loop.time()
        repeat = [put_at + REPEAT_AFTER_S, REPEAT_AFTER_S]  # when next, and the interval

        def ready() -> bool:
            self._pump(k)
            if self.stop.is_set() or all(u in self.cmds or u in self.members.dead for u in obs):
                return True
            if loop.time() >= repeat[0]:
                lacking = [u for u in sorted(obs) if u not in self.cmds and u not in self.members.dead]
                for uid, payload in self.repeats.due(lacking):
                    log.info("no command of step %d from %s %.1f s after its observation: put again", k, uid,
                             loop.time() - put_at)
                    self.bus.put(keys.obs(self.run, uid), payload)
                repeat[1] = min(2 * repeat[1], REPEAT_MAX_S)
                repeat[0] = loop.time() + repeat[1]
            return False

        what = lambda: f"the commands of step {k} from {sorted(set(obs) - set(self.cmds))}"  # noqa: E731
        await wait_for(self.notify, ready, STEP_TIMEOUT_S, what, REPEAT_POLL_S)

    async def _realtime(self) -> None:
        """The realtime ticks, pipelined as in lockstep: a tick's oracle fold
        and metrics are computed in the next tick's window, once its
        observations are out (a metric step's 64 maps take tens of ms: at
        the tick's end they made the next tick late)."""
        pending: Settled | None = None
        while not self.side.done() and not self.stop.is_set():
            pending = await self._realtime_step(pending)
        if pending is not None:
            self._measure(pending)

    async def _realtime_step(self, pending: Settled | None) -> Settled:
        """One tick of realtime mode; ``pending``: the last tick's step, to
        measure once this tick's observations are out. Tick n (from the
        first) is due at start + n * dt on the event loop's clock, so a slow
        tick does not push the ones after it; ``tick_lateness_ms`` keeps how
        late each began (0 when on time). Returns the step settled."""
        k = self.side.step
        loop = asyncio.get_running_loop()
        now = loop.time()
        if self._rt_start is None:
            self._rt_start = (now, k)
        due = self._rt_start[0] + (k - self._rt_start[1]) * self.sc.mission.dt_s
        self.tick_lateness_ms.append(max(0.0, now - due) * 1e3)
        tick_end = due + self.sc.mission.dt_s
        obs = await self._begin_step()
        if pending is not None:
            self._measure(pending)
        while (left := tick_end - loop.time()) > 0 and not self.stop.is_set():
            self.notify.clear()
            self._pump(k)
            try:
                await asyncio.wait_for(self.notify.wait(), left)
            except TimeoutError:
                pass
        self._pump(k)
        for uid in sorted(obs):
            if uid in self.members.dead:
                self.side.kill(uid)
        return self._settle({u: o for u, o in obs.items() if u not in self.members.dead})

    def _measure(self, settled: Settled) -> None:
        """A settled step's oracle fold and metrics (:meth:`WorldSide.measure`), then the progress."""
        self.side.measure(settled)
        self._publish_progress()

    def _settle(self, obs: dict[str, Any]) -> Settled:
        """:meth:`WorldSide.settle` of the step with the commands heard for
        ``obs``: in lockstep only the UAVs that sent one are observed, in
        realtime every live UAV is (one without a command holds course)."""
        cmds = {u: m for u, m in self.cmds.items() if u in obs}
        k = self.side.step
        self.stepped[k] = tuple(sorted(cmds))
        self.stepped.pop(k - STEPPED_KEPT, None)
        self.last_step.update(dict.fromkeys(cmds, k))
        return self.side.settle(
            {u: obs[u] for u in cmds} if self.mode == "lockstep" else obs,
            {u: m.command for u, m in cmds.items()},
            {u: m.report for u, m in cmds.items()},
        )

    def _publish_progress(self, force: bool = False) -> None:
        """The progress message, at most every PROGRESS_EVERY_S of wall time
        unless something other than the step and time changed (a target
        found, a mode, an agent gone, the search done) or ``force``."""
        rec = self.side.recorder
        last = rec.rows[-1] if rec.rows else {"agents": {}}
        body = {
            "step": self.side.step,
            "t_s": self.side.step * self.sc.mission.dt_s,
            "found": natural_sorted(rec.first_detection),
            "targets": len(rec.target_ids),
            "alive": natural_sorted(u for u, b in self.side.world.state.uavs.items() if b.alive),
            "modes": {u: last["agents"][u]["mode"] for u in natural_sorted(last["agents"])},
            "all_found": rec.all_found_step is not None,
            "search_done": rec.search_done_step is not None,
        }
        news = {k: v for k, v in body.items() if k not in ("step", "t_s")}
        now = time.perf_counter()
        if not force and news == self._progress_news and now - self._progress_at < PROGRESS_EVERY_S:
            return
        self._progress_news, self._progress_at = news, now
        self.bus.put(keys.progress(self.run), wire.encode_progress(body))

    async def _collect_finals(self) -> None:
        """Wait for the final message of every UAV still in the world. Its
        liveliness token may vanish before its final message arrives, so
        only the timeout ends the wait for one that never sends it."""

        seen = self.members.alive | self.members.dead  # one never seen (a stop before step 0) sends nothing

        def ready() -> bool:
            self._pump(self.side.step)
            return all(u in self.finals for u in self._alive_uavs() if u in seen)

        try:
            await wait_for(self.notify, ready, FINAL_TIMEOUT_S, lambda: "the agents' final maps")
        except RuntimeError as e:
            log.warning("%s", e)

    def _alive_uavs(self) -> list[str]:
        return [u for u, b in self.side.world.state.uavs.items() if b.alive]

    def _write(self, wall_s: float) -> None:
        rec = self.side.recorder
        finals = {u: f.q for u, f in self.finals.items()}
        summary = rec.summary(wall_s, self.interrupted, finals, self.side.oracle.q)
        bad = dict(self.bad.counts)
        for f in self.finals.values():
            for name, n in f.bad_input.items():
                bad[name] = bad.get(name, 0) + n
        summary["comm"] = LinkCounters.merge(*(counters_from_wire(f.comm) for f in self.finals.values())).as_dict()
        summary["bad_input"] = dict(sorted(bad.items()))
        if self.confirmed is not None:
            summary["held_check"] = self.confirmed.check(self.finals)
        summary["runtime"] = {
            **self.runtime,
            **_latency(self.finals),
            **_lateness(self.tick_lateness_ms),
            "agent_max_rss_mib": {u: f.stats.get("max_rss_mib") for u, f in sorted(self.finals.items())},
            "world_max_rss_mib": max_rss_mib(),
            "agent_busy_s": {u: f.stats.get("busy_s") for u, f in sorted(self.finals.items())},
            "agent_prepared_steps": {u: f.stats.get("prepared_steps") for u, f in sorted(self.finals.items())},
            "radio_bundles_put": int(sum(f.stats.get("bundles_put", 0.0) for f in self.finals.values())),
            "radio_greetings_answered": int(sum(f.stats.get("greetings_answered", 0.0) for f in self.finals.values())),
            "obs_repeats": self.repeats.obs_repeats,
            "radio_unfiled": int(sum(f.stats.get("bundles_unfiled", 0.0) for f in self.finals.values())),
            "cmd_copies": self.repeats.cmd_copies,
        }
        if self.recording is not None:
            self.recording.close(summary["comm"])
        maps = {u: f.q for u, f in self.finals.items()}
        rec.close_snapshots(maps)
        write_run(self.out, self.sc, summary, rec.rows, maps, self._footprints(), rec.snapshots, rec.strip.dropped)
        log.info("run folder written: %s", self.out)

    def _footprints(self) -> dict[str, np.ndarray]:
        out = {}
        for uid, body in self.side.world.state.uavs.items():
            if body.alive:
                spec = self.side.world.specs[uid]
                out[uid] = footprint_polygon(body.camera(), math.radians(spec.camera.fov_deg), spec.camera.range_m)
        return out


def _lateness(late_ms: list[float]) -> dict[str, float | None]:
    """Realtime mode: how late the world's ticks began (p50, p99, max)."""
    if not late_ms:
        return {}
    a = np.asarray(late_ms)
    return {"tick_lateness_p50_ms": float(np.percentile(a, 50)), "tick_lateness_p99_ms": float(np.percentile(a, 99)),
            "tick_lateness_max_ms": float(a.max()), "ticks": len(a)}


def _latency(finals: dict[str, FinalMessage]) -> dict[str, float | None]:
    """Realtime radio percentiles over the agents, the worst agent's p50 and
    p99: ``radio_latency`` from a bundle's put to its arrival in the
    receiver's process (what the links cost), ``radio_wait`` from there to
    the receiving agent's taking it (its event loop's queue: a process busy
    with its own steps, or hosting several agents, makes a bundle wait)."""
    out: dict[str, float | None] = {}
    for name in ("radio_latency", "radio_wait"):
        for q in ("p50", "p99"):
            key = f"{name}_{q}_ms"
            got = [f.stats[key] for f in finals.values() if key in f.stats]
            out[key] = max(got) if got else None
    return out


async def run_world(
    sc: Scenario, run_id: str, bus: Bus, mode: TimeMode, out: Path, t0_wall_s: float = 0.0, watch_launcher: bool = False,
    launcher_pid: int | None = None, record: RecordLevel = "none", pace: float | None = None,
) -> int:
    if (taken := await run_id_taken(bus, run_id)) is not None:  # before this world declares any token
        log.error("world: refusing the run: %s", taken)
        return 2
    world = WorldProcess(sc, run_id, bus, mode, out, t0_wall_s, watch_launcher, launcher_pid, record, pace)
    install_stop_signals(world.stop, world.notify)
    try:
        await world.serve()
    except Refused as e:
        log.error("world: refusing the run: %s", e)
        return 2
    except RuntimeError as e:
        log.error("world: %s", e)
        return 1
    return 0
