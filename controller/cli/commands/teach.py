"""``cell teach CELL_ID``: teleoperate the demonstration a running cell asked for (seed 001).

When the learning loop finds no stored strategy near a failure and the cell file says
``learning.demonstrator: operator``, the controller holds the cell in ``teaching`` and waits.
This tool streams :class:`~bus.messages.TeachCommand` steps to the controller's command key
(validated there: finite, within the demonstration skill's speed limits; on a secure cell only
an ``engineer`` may teach), ten a second; the arm follows, and the arm states recorded from the
first move to ``done`` are stored as the demonstration.

From a terminal, the keyboard: ``a``/``d`` -x/+x, ``s``/``w`` -y/+y, ``f``/``r`` -z/+z,
``q``/``e`` turn about z, space: hold, Enter: done (store it), Esc or Ctrl-C: abort. Each key
moves for a quarter second unless repeated (hold it down), so a lost connection stops the arm.

From a file or a pipe (``--script FILE``, ``-`` for stdin), one step per line, checked whole
before anything is sent::

    move VX VY VZ [WX WY WZ] SECONDS   # m/s (and rad/s), world frame, for SECONDS
    hold SECONDS
    done                               # or: abort
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from controller.cli.errors import CliError
from controller.cli.secureargs import add_security_args

ORDER = 47
RATE_HZ = 10.0
KEY_HOLD_S = 0.25
MAX_SCRIPT_STEPS = 10_000
MAX_SCRIPT_BYTES = 1 << 20


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``teach`` subcommand."""
    p = subparsers.add_parser(
        "teach",
        help="teleoperate the demonstration a running cell asks for (learning.demonstrator: operator)",
        description=(
            "When the learning loop finds no stored strategy near a failure and the cell file says "
            "learning.demonstrator: operator (or cell run --demonstrator operator), the controller holds "
            "the cell in 'teaching' and waits for a demonstration. This tool streams teleoperation steps "
            "to it, ten a second (validated there; on a secure cell only an engineer may teach). Keys: "
            "a/d -x/+x, s/w -y/+y, f/r -z/+z, q/e turn about z, space hold, Enter done (stored), Esc or "
            "Ctrl-C abort. --script FILE (- for stdin): one step per line, 'move VX VY VZ [WX WY WZ] "
            "SECONDS', 'hold SECONDS', then 'done' or 'abort'."
        ),
    )
    p.add_argument("cell", metavar="CELL_ID", help="the cell id (the cell file's cell:)")
    p.add_argument("--connect", metavar="ENDPOINT", help="a Zenoh endpoint of the cell (default: tcp/127.0.0.1:7447)")
    p.add_argument("--script", metavar="FILE", help="steps from FILE (- for stdin) instead of the keyboard")
    p.add_argument("--speed", type=float, default=0.01, metavar="M_S", help="keyboard: TCP speed (default 0.01 m/s)")
    p.add_argument("--turn", type=float, default=0.1, metavar="RAD_S", help="keyboard: turn speed (default 0.1 rad/s)")
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="seconds to wait for the cell to ask for a demonstration (default 60)")
    add_security_args(p, "engineer")
    p.set_defaults(func=handler)


# -- the steps ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Step:
    """One scripted step: ``op`` with ``velocity`` (6) for ``seconds``."""

    op: str
    velocity: tuple[float, ...] = (0.0,) * 6
    seconds: float = 0.0


