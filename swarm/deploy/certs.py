"""A certificate authority and one certificate per process, with the
``cryptography`` package: EC P-256 keys, SHA-256 signatures, the process's
name as the certificate's common name (the ACL's subject). Keys are written
mode 0600 in a folder of mode 0700, each file atomically."""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CA_NAME = "swarm-ca"
VALID_DAYS = 365
LOCAL_HOSTS = ("localhost", "127.0.0.1")  # where a local run's router is reached


@dataclass(frozen=True)
class Credentials:
    """Where a folder of credentials keeps its files."""

    folder: Path

    @property
    def ca(self) -> Path:
        return self.folder / "ca.pem"

    def cert(self, name: str) -> Path:
        return self.folder / f"{name}.pem"

    def key(self, name: str) -> Path:
        return self.folder / f"{name}.key"


def _write_private(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())


def _cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _builder(subject: str, issuer: x509.Name, public: ec.EllipticCurvePublicKey) -> x509.CertificateBuilder:
    now = dt.datetime.now(dt.timezone.utc)
    return (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
        .issuer_name(issuer)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))  # clocks of a lab's hosts differ a little
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
    )


def _san(hosts: tuple[str, ...]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def new_ca(name: str = CA_NAME) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    cert = (
        _builder(name, subject, key.public_key())
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(True, False, False, False, False, True, True, False, False), critical=True)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def issue(
    ca: tuple[ec.EllipticCurvePrivateKey, x509.Certificate], name: str, hosts: tuple[str, ...]
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A certificate for the process ``name``, valid as a TLS server on
    ``hosts`` (names or addresses) and as a client."""
    ca_key, ca_cert = ca
    key = ec.generate_private_key(ec.SECP256R1())
    usage = x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH])
    cert = (
        _builder(name, ca_cert.subject, key.public_key())
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(usage, critical=False)
        .add_extension(_san(hosts), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def write_credentials(folder: Path, names: list[str], hosts: tuple[str, ...] = LOCAL_HOSTS) -> Credentials:
    """A new CA in ``folder`` (``ca.pem``; its key ``ca.key``, to issue more
    later) and ``<name>.pem`` / ``<name>.key`` for each process name, every
    certificate valid on ``hosts``."""
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o700)
    creds = Credentials(folder)
    ca = new_ca()
    _write_private(folder / "ca.key", _key_pem(ca[0]))
    _write_private(creds.ca, _cert_pem(ca[1]))
    for name in names:
        key, cert = issue(ca, name, hosts)
        _write_private(creds.key(name), _key_pem(key))
        _write_private(creds.cert(name), _cert_pem(cert))
    return creds
