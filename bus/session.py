"""Open a Zenoh session from the cell YAML's ``bus:`` block.

``bus:`` keys (all optional)::

    bus:
      mode: peer                      # peer | client | router
      endpoint: tcp/127.0.0.1:7447    # the cell's rendezvous endpoint (loopback by default)
      listen: [tcp/127.0.0.1:7447]    # explicit listen endpoints (override ``endpoint``)
      connect: []                     # explicit connect endpoints (override ``endpoint``)
      multicast_scouting: false       # off by default: no discovery beyond the endpoints
      security: {keys: KEYDIR}        # mutual TLS + the cell's ACL (docs/security.md §3)
      max_message_size: 16777216      # bytes (default); larger messages are dropped by Zenoh
      zenoh:                          # any other Zenoh config key, passed through as is
        transport/link/tx/lease: 10000

Without ``listen``/``connect``, the driver side (``listen_by_default=True``) listens on
``endpoint`` and every other process connects to it. A peer without an explicit ``listen``
also listens on an ephemeral loopback port (``tcp/127.0.0.1:0``): peers do not route for each
other, so this is how the controller and a monitor, both connected to the driver, reach each
other (Zenoh gossip tells them the port). Timestamping is always enabled (the latest-state
keys need it).

With ``security``, the process opens its session as one identity of the key directory
(``identity=``: driver, controller, recorder, router, viewer, operator, engineer or a person
added with ``cell keys add-operator``): every ``tcp/`` endpoint becomes ``tls/``, the link
requires mutual TLS against the directory's ``ca.pem`` with ``IDENTITY.pem``/``IDENTITY.key``,
and the directory's ``acl.json5`` is the session's ``access_control``. The key directory's
files are those :mod:`controller.security.keys` writes; this module only reads them.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import zenoh

from bus.errors import BusConfigError

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
EPHEMERAL_ENDPOINT = "tcp/127.0.0.1:0"
MODES = ("peer", "client", "router")
KNOWN_KEYS = ("mode", "endpoint", "listen", "connect", "multicast_scouting", "security",
              "max_message_size", "zenoh")
#: the largest message a session accepts by default: a 1920x1080 camera snapshot (RGB + mask,
#: about 8.3 MB) fits; Zenoh's own default is 1 GiB
DEFAULT_MAX_MESSAGE_SIZE = 16 * 1024 * 1024
_ENDPOINT = re.compile(r"[a-z][a-z0-9\-]*/\S+")
# Keys our own options set: passing them through ``zenoh:`` would silently fight them.
_OWNED = ("mode", "listen/endpoints", "connect/endpoints", "scouting/multicast/enabled",
          "access_control", "transport/link/tls", "transport/link/rx/max_message_size")


def _one_line(exc: BaseException) -> str:
    """Zenoh errors end with ' at /root/.cargo/...rs:NN.': keep the human part."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    text = re.sub(r" at /\S+\.rs:\d+\.?", "", text)
    return "unknown Zenoh config key" if text == 'Str("unknown key")' else text


def _endpoints(value: Any, where: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list):
        raise BusConfigError(f"{where}: must be a list of endpoints like {DEFAULT_ENDPOINT!r}")
    for i, ep in enumerate(value):
        if not isinstance(ep, str) or not _ENDPOINT.fullmatch(ep):
            raise BusConfigError(
                f"{where}[{i}]: {ep!r} is not an endpoint like {DEFAULT_ENDPOINT!r}"
            )
    return list(value)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    # Insert leaves one by one: inserting a whole object would drop Zenoh's defaults beside it.
    if isinstance(value, Mapping) and (value or not prefix):
        for k, v in value.items():
            if not isinstance(k, str) or not k:
                raise BusConfigError(f"bus.zenoh.{prefix}: keys must be non-empty strings")
            _flatten(f"{prefix}/{k}" if prefix else k, v, out)
    else:
        out[prefix] = value


