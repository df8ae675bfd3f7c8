"""Emulated hosts on one machine: a Linux network namespace per host, all on one bridge.

:func:`hosts` makes, for the host names given, one namespace each (named
``sw<pid>-<k>-<i>``: the pid and a counter keep concurrent and nested LANs
apart) with ``lo`` up and an ``eth0`` at ``10.77.0.<i+1>/24`` (host ``i`` in
the order given; the subnet 10.77.0.0/24 is the helper's own, never routed
from the root namespace), plus a "switch" namespace ``sw<pid>-<k>-s`` whose
bridge ``br0`` joins every host's veth peer (``p<i>``). Nothing is created
in, or moved through, the root namespace. On exit, also on error, it ends
every process it started that still runs (SIGTERM, then SIGKILL after a
grace, by pid) and deletes every namespace it made (their veths and bridge
go with them). Needs root (or CAP_SYS_ADMIN and CAP_NET_ADMIN) and ``ip``
from iproute2; :func:`available` says whether they are there.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Iterator, Sequence

log = logging.getLogger(__name__)
SUBNET = "10.77.0"  # host i is SUBNET.(i+1)/PREFIX_LEN
PREFIX_LEN = 24
MAX_HOSTS = 250
_lans = itertools.count()


def _ip(*args: str) -> None:
    """Run ``ip ARGS``; raise with its stderr if it fails."""
    done = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip() or f'exit status {done.returncode}'}")


class Lan:
    """Hosts on one bridge: their namespaces, addresses, and the processes started in them."""

    def __init__(self, prefix: str, names: Sequence[str]) -> None:
        self.switch = f"{prefix}-s"
        self.namespaces = {name: f"{prefix}-{i}" for i, name in enumerate(names)}
        self.addresses = {name: f"{SUBNET}.{i + 1}" for i, name in enumerate(names)}
        self.procs: list[subprocess.Popen[bytes]] = []

    def namespace(self, name: str) -> str:
        """The network namespace of host ``name`` (for ``ip -n`` / ``ip netns exec``)."""
        return self.namespaces[name]

    def address(self, name: str) -> str:
        """Host ``name``'s IPv4 address on the LAN."""
        return self.addresses[name]

    def command(self, name: str, argv: Sequence[str]) -> list[str]:
        """The command line that runs ``argv`` on host ``name``."""
        return ["ip", "netns", "exec", self.namespaces[name], *argv]

    def popen(self, name: str, argv: Sequence[str], log_path: Path) -> subprocess.Popen[bytes]:
        """Start ``argv`` on host ``name`` (``ip netns exec`` execs it: the pid is the
        program's), stdout and stderr into ``log_path``, in a session of its own."""
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "wb") as out:
            proc = subprocess.Popen(self.command(name, argv), stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        log.info("%s: pid %d runs %s", name, proc.pid, " ".join(argv))
        return proc

    def run(self, name: str, argv: Sequence[str], timeout_s: float = 10.0) -> subprocess.CompletedProcess[str]:
        """Run ``argv`` on host ``name`` to its end; its output captured, its status not checked."""
        return subprocess.run(self.command(name, argv), capture_output=True, text=True, timeout=timeout_s, check=False)

    def stop(self, grace_s: float = 2.0) -> None:
        """End every process started here that still runs, and what it started in
        its session: SIGTERM to its process group (its pid: ``start_new_session``),
        then SIGKILL to what is left after ``grace_s``."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            running = [p for p in self.procs if _running(p)]
            for p in running:
                log.warning("ending pid %d (and its group) with %s", p.pid, sig.name)
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
            deadline = time.monotonic() + grace_s
            while running and time.monotonic() < deadline:
                time.sleep(0.02)
                running = [p for p in running if _running(p)]


def _running(p: subprocess.Popen[bytes]) -> bool:
    """Whether ``p``, or anything left in its process group, still runs (``p`` reaped once it ends)."""
    if p.poll() is None:
        return True
    try:
        os.killpg(p.pid, 0)
    except ProcessLookupError:
        return False
    return True


def _build(lan: Lan, made: list[str]) -> None:
    _ip("netns", "add", lan.switch)
    made.append(lan.switch)
    _ip("-n", lan.switch, "link", "set", "lo", "up")
    _ip("-n", lan.switch, "link", "add", "br0", "type", "bridge")  # no STP: ports forward at once
    _ip("-n", lan.switch, "link", "set", "br0", "up")
    for i, (name, ns) in enumerate(lan.namespaces.items()):
        _ip("netns", "add", ns)
        made.append(ns)
        _ip("-n", lan.switch, "link", "add", f"p{i}", "type", "veth", "peer", "name", "eth0", "netns", ns)
        _ip("-n", lan.switch, "link", "set", f"p{i}", "master", "br0", "up")
        _ip("-n", ns, "link", "set", "lo", "up")
        _ip("-n", ns, "addr", "add", f"{lan.address(name)}/{PREFIX_LEN}", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")


@contextlib.contextmanager
def hosts(names: Sequence[str], grace_s: float = 2.0) -> Iterator[Lan]:
    """One emulated host per name, on one LAN (see the module's docstring)."""
    if len(set(names)) != len(names) or not 0 < len(names) <= MAX_HOSTS:
        raise ValueError(f"expected 1 to {MAX_HOSTS} distinct host names, got {list(names)}")
    lan = Lan(f"sw{os.getpid()}-{next(_lans)}", names)
    made: list[str] = []
    try:
        _build(lan, made)
        log.info("hosts %s", ", ".join(f"{n} {lan.address(n)} (ns {lan.namespace(n)})" for n in names))
        yield lan
    finally:
        lan.stop(grace_s)
        for ns in reversed(made):
            try:
                _ip("netns", "delete", ns)
            except RuntimeError as e:
                log.error("cannot delete namespace %s: %s", ns, e)


def available() -> str | None:
    """None if network namespaces can be made here (one is made and deleted), else why not."""
    probe = f"sw{os.getpid()}-probe"
    try:
        _ip("netns", "add", probe)
    except (OSError, RuntimeError) as e:
        return f"cannot create a network namespace ({e}); it needs root and iproute2's ip"
    try:
        _ip("netns", "delete", probe)
    except RuntimeError as e:
        return f"created network namespace {probe} but cannot delete it: {e}"
    return None
