"""What the serving ``cell`` tools share: a tool's session and stopping on a signal.

Running a cell (its session, its driver or simulator, its recording) is
:mod:`controller.runner`'s, which ``cell run`` and ``cell collect`` call.
"""

from __future__ import annotations

from typing import Any

from controller.cli.errors import CliError
from controller.runner import tool_endpoint

__all__ = ["stop_on_signals", "tool_endpoint", "tool_session"]


def tool_session(command: str, connect: str | None, keys: str | None = None,
                 identity: str | None = None, mode: str = "peer") -> tuple[Any, str]:
    """A tool's session joined to ``connect`` (default: the shipped cells' endpoint) and that
    endpoint; with ``keys``, on mutual TLS as ``identity``. A bad endpoint or key directory is
    a one-line :class:`CliError` naming ``command``."""
    from bus.errors import BusError
    from controller.observe.monitor.connect import DEFAULT_ENDPOINT, open_tool_session

    endpoint = connect or DEFAULT_ENDPOINT
    try:
        return open_tool_session(endpoint, keys, identity, mode), endpoint
    except BusError as exc:
        raise CliError(f"{command}: {exc}") from None


def stop_on_signals() -> Any:
    """A :class:`bus.stopflag.StopFlag` set by SIGINT or SIGTERM: how a serving tool is told
    to finish (not a ``threading.Event``: setting one in a handler can deadlock)."""
    import signal

    from bus.stopflag import StopFlag

    stop = StopFlag()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