def secure_settings(keydir: str | os.PathLike[str], identity: str) -> dict[str, Any]:
    """The Zenoh settings that put a session on mutual TLS as ``identity`` with the ACL of
    ``keydir``; :class:`BusConfigError` if a file is missing or unreadable."""
    root = Path(keydir)
    where = "bus.security.keys"
    index = root / "identities.json"
    try:
        ids = json.loads(_small_text(index))["identities"]
        acl = json.loads(_small_text(root / "acl.json5"))
    except FileNotFoundError as exc:
        raise BusConfigError(f"{where}: {root}: not a key directory ({Path(exc.filename).name} "
                             "missing; run cell keys init)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BusConfigError(f"{where}: {root}: cannot read: {exc}") from None
    if identity not in ids:
        raise BusConfigError(f"{where}: {root} has no identity {identity!r} "
                             f"(known: {', '.join(sorted(ids))})")
    files = {"root_ca_certificate": root / "ca.pem",
             "listen_certificate": root / f"{identity}.pem",
             "listen_private_key": root / f"{identity}.key"}
    for path in files.values():
        if not path.is_file():
            raise BusConfigError(f"{where}: {path}: missing")
    tls = {k: str(v) for k, v in files.items()}
    tls["connect_certificate"] = tls["listen_certificate"]
    tls["connect_private_key"] = tls["listen_private_key"]
    # The identity is the CA-signed certificate's common name, checked by the ACL; the host
    # name is not (cells are addressed by IP across hosts, and peers learn each other's
    # addresses by gossip).
    tls["enable_mtls"] = True
    tls["verify_name_on_connect"] = False
    return {"transport/link/tls": tls, "access_control": acl}


#: a key directory's index and ACL are a few kB; anything far larger is not one
KEY_FILE_BYTES = 4 << 20


def _small_text(path: Path) -> str:
    """A key directory file's text: a regular file, at most :data:`KEY_FILE_BYTES`."""
    if path.exists() and not path.is_file():  # a FIFO would block the open
        raise ValueError(f"{path.name} is not a regular file")
    with open(path, "rb") as fh:
        data = fh.read(KEY_FILE_BYTES + 1)
    if len(data) > KEY_FILE_BYTES:
        raise ValueError(f"{path.name} is larger than {KEY_FILE_BYTES} bytes")
    return data.decode("utf-8")


def _secure_endpoint(ep: str) -> str:
    if ep.startswith("tcp/"):
        return "tls/" + ep[4:]
    if ep.startswith("tls/"):
        return ep
    raise BusConfigError(f"bus.security: endpoint {ep!r} cannot carry TLS (use tcp/ or tls/)")


def session_config(
    bus: Mapping[str, Any] | None = None, *, listen_by_default: bool = False,
    identity: str | None = None,
) -> zenoh.Config:
    """Build a :class:`zenoh.Config` from a ``bus:`` block; raise :class:`BusConfigError`.

    ``identity``: who this process is in ``bus.security``'s key directory (ignored without
    ``security``; required with it).
    """
    bus = {} if bus is None else bus
    if not isinstance(bus, Mapping):
        raise BusConfigError(f"bus: must be a mapping, got {type(bus).__name__}")
    unknown = sorted(str(k) for k in bus if k not in KNOWN_KEYS)
    if unknown:
        raise BusConfigError(
            f"bus.{unknown[0]}: unknown key (known: {', '.join(KNOWN_KEYS)}; "
            "other Zenoh settings go under bus.zenoh)"
        )
    mode = bus.get("mode", "peer")
    if mode not in MODES:
        raise BusConfigError(f"bus.mode: must be one of {', '.join(MODES)}, got {mode!r}")
    endpoint = bus.get("endpoint", DEFAULT_ENDPOINT)
    _endpoints([endpoint], "bus.endpoint")
    listen = _endpoints(bus["listen"], "bus.listen") if "listen" in bus else None
    connect = _endpoints(bus["connect"], "bus.connect") if "connect" in bus else None
    if listen is None and connect is None:
        listen, connect = ([endpoint], []) if listen_by_default else (None, [endpoint])
    if listen is None:
        # Peers do not route for each other: two processes that only connect to the driver
        # would never hear each other (controller -> monitor). Listening on an ephemeral
        # loopback port lets Zenoh's gossip scouting mesh them.
        listen = [EPHEMERAL_ENDPOINT] if mode == "peer" else []
    scouting = bus.get("multicast_scouting", False)
    if not isinstance(scouting, bool):
        raise BusConfigError(f"bus.multicast_scouting: must be true or false, got {scouting!r}")
    security = bus.get("security")
    secure: dict[str, Any] = {}
    if security is not None:
        if not isinstance(security, Mapping) or not isinstance(security.get("keys"), str | os.PathLike):
            raise BusConfigError("bus.security: must be {keys: KEYDIR}")
        if identity is None:
            raise BusConfigError("bus.security: this process was given no identity to open "
                                 "the session as (--role)")
        secure = secure_settings(security["keys"], identity)
        listen = [_secure_endpoint(e) for e in listen or []]
        connect = [_secure_endpoint(e) for e in connect or []]
    max_size = bus.get("max_message_size", DEFAULT_MAX_MESSAGE_SIZE)
    if isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < 1024:
        raise BusConfigError(f"bus.max_message_size: must be an integer >= 1024, got {max_size!r}")
    extra: dict[str, Any] = {}
    raw = bus.get("zenoh", {})
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise BusConfigError(f"bus.zenoh: must be a mapping, got {type(raw).__name__}")
    _flatten("", raw, extra)
    cfg = zenoh.Config()
    settings: list[tuple[str, Any, str]] = [
        ("mode", mode, "bus.mode"),
        ("listen/endpoints", listen or [], "bus.listen"),
        ("connect/endpoints", connect or [], "bus.connect"),
        ("scouting/multicast/enabled", scouting, "bus.multicast_scouting"),
        ("timestamping/enabled", True, "timestamping"),
        ("transport/link/rx/max_message_size", max_size, "bus.max_message_size"),
    ]
    flat: dict[str, Any] = {}
    _flatten("", secure, flat)
    settings += [(k, v, f"bus.security ({k})") for k, v in flat.items()]
    for key, value in extra.items():
        if key.strip("/") in _OWNED:
            raise BusConfigError(f"bus.zenoh.{key}: set it with the bus option instead")
        settings.append((key.strip("/"), value, f"bus.zenoh.{key}"))
    for key, value, where in settings:
        try:
            cfg.insert_json5(key, json.dumps(value))
        except (zenoh.ZError, TypeError, ValueError) as exc:
            raise BusConfigError(f"{where}: {_one_line(exc)}") from None
    return cfg


def open_session(
    bus: Mapping[str, Any] | None = None, *, listen_by_default: bool = False,
    identity: str | None = None,
) -> zenoh.Session:
    """Open a Zenoh session for a ``bus:`` block; one-line :class:`BusConfigError` on failure.

    The caller owns the session: close it (``with open_session(...) as s:`` works); a process
    that exits with sessions still open can hang at interpreter shutdown.
    """
    cfg = session_config(bus, listen_by_default=listen_by_default, identity=identity)
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise BusConfigError(f"bus: cannot open the Zenoh session: {_one_line(exc)}") from None


def loopback(port: int, *, listen: bool) -> dict[str, Any]:
    """A ``bus:`` block for one loopback port: listen on it, or connect to it."""
    ep = f"tcp/127.0.0.1:{int(port)}"
    if listen:
        return {"listen": [ep], "connect": []}
    return {"listen": [EPHEMERAL_ENDPOINT], "connect": [ep]}
