"""Quality of service per traffic class (see ``docs/protocol.md``, "QoS").

Commands and their replies must arrive and must not wait behind sensor data: reliable,
``BLOCK`` congestion control, ``REAL_TIME`` priority, ``express`` (no batching). Sensor streams
prefer the freshest sample to a late one: ``DROP``, ``DATA_HIGH``. Latest-state and event keys
(controller side) are reliable and ``BLOCK`` at ``DATA`` priority.
"""

from __future__ import annotations

from typing import Any

import zenoh

COMMAND: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.REAL_TIME,
    "express": True,
}
#: the halt publication (a safety stop's fast path): as a command, never dropped, never batched
HALT: dict[str, Any] = COMMAND
HEARTBEAT: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.REAL_TIME,
    "express": True,
}
STREAM: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.DROP,
    "priority": zenoh.Priority.DATA_HIGH,
    "express": True,
}
STATE: dict[str, Any] = {
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.DATA,
    "express": False,
}
CLOCK: dict[str, Any] = {
    # Same priority as the streams so a clock tick never overtakes the samples it covers.
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.DATA_HIGH,
    "express": True,
}
STREAM_LOCKSTEP: dict[str, Any] = {
    # A sim in lock-step loses nothing by waiting (sim time, not real time, pays for it) and
    # a dropped sample would make two runs of the same seed differ: block instead of drop.
    "congestion_control": zenoh.CongestionControl.BLOCK,
    "priority": zenoh.Priority.DATA_HIGH,
    "express": True,
}
