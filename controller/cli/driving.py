"""What ``cell run`` and ``cell collect`` share: the bus session and the driver of a cell.

:func:`bus_session` opens the cell's Zenoh session (``--endpoint`` overrides the cell file's);
:func:`driver` makes sure the cell's driver is there while a controller runs: for a simulated
cell it starts ``python -m sim`` (its output in the run directory) and stops it afterwards,
otherwise it waits for the driver's liveliness token.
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
