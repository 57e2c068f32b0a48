"""Key expressions of the petricell bus, built from one validated cell id.

Every key lives under ``petricell/v1/<cell_id>/``; ``v1`` is the protocol's major version.
See ``docs/protocol.md`` for what travels on each key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from bus.errors import BusKeyError

ROOT = "petricell"
PROTOCOL_VERSION = 1
PREFIX = f"{ROOT}/v{PROTOCOL_VERSION}"

# A name is one key chunk: letters, digits, '_', '-', '.'; no Zenoh wildcard or reserved
# characters (* $ / ? #), no spaces, so a name can never widen or split a key expression.
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,63}")
_FORBIDDEN = set("*$/?#")


def validate_name(name: object, what: str = "name") -> str:
    """Return ``name`` if it is a valid key chunk, else raise :class:`BusKeyError`.

    Valid: 1-64 characters from ``A-Z a-z 0-9 _ - .``, not starting with ``-`` or ``.``.
    """
    if not isinstance(name, str):
        raise BusKeyError(f"{what}: must be a string, got {type(name).__name__}")
    if not name:
        raise BusKeyError(f"{what}: must not be empty")
    bad = sorted(_FORBIDDEN.intersection(name))
    if bad:
        raise BusKeyError(f"{what}: {name!r} contains forbidden character(s) {''.join(bad)!r}")
    if not _NAME.fullmatch(name):
        raise BusKeyError(
            f"{what}: {name!r} is not a valid name (1-64 of A-Z a-z 0-9 _ - ., "
            "not starting with - or .)"
        )
    return name


@dataclass(frozen=True)
class CellKeys:
    """All key expressions of one cell. Construct with a cell id; every name is validated."""

    cell_id: str

    def __post_init__(self) -> None:
        validate_name(self.cell_id, "cell_id")

    @property
    def prefix(self) -> str:
        """``petricell/v1/<cell_id>``."""
        return f"{PREFIX}/{self.cell_id}"

    def _k(self, *parts: str) -> str:
        return "/".join((self.prefix, *parts))

    # --- hardware (driver side: the sim or a real arm driver) ---------------------------------
    def arm_cmd(self, arm: str) -> str:
        """Queryable of the driver: motion and gripper commands for ``arm`` (JSON)."""
        return self._k("hw", "arm", validate_name(arm, "arm"), "cmd")

    def arm_halt(self, arm: str) -> str:
        """Publication of the controller: stop ``arm`` now (an ``arm.stop``, JSON). The fast path
        of a safety stop: a publication does not wait for query routing (docs/protocol.md 6.1)."""
        return self._k("hw", "arm", validate_name(arm, "arm"), "halt")

    def arm_state(self, arm: str) -> str:
        """Stream from the driver: TCP pose/twist, joints, motion status of ``arm`` (binary)."""
        return self._k("hw", "arm", validate_name(arm, "arm"), "state")

    def ft(self, sensor: str) -> str:
        """Stream from the driver: batched 6-axis wrench samples of ``sensor`` (binary)."""
        return self._k("hw", "ft", validate_name(sensor, "sensor"), "wrench")

    def ft_cmd(self, sensor: str) -> str:
        """Queryable of the driver: F/T sensor commands (tare) for ``sensor`` (JSON)."""
        return self._k("hw", "ft", validate_name(sensor, "sensor"), "cmd")

    def camera(self, camera: str) -> str:
        """Queryable of the driver: one RGB + instance-mask snapshot of ``camera`` (binary)."""
        return self._k("hw", "camera", validate_name(camera, "camera"), "snapshot")

    def hw_info(self, driver: str) -> str:
        """Queryable of the driver: what it serves (arms, sensors, cameras, limits) (JSON)."""
        return self._k("hw", "info", validate_name(driver, "driver"))

    # --- simulation only ----------------------------------------------------------------------
    @property
    def sim_clock(self) -> str:
        """Stream from the sim: simulation time (binary). Sim only."""
        return self._k("sim", "clock")

    @property
    def sim_truth(self) -> str:
        """Stream from the sim: ground truth (offsets, contact state, primitive) (JSON)."""
        return self._k("sim", "truth")

    @property
    def sim_inject(self) -> str:
        """Queryable of the sim: set the error injection applied at the next reset (JSON)."""
        return self._k("sim", "inject")

    @property
    def sim_reset(self) -> str:
        """Queryable of the sim: reset the world for a new cycle (JSON)."""
        return self._k("sim", "reset")

    # --- controller side ----------------------------------------------------------------------
    @property
    def ctl_heartbeat(self) -> str:
        """Stream from the controller: watchdog heartbeat and lock-step acknowledgement."""
        return self._k("ctl", "heartbeat")

    @property
    def ctl_state(self) -> str:
        """Latest-state key of the controller: lifecycle state (JSON, cached for late joiners)."""
        return self._k("ctl", "state")

    @property
    def ctl_marking(self) -> str:
        """Latest-state key of the controller: the marking of the net (JSON, cached)."""
        return self._k("ctl", "marking")

    @property
    def ctl_skills(self) -> str:
        """Latest-state key of the controller: active skills (JSON, cached)."""
        return self._k("ctl", "skills")

    @property
    def ctl_events(self) -> str:
        """Stream from the controller: one message per event (JSON, recent history cached)."""
        return self._k("ctl", "events")

    @property
    def ctl_cmd(self) -> str:
        """Queryable of the controller: pause, resume, abort, step, swap, estop (JSON)."""
        return self._k("ctl", "cmd")

    # --- liveliness tokens --------------------------------------------------------------------
    def alive_driver(self, driver: str) -> str:
        """Liveliness token of a driver (``sim`` or a real arm driver)."""
        return self._k("alive", "driver", validate_name(driver, "driver"))

    @property
    def alive_controller(self) -> str:
        """Liveliness token of the cell's controller."""
        return self._k("alive", "controller")

    @property
    def alive_drivers(self) -> str:
        """Wildcard over this cell's driver tokens."""
        return self._k("alive", "driver", "*")

    @property
    def all_ft(self) -> str:
        """Wildcard over every F/T stream of this cell."""
        return self._k("hw", "ft", "*", "wrench")

    @property
    def all_arm_states(self) -> str:
        """Wildcard over every arm state stream of this cell."""
        return self._k("hw", "arm", "*", "state")

    @property
    def all_hw_info(self) -> str:
        """Wildcard over every driver's info queryable of this cell."""
        return self._k("hw", "info", "*")

    @property
    def everything(self) -> str:
        """Every key of this cell (for recorders)."""
        return self._k("**")


