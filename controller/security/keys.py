"""A cell's key directory: certificate authority, one certificate per identity, passwords, ACL.

Layout of ``KEYDIR`` (``cell keys init``)::

    identities.json     {"cell": ID or null, "identities": {name: role}}
    ca.pem  ca.key      the cell's certificate authority (ca.key: 0600; keep it offline)
    NAME.pem NAME.key   one X.509 certificate (CN=NAME, signed by the CA) and key per identity
    NAME.password       NAME's Zenoh user/password secret (0600)
    passwords.txt       the user:password dictionary of every identity (0600)
    acl.json5           the Zenoh access_control block (bus.acl.build_acl)

Private files are written 0600 and the directory 0700. ``add-operator`` issues one more
person's certificate and rewrites the dictionary and ACL: running sessions keep the ACL they
opened with (Zenoh cannot change it at run time), so restart them to apply it.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import secrets
from collections.abc import Mapping
from pathlib import Path

from bus.acl import OPERATOR_ROLES, build_acl
from bus.errors import BusError
from bus.keys import validate_name

#: the identities every cell has, and their roles
BUILTIN: dict[str, str] = {
    "driver": "driver",
    "controller": "controller",
    "recorder": "recorder",
    "router": "router",
    "viewer": "viewer",
    "operator": "operator",
    "engineer": "engineer",
}
#: how long certificates are valid (a cell's keys are reissued with ``cell keys init``)
VALID_DAYS = 365
INDEX = "identities.json"


class KeyDirError(Exception):
    """A one-line problem with a key directory (exists, missing, bad name or role)."""


def _write_private(path: Path, data: bytes) -> None:
    # created 0600 from the start: never a moment where the key is world-readable
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


def _write_public(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    os.chmod(path, 0o644)


def _new_key():  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _key_pem(key) -> bytes:  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _name(cn: str):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "petricell"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _make_ca(cell: str | None):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    key = _new_key()
    now = dt.datetime.now(dt.UTC)
    name = _name(f"petricell CA {cell or 'any cell'}")
    cert = (
        x509.CertificateBuilder().subject_name(name).issuer_name(name)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _issue(ca_key, ca_cert, cn: str, hosts: list[str]):  # type: ignore[no-untyped-def]
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    key = _new_key()
    now = dt.datetime.now(dt.UTC)
    sans: list[x509.GeneralName] = [x509.DNSName(cn)]
    for h in hosts:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    cert = (
        x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        # every process both listens and connects (peers): server and client auth
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                              ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(sans), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                       critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


class KeyDir:
    """A key directory on disk (see the module docstring for its files)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    # --- reading ----------------------------------------------------------------------------
    def _index(self) -> dict:
        path = self.root / INDEX
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise KeyDirError(f"{self.root}: not a key directory (no {INDEX}; run cell keys init)") from None
        except (OSError, ValueError) as exc:
            raise KeyDirError(f"{path}: cannot read: {exc}") from None
        if not isinstance(data, dict) or not isinstance(data.get("identities"), dict):
            raise KeyDirError(f"{path}: not a petricell key index")
        return data

    @property
    def cell(self) -> str | None:
        """The cell these keys are for (``None``: any cell)."""
        return self._index().get("cell")

    @property
    def identities(self) -> dict[str, str]:
        """``{identity name: role}``."""
        return dict(self._index()["identities"])

    def role(self, identity: str) -> str:
        """The role of ``identity``; :class:`KeyDirError` if it has no keys here."""
        ids = self.identities
        if identity not in ids:
            raise KeyDirError(f"{self.root}: no identity {identity!r} (known: {', '.join(sorted(ids))})")
        return ids[identity]

    def cert(self, identity: str) -> Path:
        """The certificate of ``identity``."""
        return self.root / f"{identity}.pem"

    def key(self, identity: str) -> Path:
        """The private key of ``identity``."""
        return self.root / f"{identity}.key"

    @property
    def ca(self) -> Path:
        """The CA certificate every session trusts."""
        return self.root / "ca.pem"

    @property
    def acl(self) -> Path:
        """The ACL file (the ``access_control`` block, JSON)."""
        return self.root / "acl.json5"

    @property
    def dictionary(self) -> Path:
        """The user:password dictionary."""
        return self.root / "passwords.txt"

    def password(self, identity: str) -> str:
        """The user/password secret of ``identity``."""
        return (self.root / f"{identity}.password").read_text(encoding="utf-8").strip()

    # --- writing ----------------------------------------------------------------------------
    def init(self, cell: str | None = None, hosts: list[str] | None = None) -> None:
        """Create the directory: CA, the built-in identities, dictionary, ACL.

        ``hosts``: extra names/addresses put in every certificate's subjectAltName.
        Refuses to overwrite an existing key directory.
        """
        if cell is not None:
            self._check(lambda: validate_name(cell, "--cell"))
        if (self.root / INDEX).exists() or (self.root / "ca.key").exists():
            raise KeyDirError(f"{self.root}: already holds keys (remove it to issue new ones)")
        if self.root.exists() and not self.root.is_dir():
            raise KeyDirError(f"{self.root}: exists and is not a directory")
        self.root.mkdir(parents=True, exist_ok=True)
        os.chmod(self.root, 0o700)
        from cryptography.hazmat.primitives import serialization

        ca_key, ca_cert = _make_ca(cell)
        _write_private(self.root / "ca.key", _key_pem(ca_key))
        _write_public(self.ca, ca_cert.public_bytes(serialization.Encoding.PEM))
        hosts = ["localhost", "127.0.0.1", "::1", *(hosts or [])]
        index = {"cell": cell, "hosts": hosts, "identities": {}}
        self._save(index)
        for name, role in BUILTIN.items():
            self._add(index, name, role, ca_key, ca_cert)

    def add_operator(self, name: str, role: str) -> None:
        """Issue a person's certificate with ``role`` (viewer, operator or engineer)."""
        self._check(lambda: validate_name(name, "NAME"))
        if role not in OPERATOR_ROLES:
            raise KeyDirError(f"--role: must be one of {', '.join(OPERATOR_ROLES)}, got {role!r}")
        index = self._index()
        if name in index["identities"]:
            raise KeyDirError(f"{self.root}: identity {name!r} exists (role {index['identities'][name]})")
        from cryptography import x509
        from cryptography.hazmat.primitives import serialization

        try:
            ca_key = serialization.load_pem_private_key((self.root / "ca.key").read_bytes(), None)
            ca_cert = x509.load_pem_x509_certificate(self.ca.read_bytes())
        except (OSError, ValueError) as exc:
            raise KeyDirError(f"{self.root}: cannot read the CA: {exc}") from None
        self._add(index, name, role, ca_key, ca_cert)

    def revoke(self, name: str) -> None:
        """Drop ``name`` from the ACL and dictionary and delete its files.

        Its certificate stays valid for TLS (there is no CRL): with no ACL subject it can open
        a link but is allowed nothing; re-issue the cell's keys to remove it altogether.
        """
        index = self._index()
        if name not in index["identities"]:
            raise KeyDirError(f"{self.root}: no identity {name!r}")
        if name in BUILTIN:
            raise KeyDirError(f"{name!r} is a built-in identity of the cell; only people are revoked")
        del index["identities"][name]
        for suffix in (".pem", ".key", ".password"):
            (self.root / f"{name}{suffix}").unlink(missing_ok=True)
        self._save(index)

    @staticmethod
    def _check(fn) -> None:  # type: ignore[no-untyped-def]
        try:
            fn()
        except BusError as exc:
            raise KeyDirError(str(exc)) from None

    def _add(self, index: dict, name: str, role: str, ca_key, ca_cert) -> None:  # type: ignore[no-untyped-def]
        from cryptography.hazmat.primitives import serialization

        key, cert = _issue(ca_key, ca_cert, name, list(index.get("hosts", [])))
        _write_private(self.key(name), _key_pem(key))
        _write_public(self.cert(name), cert.public_bytes(serialization.Encoding.PEM))
        _write_private(self.root / f"{name}.password", (secrets.token_urlsafe(24) + "\n").encode())
        index["identities"][name] = role
        self._save(index)

    def _save(self, index: Mapping) -> None:
        _write_public(self.root / INDEX, (json.dumps(index, indent=2, sort_keys=True) + "\n").encode())
        lines = [f"{n}:{self.password(n)}" for n in sorted(index["identities"])
                 if (self.root / f"{n}.password").exists()]
        _write_private(self.dictionary, ("\n".join(lines) + "\n").encode())
        acl = build_acl(index.get("cell"), index["identities"])
        _write_public(self.acl, (json.dumps(acl, indent=2) + "\n").encode())


def secured(cell, keydir: str | os.PathLike[str]):  # type: ignore[no-untyped-def]
    """A copy of a loaded cell (:class:`controller.cellfile.Cell`) whose ``bus.security`` is
    ``keydir`` (``--keys``): every process it starts opens its session with those keys.

    :class:`KeyDirError` if ``keydir`` is not a key directory or serves another cell.
    """
    import copy

    from controller.cellschema.bus import SecuritySpec

    kd = KeyDir(keydir)
    if kd.cell is not None and kd.cell != cell.spec.cell:
        raise KeyDirError(f"{keydir}: keys for cell {kd.cell!r}, not {cell.spec.cell!r}")
    bus = cell.spec.bus.model_copy(update={"security": SecuritySpec(keys=str(Path(keydir).resolve()))})
    out = copy.copy(cell)
    out.spec = cell.spec.model_copy(update={"bus": bus})
    return out
