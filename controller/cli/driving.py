"""What ``cell run`` and ``cell collect`` share: the bus session and the driver of a cell.

:func:`bus_session` opens the cell's Zenoh session (``--endpoint`` overrides the cell file's);
:func:`driver` makes sure the cell's driver is there while a controller runs: for a simulated
cell it starts ``python -m sim`` (its output in the run directory) and stops it afterwards,
otherwise it waits for the driver's liveliness token. :func:`recorder` records the run into
``run.mcap`` beside its log (:mod:`controller.observe.recording`), in a process of its own.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from controller.cli.errors import CliError


@contextmanager
def bus_session(cell: Any, endpoint: str | None) -> Iterator[tuple[Any, dict[str, Any]]]:
    """The cell's session and the ``bus:`` block it was opened with; closed on exit."""
    from bus.errors import BusConfigError
    from bus.session import open_session

    bus = dict(cell.spec.bus)
    if endpoint:
        bus.pop("listen", None)
        bus.pop("connect", None)
        bus["endpoint"] = endpoint
    try:
        session = open_session(bus)
    except BusConfigError as exc:
        raise CliError(f"{cell.where('bus')}: {exc}") from None
    try:
        yield session, bus
    finally:
        session.close()


@contextmanager
def driver(ctl: Any, bus: dict[str, Any]) -> Iterator[None]:
    """The cell's driver, present while the block runs."""
    from controller.simproc import SimProcess, SimProcessError

    spec = ctl.spec
    if not spec.hardware.simulated:
        if not ctl.wait_for_driver(timeout=10.0):
            raise CliError(f"no driver {spec.hardware.driver!r} on the bus (is it running?)")
        yield
        return
    sim = SimProcess(ctl.cell.path, cell_id=spec.cell, endpoint=bus.get("endpoint"),
                     log_path=ctl.log.run_dir / "sim.log").start()
    try:
        try:
            sim.wait_alive(ctl._driver, ctl._driver_key)
        except SimProcessError as exc:
            raise CliError(f"{ctl.cell.path}: {exc}") from None
        yield
    finally:
        sim.stop()


def tool_endpoint(bus: dict[str, Any]) -> str:
    """The endpoint a tool (recorder, monitor) of the same cell connects to."""
    from bus.session import DEFAULT_ENDPOINT

    for key in ("connect", "listen"):
        eps = bus.get(key)
        if isinstance(eps, str):
            return eps
        if eps:
            return str(eps[0])
    return str(bus.get("endpoint", DEFAULT_ENDPOINT))


@contextmanager
def recorder(ctl: Any, bus: dict[str, Any], *, enabled: bool = True) -> Iterator[None]:
    """The run's MCAP recording, taking everything on the bus while the block runs."""
    if not enabled:
        yield
        return
    from controller.observe.recording.process import RecorderError, RecorderProcess
    from controller.observe.recording.recorder import FILENAME

    run_dir = ctl.log.run_dir
    rec = RecorderProcess(tool_endpoint(bus), ctl.spec.cell, run_dir / FILENAME, log_path=run_dir / "recorder.log",
                          metadata={"run": run_dir.name})
    try:
        rec.start()
    except RecorderError as exc:
        raise CliError(f"{run_dir / FILENAME}: {exc}") from None
    try:
        yield
    finally:
        status = rec.stop(ctl.published_seqs())
        if status not in (0, None):
            ctl.log.write("recorder.failed", status=status)


def tool_session(command: str, connect: str | None) -> tuple[Any, str]:
    """A tool's session joined to ``connect`` (default: the shipped cells' endpoint) and that
    endpoint; a bad endpoint is a one-line :class:`CliError` naming ``command``."""
    from bus.errors import BusError
    from controller.observe.monitor.connect import DEFAULT_ENDPOINT, open_tool_session

    endpoint = connect or DEFAULT_ENDPOINT
    try:
        return open_tool_session(endpoint), endpoint
    except BusError as exc:
        raise CliError(f"{command}: {exc}") from None


def stop_on_signals() -> Any:
    """A ``threading.Event`` set by SIGINT or SIGTERM: how a serving tool is told to finish."""
    import signal
    import threading

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop
