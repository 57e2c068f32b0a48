"""Running a cell from Python: what ``cell run`` and ``cell collect`` do, as functions.

    from controller.runner import run_cell

    summary = run_cell("cells/pih_single_arm.yaml", cycles=5, seed=1,
                       models={"my_dnn": "data/models/dnn_two"},     # a classifier instance
                       bindings={"t1_classified": "my_dnn"})         # ... guarding t1
    print(summary.success_ratio, summary.mean_steps, summary.run_dir)

:func:`run_cell` loads and checks the cell, opens its Zenoh session, starts the simulator when
the cell is simulated (otherwise waits for the driver on the bus), records the run's streams
into ``run.mcap`` unless told not to, runs the cycles and returns a :class:`RunSummary` (also
kept as ``summary.json`` in the run directory). :class:`CellRun` is the same as an object to
hold open, for a campaign that runs cycles of its own choosing (:meth:`CellRun.cycle`).

``models`` and ``bindings`` change the cell *in memory* (:func:`with_overrides`): the cell file
is never rewritten, and the run directory keeps the file as it is plus ``overrides.json``.
Every failure a user can cause (a bad cell file, a model that does not load, no driver) is a
one-line :class:`RunError`.
"""

from __future__ import annotations

import copy
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the runtime's imports wait for a run: `cell --help` imports this module's users
    import zenoh

    from controller.cellfile import Cell
    from controller.controller import Controller, CycleResult

#: how long the started simulator may take to put its liveliness token on the bus
SIM_START_S = 60.0
#: how long a cell without a simulator waits for its driver
DRIVER_WAIT_S = 10.0

Progress = Callable[["CycleResult", "list[CycleResult]"], None]


class RunError(Exception):
    """A run could not start or go on (bad cell, model, bus or driver); the message is one line."""


def one_line(problems: list[str]) -> str:
    """The first problem, and how many more there are."""
    more = f" (and {len(problems) - 1} more problems: see cell validate)" if len(problems) > 1 else ""
    return problems[0] + more


def load(path: str | Path) -> Cell:
    """Read and shape-check a cell file (:func:`controller.cellfile.load_cell`); :class:`RunError`."""
    from controller.cellfile import CellError, load_cell

    try:
        return load_cell(path)
    except CellError as exc:
        raise RunError(one_line(exc.problems)) from None


def with_overrides(
    cell: Cell,
    *,
    models: Mapping[str, str | Path] | None = None,
    bindings: Mapping[str, str] | None = None,
    net: str | Path | None = None,
) -> Cell:
    """A copy of ``cell`` with other classifier models, guard bindings or main net; the file and
    ``cell`` itself are untouched.

    ``models`` maps a classifier instance name to a trained model directory (relative paths are
    taken from the current directory): an instance the cell has keeps its inputs and window and
    gets the new model, a new name becomes an instance of the model's own type. ``bindings``
    (transition -> instance) are put over the cell's ``bindings:``; ``net`` replaces
    ``nets.main``.
    """
    from classifiers.errors import ClassifierError
    from classifiers.storage import read_meta
    from controller.cellfile import ClassifierSpec

    if not models and not bindings and net is None:
        return cell
    spec = cell.spec
    update: dict[str, Any] = {}
    if models:
        instances = dict(spec.classifiers)
        for name, directory in models.items():
            path = str(Path(directory).resolve())
            if name in instances:
                instances[name] = instances[name].model_copy(update={"model": path})
                continue
            try:
                kind = read_meta(Path(path))["type"]
            except (ClassifierError, OSError, ValueError) as exc:
                raise RunError(f"models.{name}: {exc}") from None
            instances[name] = ClassifierSpec(type=kind, model=path)
        update["classifiers"] = instances
    if bindings:
        update["bindings"] = {**spec.bindings, **bindings}
    if net is not None:
        update["nets"] = spec.nets.model_copy(update={"main": str(Path(net).resolve())})
    out = copy.copy(cell)
    out.spec = spec.model_copy(update=update)
    return out