def parse_script(text: str, where: str) -> list[Step]:
    """The steps of a teach script; :class:`CliError` naming ``where:LINE`` for a bad line."""
    steps: list[Step] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        op, args = words[0], words[1:]
        known = op if op in ("move", "hold", "done", "abort") else "step"
        try:
            numbers = [float(a) for a in args]
        except ValueError:
            raise CliError(f"{where}:{n}: {known}: arguments must be numbers") from None
        if not all(math.isfinite(x) for x in numbers):
            raise CliError(f"{where}:{n}: {known}: arguments must be finite")
        if op == "move" and len(numbers) in (4, 7):
            v = (*numbers[:-1], *(0.0,) * (7 - len(numbers)))
            step = Step("move", tuple(v), numbers[-1])
        elif op == "hold" and len(numbers) == 1:
            step = Step("hold", seconds=numbers[0])
        elif op in ("done", "abort") and not numbers:
            step = Step(op)
        else:
            # the line itself is not quoted: the file may be anything but a teach script
            raise CliError(f"{where}:{n}: not a teach step: expected 'move VX VY VZ [WX WY WZ] SECONDS', "
                           "'hold SECONDS', 'done' or 'abort'")
        if not 0.0 <= step.seconds <= 3600.0:
            raise CliError(f"{where}:{n}: {op}: SECONDS must be 0-3600, got {step.seconds:g}")
        steps.append(step)
        if len(steps) > MAX_SCRIPT_STEPS:
            raise CliError(f"{where}: more than {MAX_SCRIPT_STEPS} steps")
    if not steps or steps[-1].op not in ("done", "abort"):
        raise CliError(f"{where}: the script must end with done or abort")
    if any(s.op in ("done", "abort") for s in steps[:-1]):
        raise CliError(f"{where}: done or abort only as the last step")
    return steps


def _script_text(path: str) -> tuple[str, str]:
    if path == "-":
        text = sys.stdin.read(MAX_SCRIPT_BYTES + 1)
        where = "<stdin>"
    else:
        try:
            with Path(path).open("r", encoding="utf-8") as f:
                text = f.read(MAX_SCRIPT_BYTES + 1)
        except (OSError, UnicodeDecodeError) as exc:
            raise CliError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
        where = path
    if len(text) > MAX_SCRIPT_BYTES:
        raise CliError(f"{where}: larger than {MAX_SCRIPT_BYTES} bytes: not a teach script")
    return text, where


def scripted(steps: list[Step]) -> Iterator[tuple[str, tuple[float, ...]]]:
    """``(op, velocity)`` every 1/RATE_HZ s for the steps."""
    for s in steps:
        if s.op in ("done", "abort"):
            yield s.op, (0.0,) * 6
            return
        for _ in range(max(1, round(s.seconds * RATE_HZ))):
            yield ("move", s.velocity) if s.op == "move" else ("hold", (0.0,) * 6)


_KEYS = {"a": (0, -1), "d": (0, 1), "s": (1, -1), "w": (1, 1), "f": (2, -1), "r": (2, 1), "q": (5, -1), "e": (5, 1)}


def keyboard(speed: float, turn: float) -> Iterator[tuple[str, tuple[float, ...]]]:
    """``(op, velocity)`` every 1/RATE_HZ s from the keys pressed (module doc)."""
    import select
    import termios
    import tty

    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    tty.setcbreak(fd)
    v = [0.0] * 6
    until = 0.0
    try:
        while True:
            ready, _, _ = select.select([sys.stdin], [], [], 1.0 / RATE_HZ)
            now = time.monotonic()
            if ready:
                ch = sys.stdin.read(1)
                if ch in ("\n", "\r"):
                    yield "done", (0.0,) * 6
                    return
                if ch == "\x1b":
                    yield "abort", (0.0,) * 6
                    return
                if ch == " ":
                    v, until = [0.0] * 6, now
                elif ch.lower() in _KEYS:
                    axis, sign = _KEYS[ch.lower()]
                    v = [0.0] * 6
                    v[axis] = sign * (speed if axis < 3 else turn)
                    until = now + KEY_HOLD_S
            yield ("move", tuple(v)) if now < until else ("hold", (0.0,) * 6)
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


# -- the session ----------------------------------------------------------------------------------


