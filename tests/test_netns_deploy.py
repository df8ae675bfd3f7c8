"""One mission over emulated hosts: the router, the world and each UAV in a
network namespace of its own (tests/netns.py), started by hand as on real
hosts (``swarm router``, ``swarm world``, ``swarm agent``), talking over TCP
through a bridge. The run folder is the in-process run's, bit for bit."""

from __future__ import annotations

import contextlib
import json
import logging
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import netns
from test_runtime import _comparable, _timeline

from swarm.config import loader as scn
from swarm.config.ids import natural_sorted
from swarm.drivers.lockstep import run_inproc

log = logging.getLogger(__name__)
PORT = 7447
RUN_TIMEOUT_S = 120.0  # the world's whole life; an idle machine takes a few seconds
EXIT_TIMEOUT_S = 30.0  # the agents, once the world is gone
POLL_S = 0.05
MIN_BYTES = 10_000  # each way through each host's eth0: sessions, observations, commands, final maps


def _tails(logs: dict[str, Path], lines: int = 25) -> str:
    out = []
    for name, path in logs.items():
        text = path.read_text(errors="replace").splitlines()[-lines:] if path.exists() else ["(no log)"]
        out.append(f"--- {name} ({path}):\n" + "\n".join(text))
    return "\n".join(out)


@contextlib.contextmanager
def _log_tails_on_failure(logs: dict[str, Path]) -> Iterator[None]:
    """A failed assertion inside says what each process's log ends with."""
    try:
        yield
    except AssertionError as e:
        raise AssertionError(f"{e}\n{_tails(logs)}") from None


def _eth0_bytes(lan: netns.Lan, host: str) -> tuple[int, int]:
    """Bytes received and sent so far by ``host``'s LAN interface."""
    done = lan.run(host, ["ip", "-j", "-s", "link", "show", "dev", "eth0"])
    assert done.returncode == 0, done.stderr
    stats = json.loads(done.stdout)[0]["stats64"]
    return int(stats["rx"]["bytes"]), int(stats["tx"]["bytes"])


def _neighbours(lan: netns.Lan, host: str) -> set[str]:
    """The addresses ``host`` has resolved to a link-layer address (ARP): hosts it talked with over the LAN."""
    done = lan.run(host, ["ip", "-j", "-4", "neigh", "show", "dev", "eth0"])
    assert done.returncode == 0, done.stderr
    return {n["dst"] for n in json.loads(done.stdout) if "lladdr" in n}


def _root_addresses() -> str:
    """The root namespace's IPv4 addresses (read only)."""
    return subprocess.run(["ip", "-4", "-o", "addr", "show"], capture_output=True, text=True, check=True).stdout


