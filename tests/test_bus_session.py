"""bus.session: a bus: block becomes a Zenoh session, bad config is one clear line."""

from __future__ import annotations

import json

import pytest

from bus.errors import BusConfigError
from bus.session import open_session, session_config
from bus.testing import bus_block, free_port, loopback_pair
from waiting import wait_until


def _get(cfg: object, key: str) -> object:
    return json.loads(cfg.get_json(key))  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("block", "error"),
    [
        ("peer", "bus: must be a mapping"),
        ({"mode": "server"}, "bus.mode: must be one of peer, client, router"),
        ({"listne": []}, "bus.listne: unknown key"),
        ({"listen": ["localhost"]}, "bus.listen[0]: 'localhost' is not an endpoint"),
        ({"connect": 7447}, "bus.connect: must be a list of endpoints"),
        ({"endpoint": "7447"}, "bus.endpoint[0]: '7447' is not an endpoint"),
        ({"multicast_scouting": "yes"}, "bus.multicast_scouting: must be true or false"),
        ({"zenoh": ["x"]}, "bus.zenoh: must be a mapping"),
        ({"zenoh": {"no/such/key": 1}}, "bus.zenoh.no/such/key: unknown Zenoh config key"),
        ({"zenoh": {"mode": "client"}}, "bus.zenoh.mode: set it with the bus option instead"),
        (
            {"zenoh": {"transport": {"unicast": {"max_links": "many"}}}},
            "bus.zenoh.transport/unicast/max_links:",
        ),
    ],
)
def test_bad_config_is_one_line(block: object, error: str) -> None:
    with pytest.raises(BusConfigError) as exc:
        session_config(block)  # type: ignore[arg-type]
    assert error in str(exc.value)
    assert "\n" not in str(exc.value) and ".rs:" not in str(exc.value)


def test_defaults_peer_loopback_no_scouting_timestamping() -> None:
    cfg = session_config(None)
    assert _get(cfg, "mode") == "peer"
    assert _get(cfg, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(cfg, "listen/endpoints") == ["tcp/127.0.0.1:0"]  # so peers can mesh
    assert _get(cfg, "scouting/multicast/enabled") is False
    assert _get(cfg, "timestamping/enabled") is True
    driver = session_config({"endpoint": "tcp/127.0.0.1:9000"}, listen_by_default=True)
    assert _get(driver, "listen/endpoints") == ["tcp/127.0.0.1:9000"]
    assert _get(driver, "connect/endpoints") == []


def test_pass_through_of_other_zenoh_keys() -> None:
    cfg = session_config(
        {"zenoh": {"transport": {"auth": {"usrpwd": {"user": "alice", "password": "pw"}}}}}
    )
    assert _get(cfg, "transport/auth/usrpwd/user") == "alice"
    assert _get(cfg, "transport/auth/usrpwd/password") == "pw"
    cfg = session_config({"zenoh": {"connect/timeout_ms": 100}})
    assert _get(cfg, "connect/timeout_ms") == 100


def test_listen_on_a_busy_port_is_one_line() -> None:
    with (
        loopback_pair() as (_a, _b, port),
        pytest.raises(BusConfigError, match=r"bus: cannot open the Zenoh session: .*in use"),
    ):
        open_session({"listen": [f"tcp/127.0.0.1:{port}"]})


def test_two_sessions_talk_over_loopback() -> None:
    with loopback_pair() as (a, b, _port):
        got: list[bytes] = []
        sub = b.declare_subscriber("petricell/test/x", lambda s: got.append(s.payload.to_bytes()))
        # published again until b's subscriber is known to a: then the first one arrives
        wait_until(lambda: a.put("petricell/test/x", b"hello") or got, 5, "hello on b")
        sub.undeclare()
        assert got[0] == b"hello"


def test_two_connectors_reach_each_other_through_gossip() -> None:
    with loopback_pair() as (_driver, b, port):
        c = open_session(bus_block(port))
        try:
            got: list[int] = []
            sub = b.declare_subscriber("petricell/test/z", lambda s: got.append(1))
            # controller and monitor must hear each other via the mesh
            wait_until(lambda: c.put("petricell/test/z", b"1") or got, 5, "c's sample on b, via gossip")
            sub.undeclare()
        finally:
            c.close()


def test_connector_started_before_listener_connects_later() -> None:
    port = free_port()
    b = open_session({"connect": [f"tcp/127.0.0.1:{port}"], "zenoh": {"connect/timeout_ms": 50}})
    try:
        a = open_session({"listen": [f"tcp/127.0.0.1:{port}"]})
        try:
            got: list[int] = []
            sub = b.declare_subscriber("petricell/test/y", lambda s: got.append(1))
            wait_until(lambda: a.put("petricell/test/y", b"1") or got, 10,
                       "a's sample on b, once b's retry connected")
            sub.undeclare()
        finally:
            a.close()
    finally:
        b.close()
