"""The UAV agent process: the brain behind a bus.

Lockstep (DESIGN.md section 2): the agent takes the world's observation of
step k, waits until it holds the bundle of its last step (k - 1, unless it
sat a fault out) of every peer that stepped then (the observation names
them) and whose liveliness token is still there, hands the brain the
bundles the radio delivers at k, and publishes
its command (with its report) and then its radio bundle for k. While it
waits for the observation of k, once every peer's bundle of k - 1 is in,
it hands the brain what the radio delivers at k ahead (``_prepare``). Realtime:
the same, but it never waits for peers: the brain gets what has arrived.

Start-up (the greeting): an agent declares its liveliness token, which the
world waits for before step 0, only once it has heard every peer on the
peer's radio key (a :class:`~swarm.protocol.messages.Hello`, or a bundle),
and it greets on its own radio key (every ``GREET_EVERY_S`` at first, backing
off to ``GREET_MAX_S``) until its first
observation. So when step 0 begins every path between two UAVs has carried a
message, and no bundle of step 0 can be put before its receivers'
subscriptions reach the sender (a lost bundle would stall the lockstep).
Nor does it take its first observation before the world's subscription to
its commands has reached it: through linked routers the observation can
come first, and a command put then reaches nobody (the world's mirror of
this is ``WorldProcess._await_listening``).

The agent stops on the world's or the launcher's ``stop``, on SIGINT or
SIGTERM, or when the launcher it was started by is gone; before leaving it
sends its final map and counters.

Cut off (a process frozen past Zenoh's lease, a link down that long), an
agent waits to be reconnected and rejoins the run, the same process with
its brain (``replay`` re-acquires what it missed by anti-entropy): see
:mod:`swarm.drivers.runtime.presence`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Sequence

import numpy as np

from agents.belief import BeliefModel
from agents.brain import AgentBrain
from agents.fusion.replay import Replay
from netem.latency import LatencyTally
from netem.profiles import netem_config
from swarm.bus.base import Bus, Overflow, Sample, Subscription, Token
from swarm.config import loader as scn
from swarm.config.faults import FaultPlan
from swarm.config.types import Scenario
from swarm.config.vocab import TimeMode
from swarm.drivers.radio import NetemRadio, counters_to_wire
from swarm.drivers.runtime.admission import QUEUE, Gate
from swarm.drivers.runtime.common import (
    HINT_AFTER_S,
    STARTUP_TIMEOUT_S,
    STEP_TIMEOUT_S,
    BadInput,
    Membership,
    Refused,
    RunCheck,
    RuntimeFailure,
    SharedDecodes,
    install_stop_signals,
    max_rss_mib,
    wait_for,
)
from swarm.drivers.runtime.presence import CUT_OFF_GRACE_S, Presence
from swarm.protocol import checks, keys, wire
from swarm.protocol.messages import CmdMessage, FinalMessage, Hello, ObsMessage, report_of
from swarm.protocol.records import RadioBundle

log = logging.getLogger(__name__)
LAST_BUNDLES_TIMEOUT_S = 2.0
GREET_EVERY_S = 0.05  # the first greetings' interval; it grows by GREET_BACKOFF up to GREET_MAX_S
GREET_BACKOFF = 1.5
GREET_MAX_S = 0.5
POSE_MEMORY = 10_000  # steps of own positions kept for late bundles
FINAL_LINGER_S = 10.0  # after the final map, at most this long until the world leaves
LISTEN_POLL_S = 0.01  # before the first step: how often it looks whether the world's subscription has come


class _FanOut(asyncio.Event):
    """A subscription's notify that wakes every hosted agent."""

    def __init__(self, events: list[asyncio.Event]) -> None:
        super().__init__()
        self.events = events

    def set(self) -> None:
        for e in self.events:
            e.set()


