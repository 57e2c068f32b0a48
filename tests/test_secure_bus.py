"""Secure sessions for real: mutual TLS with the cell's CA and the ACL of a key directory.

Real Zenoh sessions on loopback, real certificates written by ``controller.security.keys``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from bus.acl import command_key
from bus.errors import BusConfigError
from bus.keys import CellKeys
from bus.session import open_session, session_config
from bus.testing import free_port
from controller.security.keys import KeyDir
from waiting import wait_until

CELL = "seccell"
KEYS = CellKeys(CELL)


@pytest.fixture(scope="module")
def keydir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("keys") / "K"
    kd = KeyDir(root)
    kd.init(CELL)
    kd.add_operator("alice", "operator")
    return root


def _secure(keydir: Path, **bus: object) -> dict[str, object]:
    return {"security": {"keys": str(keydir)}, **bus}


class Cell:
    """A driver listening on a fresh TLS port; every other identity connects to it."""

    def __init__(self, keydir: Path) -> None:
        self.keydir = keydir
        self.port = free_port()
        self.sessions: list[zenoh.Session] = []
        self.driver = self.open("driver", listen=True)

    def open(self, identity: str, *, listen: bool = False) -> zenoh.Session:
        ep = f"tcp/127.0.0.1:{self.port}"
        block = _secure(self.keydir, listen=[ep], connect=[]) if listen else _secure(
            self.keydir, connect=[ep])
        s = open_session(block, identity=identity)
        self.sessions.append(s)
        return s

    def close(self) -> None:
        for s in reversed(self.sessions):
            s.close()


@pytest.fixture
def cell(keydir: Path):  # type: ignore[no-untyped-def]
    c = Cell(keydir)
    try:
        yield c
    finally:
        c.close()


def test_secure_config_is_tls_with_the_acl(keydir: Path) -> None:
    cfg = session_config(_secure(keydir, connect=["tcp/10.0.0.1:7447"]), identity="viewer")
    text = str(cfg)
    assert '"tls/10.0.0.1:7447"' in text and '"tcp/10.0.0.1:7447"' not in text
    assert '"enable_mtls":true' in text
    assert '"default_permission":"deny"' in text and '"enabled":true' in text
    assert str(keydir / "viewer.pem") in text


@pytest.mark.parametrize("block, identity, error", [
    ({"security": {"keys": "/nonexistent/K"}}, "driver", "not a key directory"),
    ({"security": "K"}, "driver", "bus.security: must be {keys: KEYDIR}"),
    (None, None, "no identity to open the session as"),
    (None, "mallory", "has no identity 'mallory'"),
    ({"connect": ["udp/127.0.0.1:7447"]}, "viewer", "cannot carry TLS"),
    ({"max_message_size": 10}, None, "bus.max_message_size: must be an integer >= 1024"),
])
def test_bad_security_settings_are_one_line(keydir: Path, block: dict | None, identity: str | None,
                                            error: str) -> None:
    if block is None or ("security" not in block and "max_message_size" not in block):
        block = _secure(keydir, **(block or {}))
    with pytest.raises(BusConfigError) as err:
        session_config(block, identity=identity)
    assert error in str(err.value) and "\n" not in str(err.value)


def test_a_tampered_key_directory_index_is_refused_bounded(keydir: Path, tmp_path: Path) -> None:
    import os
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(keydir, bad)
    (bad / "identities.json").unlink()
    os.mkfifo(bad / "identities.json")  # would block a plain read
    with pytest.raises(BusConfigError) as err:
        session_config(_secure(bad), identity="driver")
    assert "identities.json is not a regular file" in str(err.value) and "\n" not in str(err.value)
    (bad / "identities.json").unlink()
    (bad / "identities.json").write_bytes(b" " * (5 << 20))  # above the 4 MiB a key file may be
    with pytest.raises(BusConfigError) as err:
        session_config(_secure(bad), identity="driver")
    assert "identities.json is larger than" in str(err.value)


def test_message_size_cap_is_zenohs_own() -> None:
    assert '"max_message_size":65536' in str(session_config({"max_message_size": 65536}))
    assert '"max_message_size":16777216' in str(session_config({}))


def test_identities_meet_over_mutual_tls(cell: Cell) -> None:
    ctl = cell.open("controller")
    got: list[bytes] = []
    ctl.declare_subscriber(KEYS.ft("wrist"), lambda s: got.append(bytes(s.payload.to_bytes())))
    wait_until(lambda: cell.driver.declare_publisher(KEYS.ft("wrist")).matching_status.matching,
               10, "the driver sees the controller's F/T subscriber")
    cell.driver.put(KEYS.ft("wrist"), b"real")
    wait_until(lambda: got == [b"real"], 10, "the driver's sample at the controller")


def test_a_peer_without_a_certificate_cannot_connect(cell: Cell) -> None:
    for ep in (f"tls/127.0.0.1:{cell.port}", f"tcp/127.0.0.1:{cell.port}"):
        with open_session({"connect": [ep]}) as stranger:
            querier = stranger.declare_querier(KEYS.ctl_cmd)
            # the TLS handshake fails: no peer, ever (checked for well past a handshake)
            with pytest.raises(AssertionError):
                wait_until(lambda s=stranger: list(s.info.peers_zid()), 2.0, "a peer")
            assert not querier.matching_status.matching
    assert list(cell.driver.info.peers_zid()) == []


def _ordered_probe(cell: Cell, sender: zenoh.Session, ctl: zenoh.Session) -> None:
    """Wait until a query from ``sender`` reached ``ctl`` over the same link and came back:
    anything ``sender`` put before it has been delivered or dropped by then."""
    state = ctl.declare_queryable(KEYS.ctl_state, lambda q: q.reply(KEYS.ctl_state, b"idle"))
    try:
        wait_until(lambda: [r for r in sender.get(KEYS.ctl_state, timeout=1.0) if r.ok],
                   15, "a reply from the controller to the sender")
    finally:
        state.undeclare()


@pytest.mark.parametrize("forger", ["viewer", "operator", "recorder", "alice"])
def test_a_forged_ft_sample_never_reaches_the_controller(cell: Cell, forger: str) -> None:
    ctl = cell.open("controller")
    got: list[bytes] = []
    ctl.declare_subscriber(KEYS.ft("wrist"), lambda s: got.append(bytes(s.payload.to_bytes())))
    bad = cell.open(forger)
    _ordered_probe(cell, bad, ctl)
    bad.put(KEYS.ft("wrist"), b"forged 500 N")
    _ordered_probe(cell, bad, ctl)
    pub = cell.driver.declare_publisher(KEYS.ft("wrist"))
    wait_until(lambda: pub.matching_status.matching, 10, "the driver sees the subscriber")
    pub.put(b"real")
    wait_until(lambda: b"real" in got, 10, "the driver's sample")
    assert got == [b"real"]


def _serve_commands(ctl: zenoh.Session, seen: list[str]) -> zenoh.Queryable:
    def on_query(q: zenoh.Query) -> None:
        seen.append(str(q.key_expr))
        q.reply(q.key_expr, b"ok")

    return ctl.declare_queryable(f"{KEYS.ctl_cmd}/**", on_query)


def test_only_the_identity_itself_may_use_its_command_key(cell: Cell) -> None:
    ctl = cell.open("controller")
    seen: list[str] = []
    _serve_commands(ctl, seen)
    alice = cell.open("alice")
    mine = command_key(KEYS, "operator", "alice")
    wait_until(lambda: [r for r in alice.get(mine, timeout=1.0) if r.ok], 15, "alice's command")
    viewer = cell.open("viewer")
    for key in (mine, command_key(KEYS, "operator", "viewer"), command_key(KEYS, "engineer", "viewer")):
        assert [r for r in viewer.get(key, timeout=1.0) if r.ok] == []
    # the operator identity may not use the engineer key (swap) either
    op = cell.open("operator")
    assert [r for r in op.get(command_key(KEYS, "engineer", "operator"), timeout=1.0) if r.ok] == []
    assert seen and set(seen) == {mine}


def test_only_the_driver_may_serve_arm_commands(cell: Cell) -> None:
    ctl = cell.open("controller")
    ctl_probe = ctl.declare_querier(KEYS.arm_cmd("arm"))
    bad = cell.open("engineer")
    bad.declare_queryable(KEYS.arm_cmd("arm"), lambda q: q.reply(q.key_expr, b"forged"))
    _ordered_probe(cell, bad, ctl)
    assert not ctl_probe.matching_status.matching
    cell.driver.declare_queryable(KEYS.arm_cmd("arm"), lambda q: q.reply(q.key_expr, b"driver"))
    wait_until(lambda: ctl_probe.matching_status.matching, 10, "the driver's queryable")
    replies = [bytes(r.ok.payload.to_bytes()) for r in ctl.get(KEYS.arm_cmd("arm"), timeout=2.0) if r.ok]
    assert replies == [b"driver"]


def test_an_oversize_message_is_dropped_by_zenoh_itself() -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    with open_session({"listen": [ep], "connect": [], "max_message_size": 65536}) as rx, \
            open_session({"connect": [ep]}) as tx:
        got: list[int] = []
        rx.declare_subscriber(KEYS.ft("wrist"), lambda s: got.append(len(s.payload.to_bytes())))
        pub = tx.declare_publisher(KEYS.ft("wrist"))
        wait_until(lambda: pub.matching_status.matching, 10, "the subscriber")
        pub.put(b"x" * 200_000)
        pub.put(b"y" * 1000)
        wait_until(lambda: 1000 in got, 10, "the small message after the big one")
        assert got == [1000]


def test_a_forged_driver_token_never_reaches_the_controller(cell: Cell) -> None:
    """eclipse-zenoh #1562 (liveliness tokens passed a deny-all ACL): with the cell's ACL on
    1.10 a viewer's token on the driver's key is dropped; this fails if that regresses."""
    ctl = cell.open("controller")
    seen: list[str] = []
    ctl.liveliness().declare_subscriber(f"{KEYS.prefix}/alive/**", lambda s: seen.append(str(s.key_expr)))
    viewer = cell.open("viewer")
    forged = viewer.liveliness().declare_token(KEYS.alive_driver("sim"))
    _ordered_probe(cell, viewer, ctl)
    real = cell.driver.liveliness().declare_token(KEYS.alive_driver("real"))
    wait_until(lambda: KEYS.alive_driver("real") in seen, 10, "the driver's own token")
    _ordered_probe(cell, viewer, ctl)
    assert seen == [KEYS.alive_driver("real")]
    forged.undeclare()
    real.undeclare()


def test_the_acl_is_read_when_a_session_opens_so_a_new_operator_needs_a_restart(tmp_path: Path) -> None:
    """Zenoh cannot change an ACL at run time: an operator issued while the cell runs is
    refused until the cell's sessions are opened again (docs/security.md §3)."""
    root = tmp_path / "K"
    KeyDir(root).init(CELL)
    c = Cell(root)
    try:
        ctl = c.open("controller")
        seen: list[str] = []
        _serve_commands(ctl, seen)
        KeyDir(root).add_operator("bob", "operator")
        bob = c.open("bob")
        key = command_key(KEYS, "operator", "bob")
        # bob's certificate is the CA's: the link opens, but the running ACL knows no bob
        wait_until(lambda: str(ctl.info.zid()) in {str(z) for z in bob.info.peers_zid()}, 15,
                   "bob's link to the controller")
        assert [r for r in bob.get(key, timeout=1.0) if r.ok] == [] and seen == []
        ctl.close()  # "restart": the controller's new session reads the new ACL
        ctl2 = c.open("controller")
        _serve_commands(ctl2, seen)
        wait_until(lambda: [r for r in bob.get(key, timeout=1.0) if r.ok], 15, "bob's command after the restart")
        assert seen and set(seen) == {key}
    finally:
        c.close()