# --- wildcards across cells (monitors) ----------------------------------------------------------
ALL_CELLS_ALIVE = f"{PREFIX}/*/alive/**"
"""Every liveliness token of every cell: a monitor's way to discover cells."""

ALL_CELLS_CTL_STATE = f"{PREFIX}/*/ctl/state"
"""The lifecycle state of every cell's controller."""

_ALIVE = re.compile(
    rf"{re.escape(PREFIX)}/(?P<cell>[^/]+)/alive/(?:(?P<controller>controller)|driver/(?P<driver>[^/]+))"
)


@dataclass(frozen=True)
class AliveKey:
    """A parsed liveliness token key: the cell, and which party holds the token."""

    cell_id: str
    role: str  # "controller" or "driver"
    name: str  # "controller" or the driver's name


def parse_alive_key(key: str) -> AliveKey:
    """Parse a liveliness token key; raise :class:`BusKeyError` if it is not one of ours."""
    m = _ALIVE.fullmatch(str(key))
    if not m:
        raise BusKeyError(f"{key}: not a petricell liveliness key")
    if m["controller"]:
        return AliveKey(m["cell"], "controller", "controller")
    return AliveKey(m["cell"], "driver", m["driver"])


def cell_of(key: str) -> str:
    """The cell id of any key under :data:`PREFIX`; raise :class:`BusKeyError` otherwise."""
    parts = str(key).split("/")
    if len(parts) < 3 or "/".join(parts[:2]) != PREFIX:
        raise BusKeyError(f"{key}: not under {PREFIX}/")
    return validate_name(parts[2], f"{key}: cell_id")