def handler(args: argparse.Namespace) -> int:
    """Wait for the cell to ask, stream the steps, print the stored demonstration's reply."""
    from bus.errors import BusError
    from bus.keys import CellKeys
    from controller.cli.commands.ctl import _command_key
    from controller.cli.secureargs import identity_of
    from controller.observe.monitor.connect import (
        DEFAULT_ENDPOINT,
        open_tool_session,
        wait_for_queryable,
    )

    where = "teach"
    for name in ("speed", "turn", "wait"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise CliError(f"{where}: --{name} must be positive, got {value:g}")
    steps = None
    if args.script is not None:
        steps = parse_script(*_script_text(args.script))
    elif not sys.stdin.isatty():
        raise CliError(f"{where}: stdin is not a terminal: give the steps with --script FILE (or - for stdin)")
    try:
        keys = CellKeys(args.cell)
    except BusError as exc:
        raise CliError(f"{where}: {exc}") from None
    identity = identity_of(args)
    key = keys.ctl_cmd if identity is None else _command_key(where, keys, args.keys, identity, "teach")
    endpoint = args.connect or DEFAULT_ENDPOINT
    try:
        session = open_tool_session(endpoint, args.keys, identity, args.mode)
    except BusError as exc:
        raise CliError(f"{where}: {exc}") from None
    try:
        if not wait_for_queryable(session, key, min(args.wait, 10.0)):
            raise CliError(f"{where}: no controller of cell {args.cell!r} answers on {endpoint}")
        state = _wait_teaching(session, keys, args.wait)
        if state != "teaching":
            raise CliError(f"{where}: cell {args.cell!r} did not ask for a demonstration within "
                           f"{args.wait:g} s (lifecycle {state or 'unknown'})")
        print(f"teach: cell {args.cell} is waiting for a demonstration", file=sys.stderr, flush=True)
        source = scripted(steps) if steps is not None else keyboard(args.speed, args.turn)
        reply = _stream(session, key, source)
    finally:
        session.close()
    print(json.dumps(reply, sort_keys=True))
    return 0 if reply.get("op") == "done" else 1


def _wait_teaching(session: Any, keys: Any, timeout: float) -> str | None:
    """The cell's lifecycle once it is ``teaching``, or the last seen when ``timeout`` passes."""
    import threading

    from bus.messages import ControllerState
    from bus.pubsub import subscribe_state

    seen: list[str] = []
    teaching = threading.Event()

    def on_state(_key: str, msg: ControllerState) -> None:
        seen.append(msg.lifecycle)
        if msg.lifecycle == "teaching":
            teaching.set()

    sub = subscribe_state(session, keys.ctl_state, ControllerState, on_state)
    try:
        teaching.wait(timeout)
    finally:
        sub.close()
    return "teaching" if teaching.is_set() else (seen[-1] if seen else None)


def _stream(session: Any, key: str, source: Iterator[tuple[str, tuple[float, ...]]]) -> dict[str, Any]:
    """Send every step of ``source`` (paced by it); the last reply's detail."""
    from bus.errors import BusError, BusTimeout, CommandError
    from bus.messages import TeachCommand
    from bus.rpc import CommandClient

    client = CommandClient(session, key, timeout=2.0)
    reply: dict[str, Any] = {}
    period = 1.0 / RATE_HZ
    next_at = time.monotonic()
    try:
        for op, velocity in source:
            try:
                ack = client.call(TeachCommand(id=0, op=op, velocity=velocity, hold_s=2.5 * period))
            except CommandError as exc:
                raise CliError(f"teach {op}: {exc.code}: {exc.reason}") from None
            except BusTimeout:
                raise CliError(f"teach {op}: no reply from the controller within 2 s") from None
            except BusError as exc:  # a step the bus refuses to encode (too fast, NaN)
                raise CliError(f"teach {op}: {exc}") from None
            reply = dict(ack.detail)
            if op in ("done", "abort"):
                break
            next_at += period
            time.sleep(max(0.0, next_at - time.monotonic()))
    except KeyboardInterrupt:
        # best effort: without it the skill times out
        with contextlib.suppress(BusError):
            client.call(TeachCommand(id=0, op="abort", reason="Ctrl-C"))
        raise CliError("teach: interrupted: the demonstration was abandoned", exit_code=1) from None
    finally:
        client.close()
    return reply
