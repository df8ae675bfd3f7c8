"""What an agent makes of the run's liveliness tokens: when to stop, and when
it was cut off and is back.

An agent stops when the world (once seen) or the launcher that started it
is gone: its token has been gone for ``GONE_CONFIRM_S`` while the agent's
own is there. A world that dies thus takes its agents down within about a
second.

Cut off (a process frozen past Zenoh's lease, a link down that long): the
router drops the agent's session, and with it every token the agent sees,
its own included, a moment before or after the world's and the launcher's.
That is a cut, not the end of the run: the agent waits up to
``CUT_OFF_GRACE_S`` for Zenoh to reconnect it (which declares its token
again, in milliseconds), and once its own, the world's and the launcher's
tokens are back it is *rejoining* until its next step: the world takes it
back at the next step it begins (it had declared it dead), and the agent's
gates and checks take the world's step, however far ahead, as a restarted
agent's do.
"""

from __future__ import annotations

import asyncio
import logging
import time

from swarm.drivers.runtime.common import Membership

log = logging.getLogger(__name__)
LAUNCHER = "launcher"
WORLD = "world"
CUT_OFF_GRACE_S = 60.0  # a session the router dropped: this long (monotonic clock) to be back in the run
GONE_CONFIRM_S = 1.0  # the world's or launcher's token gone this long, and not the agent's own: they are gone


class Presence:
    def __init__(self, members: Membership, own: str, watch_launcher: bool, notify: asyncio.Event) -> None:
        self.members, self.own, self.watch_launcher, self.notify = members, own, watch_launcher, notify
        self.cut_since: float | None = None  # when the router dropped its session (its own token went)
        self.rejoining = False  # back from being cut off, until its next step
        self.gone_since: float | None = None  # when the world's or the launcher's token went
        self.departures = 0  # how often its own token went, as last seen (it may be back within one look)
        self.backs = 0  # how often it came back from being cut off

    @property
    def away(self) -> bool:
        """Cut off, or back and not yet stepped: the run has gone on without it."""
        return self.rejoining or self.cut_since is not None

    @property
    def cut_off(self) -> bool:
        """Its session dropped, and not back yet: what it puts now is lost."""
        return self.cut_since is not None

    def stepped(self) -> None:
        self.rejoining = False

    def why_stop(self, joined: bool) -> str | None:
        """After ``members.update()``: why the agent must stop now (None: it goes on);
        ``joined``: it has declared its own token."""
        cut, why = self._cut_off(joined)
        if why is not None:
            return why
        gone = [n for n, watched in ((LAUNCHER, self.watch_launcher), (WORLD, True)) if watched and n in self.members.dead]
        if not gone or cut:
            self.gone_since = None
            return None
        now = time.monotonic()
        if self.gone_since is None:
            self.gone_since = now
            self._look_again(GONE_CONFIRM_S)
        elif now - self.gone_since >= GONE_CONFIRM_S:
            return f"the {gone[0]} is gone"
        return None

    def _cut_off(self, joined: bool) -> tuple[bool, str | None]:
        """(cut off now, a reason to stop): from its own token going until its own,
        the world's and the launcher's are back, for at most ``CUT_OFF_GRACE_S``."""
        if not joined:
            return False, None
        now = time.monotonic()
        went = self.members.departures.get(self.own, 0) > self.departures
        self.departures = self.members.departures.get(self.own, 0)
        if self.cut_since is None and (went or self.own in self.members.dead):
            self.cut_since = now
            self._look_again(CUT_OFF_GRACE_S)
            log.warning("%s: its session was dropped (declared dead): waiting up to %.0f s to be back",
                        self.own, CUT_OFF_GRACE_S)
        if self.cut_since is None:
            return False, None
        if {self.own, WORLD} | ({LAUNCHER} if self.watch_launcher else set()) <= self.members.alive:
            log.warning("%s: back after %.1f s cut off: rejoining at the world's next step", self.own, now - self.cut_since)
            self.cut_since, self.rejoining = None, True
            self.backs += 1
            return False, None
        if now - self.cut_since >= CUT_OFF_GRACE_S:
            return False, f"not back in the run {CUT_OFF_GRACE_S:.0f} s after its session was dropped"
        return True, None

    def _look_again(self, after_s: float) -> None:
        """Wake whoever waits on ``notify`` after ``after_s``, to look again."""
        asyncio.get_running_loop().call_later(after_s, self.notify.set)
