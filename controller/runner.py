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
Every failure a user can cause before a run exists (a bad cell file, a model that does not
load) is a one-line :class:`RunError`.

A run always ends with a summary: :meth:`CellRun.run` returns one whatever ends the run, and
its ``ended`` says what did (:data:`ENDINGS`): ``completed`` (every cycle ran, whatever their
outcomes), ``estop`` (an operator e-stop), ``aborted`` (an operator abort), ``driver_lost``
(the driver's liveliness token went, e.g. the simulator was killed), ``interrupted`` (SIGINT or
SIGTERM: :func:`stop_on_signals`) or ``error`` (the run log could not be written, or anything
unexpected), with a one-line ``reason``. Cycles stopped by an e-stop, an abort, a safety fault
or the driver's loss are counted as ``stopped``, never as failures of an injected error.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the runtime's imports wait for a run: `cell --help` imports this module's users
    import zenoh

    from controller.cellfile import Cell
    from controller.controller import Controller, CycleResult
    from controller.simproc import SimProcess

#: how long the started simulator may take to put its liveliness token on the bus
SIM_START_S = 60.0
#: how long a cell without a simulator waits for its driver
DRIVER_WAIT_S = 10.0
#: how long a simulated cell looks for a driver of its cell id already on its bus before it
#: starts its own simulator (a fresh session hears of the peers it connects to within ~50 ms)
FOREIGN_DRIVER_S = 0.3

Progress = Callable[["CycleResult", "list[CycleResult]"], None]

#: what can end a run (``RunSummary.ended``), with ``cell run``'s exit status for each
ENDINGS: dict[str, int] = {"completed": 0, "estop": 1, "aborted": 1, "driver_lost": 1, "interrupted": 1,
                           "error": 3}
#: ``cell run``'s exit status for bad input (a cell file, model or argument refused before the run)
EXIT_BAD_INPUT = 2
#: cycle outcomes that are a stop, not a judgement of the cycle: counted as ``stopped``
STOPS = frozenset({"estop", "aborted", "fault", "driver_lost", "interrupted"})


class RunError(Exception):
    """A run could not start or go on (bad cell, model, bus or driver); the message is one line."""


class RunInterrupted(BaseException):
    """A signal (SIGINT, SIGTERM) asked the run to end; the message names it. Derives from
    :class:`BaseException`, as :class:`KeyboardInterrupt` does, so no ``except Exception``
    on the way swallows it."""


