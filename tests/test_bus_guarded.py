"""bus.guarded: a publisher or command client closed by one thread while another uses it.

Without the lock, zenoh-python's undeclare() raised "Already borrowed" in nearly every trial
of this race and left the entity declared (see bus/guarded.py)."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator

import pytest
import zenoh

from bus.errors import BusError, BusTimeout
from bus.keys import CellKeys
from bus.messages import Ack, Stop
from bus.pubsub import Publisher, StatePublisher
from bus.rpc import CommandClient
from bus.testing import loopback_pair
from waiting import wait_until

KEYS = CellKeys("guarded")


@pytest.fixture(scope="module")
def session() -> Iterator[zenoh.Session]:
    with loopback_pair() as (a, _b, _port):
        yield a


def _close_while_used(use: Callable[[], None], close: Callable[[], None]) -> list[BaseException]:
    """Run ``use`` in a loop on a thread, close mid-use; the errors either side raised."""
    errors: list[BaseException] = []
    calls = [0]
    done = threading.Event()

    def loop() -> None:
        while not done.is_set():
            try:
                use()
            except BusError:  # the owner's refusal after the close
                return
            except BaseException as exc:  # what the test looks for
                errors.append(exc)
                return
            calls[0] += 1

    t = threading.Thread(target=loop)
    t.start()
    wait_until(lambda: calls[0] >= 3 or not t.is_alive(), 10, "the thread using it", every=0.0005)
    try:
        close()
    except BaseException as exc:
        errors.append(exc)
    done.set()
    t.join(10)
    return errors


@pytest.mark.parametrize("kind", ["publisher", "state"])
def test_a_publisher_closed_mid_put_closes_and_drops_later_puts(session: zenoh.Session, kind: str) -> None:
    for trial in range(20):
        key = f"{KEYS.prefix}/test/{kind}{trial}"
        pub = Publisher(session, key, Ack) if kind == "publisher" else StatePublisher(session, key, Ack)
        assert _close_while_used(lambda pub=pub: pub.put(Ack(id=1, t=0.0)), pub.close) == []
        pub.put(Ack(id=2, t=0.0))  # after the close: nothing sent, nothing raised
        pub.close()  # twice: harmless


def test_a_command_client_closed_mid_query_refuses_later_calls(session: zenoh.Session) -> None:
    for trial in range(20):
        client = CommandClient(session, f"{KEYS.prefix}/test/q{trial}", timeout=0.05)

        def use(client: CommandClient = client) -> None:
            with contextlib.suppress(BusTimeout):  # nobody serves it: the query is what is raced
                client.call(Stop(id=0))

        assert _close_while_used(use, client.close) == []
        with pytest.raises(BusError, match="closed"):
            client.send(Stop(id=0))
        client.close()
