"""Runs on the secured bus (``swarm run --secure``), the config file through
the command line (``--zenoh-config``), and the router's listening endpoints."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import zenoh
from helpers_runtime import comparable, radio_bundle, summary, timeline

from swarm.bus.zenoh_bus import ZenohBus, make_config
from swarm.config import loader as scn
from swarm.deploy.certs import write_credentials
from swarm.deploy.tls import nested, tls_settings
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.runtime.launcher import free_port, open_swarm
from swarm.protocol import keys, wire
from swarm.protocol.messages import CtlMessage

SHORT = ["mission.duration_s=30"]


def _swarm(*args: str, timeout_s: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm.cli", *args], capture_output=True, text=True, timeout=timeout_s)


def _inproc(tmp: Path, *overrides: str) -> Path:
    out = tmp / "inproc"
    done = _swarm("run", "--runner", "inproc", "--out", str(out), *[a for o in overrides for a in ("--set", o)])
    assert done.returncode == 0, done.stderr
    return out


async def test_a_uav_with_its_own_certificate_cannot_spoof_a_secured_run(tmp_path: Path) -> None:
    """During a secured run, a process holding uav-2's certificate puts uav-1's
    bundles, a command for uav-1 and a stop: the ACL drops them all, and the
    run gives the in-process bits."""
    sc = scn.load(None, ["network.profile=lossy", *SHORT])
    ref = run_inproc(sc)
    async with open_swarm(sc, tmp_path / "run", "lockstep", secure=True) as live:
        await live.wait_until(lambda p: p["step"] >= 5, 120)
        conf = make_config("client", [live.endpoint], config_file=str(tmp_path / "run" / "secrets" / "uav-2.json5"))
        spoofer = await ZenohBus.open_async(conf)
        try:
            for step in range(5, 60):
                spoofer.put(keys.radio(live.run_id, "uav-1"), wire.encode_radio(radio_bundle("uav-1", step), 0.0))
                spoofer.put(keys.ctl(live.run_id), wire.encode_ctl(CtlMessage("stop", step, "spoofed")))
                spoofer.put(keys.obs(live.run_id, "uav-1"), b"spoof")
            await live.wait_finished(180)
        finally:
            await spoofer.aclose()
        got = live.summary()
    ours = json.loads(json.dumps(ref.summary()))
    assert got["steps"] == sc.mission.steps and not got.get("interrupted")
    assert comparable(got) | {"runner": "x"} == comparable(ours) | {"runner": "x"}
    assert [r["agents"] for r in timeline(tmp_path / "run")] == [r["agents"] for r in json.loads(json.dumps(ref.recorder.rows))]
    assert got["bad_input"] == {}  # the spoofs never reached a process: the router dropped them


def test_swarm_run_secure_from_the_command_line(tmp_path: Path) -> None:
    """``swarm run --secure``: the in-process bits, the secrets private to the user."""
    done = _swarm("run", "--secure", "--out", str(tmp_path / "run"), *[a for o in SHORT for a in ("--set", o)])
    assert done.returncode == 0, done.stderr
    assert "(mutual TLS, access control)" in done.stderr
    secrets = tmp_path / "run" / "secrets"
    assert stat.S_IMODE(secrets.stat().st_mode) == 0o700
    files = sorted(p.name for p in secrets.iterdir())
    assert {"ca.pem", "world.json5", "uav-1.key", "uav-2.pem", "launcher.json5"} <= set(files)
    assert all(stat.S_IMODE((secrets / f).stat().st_mode) == 0o600 for f in files)
    world_conf = zenoh.Config.from_file(str(secrets / "world.json5"))
    assert json.loads(world_conf.get_json("access_control/default_permission")) == "deny"
    ref = _inproc(tmp_path, *SHORT)
    assert comparable(summary(tmp_path / "run")) | {"runner": "x"} == comparable(summary(ref)) | {"runner": "x"}


def test_the_zenoh_config_file_reaches_every_process_of_a_run(tmp_path: Path) -> None:
    """A file with TLS and its own listening endpoint: the world listens where
    the file says and every session (the launcher's too) speaks TLS: with
    the file ignored anywhere, a connection would fail."""
    creds = write_credentials(tmp_path / "kit", ["shared"])
    port = free_port()
    conf = nested({"listen/endpoints": [f"tls/0.0.0.0:{port}"], "transport/link/tx/lease": 2000,
                   **tls_settings(creds, "shared")})
    path = tmp_path / "zenoh.json5"
    path.write_text(json.dumps(conf))
    done = _swarm("run", "--zenoh-config", str(path), "--out", str(tmp_path / "run"), "--set", "mission.duration_s=10")
    assert done.returncode == 0, done.stderr
    assert f"world at tls/0.0.0.0:{port}" in done.stderr
    assert summary(tmp_path / "run")["steps"] == 33  # 10 s of 0.3 s steps


def _connects(endpoint: str) -> bool:
    try:
        with zenoh.open(make_config("client", connect=[endpoint])):
            return True
    except zenoh.ZError:
        return False


def _router(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as f:
        return subprocess.Popen([sys.executable, "-m", "swarm.cli", "router", *args], stdout=f, stderr=subprocess.STDOUT)


def _until_listening(proc: subprocess.Popen[bytes], log: Path) -> str:
    deadline = time.monotonic() + 60
    while "router listening on" not in log.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    return log.read_text()


def test_the_router_listens_where_its_file_says_unless_listen_is_given(tmp_path: Path) -> None:
    file_port, flag_port = free_port(), free_port()
    conf = tmp_path / "router.json5"
    conf.write_text(json.dumps({"mode": "router", "listen": {"endpoints": [f"tcp/0.0.0.0:{file_port}"]}}))
    for args, port, other in (([], file_port, flag_port), ([f"--listen=tcp/127.0.0.1:{flag_port}"], flag_port, file_port)):
        log = tmp_path / f"router-{port}.log"
        proc = _router(["--zenoh-config", str(conf), *args], log)
        try:
            text = _until_listening(proc, log)
            assert f":{port}" in text and _connects(f"tcp/127.0.0.1:{port}")
            assert not _connects(f"tcp/127.0.0.1:{other}")
        finally:
            proc.terminate()
            assert proc.wait(30) == 0
    assert os.path.exists(conf)