class stop_on_signals:  # a context manager, named like contextlib's
    """While the block runs, SIGINT and SIGTERM raise :class:`RunInterrupted` in the main
    thread, once: a second signal during the cleanup that follows is only noted, so the
    simulator and the recorder are still stopped. After :meth:`defer` (the run is over, its
    summary written) a signal is only noted. The old handlers come back on exit.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: list[str] = []
        self._raising = True
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, _frame: object) -> None:
        name = signal.Signals(signum).name
        self.received.append(name)
        if self._raising:
            self._raising = False
            raise RunInterrupted(f"{name} received")

    def defer(self) -> None:
        """From now on a signal is only noted (in :attr:`received`)."""
        self._raising = False

    def __enter__(self) -> stop_on_signals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *_: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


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


def with_profile(cell: Cell, name: str | None) -> Cell:
    """``cell`` running the simulator's randomisation profile ``name`` (``hardware.sim.profiles``;
    ``nominal`` or None: nothing drawn); :class:`RunError` naming the cell's profiles if it has
    no such profile."""
    from controller.cellfile import CellError
    from controller.simproc import with_profile as profiled

    try:
        return profiled(cell, name)
    except CellError as exc:
        raise RunError(one_line(exc.problems)) from None


def with_learning(cell: Cell) -> Cell:
    """``cell`` running its ``nets.learning`` net (seed 001's exception-learning loop) instead
    of ``nets.main``; :class:`RunError` if the cell file names none, or has no ``learning:``
    block for it to learn into."""
    spec = cell.spec
    if spec.nets.learning is None or spec.learning is None:
        missing = "nets.learning" if spec.nets.learning is None else "a learning: block"
        raise RunError(f"{cell.path}: --learning needs {missing} in the cell file (docs/learning.md)")
    import petri

    try:
        net = petri.load(cell.resolve(spec.nets.learning), roots=cell.roots)
    except (petri.NetError, OSError) as exc:
        raise RunError(f"{cell.where('nets', 'learning')}: nets.learning: {exc}") from None
    # the bindings of the main net's transitions mean nothing to this one
    from controller.validate import net_tree

    known = {t for n in net_tree(net) for t in n.transitions}
    out = copy.copy(cell)
    out.spec = spec.model_copy(update={"nets": spec.nets.model_copy(update={"main": spec.nets.learning}),
                                       "bindings": {t: c for t, c in spec.bindings.items() if t in known}})
    return out


def with_instances(cell: Cell, *, skills: Mapping[str, Mapping[str, Any]] | None = None,
                   classifiers: Mapping[str, Mapping[str, Any]] | None = None, learning_net: str | None = None,
                   roots: Sequence[str | Path] = ()) -> Cell:
    """``cell`` with more skill and classifier instances (as the cell file writes them:
    ``{"observe": {"type": "observe"}}``), another ``nets.learning`` and more ``paths.roots``, in
    memory (the file is untouched); :class:`RunError` naming the key of an instance that is not
    one. What an experiment needs to run a cell variant without editing its YAML."""
    from pydantic import ValidationError

    from controller.cellfile import ClassifierSpec, SkillSpec

    spec = cell.spec
    try:
        more_skills = {n: SkillSpec.model_validate(dict(v)) for n, v in (skills or {}).items()}
        more_classifiers = {n: ClassifierSpec.model_validate(dict(v)) for n, v in (classifiers or {}).items()}
    except ValidationError as exc:
        err = exc.errors()[0]
        raise RunError(f"{cell.path}: {'.'.join(map(str, err['loc'])) or 'instance'}: {err['msg']}") from None
    update: dict[str, Any] = {
        "skills": {**spec.skills, **more_skills},
        "classifiers": {**spec.classifiers, **more_classifiers},
        "paths": spec.paths.model_copy(update={"roots": [*spec.paths.roots, *map(str, roots)]}),
    }
    if learning_net is not None:
        update["nets"] = spec.nets.model_copy(update={"learning": learning_net})
    out = copy.copy(cell)
    out.spec = spec.model_copy(update=update)
    return out


def with_demonstrator(cell: Cell, who: str) -> Cell:
    """``cell`` with ``learning.demonstrator`` set to ``who`` (``sim``, ``operator``, ``none``);
    :class:`RunError` if it has no ``learning:`` block."""
    spec = cell.spec
    if spec.learning is None:
        raise RunError(f"{cell.path}: --demonstrator needs a learning: block in the cell file (docs/learning.md)")
    if who not in ("sim", "operator", "none"):
        raise RunError(f"--demonstrator {who!r}: one of sim, operator, none")
    out = copy.copy(cell)
    out.spec = spec.model_copy(update={"learning": spec.learning.model_copy(update={"demonstrator": who})})
    return out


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
    from classifiers import model_type
    from classifiers.errors import ClassifierError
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
                kind = model_type(path)  # a snapshot classifier's or a sequence model's
            except (ClassifierError, OSError, ValueError) as exc:
                raise RunError(f"models.{name}: {exc}") from None
            instances[name] = ClassifierSpec(type=kind, model=path)
        update["classifiers"] = instances
    if bindings:
        update["bindings"] = {**spec.bindings, **bindings}
    if net is not None:
        update["nets"] = spec.nets.model_copy(update={"main": str(Path(net).resolve())})
        # the campaign's net and its subnets come from its own directory
        update["paths"] = spec.paths.model_copy(update={"roots": [*spec.paths.roots, str(Path(net).resolve().parent)]})
    out = copy.copy(cell)
    out.spec = spec.model_copy(update=update)
    return out


def check_net(cell: Cell, net: str | Path) -> None:
    """That ``net`` (a campaign's own main net) validates against ``cell``'s skills and
    sensors; :class:`RunError` with the first problem."""
    import petri
    from controller.environment import build_environment

    problems = [str(p) for p in petri.validate(Path(net), build_environment(cell.spec),
                                                   roots=(*cell.roots, Path(net).resolve().parent))]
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
    #: failed cycles by their injected error (``class 3``, ``offset +4.0,+0.0 mm``) or outcome;
    #: only cycles the cell ran to a judgement (never an e-stop, abort, fault or lost driver)
    failures: dict[str, int]
    outcomes: dict[str, int]
    run_dir: Path
    results: list[CycleResult] = field(default_factory=list, repr=False, compare=False)
    #: what ended the run (:data:`ENDINGS`), and why in one line (``None`` when completed)
    ended: str = "completed"
    reason: str | None = None
    #: cycles ended by a stop (:data:`STOPS`: e-stop, abort, safety fault, driver lost)
    stopped: int = 0
    #: the exception-learning loop's counts (:func:`learning_counts`); None: it never ran
    learning: dict[str, Any] | None = None

    @property
    def exit_status(self) -> int:
        """``cell run``'s exit status for this ending (:data:`ENDINGS`)."""
        return ENDINGS.get(self.ended, ENDINGS["error"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON summary (``summary.json``): every field but the per-cycle results."""
        return {"ended": self.ended, "reason": self.reason, "cycles": self.cycles,
                "success_ratio": self.success_ratio, "mean_steps": self.mean_steps,
                "mean_cycle_s": self.mean_cycle_s, "wall_s": self.wall_s, "failures": self.failures,
                "stopped": self.stopped, "outcomes": self.outcomes, "run_dir": str(self.run_dir),
                **(self.learning or {})}


def cycle_learning(result: CycleResult) -> dict[str, int]:
    """What seed 001's loop did in one cycle: ``reached`` (1 if a failure went to it),
    ``found`` (strategies generalised and executed), ``demonstrated`` (demonstrations stored)."""
    recalls = [s for s in result.skills if s["kind"] == "recall_strategy"]
    return {"reached": int(bool(recalls)), "found": sum(1 for s in recalls if s["data"].get("found")),
            "demonstrated": sum(1 for s in result.skills if s["kind"] == "demonstration" and s["event"] == "done")}


def learning_counts(results: list[CycleResult]) -> dict[str, Any] | None:
    """What seed 001's loop did over ``results`` (None if it never ran): ``learning_episodes``
    (cycles that reached it), ``demonstrations`` (stored), ``strategies_used`` (generalised and
    executed), ``solved_without_demonstration`` and ``autonomy`` (their fraction of the episodes)."""
    per = [(r, cycle_learning(r)) for r in results]
    per = [(r, c) for r, c in per if c["reached"]]
    if not per:
        return None
    autonomous = sum(int(r.success and not c["demonstrated"]) for r, c in per)
    return {"learning_episodes": len(per), "demonstrations": sum(c["demonstrated"] for _, c in per),
            "strategies_used": sum(c["found"] for _, c in per),
            "solved_without_demonstration": autonomous, "autonomy": round(autonomous / len(per), 4)}


def summarise(results: list[CycleResult], wall_s: float, run_dir: Path, *, ended: str = "completed",
              reason: str | None = None) -> RunSummary:
    """The summary of a run's cycle results (``ended``/``reason``: what ended it)."""
    n = len(results)
    failures: Counter[str] = Counter(_error_label(r) for r in results if not r.success and r.outcome not in STOPS)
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
        ended=ended,
        reason=reason,
        stopped=sum(r.outcome in STOPS for r in results),
        learning=learning_counts(results),
    )


def write_summary(run_dir: Path, summary: RunSummary) -> RunSummary:
    """Keep ``summary`` as ``run_dir/summary.json`` (durably); when that fails, the summary
    returned says ``ended: error`` and why (it is still printed)."""
    from petri.durable import atomic_write_json

    try:
        atomic_write_json(Path(run_dir) / "summary.json", summary.to_dict(), default=str)
    except OSError as exc:
        reason = f"{Path(run_dir) / 'summary.json'}: {exc.strerror or exc}"
        return dataclasses.replace(summary, ended="error", reason=_join(summary.reason, reason))
    return summary


# -- what a run leaves behind: its recording ------------------------------------------------


def recorded_ft(mcap: str | Path) -> dict[str, Any]:
    """Every F/T stream of a run's recording (``run.mcap``), by sensor
    (:func:`controller.observe.recording.reader.ft_streams`); :class:`RunError` for a file
    that is not a readable recording."""
    from controller.observe.recording.reader import RecordingError, ft_streams

    try:
        return ft_streams(Path(mcap))
    except RecordingError as exc:
        raise RunError(str(exc)) from None


def recorded_messages(mcap: str | Path, topics: list[str]) -> list[Any]:
    """The messages of a run's recording on ``topics`` (e.g. ``/sim/truth``), in log-time
    order; :class:`RunError` for a file that is not a readable recording."""
    from controller.observe.recording.reader import RecordingError, read_messages

    try:
        return list(read_messages(Path(mcap), topics))
    except RecordingError as exc:
        raise RunError(str(exc)) from None


def _join(*reasons: str | None) -> str:
    return "; ".join(r for r in reasons if r)


def _error_label(r: CycleResult) -> str:
    inj = r.injection
    if inj.get("bad_part"):
        return "bad part"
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
def driver(ctl: Controller, cell: Cell, bus: dict[str, Any], *, external: bool = False) -> Iterator[SimProcess | None]:
    """The cell's driver, present while the block runs: a simulated cell's ``python -m sim``
    (yielded; its output in the run directory's ``sim.log``, its temporary files in a
    directory of the run's own that is removed with it), stopped afterwards; otherwise, or
    when ``external`` (e.g. ``cell replay-driver``), the driver already on the bus (``None``)."""
    from controller.simproc import SimProcess

    spec = cell.spec
    if external or not spec.hardware.simulated:
        if not ctl.wait_for_driver(timeout=DRIVER_WAIT_S):
            raise RunError(f"no driver {spec.hardware.driver!r} on the bus (is it running?)")
        yield None
        return
    # Another run of the same cell on the same endpoint (a second `cell run`, a campaign beside
    # a report): our simulator could not listen there, and this controller would drive the other
    # run's simulator beside its own controller. Refused before anything moves.
    if ctl.wait_for_driver(timeout=FOREIGN_DRIVER_S):
        raise RunError(f"{cell.path}: a driver {spec.hardware.driver!r} of cell {spec.cell!r} is already on "
                       f"{bus.get('endpoint')} (another run?): stop it, or run this one on another endpoint "
                       "(--endpoint tcp/127.0.0.1:PORT)")
    log_path = ctl.log.run_dir / "sim.log"
    sim = SimProcess(cell, cell_id=spec.cell, endpoint=bus.get("endpoint"), log_path=log_path,
                     tmp_dir=ctl.log.run_dir / ".sim-tmp")
    try:
        sim.start()
        deadline = time.monotonic() + SIM_START_S
        while not ctl.wait_for_driver(timeout=0.2):
            if not sim.alive():
                status = sim.proc.returncode if sim.proc is not None else None
                raise RunError(f"{cell.path}: the simulator exited with status {status}{_tail(log_path)}")
            if time.monotonic() > deadline:
                raise RunError(f"{cell.path}: the simulator did not come up within {SIM_START_S:g} s"
                               + _tail(log_path))
        yield sim
    finally:
        sim.stop()


class DriverWatch:
    """Watches the driver's liveliness token during a run: when it goes, the run stops (no
    further cycle; the running one ends ``driver_lost``) and :attr:`lost` says why."""

    def __init__(self, ctl: Controller, sim: SimProcess | None) -> None:
        from bus.liveliness import LivelinessWatcher

        self.ctl = ctl
        self.sim = sim
        self.name = ctl.spec.hardware.driver
        self.lost: str | None = None
        self.armed = True
        self._watcher = LivelinessWatcher(ctl.session, ctl.adapter.driver_key, self._on_change)

    def _on_change(self, _key: str, alive: bool) -> None:
        if alive or not self.armed or self.lost is not None:
            return
        rt = self.ctl.runtime
        self.lost = f"the driver {self.name!r} left the bus (its liveliness token went) in cycle {rt.cycle}"
        rt.stop_requested = True
        rt.end_cycle("driver_lost", self.lost)

    def gone(self, wait_s: float = 1.0) -> bool:
        """Whether the driver is gone (its token, or the simulator's process), waiting up to
        ``wait_s`` for the token's loss to arrive (a call that failed may come first)."""
        if self.lost is None and self.sim is not None and not self.sim.alive():
            self._on_change("", False)
        if self.lost is None and self._watcher.wait(self.ctl.adapter.driver_key, alive=False, timeout=wait_s):
            self._on_change("", False)
        return self.lost is not None

    def reason(self) -> str:
        """Why the driver was lost, with the simulator's exit status when it is known."""
        detail = ""
        if self.sim is not None and self.sim.proc is not None:
            with contextlib.suppress(Exception):
                self.sim.proc.wait(timeout=2.0)
            rc = self.sim.proc.returncode
            if rc is not None:
                detail = (f"; the simulator was killed by {signal.Signals(-rc).name}" if rc < 0
                          else f"; the simulator exited with status {rc}")
        return (self.lost or f"the driver {self.name!r} left the bus") + detail

    def close(self) -> None:
        """Stop watching (before the run stops the driver itself)."""
        self.armed = False
        self._watcher.close()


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
        # the recorder stops as soon as it has every message the controller published, and the
        # driver's samples it received (without those a recording can miss the batches that
        # decided the run's last firing: a replay of it then stops short, seen in CI)
        status = rec.stop({**ctl.published_seqs(), **ctl.received_seqs()})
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
        if runs_root is not None:  # run.runs_dir itself was checked with the cell
            from controller.validate import runs_dir_problem

            if (problem := runs_dir_problem(self.runs_root)) is not None:
                raise RunError(f"--runs: {problem}")
        self.record = record
        self.progress = progress
        self.controller: Controller | None = None
        #: the run's directory once it exists (also when the start failed after creating it)
        self.created_dir: Path | None = None
        self.watch: DriverWatch | None = None
        self._stack: ExitStack | None = None
        self._started = False
        self._results: list[CycleResult] = []
        self._t0 = time.monotonic()

    def __enter__(self) -> CellRun:
        from controller.controller import Controller

        self._t0 = time.monotonic()
        with ExitStack() as stack:
            session, bus = stack.enter_context(bus_session(self.cell, self.endpoint))
            ctl = stack.enter_context(Controller(self.cell, session, self._models, runs_root=self.runs_root,
                                                 progress=self._on_result))
            self.created_dir = Path(ctl.log.run_dir)
            if self._overrides:
                ctl.log.keep_json("overrides.json", self._overrides)
            sim = stack.enter_context(driver(ctl, self.cell, bus, external=self.external_driver))
            # closed before the driver is stopped: the run's own stop is not a lost driver
            self.watch = DriverWatch(ctl, sim)
            stack.callback(self.watch.close)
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

    def _on_result(self, result: CycleResult, results: list[CycleResult]) -> None:
        self._results.append(result)
        ctl = self.controller
        if ctl is not None and ctl.log.error is not None:
            raise ctl.log.error  # the log failed on another thread: the run cannot be recorded
        if self.progress is not None:
            self.progress(result, results)

    @property
    def run_dir(self) -> Path:
        """The run's directory (``events.jsonl``, ``summary.json``, ``run.mcap``, ...)."""
        return Path(self._ctl().log.run_dir)

    def run(self, cycles: int | None = None, seed: int | None = None) -> RunSummary:
        """Run ``cycles`` cycles (default: the cell's ``run.cycles``) with error seed ``seed``
        (default ``run.seed``); the summary, also kept as ``summary.json``.

        Whatever ends the run, a summary comes back: its ``ended`` and ``reason`` say what
        ended it (a :class:`RunInterrupted` or :class:`KeyboardInterrupt` is one ending,
        ``interrupted``; the cycles run until then are summarised)."""
        ctl = self._ctl()
        self._results = []
        ended, reason = "completed", None
        try:
            ctl.run(cycles, seed)
        except (RunInterrupted, KeyboardInterrupt) as exc:
            ended, reason = "interrupted", str(exc) or "SIGINT received"
        except Exception as exc:  # every ending gets its summary
            ended, reason = self._failure(exc)
        if ended == "completed":
            ended, reason = self._ending(ctl)
        summary = summarise(self._results, time.monotonic() - self._t0, ctl.log.run_dir, ended=ended,
                            reason=reason)
        return write_summary(ctl.log.run_dir, summary)

    def _failure(self, exc: Exception) -> tuple[str, str]:
        """The ending of a run that raised ``exc``: a lost driver, the log or another error."""
        from controller.episode import EpisodeError

        watch, log = self.watch, self._ctl().log
        if watch is not None and (watch.lost is not None or (isinstance(exc, EpisodeError)
                                                             and (watch.gone() or exc.driver_gone))):
            return "driver_lost", watch.reason()
        if isinstance(exc, OSError):
            where = exc.filename or (log.path if log.error is not None else None)
            return "error", f"{where}: {exc.strerror or exc}" if where else f"{type(exc).__name__}: {exc}"
        return "error", f"{type(exc).__name__}: {exc}"

    def _ending(self, ctl: Controller) -> tuple[str, str | None]:
        """The ending of a run whose cycle loop returned: completed, or stopped early."""
        if self.watch is not None and self.watch.lost is not None:
            return "driver_lost", self.watch.reason()
        if ctl.log.error is not None:
            exc = ctl.log.error
            return "error", f"{ctl.log.path}: {exc.strerror or exc}"
        last = self._results[-1] if self._results else None
        if ctl.runtime.stop_requested and last is not None and last.outcome in ("estop", "aborted"):
            return last.outcome, last.reason or f"operator {last.outcome}"
        if ctl.runtime.stop_requested:  # the stop came between two cycles
            return "aborted", "operator stop between cycles"
        return "completed", None

    def cycle(self, index: int, seed: int, offset: tuple[float, float] | None = None,
              *, bad_part: bool | None = None, reason: str = "campaign") -> CycleResult:
        """One cycle with the hole ``offset`` (m, world x/y) and, if ``bad_part``, the sim's bad
        part injected: a campaign's sample. The first call starts the run (``reason`` goes to
        the lifecycle log)."""
        ctl = self._ctl()
        if not self._started:
            ctl.lifecycle.apply("start", reason)
            self._started = True
        return ctl.run_cycle(index, seed, offset, bad_part)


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


def run_completed(cell: str | Path | Cell, *, cycles: int, seed: int, each: Callable[[CycleResult], None] | None = None,
                  **kwargs: Any) -> RunSummary:
    """:func:`run_cell` for a campaign or an experiment, which needs every cycle: ``each(result)``
    after each cycle; :class:`RunError` if the run could not start or ended early (its
    ``summary.results`` are every cycle's results)."""
    progress = None if each is None else (lambda result, _so_far: each(result))
    summary = run_cell(cell, cycles=cycles, seed=seed, progress=progress, **kwargs)
    if summary.ended != "completed":
        raise RunError(f"{summary.run_dir}: the run ended {summary.ended}: {summary.reason}")
    return summary