def check_net(cell: Cell, net: str | Path) -> None:
    """That ``net`` (a campaign's own main net) validates against ``cell``'s skills and
    sensors; :class:`RunError` with the first problem."""
    import petri
    from controller.environment import build_environment

    problems = [str(p) for p in petri.validate(Path(net), build_environment(cell.spec))]
    if problems:
        raise RunError(one_line(problems))


def prepare(cell: str | Path | Cell, *, models: Mapping[str, str | Path] | None = None,
            bindings: Mapping[str, str] | None = None) -> tuple[Cell, dict[str, Any]]:
    """The cell (loaded if a path, with the overrides) and its loaded classifier models, after
    every check ``cell validate`` makes; :class:`RunError` with the first problem."""
    from controller.validate import check_loaded

    loaded = load(cell) if isinstance(cell, str | Path) else cell
    loaded = with_overrides(loaded, models=models, bindings=bindings)
    guard_models, problems = check_loaded(loaded)
    if problems:
        raise RunError(one_line(problems))
    return loaded, guard_models


# -- the summary ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSummary:
    """How a run went; :meth:`to_dict` is ``cell run``'s JSON summary."""

    cycles: int
    success_ratio: float
    mean_steps: float
    mean_cycle_s: float
    wall_s: float
    #: failed cycles by their injected error (``class 3``, ``offset +4.0,+0.0 mm``) or outcome
    failures: dict[str, int]
    outcomes: dict[str, int]
    run_dir: Path
    results: list[CycleResult] = field(default_factory=list, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The JSON summary (``summary.json``): every field but the per-cycle results."""
        return {"cycles": self.cycles, "success_ratio": self.success_ratio, "mean_steps": self.mean_steps,
                "mean_cycle_s": self.mean_cycle_s, "wall_s": self.wall_s, "failures": self.failures,
                "outcomes": self.outcomes, "run_dir": str(self.run_dir)}


def summarise(results: list[CycleResult], wall_s: float, run_dir: Path) -> RunSummary:
    """The summary of a run's cycle results."""
    n = len(results)
    failures: Counter[str] = Counter(_error_label(r) for r in results if not r.success)
    return RunSummary(
        cycles=n,
        success_ratio=round(sum(r.success for r in results) / n, 4) if n else 0.0,
        mean_steps=round(sum(r.steps for r in results) / n, 3) if n else 0.0,
        mean_cycle_s=round(sum(r.sim_s for r in results) / n, 3) if n else 0.0,
        wall_s=round(wall_s, 2),
        failures=dict(sorted(failures.items())),
        outcomes=dict(Counter(r.outcome for r in results)),
        run_dir=Path(run_dir),
        results=list(results),
    )


def _error_label(r: CycleResult) -> str:
    inj = r.injection
    if "error_class" in inj:
        return f"class {inj['error_class']}"
    off = inj.get("hole_offset_m")
    if off:
        return "offset " + ",".join(f"{1000 * v:+.1f}" for v in off) + " mm"
    return r.outcome


# -- bus, driver, recorder -------------------------------------------------------------------------


@contextmanager
def bus_session(cell: Cell, endpoint: str | None = None) -> Iterator[tuple[zenoh.Session, dict[str, Any]]]:
    """The cell's session and the ``bus:`` block it was opened with (``endpoint`` replaces the
    block's endpoints); closed on exit."""
    from bus.errors import BusConfigError
    from bus.session import open_session

    bus = dict(cell.spec.bus)
    if endpoint:
        bus.pop("listen", None)
        bus.pop("connect", None)
        bus["endpoint"] = endpoint
    try:
        session = open_session(bus, identity="controller")  # identity: with bus.security only
    except BusConfigError as exc:
        raise RunError(f"{cell.where('bus')}: {exc}") from None
    try:
        yield session, bus
    finally:
        session.close()


@contextmanager
def driver(ctl: Controller, cell: Cell, bus: dict[str, Any], *, external: bool = False) -> Iterator[None]:
    """The cell's driver, present while the block runs: a simulated cell's ``python -m sim``
    (its output in the run directory's ``sim.log``), stopped afterwards; otherwise, or when
    ``external`` (e.g. ``cell replay-driver``), the driver already on the bus."""
    from controller.simproc import SimProcess

    spec = cell.spec
    if external or not spec.hardware.simulated:
        if not ctl.wait_for_driver(timeout=DRIVER_WAIT_S):
            raise RunError(f"no driver {spec.hardware.driver!r} on the bus (is it running?)")
        yield
        return
    log_path = ctl.log.run_dir / "sim.log"
    sim = SimProcess(cell, cell_id=spec.cell, endpoint=bus.get("endpoint"), log_path=log_path).start()
    try:
        deadline = time.monotonic() + SIM_START_S
        while not ctl.wait_for_driver(timeout=0.2):
            if not sim.alive():
                status = sim.proc.returncode if sim.proc is not None else None
                raise RunError(f"{cell.path}: the simulator exited with status {status}{_tail(log_path)}")
            if time.monotonic() > deadline:
                raise RunError(f"{cell.path}: the simulator did not come up within {SIM_START_S:g} s"
                               + _tail(log_path))
        yield
    finally:
        sim.stop()


def _tail(log_path: Path) -> str:
    """``: <the log's last line>``, or nothing."""
    try:
        lines = [ln for ln in log_path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return f": {lines[-1][:300]}" if lines else ""


def tool_endpoint(bus: Mapping[str, Any]) -> str:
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
def recorder(ctl: Controller, cell: Cell, bus: Mapping[str, Any], *, enabled: bool = True) -> Iterator[None]:
    """The run's MCAP recording (``run.mcap`` beside its log, in a process of its own), taking
    everything on the bus while the block runs."""
    if not enabled:
        yield
        return
    from controller.observe.recording.process import RecorderError, RecorderProcess
    from controller.observe.recording.recorder import FILENAME

    run_dir = ctl.log.run_dir
    rec = RecorderProcess(tool_endpoint(bus), cell.spec.cell, run_dir / FILENAME, log_path=run_dir / "recorder.log",
                          metadata={"run": run_dir.name}, keys=(bus.get("security") or {}).get("keys"))
    try:
        rec.start()
    except RecorderError as exc:
        raise RunError(f"{run_dir / FILENAME}: {exc}") from None
    try:
        yield
    finally:
        # the recorder stops as soon as it has every message the controller published
        status = rec.stop(ctl.published_seqs())
        if status not in (0, None):
            ctl.log.write("recorder.failed", status=status)


# -- a run ---------------------------------------------------------------------------------------


class CellRun:
    """A cell's controller with its bus session, driver and recording, between ``with`` and
    exit (or :meth:`close`).

        with CellRun("cells/pih_single_arm.yaml", cycles=3, record=False) as run:
            summary = run.run()

    ``models`` and ``bindings`` are :func:`with_overrides`'s. ``net`` runs another main net,
    for a campaign (checked by :func:`check_net`; it calls no classifier). ``progress`` is called after
    every cycle of :meth:`run` with the result and the results so far.
    """

    def __init__(
        self,
        cell: str | Path | Cell,
        *,
        endpoint: str | None = None,
        runs_root: str | Path | None = None,
        record: bool = True,
        progress: Progress | None = None,
        models: Mapping[str, str | Path] | None = None,
        bindings: Mapping[str, str] | None = None,
        net: str | Path | None = None,
        external_driver: bool = False,
        keys: str | Path | None = None,
    ) -> None:
        self.external_driver = external_driver  # a driver already on the bus, even for a sim cell
        if net is None:
            self.cell, self._models = prepare(cell, models=models, bindings=bindings)
        else:  # a campaign's own net, which calls no classifier
            base = load(cell) if isinstance(cell, str | Path) else cell
            check_net(base, net)
            self.cell, self._models = with_overrides(base, models=models, bindings=bindings, net=net), {}
        if keys is not None:  # --keys: every process of the run on mutual TLS with the cell's ACL
            from controller.security.keys import KeyDirError, secured

            try:
                self.cell = secured(self.cell, keys)
            except KeyDirError as exc:
                raise RunError(f"--keys: {exc}") from None
        self._overrides = {k: v for k, v in {
            "models": {n: str(Path(p).resolve()) for n, p in (models or {}).items()} or None,
            "bindings": dict(bindings) if bindings else None,
            "net": str(Path(net).resolve()) if net is not None else None,
        }.items() if v is not None}
        self.endpoint = endpoint
        self.runs_root = Path(runs_root) if runs_root is not None else Path(self.cell.spec.run.runs_dir)
        self.record = record
        self.progress = progress
        self.controller: Controller | None = None
        self._stack: ExitStack | None = None
        self._started = False
        self._t0 = time.monotonic()

    def __enter__(self) -> CellRun:
        from controller.controller import Controller

        self._t0 = time.monotonic()
        with ExitStack() as stack:
            session, bus = stack.enter_context(bus_session(self.cell, self.endpoint))
            ctl = stack.enter_context(Controller(self.cell, session, self._models, runs_root=self.runs_root,
                                                 progress=self.progress))
            if self._overrides:
                ctl.log.keep_json("overrides.json", self._overrides)
            stack.enter_context(driver(ctl, self.cell, bus, external=self.external_driver))
            stack.enter_context(recorder(ctl, self.cell, bus, enabled=self.record))
            self.controller = ctl
            self._stack = stack.pop_all()
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the recording and the simulator, close the controller and the session."""
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.close()

    def _ctl(self) -> Controller:
        if self.controller is None or self._stack is None:
            raise RuntimeError("CellRun is not open: use it in a with block")
        return self.controller

    @property
    def run_dir(self) -> Path:
        """The run's directory (``events.jsonl``, ``summary.json``, ``run.mcap``, ...)."""
        return Path(self._ctl().log.run_dir)

    def run(self, cycles: int | None = None, seed: int | None = None) -> RunSummary:
        """Run ``cycles`` cycles (default: the cell's ``run.cycles``) with error seed ``seed``
        (default ``run.seed``); the summary, also kept as ``summary.json``."""
        ctl = self._ctl()
        results = ctl.run(cycles, seed)
        summary = summarise(results, time.monotonic() - self._t0, ctl.log.run_dir)
        ctl.log.keep_json("summary.json", summary.to_dict())
        return summary

    def cycle(self, index: int, seed: int, offset: tuple[float, float] | None = None,
              *, reason: str = "campaign") -> CycleResult:
        """One cycle with the hole ``offset`` (m, world x/y) injected: a campaign's sample.
        The first call starts the run (``reason`` goes to the lifecycle log)."""
        ctl = self._ctl()
        if not self._started:
            ctl.lifecycle.apply("start", reason)
            self._started = True
        return ctl.run_cycle(index, seed, offset)


def run_cell(
    cell: str | Path | Cell,
    *,
    cycles: int | None = None,
    seed: int | None = None,
    endpoint: str | None = None,
    runs_root: str | Path | None = None,
    record: bool = True,
    progress: Progress | None = None,
    models: Mapping[str, str | Path] | None = None,
    bindings: Mapping[str, str] | None = None,
    keys: str | Path | None = None,
) -> RunSummary:
    """Run ``cycles`` cycles of a cell (a path or a loaded :class:`~controller.cellfile.Cell`)
    and return the summary: ``cell run`` without the command line. See :class:`CellRun`."""
    with CellRun(cell, endpoint=endpoint, runs_root=runs_root, record=record, progress=progress,
                 models=models, bindings=bindings, keys=keys) as run:
        return run.run(cycles, seed)
