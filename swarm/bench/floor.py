"""The messaging floor of the lockstep over Zenoh: its message pattern with
no work, for ``swarm bench`` (``zenoh_floor_s``).

A world process and one process per UAV, each a fresh interpreter on the
project's own :class:`~swarm.bus.zenoh_bus.ZenohBus`, laid out as ``swarm run``
lays them out (the world is the run's Zenoh router, the agents its clients),
exchange what the lockstep exchanges each step and nothing else: the world
puts each agent's observation and waits for every agent's command; an agent,
on its observation of step k, once it holds every peer's radio bundle of
k - 1 (as the lockstep agent waits), puts its command, then its bundle. At
start-up the agents greet each other as the runtime's do (a bundle of step
-1 every 50 ms until the first observation; alive once every peer is heard),
so no bundle of step 0 is put before the peers' subscriptions reach it.
Payloads have the sizes of the default mission's (observation 200 B,
command 64 B, bundle 128 B). The world times its steps alone (start-up
excluded, as in ``zenoh_vs_inproc_wall_ratio``) and prints the seconds.

So ``zenoh_floor_s`` over the in-process mission's wall time is the least
``zenoh_vs_inproc_wall_ratio`` that any work on the agents and the world
could reach on this machine, with these processes on this bus.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import struct
import sys
import time

from swarm.bus.base import Overflow, Subscription
from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.drivers.runtime.common import CONNECT_TIMEOUT_MS, Membership, wait_for
from swarm.protocol import keys

OBS_B, CMD_B, RADIO_B = 200, 64, 128
START_TIMEOUT_S = 60.0


def _payload(step: int, size: int) -> bytes:
    return struct.pack("<i", step) + bytes(size - 4)


def _step_of(payload: bytes) -> int:
    return int(struct.unpack_from("<i", payload)[0])


HELLO = -1  # the step a greeting carries (the start-up handshake of swarm.drivers.runtime.agent_proc)
GREET_EVERY_S = 0.05


class _Peers:
    """What an agent has heard of its peers: greetings, and the newest bundle of each."""

    def __init__(self, bus: ZenohBus, run: str, uav: str, uavs: list[str], notify: asyncio.Event) -> None:
        self.subs = [bus.subscribe(keys.radio(run, u), 1 << 16, Overflow.DROP_NEWEST, notify) for u in uavs if u != uav]
        self.heard = {u: HELLO - 1 for u in uavs if u != uav}  # peer -> newest step heard (HELLO: greeted)

    def pump(self) -> None:
        for s in (s for sub in self.subs for s in sub.drain()):
            peer = keys.last_segment(s.key)
            self.heard[peer] = max(self.heard[peer], _step_of(s.payload))

    def all_at(self, step: int) -> bool:
        self.pump()
        return all(h >= step for h in self.heard.values())


async def _greet(bus: ZenohBus, run: str, uav: str, peers: _Peers, first_obs: asyncio.Event) -> None:
    """As the runtime's agents: greet until the first observation, alive once every peer is heard."""
    declared = False
    while not first_obs.is_set():
        bus.put(keys.radio(run, uav), _payload(HELLO, RADIO_B))
        if not declared and peers.all_at(HELLO):
            bus.declare_token(keys.alive(run, uav))
            declared = True
        await asyncio.sleep(GREET_EVERY_S)


async def _agent(bus: ZenohBus, run: str, uav: str, uavs: list[str], steps: int) -> None:
    notify, first_obs = asyncio.Event(), asyncio.Event()
    obs = bus.subscribe(keys.obs(run, uav), 64, Overflow.DROP_NEWEST, notify)
    peers = _Peers(bus, run, uav, uavs, notify)
    async with asyncio.TaskGroup() as tasks:
        tasks.create_task(_greet(bus, run, uav, peers, first_obs))
        step = -1
        while step < steps - 1:
            step = _step_of((await obs.get(START_TIMEOUT_S)).payload)
            first_obs.set()
            await _await_bundles(notify, peers, step - 1)  # as the lockstep agent: every peer's bundle of k - 1
            bus.put(keys.cmd(run, uav), _payload(step, CMD_B))
            bus.put(keys.radio(run, uav), _payload(step, RADIO_B))


