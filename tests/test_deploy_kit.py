"""The lab kit's commands: ``swarm deploy certs`` and ``swarm deploy acl``."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
from pathlib import Path

import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from swarm.deploy.acl import access_control


def _deploy(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "swarm.cli", "deploy", *args], capture_output=True, text=True, timeout=60)


def _cn(path: Path) -> str:
    cert = x509.load_pem_x509_certificate(path.read_bytes())
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def test_certs_and_acl_write_a_kit_zenoh_loads(tmp_path: Path) -> None:
    kit = tmp_path / "kit"
    done = _deploy("certs", str(kit), "--uavs", "uav-1,uav-2", "--host", "10.0.0.1", "--router", "tls/10.0.0.1:7447")
    assert done.returncode == 0, done.stderr
    done = _deploy("acl", str(kit), "--uavs", "uav-1,uav-2", "--listen", "tls/0.0.0.0:7447")
    assert done.returncode == 0, done.stderr
    assert stat.S_IMODE(kit.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in kit.iterdir())
    for name in ("world", "launcher", "uav-1", "uav-2", "router"):
        assert _cn(kit / f"{name}.pem") == name
    san = x509.load_pem_x509_certificate((kit / "router.pem").read_bytes()).extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert "10.0.0.1" in {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
    client = zenoh.Config.from_file(str(kit / "uav-1.json5"))
    assert json.loads(client.get_json("connect/endpoints")) == ["tls/10.0.0.1:7447"]
    assert json.loads(client.get_json("transport/link/tls/connect_certificate")) == str((kit / "uav-1.pem").resolve())
    router = zenoh.Config.from_file(str(kit / "router.json5"))
    assert json.loads(router.get_json("mode")) == "router"
    assert json.loads(router.get_json("access_control/default_permission")) == "deny"
    subjects = [{k: v for k, v in sub.items() if v is not None} for sub in json.loads(router.get_json("access_control/subjects"))]
    assert subjects == access_control({"uav-1": ["uav-1"], "uav-2": ["uav-2"]})["subjects"]


def test_bad_kit_input_is_one_clear_line(tmp_path: Path) -> None:
    done = _deploy("certs", str(tmp_path / "kit"), "--uavs", "uav 1")
    assert done.returncode == 2 and "not a valid run or agent name" in done.stderr and "Traceback" not in done.stderr
    done = _deploy("acl", str(tmp_path / "empty"), "--uavs", "uav-1")
    assert done.returncode == 2 and "run `swarm deploy certs`" in done.stderr and "Traceback" not in done.stderr
    done = _deploy("acl", str(tmp_path / "kit"), "--uavs", "uav-1", "--name", "router-z")
    assert done.returncode == 2 and "--name router-z is not one of --routers router" in done.stderr


def test_each_uav_speaks_only_for_itself_in_the_acl() -> None:
    acl = access_control({"uav-1": ["uav-1"], "agents-uav-2..uav-3": ["uav-2", "uav-3"]})
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["uav-1/put"]["key_exprs"] == ["swarm/*/radio/uav-1", "swarm/*/cmd/uav-1", "swarm/*/final/uav-1"]
    assert "swarm/*/radio/uav-3" in rules["agents-uav-2..uav-3/put"]["key_exprs"]
    assert rules["world/put"]["key_exprs"] == ["swarm/*/obs/*", "swarm/*/ctl", "swarm/*/progress"]
    puts_ctl = {r["id"] for r in acl["rules"] if r["flows"] == ["ingress"] and "put" in r["messages"]
                and "swarm/*/ctl" in r["key_exprs"]}
    assert puts_ctl == {"world/put", "launcher/put"}
    assert acl["default_permission"] == "deny"
