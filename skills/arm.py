"""One arm as skills see it: commands out over the bus, the latest state in.

The controller creates one :class:`ArmLink` per arm and feeds it every ``arm.state``; skills
call :meth:`impedance`, :meth:`guarded`, :meth:`stop` and :meth:`gripper`. Commands are sent
without waiting (the reply arrives on a Zenoh thread); a refusal is kept until the skill that
sent it takes it with :meth:`take_refusal` and fails with the driver's reason.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from bus.errors import BusTimeout, CommandError
from bus.messages import ArmState, Command, Gripper, GuardedMove, ImpedanceTarget, Stop
from bus.rpc import CommandClient

#: statuses after which a motion command is over (protocol §6.2)
SETTLED = frozenset({"holding", "guard_hit", "guard_expired", "stopped", "watchdog", "fault"})


class ArmLink:
    """Commands and state of one arm.

    ``on_command(arm, cmd)`` is called for every command sent, so the controller can log it.
    """

    def __init__(
        self,
        name: str,
        client: CommandClient,
        wrist_sensor: str | None = None,
        on_command: Callable[[str, Command], None] | None = None,
    ) -> None:
        self.name = name
        self.wrist_sensor = wrist_sensor
        self._client = client
        self._on_command = on_command
        self._lock = threading.Lock()
        self._refusal: str | None = None
        self.state: ArmState | None = None
        self.last_cmd_id = 0

    # -- state in ---------------------------------------------------------------------------

    def on_state(self, state: ArmState) -> None:
        """Feed the newest ``arm.state``."""
        self.state = state

    @property
    def pose(self) -> np.ndarray:
        """Measured TCP pose ``[x, y, z, qx, qy, qz, qw]`` (zeros before the first state)."""
        return np.asarray(self.state.pose) if self.state is not None else np.zeros(7)

    @property
    def target(self) -> np.ndarray:
        """Current impedance target pose."""
        return np.asarray(self.state.target) if self.state is not None else self.pose

    def settled(self, cmd_id: int) -> str | None:
        """The arm's status if the command ``cmd_id`` is the current one and its motion is
        over, else None (still moving, or the driver has not seen the command yet)."""
        st = self.state
        if st is None or st.cmd_id != cmd_id:
            return None
        return st.status if st.status in SETTLED else None

    def take_refusal(self) -> str | None:
        """The reason of the last refused command, once."""
        with self._lock:
            reason, self._refusal = self._refusal, None
        return reason

    # -- commands out -----------------------------------------------------------------------

    def send(self, cmd: Command) -> int:
        """Send ``cmd`` without waiting; return its id."""
        cid = self._client.send(cmd, self._on_reply)
        self.last_cmd_id = cid
        if self._on_command is not None:
            self._on_command(self.name, cmd)
        return cid

    def _on_reply(self, reply: Any) -> None:
        if isinstance(reply, CommandError | BusTimeout):
            with self._lock:
                self._refusal = str(reply)

    def impedance(
        self,
        pose: Sequence[float],
        stiffness: Sequence[float],
        damping: Sequence[float],
        ramp_s: float = 0.0,
        primitive: str | None = None,
    ) -> int:
        """Move the impedance target to ``pose`` over ``ramp_s`` seconds."""
        return self.send(ImpedanceTarget(
            id=0, pose=_floats(pose), stiffness=_floats(stiffness), damping=_floats(damping),
            ramp_s=float(ramp_s), primitive=primitive,
        ))

    def guarded(
        self,
        twist: Sequence[float],
        guard: str,
        f_limit: float,
        *,
        timeout_s: float = 10.0,
        max_distance_m: float | None = None,
        sensor: str | None = None,
        stiffness: Sequence[float] | None = None,
        damping: Sequence[float] | None = None,
        primitive: str | None = None,
    ) -> int:
        """A guarded Cartesian velocity move (seed 002's move_max / move_min), evaluated by
        the driver at the sensor rate."""
        return self.send(GuardedMove(
            id=0, twist=_floats(twist), guard=guard, f_limit=float(f_limit),
            timeout_s=float(timeout_s),
            max_distance_m=None if max_distance_m is None else float(max_distance_m),
            sensor=sensor,
            stiffness=None if stiffness is None else _floats(stiffness),
            damping=None if damping is None else _floats(damping),
            primitive=primitive,
        ))

    def stop(self) -> int:
        """Hold the current pose now."""
        return self.send(Stop(id=0))

    def halt(self) -> Stop:
        """Hold the current pose now, the fastest way the port has (a safety stop's first
        half; a port without ``halt`` sends nothing here). Returns the stop with its id: send
        it next with :meth:`send`, for the reply (several arms: halt them all, then send)."""
        halt = getattr(self._client, "halt", None)
        return halt(Stop(id=0)) if halt is not None else Stop(id=0)

    def gripper(self, action: str, width_m: float | None = None, force_n: float | None = None) -> int:
        """Open or close the gripper."""
        return self.send(Gripper(id=0, action=action, width_m=width_m, force_n=force_n))


def _floats(values: Sequence[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)