async def _await_bundles(notify: asyncio.Event, peers: _Peers, step: int) -> None:
    await wait_for(notify, lambda: peers.all_at(step), START_TIMEOUT_S, lambda: f"the bundles of step {step}")


async def _world(bus: ZenohBus, run: str, uavs: list[str], steps: int) -> float:
    notify = asyncio.Event()
    members = Membership(bus.watch_alive(keys.all_of(run, "alive"), notify))
    cmds = bus.subscribe(keys.all_of(run, "cmd"), 4096, Overflow.DROP_NEWEST, notify)

    def everyone_here() -> bool:
        members.update()
        return members.alive >= set(uavs)

    await wait_for(notify, everyone_here, START_TIMEOUT_S, lambda: f"{sorted(set(uavs) - members.alive)} to come alive")
    t0 = time.perf_counter()
    for k in range(steps):
        for uav in uavs:
            bus.put(keys.obs(run, uav), _payload(k, OBS_B))
        await _await_commands(notify, cmds, len(uavs), k)
    return time.perf_counter() - t0


async def _await_commands(notify: asyncio.Event, cmds: Subscription, n: int, step: int) -> None:
    got: set[str] = set()

    def all_in() -> bool:
        got.update(keys.last_segment(s.key) for s in cmds.drain() if _step_of(s.payload) == step)
        return len(got) == n

    await wait_for(notify, all_in, START_TIMEOUT_S, lambda: f"the commands of step {step}")


async def _child(args: argparse.Namespace) -> None:
    if args.role == "world":
        conf = make_config("router", listen=[args.connect])
    else:
        listen = ["tcp/127.0.0.1:0"] if args.zenoh_mode == "peer" else []
        conf = make_config(args.zenoh_mode, [args.connect], listen, connect_timeout_ms=CONNECT_TIMEOUT_MS)
    bus = await ZenohBus.open_async(conf)
    try:
        if args.role == "world":
            print(json.dumps({"floor_s": await _world(bus, args.run, args.uavs.split(","), args.steps)}))
        else:
            await _agent(bus, args.run, args.id, args.uavs.split(","), args.steps)
    finally:
        await bus.aclose()


async def measure(uavs: list[str], steps: int, zenoh_mode: str = "client") -> float:
    """The floor's wall time (s) for ``steps`` steps of ``uavs``: the world
    and the agents as fresh interpreters, the world the router, the agents
    its clients (as ``swarm run`` starts them) or peers (their bundles then
    go to each other directly, the world only introducing them)."""
    from swarm.drivers.runtime.launcher import free_port, reap

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = f"f{time.time_ns()}"
    common = ["--connect", endpoint, "--run", run, "--steps", str(steps), "--uavs", ",".join(uavs), "--zenoh-mode", zenoh_mode]
    procs: dict[str, asyncio.subprocess.Process] = {}
    try:
        roles = [("world", ["world"])] + [(u, ["agent", "--id", u]) for u in uavs]
        for name, extra in roles:
            procs[name] = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "swarm.bench.floor", *extra, *common,
                stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.PIPE, start_new_session=True,
            )
        out, _ = await asyncio.wait_for(procs["world"].communicate(), 600)
        if procs["world"].returncode != 0:
            raise RuntimeError(f"the floor's world exited with status {procs['world'].returncode}")
        return float(json.loads(out.decode().strip().splitlines()[-1])["floor_s"])
    finally:
        await reap(procs, 5.0)


def main() -> None:
    p = argparse.ArgumentParser(prog="python -m swarm.bench.floor")
    p.add_argument("role", choices=["world", "agent"])
    p.add_argument("--connect", required=True, help="the world's endpoint (the world listens on it)")
    p.add_argument("--run", required=True)
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--id", default="")
    p.add_argument("--uavs", default="")
    p.add_argument("--zenoh-mode", choices=["client", "peer"], default="client")
    asyncio.run(_child(p.parse_args()))


if __name__ == "__main__":
    main()
