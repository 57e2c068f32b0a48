"""A campaign on a Dask cluster: ``cell collect --scheduler ADDRESS``.

The same campaign as :meth:`experiments.campaign.Campaign.collect`, its samples run by the
workers of a Dask ``distributed`` scheduler (``dask scheduler`` and ``dask worker ADDRESS``
processes, on this machine or others). Each sample is one task; a worker process keeps one
simulator + controller pair warm across the tasks it runs (:class:`CellRuns`, a worker plugin
that closes it when the worker stops), so a cluster of N worker processes runs N pairs. This
process stores every sample as its task finishes, as the local collection does: a campaign cut
short (Ctrl-C, a lost scheduler) keeps what it stored and resumes from there. A sample depends
only on its seed and offset, so the dataset holds the same samples as a local collection, bit
for bit.

What the workers need: petricell installed with the ``distributed`` extra, and the cell's
files at the same path as here (one checkout on a shared filesystem, or the same checkout on
every machine). A worker whose cell file differs from ours (its SHA-256) refuses the task
instead of collecting another cell's samples. Start workers with ``--nthreads 1``: a worker's
pair runs one cycle at a time (more threads only queue behind it).

Dask's wire protocol pickles, so a scheduler is trusted as code is: use one on a network you
control, and TLS (``tls://`` addresses, with Dask's own ``distributed.comm.tls`` settings) to
keep others out. Tasks here carry only plain data (paths, seeds, offsets; rows and draws back).
"""

from __future__ import annotations

import contextlib
import hashlib
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import distributed

from experiments.campaign import (
    NET,
    CampaignError,
    Sample,
    pending,
    sample_of,
    worker_endpoints,
)

if TYPE_CHECKING:
    from experiments.campaign import Campaign

PLUGIN = "petricell-cell-runs"
#: how long to wait for the scheduler to answer, and for a first worker to join it (s)
CONNECT_TIMEOUT_S = 20.0
#: a task whose worker died is run again on another this many times (Dask's own count)
TASK_RETRIES = 1
_SCHEMES = ("tcp://", "tls://", "inproc://", "ws://", "wss://", "ucx://")


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file (the cell file a worker must share with the client)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_address(address: str) -> str:
    """``address`` if it is a Dask scheduler address (``tcp://HOST:PORT``, ``tls://...``)."""
    if not address.startswith(_SCHEMES) or ":" not in address.split("://", 1)[1]:
        raise CampaignError(f"--scheduler {address!r}: not a Dask scheduler address (e.g. tcp://127.0.0.1:8786)")
    return address


class CellRuns(distributed.WorkerPlugin):
    """Worker plugin: the worker's open :class:`controller.runner.CellRun`, for one campaign
    job (cell file, profile, runs directory, recording) at a time, opened by the first task
    that needs it and closed when the worker stops or a task of another job comes."""

    name = PLUGIN

    def setup(self, worker: Any = None) -> None:
        """Called by the worker when the plugin is registered."""
        self.lock = threading.Lock()
        self._key: tuple[Any, ...] | None = None
        self._run: Any = None

    def teardown(self, worker: Any = None) -> None:
        """Called by the worker as it stops: stop the simulator and the controller."""
        with self.lock:
            self.drop()

    def drop(self) -> None:
        """Close the open pair, if any (call with :attr:`lock` held)."""
        run, self._run, self._key = self._run, None, None
        if run is not None:
            run.close()

    def run_for(self, job: dict[str, Any]) -> Any:
        """The open CellRun for ``job`` (call with :attr:`lock` held)."""
        key = (job["cell"], job["digest"], job["profile"], job["runs_root"], job["record"])
        if self._key == key:
            return self._run
        self.drop()
        from controller.runner import CellRun, load, with_profile

        path = Path(job["cell"])
        if not path.is_file():
            raise CampaignError(f"{path}: no such cell file on this worker (workers need the cell's files at the same path)")
        if file_digest(path) != job["digest"]:
            raise CampaignError(f"{path}: this worker's cell file differs from the client's (another checkout?)")
        cell = with_profile(load(path), job["profile"])
        run = CellRun(cell, endpoint=worker_endpoints(1, None)[0], runs_root=job["runs_root"],
                      record=job["record"], net=cell.base_dir / NET)
        run.__enter__()
        self._key, self._run = key, run
        return run