def test_the_password_dictionary_is_zenohs_usrpwd(keydir: Path) -> None:
    """``passwords.txt`` works as Zenoh's ``transport/auth/usrpwd/dictionary_file``: the right
    identity's password links, a wrong one or none does not (for deployments that add it)."""
    kd = KeyDir(keydir)
    ep = f"tcp/127.0.0.1:{free_port()}"

    def auth(name: str, password: str | None = None, dictionary: bool = False) -> dict[str, object]:
        z: dict[str, object] = {"transport/auth/usrpwd/user": name,
                                "transport/auth/usrpwd/password": password or kd.password(name)}
        if dictionary:
            z["transport/auth/usrpwd/dictionary_file"] = str(kd.dictionary)
        return {"zenoh": z}

    with open_session({"listen": [ep], "connect": [], **auth("driver", dictionary=True)}) as a, \
            open_session({"connect": [ep], **auth("alice")}) as good, \
            open_session({"connect": [ep], **auth("alice", "wrong")}) as bad, \
            open_session({"connect": [ep]}) as anonymous:
        wait_until(lambda: list(good.info.peers_zid()), 10, "the right password's link")
        for s in (bad, anonymous):
            with pytest.raises(AssertionError):
                wait_until(lambda s=s: list(s.info.peers_zid()), 2.0, "a link")
        assert len(list(a.info.peers_zid())) == 1
