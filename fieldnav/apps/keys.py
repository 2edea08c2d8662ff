"""``fieldnav keys init DIR``: a CA, one certificate and key per role, and the passwords.

Every role of the bus (fieldnav/core/access.py ROLES) gets a certificate whose common
name is the role, signed by a CA made for this folder, and a random password; the
router's certificate also names the addresses clients reach it at (``--host``). The
folder is 0700 and every file 0600: copy it to the other hosts of a topology over a
channel you trust, and never commit it.
"""
from __future__ import annotations

import argparse
import datetime
import ipaddress
import os
import secrets
import sys
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from fieldnav.core.access import ROLES, ROUTER

VALID_DAYS = 3650           # a lab's keys; `keys init` again (new folder) to rotate
PASSWORD_BYTES = 24


def _write(path: Path, data: bytes) -> None:
    """Written 0600 from the start: never readable by others, not even for a moment."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _names(hosts: list[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in dict.fromkeys(["localhost", "127.0.0.1", *hosts]):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def init_keys(folder: Path, hosts: list[str] = ()) -> list[Path]:
    """Creates the key folder; refuses to overwrite one that exists (keys in use elsewhere)."""
    folder = Path(folder)
    if (folder / "ca.pem").exists():
        raise FileExistsError(f"{folder}: already holds keys (ca.pem); choose another folder")
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(folder, 0o700)
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=VALID_DAYS)

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "fieldnav CA")])
    ca_cert = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
               .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(start).not_valid_after(end)
               .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
               .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                            key_encipherment=False, data_encipherment=False, key_agreement=False,
                                            key_cert_sign=True, crl_sign=True, encipher_only=False,
                                            decipher_only=False), critical=True)
               .sign(ca_key, hashes.SHA256()))
    written = [folder / "ca.pem", folder / "ca.key"]
    _write(written[0], ca_cert.public_bytes(serialization.Encoding.PEM))
    _write(written[1], _key_pem(ca_key))

    dictionary = []
    for role in ROLES:
        key = ec.generate_private_key(ec.SECP256R1())
        # Every certificate names the router's addresses: rustls wants a name it can
        # check on the serving side, and a client's name is checked by common name.
        builder = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, role)]))
                   .issuer_name(ca_name).public_key(key.public_key())
                   .serial_number(x509.random_serial_number()).not_valid_before(start).not_valid_after(end)
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.SubjectAlternativeName(_names(list(hosts) if role == ROUTER else [])),
                                  critical=False)
                   .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                         ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False))
        cert = builder.sign(ca_key, hashes.SHA256())
        password = secrets.token_urlsafe(PASSWORD_BYTES)
        dictionary.append(f"{role}:{password}")
        for suffix, data in ((".pem", cert.public_bytes(serialization.Encoding.PEM)),
                             (".key", _key_pem(key)), (".password", password.encode() + b"\n")):
            written.append(folder / f"{role}{suffix}")
            _write(written[-1], data)
    written.append(folder / "passwords.txt")
    _write(written[-1], ("\n".join(dictionary) + "\n").encode())
    return written


def ensure_keys(folder: Path, hosts: list[str] = ()) -> bool:
    """Creates the key folder on first use; True if it was created now."""
    if (Path(folder) / "ca.pem").exists():
        return False
    init_keys(Path(folder), hosts)
    return True


def ensure_topology_keys(topology) -> bool:
    """A secured topology's keys, created on first use (``fieldnav up``, ``fieldnav demo``),
    the router's certificate naming every host of the topology and the router's address."""
    if topology.security is None:
        return False
    router_host = topology.router.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    hosts = [*topology.hosts.values(), router_host]
    created = ensure_keys(topology.security.keys, [h for h in hosts if h not in ("0.0.0.0", "::")])
    if created:
        print(f"fieldnav: created keys for {topology.name} in {topology.security.keys} "
              f"(copy this folder to the topology's other hosts)", file=sys.stderr, flush=True)
    return created


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav keys", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    init = sub.add_parser("init", help="create the CA, the roles' certificates and keys, and passwords")
    init.add_argument("folder", help="where to write them (created 0700; must not hold keys already)")
    init.add_argument("--host", action="append", default=[], metavar="ADDRESS",
                      help="an address or name clients reach the router at (repeatable; "
                           "localhost and 127.0.0.1 are always included)")
    args = parser.parse_args(argv)
    try:
        written = init_keys(Path(args.folder), args.host)
    except (FileExistsError, OSError) as exc:
        print(f"fieldnav keys: {exc}", file=sys.stderr)
        return 2
    print(f"fieldnav keys: {len(written)} files in {Path(args.folder).resolve()} "
          f"(roles: {', '.join(ROLES)})")
    return 0
