"""The secured bus on real Zenoh sessions: mutual TLS refuses whoever has no
certificate of the kit's authority, and the access-control list lets a UAV
speak only for itself (swarm.deploy)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from swarm.bus.zenoh_bus import make_config
from swarm.deploy.acl import access_control
from swarm.deploy.certs import Credentials, write_credentials
from swarm.deploy.tls import tls_settings
from swarm.drivers.runtime.launcher import free_port
from swarm.protocol import keys

RUN = "rsec"
WAIT_S = 10.0  # generous: a loaded machine routes a declaration in milliseconds, rarely in seconds


@pytest.fixture
def kit(tmp_path: Path) -> Credentials:
    return write_credentials(tmp_path / "kit", ["router", "world", "uav-1", "uav-2"])


@pytest.fixture
def router(kit: Credentials) -> Iterator[str]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    acl = access_control({"uav-1": ["uav-1"], "uav-2": ["uav-2"]})
    conf = make_config("router", listen=[endpoint], settings=tls_settings(kit, "router") | {"access_control": acl})
    with zenoh.open(conf):
        yield endpoint


def _client(endpoint: str, settings: dict[str, object]) -> zenoh.Session:
    return zenoh.open(make_config("client", connect=[endpoint], settings=settings))


def _wait(cond: object, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not cond():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"{what} within {WAIT_S} s"
        time.sleep(0.02)


def test_a_client_without_a_certificate_is_refused(kit: Credentials, router: str) -> None:
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        _client(router, {"transport/link/tls/root_ca_certificate": str(kit.ca)})


def test_a_certificate_of_another_authority_is_refused(kit: Credentials, router: str, tmp_path: Path) -> None:
    """A UAV's name signed by someone else's CA: the same common name, refused."""
    stranger = write_credentials(tmp_path / "stranger", ["uav-1"])
    settings = tls_settings(stranger, "uav-1") | {"transport/link/tls/root_ca_certificate": str(kit.ca)}
    cert = x509.load_pem_x509_certificate(stranger.cert("uav-1").read_bytes())
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "uav-1"
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        _client(router, settings)


def test_a_uav_puts_only_on_its_own_keys(kit: Credentials, router: str) -> None:
    """uav-2 speaking as uav-1 (its radio, its command), as the world (an
    observation) or as the launcher (a stop): nothing arrives; its own radio
    key does, and so does a marker sent after the spoofs on the same link."""
    heard: list[str] = []
    with _client(router, tls_settings(kit, "uav-1")) as uav1, _client(router, tls_settings(kit, "world")) as world, \
            _client(router, tls_settings(kit, "uav-2")) as uav2:
        subs = [uav1.declare_subscriber(k, lambda s: heard.append(str(s.key_expr)))
                for k in (keys.all_of(RUN, "radio"), keys.ctl(RUN), keys.obs(RUN, "uav-1"))]
        subs.append(world.declare_subscriber(keys.all_of(RUN, "cmd"), lambda s: heard.append(str(s.key_expr))))
        _wait(lambda: (uav2.put(keys.radio(RUN, "uav-2"), b"hello"), bool(heard))[1], "uav-2's own radio heard")
        for key in (keys.radio(RUN, "uav-1"), keys.cmd(RUN, "uav-1"), keys.obs(RUN, "uav-1"), keys.ctl(RUN)):
            uav2.put(key, b"spoof")
        uav2.put(keys.cmd(RUN, "uav-2"), b"marker")  # after the spoofs, on the same link
        _wait(lambda: keys.cmd(RUN, "uav-2") in heard, "uav-2's own command heard")
        for s in subs:
            s.undeclare()
    assert set(heard) == {keys.radio(RUN, "uav-2"), keys.cmd(RUN, "uav-2")}


def test_a_uav_hears_only_its_own_observations(kit: Credentials, router: str) -> None:
    got: dict[str, list[str]] = {"uav-1": [], "uav-2": []}
    with _client(router, tls_settings(kit, "uav-1")) as uav1, _client(router, tls_settings(kit, "uav-2")) as uav2, \
            _client(router, tls_settings(kit, "world")) as world:
        subs = [uav1.declare_subscriber(keys.obs(RUN, "uav-1"), lambda s: got["uav-1"].append(str(s.key_expr))),
                uav2.declare_subscriber(keys.obs(RUN, "uav-1"), lambda s: got["uav-2"].append(str(s.key_expr))),
                uav2.declare_subscriber(keys.obs(RUN, "uav-2"), lambda s: got["uav-2"].append(str(s.key_expr)))]
        def both() -> bool:
            world.put(keys.obs(RUN, "uav-1"), b"o1")
            world.put(keys.obs(RUN, "uav-2"), b"o2")
            return bool(got["uav-1"]) and bool(got["uav-2"])
        _wait(both, "each UAV's observation")
        for s in subs:
            s.undeclare()
    assert set(got["uav-1"]) == {keys.obs(RUN, "uav-1")}
    assert set(got["uav-2"]) == {keys.obs(RUN, "uav-2")}  # uav-1's were put many times, none reached uav-2


def test_a_uav_cannot_declare_another_ones_liveliness(kit: Credentials, router: str) -> None:
    seen: list[str] = []
    with _client(router, tls_settings(kit, "world")) as world, _client(router, tls_settings(kit, "uav-2")) as uav2:
        watch = world.liveliness().declare_subscriber(keys.all_of(RUN, "alive"), lambda s: seen.append(str(s.key_expr)),
                                                      history=True)
        fake = uav2.liveliness().declare_token(keys.alive(RUN, "uav-1"))
        own = uav2.liveliness().declare_token(keys.alive(RUN, "uav-2"))
        _wait(lambda: keys.alive(RUN, "uav-2") in seen, "uav-2's own token seen")  # declared after the fake one
        for h in (fake, own, watch):
            h.undeclare()
    # its own token may come twice (the history's answer and the live declaration, when they cross: seen under load)
    assert set(seen) == {keys.alive(RUN, "uav-2")}