class RadioHub:
    """The radio of the agents hosted in one process: one subscription to
    every UAV's radio key for them all (Zenoh hands the process each bundle
    once, on one callback thread), each sample handed to every hosted agent
    but its sender, which decodes it through the process's
    :class:`SharedDecodes` (once for them all) and counts bad input as if
    alone. A flood is refused once for all by the gate of the key's name
    (``strangers``: a name of nobody in the run), which every hosted agent
    watches but the sender its own."""

    def __init__(self, bus: Bus, run_id: str, uav_ids: Sequence[str]) -> None:
        self.events: list[asyncio.Event] = []
        self.feeds: dict[str, _Feed] = {}
        fan = _FanOut(self.events)
        self.gates = {u: Gate("radio", [u]) for u in uav_ids}
        self.strangers = Gate("radio", [])
        self.sub = bus.subscribe(keys.all_of(run_id, "radio"), 1 << 16, Overflow.DROP_NEWEST, fan, self._admit)

    def _admit(self, key: str, payload: bytes) -> bool:
        """On Zenoh's thread: the gate of the key's name decides."""
        return self.gates.get(keys.last_segment(key), self.strangers)(key, payload)

    def join(self, uav_id: str, notify: asyncio.Event, bad: BadInput) -> _Feed:
        self.events.append(notify)
        for u, gate in [*self.gates.items(), ("", self.strangers)]:
            if u != uav_id:  # each hosted agent counts what its peers' gates refuse, as if alone
                bad.watch(gate)
        feed = self.feeds[uav_id] = _Feed(self)
        return feed

    def pump(self) -> None:
        if not len(self.sub):  # every hosted agent pumps, often: mostly nothing has come
            return
        for sample in self.sub.drain():
            sender = keys.last_segment(sample.key)
            for uav_id, feed in self.feeds.items():
                if uav_id != sender:
                    feed.items.append(sample)


class _Feed:
    """One hosted agent's share of the hub: drained like a subscription."""

    def __init__(self, hub: RadioHub) -> None:
        self.hub = hub
        self.items: list[Sample] = []

    def drain(self) -> list[Sample]:
        self.hub.pump()
        items, self.items = self.items, []
        return items


def _not_from(own_key: str, gate: Gate) -> Callable[[str, bytes], bool]:
    """An admission filter: nothing on ``own_key`` (an agent's own bundles come back), the rest as ``gate`` says."""
    return lambda key, payload: key != own_key and gate(key, payload)


