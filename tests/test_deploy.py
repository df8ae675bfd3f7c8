"""The Zenoh configs under deploy/ load and open real sessions."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import zenoh

from swarm.bus.zenoh_bus import make_config
from swarm.drivers.runtime.launcher import free_port

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


def _with_port(src: Path, dst: Path, port: int) -> Path:
    text = re.sub(r"tcp/[0-9.]+:7447", f"tcp/127.0.0.1:{port}", src.read_text())
    dst.write_text(text)
    return dst


def test_the_deploy_configs_open_a_router_and_a_client_that_talk(tmp_path: Path) -> None:
    port = free_port()
    router_conf = make_config(config_file=str(_with_port(DEPLOY / "router.json5", tmp_path / "r.json5", port)))
    client_conf = make_config(config_file=str(_with_port(DEPLOY / "client.json5", tmp_path / "c.json5", port)))
    assert json.loads(router_conf.get_json("mode")) == "router"
    assert json.loads(client_conf.get_json("mode")) == "client"
    got: list[bytes] = []
    with zenoh.open(router_conf) as router, zenoh.open(client_conf) as a, zenoh.open(client_conf) as b:
        sub = b.declare_subscriber("deploy/test", lambda s: got.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            a.put("deploy/test", b"hello")
            time.sleep(0.05)
        sub.undeclare()
        assert router is not None
    assert got and got[0] == b"hello"


def test_connect_overrides_the_file_endpoint(tmp_path: Path) -> None:
    conf = make_config(connect=["tcp/127.0.0.1:9"], config_file=str(DEPLOY / "client.json5"))
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]
