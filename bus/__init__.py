"""The Zenoh bus protocol: key expressions, message types, encoding, session setup.

This is the one contract that the simulator and a real arm driver implement; the protocol is
documented in ``docs/protocol.md``. It imports nothing else of petricell.

Modules: :mod:`bus.keys` (key expressions), :mod:`bus.messages` (typed messages),
:mod:`bus.codec` and :mod:`bus.schema` (encoding and validation), :mod:`bus.session`
(opening a session from a ``bus:`` block), :mod:`bus.rpc` (command server/client),
:mod:`bus.pubsub` (typed streams and latest-state keys), :mod:`bus.liveliness`,
:mod:`bus.lockstep` (watchdog, lock-step, heartbeat), :mod:`bus.driver` (a driver in one
class: :class:`~bus.driver.DriverNode`), :mod:`bus.qos`, :mod:`bus.testing`
(loopback sessions for tests), :mod:`bus.errors`.
"""