def run_sample(job: dict[str, Any], sid: int, index: int, seed: int,
               offset: tuple[float, float]) -> tuple[int, list[float] | None, dict[str, Any]]:
    """The task: one sample on this worker's pair -> ``(sample id, row or None, draws)``."""
    worker = distributed.get_worker()
    runs = worker.plugins.get(PLUGIN)
    if runs is None:
        raise CampaignError("this worker has no petricell plugin (registered by the client)")
    with runs.lock:
        cell_run = runs.run_for(job)

        def one(i: int, s: int, off: tuple[float, float]) -> Any:
            return cell_run.cycle(i, s, off, reason=f"campaign {job['name']}/{job['task']}")

        try:
            row, draws = sample_of(one, index, seed, tuple(offset), job["sensors"])
        except Exception:
            runs.drop()  # a pair that failed mid-cycle is not reused: the next task opens a fresh one
            raise
    return sid, None if row is None else row.tolist(), draws


def collect_on(campaign: Campaign, address: str, *, runs_root: str | Path | None = None, record: bool = False,
               on_sample: Callable[[Sample, bool], None] | None = None) -> dict[str, Any]:
    """Collect ``campaign``'s pending samples on the cluster at ``address``; what
    :meth:`Campaign.collect` returns, with ``"scheduler"`` and ``"workers"`` (how many had
    joined when the collection started)."""
    check_address(address)
    t0 = time.monotonic()
    todo = list(pending(campaign.samples, campaign.writer))
    sim = campaign.cell.spec.hardware.sim
    path = Path(campaign.cell.path).resolve()
    job = {"cell": str(path), "digest": file_digest(path), "profile": sim.profile if sim is not None else None,
           "name": campaign.name, "task": campaign.task,
           "runs_root": None if runs_root is None else str(Path(runs_root).resolve()),
           "record": record, "sensors": campaign.sensors}
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"--scheduler {address}: cannot connect ({type(exc).__name__}: {exc})") from None
    stored = missed = 0
    by_id = {s.sample_id: s for s in todo}
    try:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise CampaignError(f"--scheduler {address}: no worker joined within {CONNECT_TIMEOUT_S:g} s") from None
        workers = len(client.scheduler_info(n_workers=-1)["workers"])
        client.register_plugin(CellRuns(), name=PLUGIN)
        futures = [client.submit(run_sample, job, s.sample_id, s.index, s.seed, s.offset, pure=False,
                                 retries=TASK_RETRIES)
                   for s in todo]
        try:
            for fut in distributed.as_completed(futures, loop=client.loop):
                try:
                    sid, row, draws = fut.result()
                except CampaignError:
                    raise
                except Exception as exc:
                    raise CampaignError(f"{campaign.out}: a worker failed ({type(exc).__name__}: {exc}); "
                                        "the samples stored so far are kept") from None
                if campaign.store_result(by_id[sid], row, draws, on_sample):
                    stored += 1
                else:
                    missed += 1
        finally:
            client.cancel([f for f in futures if not f.done()])
    finally:
        client.close()
    ds = campaign.writer.load()
    return {"dataset": str(campaign.out), "samples": len(ds), "stored_now": stored, "missed": missed,
            "counts": ds.manifest["counts"], "wall_s": round(time.monotonic() - t0, 1),
            "scheduler": address, "workers": workers}


@contextlib.contextmanager
def local_cluster(workers: int, log_dir: Path, *, cwd: Path | None = None) -> Iterator[str]:
    """A ``dask scheduler`` and ``workers`` single-thread ``dask worker`` processes on loopback,
    each logging into ``log_dir``; yields the scheduler's address once every worker has joined
    (for tests and benchmarks: a real cluster on one machine). Workers are stopped first, so
    each closes its simulator (:class:`CellRuns`)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen[bytes]] = []
    with contextlib.ExitStack() as logs:
        def start(name: str, args: list[str]) -> None:
            log = logs.enter_context(open(Path(log_dir) / f"{name}.log", "wb"))
            procs.append(subprocess.Popen([sys.executable, "-m", *args], cwd=cwd, stdout=log, stderr=log))

        try:
            start("scheduler", ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                                "--no-dashboard"])
            for i in range(workers):
                start(f"worker{i}", ["distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                                     "--no-dashboard", "--host", "127.0.0.1", "--death-timeout", "60"])
            with distributed.Client(address, timeout=30, set_as_default=False) as client:
                client.wait_for_workers(workers, timeout=60)
            yield address
        finally:
            for p in reversed(procs):
                p.terminate()
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