def _wait(procs: dict[str, subprocess.Popen[bytes]], names: list[str], timeout_s: float, why: str) -> None:
    """Wait until the processes ``names`` have ended; fail at once if any other
    (or any of them) ends with an error meanwhile, or after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while any(procs[n].poll() is None for n in names):
        failed = {n: p.returncode for n, p in procs.items() if p.poll() not in (None, 0)}
        assert not failed, f"{why}: a process failed: {failed}"
        assert time.monotonic() < deadline, f"{why}: still running after {timeout_s} s: " + \
            ", ".join(n for n in names if procs[n].poll() is None)
        time.sleep(POLL_S)


def test_a_mission_over_emulated_hosts_gives_the_inproc_bits(tmp_path: Path) -> None:
    reason = netns.available()
    assert reason is None, f"this test runs the swarm over network namespaces (as root): {reason}"
    scenario = tmp_path / "scenario.toml"  # the default mission, 40 steps of 0.3 s
    scenario.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=12"])))
    sc = scn.load(str(scenario), [])
    uavs = natural_sorted(u.id for u in sc.uavs)
    out, logdir, run_id = tmp_path / "run", tmp_path / "logs", "netns"
    swarm = [sys.executable, "-m", "swarm.cli"]
    logs = {name: logdir / f"{name}.log" for name in ["router", "world", *uavs]}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    with _log_tails_on_failure(logs):
        with netns.hosts(["router", "world", *uavs]) as lan:
            endpoint = f"tcp/{lan.address('router')}:{PORT}"
            procs["router"] = lan.popen("router", [*swarm, "router", "--listen", endpoint], logs["router"])
            procs["world"] = lan.popen("world", [*swarm, "world", str(scenario), "--connect", endpoint,
                                                 "--run-id", run_id, "--out", str(out)], logs["world"])
            for u in uavs:
                procs[u] = lan.popen(u, [*swarm, "agent", str(scenario), "--id", u, "--connect", endpoint,
                                         "--run-id", run_id], logs[u])
            _wait(procs, ["world"], RUN_TIMEOUT_S, "the mission")
            _wait(procs, uavs, EXIT_TIMEOUT_S, "the agents' exit")
            # separate hosts: the router heard each of them on the LAN, whose addresses are in no namespace
            # but theirs, and every host's traffic crossed its own interface (on loopback none would)
            clients = ["world", *uavs]
            assert _neighbours(lan, "router") >= {lan.address(h) for h in clients}, _neighbours(lan, "router")
            assert f" {netns.SUBNET}." not in _root_addresses(), _root_addresses()
            traffic = {h: _eth0_bytes(lan, h) for h in clients}
            log.info("bytes received and sent on each host's eth0: %s", traffic)
            assert all(rx >= MIN_BYTES and tx >= MIN_BYTES for rx, tx in traffic.values()), traffic
            procs["router"].terminate()
            _wait(procs, ["router"], EXIT_TIMEOUT_S, "the router's exit")
            codes = {n: p.returncode for n, p in procs.items()}
            assert codes == dict.fromkeys(codes, 0), codes

        summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
        ref = run_inproc(sc)
        assert summary["runner"] == "zenoh" and summary["steps"] == sc.mission.steps == 40
        assert _comparable(summary) == _comparable(json.loads(json.dumps(ref.summary())))
        got = _timeline(out)
        assert len(got) == len(ref.recorder.rows)
        for mine, theirs in zip(got, json.loads(json.dumps(ref.recorder.rows))):
            assert mine == theirs, f"step {mine['step']} differs"
        assert summary["bad_input"] == {} and summary["died"] == []
        assert set(summary["runtime"]["agent_busy_s"]) == set(uavs)  # every final map came over the LAN


def _deploy(*args: str) -> None:
    done = subprocess.run([sys.executable, "-m", "swarm.cli", "deploy", *args], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_a_secured_mission_over_two_linked_routers_gives_the_inproc_bits(tmp_path: Path) -> None:
    """deploy/README.md's layouts (b) and (c): a router per host, linked, with
    the kit's mutual TLS and access-control list; the world on router-a, the
    UAVs on router-b. An intruder host holding uav-2's certificate puts
    uav-1's radio and a stop: the run gives the in-process bits."""
    reason = netns.available()
    assert reason is None, f"this test runs the swarm over network namespaces (as root): {reason}"
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(scn.to_toml(scn.load(None, ["mission.duration_s=30", "network.profile=lossy"])))
    sc = scn.load(str(scenario), [])
    uavs = natural_sorted(u.id for u in sc.uavs)
    out, logdir, run_id, kit = tmp_path / "run", tmp_path / "logs", "netns-secure", tmp_path / "kit"
    swarm = [sys.executable, "-m", "swarm.cli"]
    names = ["router-a", "router-b", "world", *uavs, "intruder"]
    logs = {name: logdir / f"{name}.log" for name in names}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    with _log_tails_on_failure(logs), netns.hosts(names) as lan:
        a, b = (f"tls/{lan.address(r)}:{PORT}" for r in ("router-a", "router-b"))
        hosts = [arg for r in ("router-a", "router-b") for arg in ("--host", lan.address(r))]
        _deploy("certs", str(kit), "--scenario", str(scenario), "--routers", "router-a,router-b", *hosts, "--router", b)
        _deploy("acl", str(kit), "--scenario", str(scenario), "--routers", "router-a,router-b", "--name", "router-a",
                "--listen", a)
        _deploy("acl", str(kit), "--scenario", str(scenario), "--routers", "router-a,router-b", "--name", "router-b",
                "--listen", b, "--link", a)
        for r in ("router-a", "router-b"):
            procs[r] = lan.popen(r, [*swarm, "router", "--zenoh-config", str(kit / f"{r}.json5")], logs[r])
        procs["world"] = lan.popen("world", [*swarm, "world", str(scenario), "--connect", a, "--run-id", run_id,
                                             "--out", str(out), "--zenoh-config", str(kit / "world.json5")], logs["world"])
        for u in uavs:  # connect: the kit's default, router-b
            procs[u] = lan.popen(u, [*swarm, "agent", str(scenario), "--id", u, "--run-id", run_id,
                                     "--zenoh-config", str(kit / f"{u}.json5")], logs[u])
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while "stepping" not in (logs["world"].read_text() if logs["world"].exists() else ""):
            assert procs["world"].poll() is None and time.monotonic() < deadline, "the world never began stepping"
            time.sleep(POLL_S)
        marker = tmp_path / "intruder-put"
        spoof = ("import sys, time, zenoh\n"
                 "s = zenoh.open(zenoh.Config.from_file(sys.argv[1]))\n"
                 "for i in range(400):\n"
                 f"    s.put('swarm/{run_id}/radio/uav-1', b'x'); s.put('swarm/{run_id}/ctl', b'stop'); time.sleep(0.01)\n"
                 "    open(sys.argv[2], 'w').close()\n"
                 "s.close()\n")
        procs["intruder"] = lan.popen("intruder", [sys.executable, "-c", spoof, str(kit / "uav-2.json5"), str(marker)],
                                      logs["intruder"])
        while not marker.exists():  # the spoofs go out while the mission runs
            assert procs["world"].poll() is None, "the mission ended before the intruder could put"
            assert procs["intruder"].poll() is None, "the intruder could not connect"
            time.sleep(POLL_S / 5)
        _wait(procs, ["world"], RUN_TIMEOUT_S, "the mission")
        _wait(procs, [*uavs, "intruder"], EXIT_TIMEOUT_S, "the agents' exit")
        for r in ("router-a", "router-b"):
            procs[r].terminate()
        _wait(procs, ["router-a", "router-b"], EXIT_TIMEOUT_S, "the routers' exit")
        assert {n: p.returncode for n, p in procs.items()} == dict.fromkeys(procs, 0)
        summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
        ref = run_inproc(sc)
        assert _comparable(summary) == _comparable(json.loads(json.dumps(ref.summary())))
        assert [r["agents"] for r in _timeline(out)] == [r["agents"] for r in json.loads(json.dumps(ref.recorder.rows))]
        assert summary["bad_input"] == {}  # the spoofs never reached a process: the routers dropped them