class Agent:
    def __init__(
        self, sc: Scenario, uav_id: str, run_id: str, bus: Bus, mode: TimeMode, watch_launcher: bool,
        model: BeliefModel | None = None, shared: SharedDecodes | None = None, hub: RadioHub | None = None,
        digest: str | None = None,
    ) -> None:
        self.sc, self.id, self.run, self.bus, self.mode = sc, uav_id, run_id, bus, mode
        self.watch_launcher = watch_launcher
        self.brain = AgentBrain(sc, uav_id, model)
        self.radio = NetemRadio(netem_config(sc), sc.mission.dt_s)
        self.poses: dict[int, tuple[float, float]] = {}  # own position per step: netem's range test
        # per step, the (bundle, sent, size) heard before this UAV's own pose of that step
        self.unfiled: dict[int, list[tuple[RadioBundle, float, int]]] = {}
        self.bad = BadInput(shared=shared)
        self.notify = asyncio.Event()
        self.stop = asyncio.Event()
        self.held: dict[str, int] = {}  # peer -> newest step of its bundles received
        self._awaited: tuple[int, str | None] = (-1, None)  # (observation's step, a peer whose bundle it lacked)
        self.greeted: set[str] = set()  # peers heard on their radio keys (a greeting or a bundle)
        self.latency = LatencyTally()  # realtime: a bundle's put to its arrival in this process (netem.latency)
        self.waits = LatencyTally()  # realtime: its arrival to this agent's taking it (the event loop's queue)
        self.busy_s = 0.0  # time spent stepping (brain, encode, publish), for the runtime counters
        self.bundles_put = 0  # radio bundles of its steps put on the bus (against what its peers' netem heard)
        self.greetings_answered = 0  # greetings of peers not alive answered while stepping (_answer)
        self.obs_taken: bytes | None = None  # the last observation taken, as received (a repeat is the same bytes)
        self.cmd_put: bytes | None = None  # the command of its last step, as put (a repeat is answered with it)
        self.obs_repeats = 0  # repeats of an observation answered
        self._backs = 0  # returns from being cut off seen (presence.backs)
        self.step = -1
        self.last_seq: int | None = None  # the number of its last record
        self.token: Token | None = None  # declared once every peer has been heard (_greet)
        self.prepared = -1  # the step whose delivered bundles the brain heard ahead (_prepare)
        self.prepared_n = 0  # steps prepared ahead
        self.stepped_q: np.ndarray | None = None  # the map at the end of the last step, when prepared past it
        self.stop_step: int | None = None  # the world's last step + 1, when it ends the run
        n = self.notify
        gate, mine = self.bad.gate, self._gate_step  # admission before queuing: a flood cannot push out the real ones
        self.obs_sub = bus.subscribe(keys.obs(run_id, uav_id), QUEUE, Overflow.DROP_NEWEST, n, gate("obs", [uav_id], mine))
        # one subscription to every radio key (one Zenoh callback thread, not one per peer: at 64 UAVs the
        # threads' wake-ups cost more than the bundles); its own bundles are dropped before anything else
        peers = [u.id for u in sc.uavs if u.id != uav_id]
        self.radio_sub: Subscription | _Feed = hub.join(uav_id, n, self.bad) if hub is not None else bus.subscribe(
            keys.all_of(run_id, "radio"), 1 << 16, Overflow.DROP_NEWEST, n,
            _not_from(keys.radio(run_id, uav_id), gate("radio", peers, mine)))
        self.ctl_sub = bus.subscribe(keys.ctl(run_id), 64, Overflow.DROP_OLDEST, n)
        self.members = Membership(bus.watch_alive(keys.all_of(run_id, "alive"), n))
        self.check = RunCheck(bus, run_id, [uav_id], digest or scn.digest(sc), "world", n)
        self.facts = checks.RunFacts.of(sc)  # what a message must make sense of
        self.plan = FaultPlan(sc)  # the scheduled faults: no working ahead into a step this UAV sits out
        self._answered_at = -1.0  # when it last answered a peer's greeting (a restarted peer's)
        self.world_seen = False
        self.refused: str | None = None  # why this agent cannot join the run
        self.presence = Presence(self.members, uav_id, watch_launcher, n)  # when to stop; cut off and back

    # --- inbound -------------------------------------------------------------
    def _pump(self) -> None:
        """Move everything that has arrived into the agent's state."""
        self.members.update()
        for s in self.ctl_sub.drain():
            msg = self.bad.decode("ctl", s)
            if msg is not None and not self.bad.sane("ctl", checks.check_ctl, msg, self.facts):
                continue
            if msg is not None and msg.op == "stop":
                log.info("stop at step %d: %s", msg.step, msg.reason)
                self.stop_step = msg.step if msg.reason == "done" else None
                self.stop.set()
                if msg.reason.startswith(f"refused: {self.id} "):  # the world refused this very agent
                    self.refused = f"the world {msg.reason}"
        if not self.world_seen and "world" in self.members.alive:
            self.world_seen = True
            log.info("%s: the world of run %s is here", self.id, self.run)
        self._stop_if_left()
        now = time.time()
        for s in self.radio_sub.drain():
            got = self.bad.decode("radio", s, claimed=lambda m: m.uav if isinstance(m, Hello) else m[0].sender)
            if isinstance(got, Hello):
                self.greeted.add(got.uav)
                self._answer(got.uav, now)
                continue
            if got is None:
                continue
            bundle, sent_wall_s = got
            if not self._sane(bundle, s.payload):
                continue
            self.greeted.add(bundle.sender)
            if sent_wall_s > 0:
                arrived_s = s.arrived_s or now
                self.latency.add(max(0.0, arrived_s - sent_wall_s))
                self.waits.add(max(0.0, now - arrived_s))
            self.held[bundle.sender] = bundle.step
            self.unfiled.setdefault(bundle.step, []).append((bundle, sent_wall_s, wire.radio_size(len(s.payload), sent_wall_s)))
        self._file()

    def _stop_if_left(self) -> None:
        why = self.presence.why_stop(self.token is not None) if not self.stop.is_set() else None
        if why is not None:
            log.warning("%s: stopping", why)
            self.stop.set()
        if self.presence.backs > self._backs:  # back from being cut off: its last command may have been put
            self._backs = self.presence.backs  # while its session was down (a freeze between its two puts)
            self._put_cmd_again()

    def _put_cmd_again(self) -> None:
        """Its last command once more: the answer to the world's repeat of an
        observation, or after a cut (swarm.drivers.runtime.repeats)."""
        if self.cmd_put is not None:
            self.bus.put(keys.cmd(self.run, self.id), self.cmd_put)

    def _gate_step(self) -> int:
        """This agent's step, for its gates on Zenoh's thread (an int read is
        atomic); -1 while cut off or rejoining: the run has gone on without it."""
        return -1 if self.presence.away else self.step

    def _answer(self, peer: str, now: float) -> None:
        """A peer greets while this agent steps: a restarted peer, which declares
        itself alive only once it has heard everyone. Answered at most every
        ``GREET_EVERY_S``, and only while that peer is not alive: an answer is
        a greeting too, and answering the answers of peers already in the run
        kept every agent greeting every ``GREET_EVERY_S`` for the whole run
        (at 64 UAVs over Zenoh, half the swarm's CPU)."""
        if self.step >= 0 and peer not in self.members.alive and now - self._answered_at >= GREET_EVERY_S:
            self._answered_at = now
            self.greetings_answered += 1
            self.bus.put(keys.radio(self.run, self.id), wire.encode_hello(Hello(self.id)))

    def _now_step(self) -> int:
        """The step a message's step is checked against: this agent's, or before
        its first step or while it rejoins (it may be joining a run at any step) the mission's end."""
        return self.step if self.step >= 0 and not self.presence.away else self.facts.steps

    def _sane(self, bundle: RadioBundle, payload: bytes) -> bool:
        """A bundle this run can have sent, newer than its sender's last (a
        peer sends one bundle a step, in order: an older or equal step is a
        replay or a duplicate). Hosted agents check its body once between
        them (``SharedDecodes.check_bundle``), each its head against its own step."""
        shared, now = self.bad.shared, self._now_step()
        if shared is None:
            ok = self.bad.sane("radio", checks.check_bundle, bundle, self.facts, now)
        else:
            ok = self.bad.sane("radio", shared.check_bundle, payload, bundle, self.facts, now)
        if not ok:
            return False
        last = self.held.get(bundle.sender, -1)
        if bundle.step <= last:
            self.bad.drop("radio", "replayed", f"{bundle.sender} step {bundle.step} after step {last}")
            return False
        return True

    def _file(self) -> None:
        """Hand heard bundles to netem once this UAV's own position at their
        step is known, step by step (each sender's bundles in their order).
        Those waiting are looked at a step at a time, not a bundle at a
        time: a realtime agent behind its peers holds a few steps of them,
        and looking at each on every pump made it fall further behind."""
        wall = self.mode == "realtime"
        for step in sorted(self.unfiled):
            xy = self.poses.get(step)
            if xy is None and (self.step < 0 or step > self.step):  # its step is still to come here
                continue
            for bundle, sent_wall_s, size in self.unfiled.pop(step):
                if xy is not None:  # (else not for this UAV: it was not in the world at that step; it joined, or froze)
                    self.radio.send(step, bundle, {self.id: xy}, sent_wall_s if wall else None, size)

    def _take_obs(self) -> ObsMessage | None:
        """The observation to step on now, if any: none while cut off. What
        it puts then is lost, and a record whose command the world never
        hears of is one the world cannot check (the command put as a thaw
        ends the step it froze in is lost too: it is put again once back,
        before any later one, since the world takes a UAV's commands in
        their steps' order)."""
        return None if self.presence.cut_off else self._next_obs()

    def _next_obs(self) -> ObsMessage | None:
        """The next observation to step on: the first sane one queued, in
        realtime too (stepping on the newest was tried twice: see the README)."""
        while (s := self.obs_sub.get_nowait()) is not None:
            if s.payload == self.obs_taken and self.cmd_put is not None:  # the world's repeat: its command again
                self._put_cmd_again()
                self.obs_repeats += 1
                continue
            msg = self.bad.decode("obs", s, claimed=lambda m: m.uav)
            if msg is None:
                continue
            if msg.step <= self.step:
                self.bad.drop("obs", "stale", f"step {msg.step} after {self.step}")
                continue
            if not self.bad.sane("obs", checks.check_obs, msg, self.facts, self._now_step()):
                continue
            self.obs_taken = s.payload
            return msg
        return None

    def _note_position(self, obs: ObsMessage) -> None:
        """This UAV's position at ``obs``'s step (netem's range test of the bundles heard of that step)."""
        self.poses[obs.step] = (obs.pose.x_m, obs.pose.y_m)
        self.poses.pop(obs.step - POSE_MEMORY, None)

    def _ready_to_step(self, obs: ObsMessage) -> bool:
        self._pump()
        return self._peers_ready(obs) or self.stop.is_set()

    def _peers_ready(self, obs: ObsMessage) -> bool:
        """Lockstep: every bundle sent at this agent's last step by the UAVs that
        stepped then (``obs.live``) is in: what the radio delivers at
        ``obs.step`` is complete. An agent without a last step (its first, or
        after a restart) was sent nothing."""
        if self.mode == "realtime" or self.step < 0:
            return True
        awaited = self._awaited
        if awaited[0] == obs.step and self._lacks(awaited[1]):  # the peer found lacking last time still is
            return False  # (the loop wakes for every burst of bundles: one look, not one per peer, each time)
        lacking = next((p for p in obs.live if p != self.id and self._lacks(p)), None)
        self._awaited = (obs.step, lacking)
        return lacking is None

    def _lacks(self, peer: str | None) -> bool:
        """Whether ``peer``'s bundle of this agent's step is still due (it is alive and has not sent it)."""
        return peer is not None and self.held.get(peer, -1) < self.step and peer not in self.members.dead

    # --- the loop --------------------------------------------------------------
    async def serve(self) -> None:
        greeter = asyncio.create_task(self._greet())
        try:
            while not self.stop.is_set():
                obs = await self._await_obs()
                if obs is None:
                    break
                await self._await_peers(obs)
                if self.stop.is_set():
                    break
                self._step(obs)
            await self._hear_last_bundles()
        finally:
            greeter.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await greeter
            if self.token is not None:  # it was in the run: a refused or never-alive agent speaks for nobody
                self._send_final()
                await self._linger()
                self.token.undeclare()
            self.check.close()

    async def _linger(self) -> None:
        """Keep the session open until the world is gone (it leaves once it
        holds every final map and has written the run folder), at most
        ``FINAL_LINGER_S``: a session closed at once may drop the final
        message still queued in it (seen with 64 processes on 2 cores)."""
        def world_gone() -> bool:
            self.members.update()
            return "world" in self.members.dead

        if not self.world_seen:  # no world to take the final map
            return

        try:
            await wait_for(self.notify, world_gone, FINAL_LINGER_S, lambda: "the world to leave")
        except RuntimeFailure:
            log.info("the world is still there %.0f s after the final map: leaving", FINAL_LINGER_S)

    async def _await_peers(self, obs: ObsMessage) -> None:
        """Until every live peer's bundle of the step before ``obs``'s is in (lockstep)."""
        what = lambda: f"the bundles of step {self.step} from {self._missing(obs)}"  # noqa: E731
        await wait_for(self.notify, lambda: self._ready_to_step(obs), STEP_TIMEOUT_S, what)

    async def _greet(self) -> None:
        """Greet on the own radio key until the first observation; declare the
        liveliness token once every peer has been heard (the module's docstring)."""
        hello = wire.encode_hello(Hello(self.id))
        peers = {u.id for u in self.sc.uavs} - {self.id}
        every_s = GREET_EVERY_S
        while self.step < 0 and not self.stop.is_set():
            self.bus.put(keys.radio(self.run, self.id), hello)
            self._pump()
            if self.token is None and self.id in self.members.alive:  # another process speaks as this UAV
                self.refused = f"{self.id} of run {self.run} is alive already (another process with --id {self.id})"
                self.notify.set()
                return
            if self.token is None and peers <= self.greeted | self.members.dead:
                self.token = self.bus.declare_token(keys.alive(self.run, self.id))
                log.info("heard every peer: alive")
            await asyncio.sleep(every_s)
            # backing off: a swarm of n greeting every 50 ms puts n * n greetings a second through the
            # router, which at 64 UAVs on 2 cores took longer to get through than the processes to start
            every_s = min(GREET_MAX_S, every_s * GREET_BACKOFF)

    async def _hear_last_bundles(self) -> None:
        """At the end of a run, the peers' bundles of the last step still
        reach netem's counters (in process they are decided when sent), or
        for at most ``LAST_BUNDLES_TIMEOUT_S`` (realtime: a peer behind may
        never send that step's), and every bundle heard is placed (realtime:
        by the positions of the observations queued or still arriving, which
        an agent behind did not step on; seen: 399 bundles never placed in a
        run of 64 hosted agents, their observations late behind the stop)."""
        last = self.stop_step - 1 if self.stop_step is not None else -1
        if last < 0 or self.step < 0:
            return

        def heard() -> bool:
            while self.mode == "realtime" and (obs := self._next_obs()) is not None:  # queued or still arriving,
                self._note_position(obs)  # never stepped on: their positions place the bundles of their steps
            self._pump()
            peers = [u.id for u in self.sc.uavs if u.id != self.id]
            placed = self.mode != "realtime" or not self.unfiled
            return placed and all(self.held.get(p, -1) >= last or p in self.members.dead for p in peers)

        try:
            await wait_for(self.notify, heard, LAST_BUNDLES_TIMEOUT_S, lambda: f"the bundles of step {last}")
        except RuntimeFailure as e:  # (realtime: a peer behind at the end, not a fault)
            log.log(logging.WARNING if self.mode == "lockstep" else logging.INFO, "%s", e)

    async def _await_obs(self) -> ObsMessage | None:
        box: list[ObsMessage | None] = [None]

        def ready() -> bool:
            self._pump()
            if self.step < 0:
                self.check.check({"world"})
                if self.refused:
                    raise Refused(self.refused)
                if self.token is None:  # not alive in the run yet: no observation is for this process
                    return self.stop.is_set()
                if not len(self.obs_sub):  # (a sample wakes it)
                    return self.stop.is_set()
                if not self._world_listening():  # its command would reach nobody yet: the observation waits,
                    asyncio.get_running_loop().call_later(LISTEN_POLL_S, self.notify.set)  # looked at again soon
                    return self.stop.is_set()
            box[0] = box[0] or self._take_obs()
            if box[0] is None:
                self._prepare()
            return box[0] is not None or self.stop.is_set()

        first = self.step < 0
        timeout = STARTUP_TIMEOUT_S if first else STEP_TIMEOUT_S
        hint = asyncio.get_running_loop().call_later(HINT_AFTER_S, self._hint) if first else None
        what = lambda: "the world's subscription to its commands" if first and len(self.obs_sub) and \
            not self._world_listening() else f"the observation of step {self.step + 1}"  # noqa: E731
        try:
            try:
                await wait_for(self.notify, ready, timeout, what)
            except RuntimeFailure:
                if not self.presence.away:
                    raise
                # cut off (bounded by its grace) or back and waiting for the world's next step: once more
                await wait_for(self.notify, ready, CUT_OFF_GRACE_S + timeout, lambda: "the observation to rejoin at")
        finally:
            if hint is not None:
                hint.cancel()
        return box[0]

    def _world_listening(self) -> bool:
        """Whether the world is alive and its subscription to this agent's
        commands has reached this session (before the first step)."""
        return "world" in self.members.alive and self.bus.has_subscriber(keys.cmd(self.run, self.id))

    def _hint(self) -> None:
        if "world" not in self.members.alive:
            log.warning("%s: %s", self.id, self.check.hint("the world"))

    def _prepare(self) -> None:
        """Lockstep, while the world settles step k: once every peer's bundle
        of k is in (each peer's bundles arrive in order), what the radio
        delivers at k + 1 is known, so the brain hears it and folds it in now
        (:meth:`AgentBrain.prepare`), off the step's critical path. Anything
        delivered later is heard at the step as usual. Not done when a peer
        is missing (it may be dead: then the step waits as usual)."""
        k = self.step
        if self.mode != "lockstep" or k < 0 or self.prepared > k or self.plan.away(self.id, k + 1):
            return
        if len(self.held) < len(self.sc.uavs) - 1 or min(self.held.values()) < k:  # (held: peers only)
            return
        self.prepared = k + 1
        self.prepared_n += 1
        t0 = time.perf_counter()
        self.stepped_q = self.brain.belief.q.copy()  # the map of step k, for the final message if k is the last
        self.brain.prepare(k + 1, self.radio.deliver(k + 1, self.id))
        self.busy_s += time.perf_counter() - t0

    def _missing(self, obs: ObsMessage) -> list[str]:
        return [p for p in obs.live if p != self.id and self.held.get(p, -1) < self.step]

    def _step(self, obs: ObsMessage) -> None:
        t0 = time.perf_counter()
        k = obs.step
        self._note_position(obs)
        self._file()
        inbox = self.radio.deliver(k, self.id, time.time() if self.mode == "realtime" else None)
        # its records are numbered on: the world's number only for the first (after a (re)start)
        seq = self.last_seq + 1 if self.last_seq is not None else (obs.seq if obs.seq is not None else k)
        if self.last_seq is None and seq:
            log.info("%s: its records numbered from %d at step %d", self.id, seq, k)
        self.last_seq = seq
        cmd, bundle = self.brain.step(k, obs.pose, obs.gimbal, obs.detections, inbox, seq)
        radio = wire.encode_radio(bundle, time.time() if self.mode == "realtime" else 0.0)  # lockstep: sizes as in process
        with_map = k % self.sc.metrics.every_steps == 0
        report = report_of(
            self.id, k, self.brain.mode, self.brain.confirmed_tracks(), self.brain.belief.q, len(radio), with_map,
            wire.radio_parts(bundle) if with_map else None, seq=seq,
        )
        # lockstep: the command first (the world waits for it, the peers only at the next step); realtime: the
        # bundle first, so a record the world has the command of has left this process (a kill may come any time)
        self.cmd_put = wire.encode_cmd(CmdMessage(cmd, report))
        puts = [(keys.cmd(self.run, self.id), self.cmd_put), (keys.radio(self.run, self.id), radio)]
        for key, payload in puts if self.mode == "lockstep" else puts[::-1]:
            self.bus.put(key, payload)
        self.bundles_put += 1
        self.step = k
        self.presence.stepped()
        self.busy_s += time.perf_counter() - t0

    def _held(self) -> dict[str, list[tuple[int, int]]] | None:
        """Realtime, ``replay``: fold in what was heard since the last step, and
        say which records it got (the world checks its map against them)."""
        fusion = self.brain.fusion
        if self.mode != "realtime" or not isinstance(fusion, Replay) or self.step < 0:
            return None
        fusion.fold_to(self.step)
        return fusion.got()

    def _send_final(self) -> None:
        stats: dict[str, float] = {
            "radio_latency_n": float(len(self.latency)), "busy_s": self.busy_s, "prepared_steps": float(self.prepared_n),
            "max_rss_mib": max_rss_mib(), "bundles_put": float(self.bundles_put),
            "greetings_answered": float(self.greetings_answered), "obs_repeats": float(self.obs_repeats),
            "bundles_unfiled": float(sum(len(v) for v in self.unfiled.values())),  # heard, never placed by netem
        }
        for name, tally in (("radio_latency", self.latency), ("radio_wait", self.waits)):
            if len(tally):
                at = tally.quantiles({"p50": 0.5, "p99": 0.99})
                stats.update({f"{name}_p50_ms": 1e3 * (at["p50"] or 0.0), f"{name}_p99_ms": 1e3 * (at["p99"] or 0.0)})
        held = self._held()
        comm = counters_to_wire(self.radio.counters)
        q = self.stepped_q if self.prepared > self.step and self.stepped_q is not None else self.brain.belief.q
        msg = FinalMessage(self.id, max(self.step, 0), q, dict(self.bad.counts), stats, comm, held)
        self.bus.put(keys.final(self.run, self.id), wire.encode_final(msg))


