"""A live cell in the Foxglove app: ``cell monitor CELL_ID --foxglove [--port P]``.

A Foxglove WebSocket server (foxglove-sdk) fed by a :class:`~controller.observe.recording.logger.CellLogger`:
the same topics and schemas as a recording, so a layout (Plot of ``/ft/wrist.force_norm``,
State Transitions of ``/ctl/marking.active`` and ``/ctl/state.lifecycle``) works live and on
``run.mcap`` alike. Connect the app to ``ws://HOST:PORT``. Read-only, like the monitor: the
server offers no services and no client publishing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import foxglove
import zenoh

from controller.observe.recording.logger import CellLogger

DEFAULT_PORT = 8765


class BridgeError(RuntimeError):
    """The WebSocket server could not start (e.g. the port is taken)."""


class Bridge:
    """Serves cell ``cell_id`` to Foxglove on ``host:port`` until closed (port 0: any free)."""

    def __init__(self, session: zenoh.Session, cell_id: str, *, host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT) -> None:
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=f"petricell {cell_id}", host=host, port=port,
                                                context=self.context)
        except Exception as exc:  # the SDK raises its own RuntimeError subclasses
            raise BridgeError(f"cannot serve on {host}:{port}: {str(exc).strip().splitlines()[0]}") from None
        self.host = host
        self.port = self.server.port
        self.logger = CellLogger(session, cell_id, self.context)

    @property
    def url(self) -> str:
        """What to open in the Foxglove app."""
        return f"ws://{self.host}:{self.port}"

    def close(self) -> None:
        """Stop logging and serving."""
        self.logger.close()
        self.server.stop()

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def serve(session: zenoh.Session, cell_id: str, stop: threading.Event, *, host: str = "127.0.0.1",
          port: int = DEFAULT_PORT, started: Callable[[Bridge], None] | None = None) -> None:
    """Run a :class:`Bridge` until ``stop`` is set."""
    with Bridge(session, cell_id, host=host, port=port) as bridge:
        if started is not None:
            started(bridge)
        stop.wait()
