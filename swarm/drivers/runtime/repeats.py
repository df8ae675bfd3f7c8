"""Lockstep's repeats: a UAV's first observation since it came alive put
again while its command does not come, and the copies of commands they ask for.

Through linked routers, a put made while the routes between them still
form can reach nobody, although the sender's router knew the subscription
(seen: the world's first observations lost, the run stuck at step 0). So
the world puts a joining UAV's observation again (``WorldProcess._await_cmds``),
and the agent answers a repeat with its command again. As many copies of a
command taken as repeats were put, and one more (an agent back from a cut
puts its last command again: one put while its session was down is lost),
are no news; any more are duplicates, bad input like any other.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence


class Repeats:
    def __init__(self, uavs: Sequence[str]) -> None:
        self.joining = set(uavs)  # UAVs (re)joined whose first command has not come
        self.obs_put: dict[str, bytes] = {}  # UAV -> its observation of this step, as put
        self.asked: dict[str, int] = {}  # UAV -> repeats of this step's observation put to it
        self.cmd_got: dict[str, bytes] = {}  # UAV -> its last command taken, as received
        self.copies_free: dict[str, int] = {}  # UAV -> copies of that command still no news
        self.obs_repeats = 0  # observations put again
        self.cmd_copies = 0  # copies of commands dropped as no news

    def new_step(self) -> None:
        self.obs_put, self.asked = {}, {}

    def put(self, uid: str, payload: bytes) -> None:
        """This step's observation of ``uid``, as put."""
        self.obs_put[uid] = payload

    def joined(self, uid: str) -> None:
        self.joining.add(uid)

    def due(self, lacking: Iterable[str]) -> list[tuple[str, bytes]]:
        """The observations to put again: those of the joining UAVs among ``lacking``."""
        out = [(u, self.obs_put[u]) for u in lacking if u in self.joining and u in self.obs_put]
        for u, _ in out:
            self.asked[u] = self.asked.get(u, 0) + 1
        self.obs_repeats += len(out)
        return out

    def is_copy(self, uid: str, payload: bytes) -> bool:
        """Whether a command received is a copy of the one taken that is no news (counted)."""
        if self.copies_free.get(uid, 0) > 0 and payload == self.cmd_got.get(uid):
            self.copies_free[uid] -= 1
            self.cmd_copies += 1
            return True
        return False

    def took(self, uid: str, payload: bytes) -> None:
        """``uid``'s command was taken: copies of it are no news as many times as it was asked for, and one."""
        self.cmd_got[uid] = payload
        self.copies_free[uid] = 1 + self.asked.get(uid, 0)
        self.joining.discard(uid)