async def run_agents(
    sc: Scenario, uav_ids: Sequence[str], run_id: str, bus: Bus, mode: TimeMode, watch_launcher: bool
) -> int:
    """Serve one agent, or several hosted in this process (each its own
    asyncio task, brain, netem, liveliness token, keys and subscriptions, as
    if alone; they share the bus, the belief model's memos and the decoding
    of radio payloads, none of which reaches a bit of the results), until
    the run stops; 0 when every one stopped cleanly."""
    hosted = len(uav_ids) > 1
    model = BeliefModel.from_scenario(sc) if hosted else None
    shared = SharedDecodes() if hosted else None
    hub = RadioHub(bus, run_id, [u.id for u in sc.uavs]) if hosted else None
    digest = scn.digest(sc)
    agents = [Agent(sc, u, run_id, bus, mode, watch_launcher, model, shared, hub, digest) for u in uav_ids]
    stop = asyncio.Event()
    install_stop_signals(stop)
    relay = asyncio.create_task(_relay_stop(stop, agents))
    try:
        codes = await asyncio.gather(*(_serve(a) for a in agents))
    finally:
        relay.cancel()
        await asyncio.sleep(0.05)  # let the final messages leave before the session closes
    return max(codes)


async def _relay_stop(stop: asyncio.Event, agents: list[Agent]) -> None:
    """A stop signal stops every hosted agent, and wakes it: one waiting for a
    message (at start-up, for the world) sees the stop at once."""
    await stop.wait()
    for agent in agents:
        agent.stop.set()
        agent.notify.set()


async def _serve(agent: Agent) -> int:
    try:
        await agent.serve()
    except Refused as e:
        log.error("%s refuses to join: %s", agent.id, e)
        return 2
    except RuntimeFailure as e:
        log.error("%s: %s", agent.id, e)
        return 1
    log.info("%s stopped after step %d", agent.id, agent.step)
    return 0
