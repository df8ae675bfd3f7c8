"""Pool workers that die with the sweep, however the sweep dies.

A spawned worker of ``ProcessPoolExecutor`` outlives its parent killed by
SIGKILL (or any signal it does not handle): it is re-parented and runs its
mission to the end, and then the next one it had taken. :func:`die_with_parent`,
the pool's initializer, ties each worker's life to the sweep's:

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker
  when the thread that started it ends. The local backend starts every
  worker from the thread that submits the jobs (no ``max_tasks_per_child``,
  so the pool never starts one from its manager thread), and that thread
  waits for the pool, so it outlives every worker;
- elsewhere, a daemon thread that polls ``os.getppid()`` every ``POLL_S``
  and ends the process once it changes.

Either way, a worker whose parent died before the initializer ran exits at
once. The resource tracker that multiprocessing starts beside the pool ends
by itself once the last worker holding its pipe is gone. A worker of a
``--runner zenoh`` sweep is the launcher of a swarm, which follows it: the
world watches the launcher (its token, and its process before the token is
there) and the fork server ends its agents once the launcher's pipe closes.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time

log = logging.getLogger(__name__)
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_S = 0.5  # the portable watch's period
ORPHAN_EXIT = 1  # a worker's exit status when its sweep is gone


def _set_pdeathsig(sig: int) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent ends; whether it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def watch_parent(parent_pid: int) -> None:
    """Poll the parent; end this process once it is gone (never returns before)."""
    while os.getppid() == parent_pid:
        time.sleep(POLL_S)
    _orphaned(parent_pid)


def _orphaned(parent_pid: int) -> None:
    log.warning("the sweep (pid %d) is gone: worker %d exits", parent_pid, os.getpid())
    os._exit(ORPHAN_EXIT)


def die_with_parent(parent_pid: int) -> None:
    """The pool's initializer: this worker ends when the process ``parent_pid``
    (the sweep, which started it) ends."""
    if not _set_pdeathsig(signal.SIGKILL):
        threading.Thread(target=watch_parent, args=(parent_pid,), name="watch-sweep", daemon=True).start()
    if os.getppid() != parent_pid:  # it died before the watch began
        _orphaned(parent_pid)
