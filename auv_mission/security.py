"""``auv-mission security init DIR``: what a deployment under security needs, written to one folder.

- ``passwords.txt``: the router's user/password dictionary (``role:password`` a line; Zenoh
  ``usrpwd``), one fresh random password per role.
- ``router.json5``: the router's config: where it listens, the dictionary, and the
  ``access_control`` block of :mod:`auv_mission.common.security` (default ``deny``).
- ``<role>.json5``: each role's session config (what a client of that role passes to
  ``zenoh.Config.from_file``): the router's endpoint, its user and password.
- With ``tls``: ``tls/ca.pem`` (the authority), ``tls/ca.key`` (keep it offline: it signs new
  certificates), ``tls/router.pem``/``.key`` (the router's, valid for ``hosts``) and one
  certificate and key per role whose common name is the role; the router then asks every client
  for its certificate (mutual TLS) and each rule's subject needs both the name and the password.

Paths inside the files are ``mount`` (where the services will read the folder: a container's
mount point) or the folder's absolute path. The files that hold secrets are readable by their
owner alone (0600, the folder 0700).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auv_mission.common import security
from auv_mission.common.validation import InputError

CERT_DAYS = 825
"""How long the certificates are valid (the most that browsers and most TLS stacks accept)."""


@dataclass(frozen=True)
class Written:
    """What :func:`init` wrote: the folder, the roles, whether with TLS."""

    folder: Path
    roles: list[str]
    tls: bool


def init(
    folder: Path,
    vehicles: list[str],
    listen: str = "",
    connect: str = "",
    tls: bool = False,
    hosts: list[str] | None = None,
    mount: str = "",
    replay: bool = False,
    force: bool = False,
) -> Written:
    """Write the folder (module docstring). ``listen``: where the router listens; ``connect``:
    where the roles connect (defaults ``tcp/127.0.0.1:7447``, ``tls/...`` with ``tls``);
    ``hosts``: the names and addresses the router's certificate is valid for."""
    scheme = "tls" if tls else "tcp"
    listen = listen or f"{scheme}/127.0.0.1:7447"
    connect = connect or listen.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]")
    for name, endpoint in (("--listen", listen), ("--connect", connect)):
        if not endpoint.startswith(f"{scheme}/"):
            raise InputError(
                name, endpoint, f"must be a {scheme}/HOST:PORT endpoint{' with --tls' if tls else ''}"
            )
    for vehicle in vehicles:
        if not vehicle or not all(c.isalnum() or c in "-_" for c in vehicle):
            raise InputError("--vehicles", vehicle, "must be plain names (letters, digits, '-', '_')")
    if folder.exists() and any(folder.iterdir()) and not force:
        raise InputError("DIR", str(folder), "is not empty (give --force to write new credentials over it)")
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o700)
    base = (mount or str(folder.resolve())).rstrip("/")
    roles = security.roles(vehicles, replay)
    passwords = {role: secrets.token_urlsafe(24) for role in roles}
    _secret(folder / "passwords.txt", "".join(f"{r}:{p}\n" for r, p in passwords.items()))
    files: dict[str, dict[str, str] | None] = dict.fromkeys(["router", *roles])
    if tls:
        files = _certificates(folder, base, ["router", *roles], hosts or _default_hosts(listen, connect))
    acl = security.access_control(roles, tls)
    router = security.router_config([listen], f"{base}/passwords.txt", acl, files["router"])
    _secret(folder / "router.json5", _json5("the router", router))
    for role in roles:
        config = security.client_config(role, [connect], passwords[role], files[role])
        _secret(folder / f"{role}.json5", _json5(f"the role {role}", config))
    return Written(folder, roles, tls)


def _json5(what: str, config: dict[str, Any]) -> str:
    return f"// auv-mission security init: the Zenoh session config of {what} (docs/security.md)\n" + (
        json.dumps(config, indent=2) + "\n"
    )


def _secret(path: Path, text: str) -> None:
    """Write ``text`` readable by its owner alone (created 0600: never readable by others)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    path.chmod(0o600)


def _default_hosts(*endpoints: str) -> list[str]:
    hosts = {"127.0.0.1", "localhost", socket.gethostname()}
    for endpoint in endpoints:
        host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
        if host and host not in ("0.0.0.0", "::"):
            hosts.add(host)
    return sorted(hosts)


def _certificates(
    folder: Path, base: str, names: list[str], hosts: list[str]
) -> dict[str, dict[str, str] | None]:
    """The authority, then a certificate and key per name signed by it (the router's valid for
    ``hosts``); returns each name's ``{"ca", "certificate", "key"}`` paths as the files name them."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    def subject(common_name: str) -> x509.Name:
        return x509.Name(
            [
                x509.NameAttribute(NameOID.ORGANIZATION_NAME, "auv-mission"),
                x509.NameAttribute(NameOID.COMMON_NAME, common_name),
            ]
        )

    def write_key(key: ec.EllipticCurvePrivateKey, path: Path) -> None:
        pem = key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
        _secret(path, pem.decode())

    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=CERT_DAYS)
    (folder / "tls").mkdir(exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(subject("auv-mission CA"))
        .issuer_name(subject("auv-mission CA"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )
    (folder / "tls" / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    write_key(ca_key, folder / "tls" / "ca.key")
    out: dict[str, dict[str, str] | None] = {}
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        usage = ExtendedKeyUsageOID.SERVER_AUTH if name == "router" else ExtendedKeyUsageOID.CLIENT_AUTH
        builder = (
            x509.CertificateBuilder()
            .subject_name(subject(name))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
        )
        if name == "router":
            builder = builder.add_extension(
                x509.SubjectAlternativeName([_san(h) for h in hosts]), critical=False
            )
        certificate = builder.sign(ca_key, hashes.SHA256())
        (folder / "tls" / f"{name}.pem").write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
        write_key(key, folder / "tls" / f"{name}.key")
        out[name] = {
            "ca": f"{base}/tls/ca.pem",
            "certificate": f"{base}/tls/{name}.pem",
            "key": f"{base}/tls/{name}.key",
        }
    return out


def _san(host: str) -> Any:
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)
