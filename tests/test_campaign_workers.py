"""``cell collect --workers N``: N simulator + controller pairs give the same samples as one
(same ids, labels and cycles; the F/T rows equal up to sensor noise)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bus.testing import free_port
from experiments.campaign import Campaign, worker_endpoints

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"

pytestmark = pytest.mark.slow


def _by_id(path: Path) -> dict[int, tuple[int, tuple[float, ...]]]:
    ds = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=path).writer.load()
    return {int(i): (int(y), tuple(x)) for i, y, x in zip(ds.sample_id, ds.y, ds.X, strict=True)}


def test_two_workers_collect_the_same_samples_as_one_and_resume(tmp_path: Path) -> None:
    one = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "one")
    c1 = one.collect(endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs")
    two = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "two")
    seen: list[int] = []
    c2 = two.collect(runs_root=tmp_path / "runs", workers=2, on_sample=lambda s, ok: seen.append(s.sample_id))
    assert c1["stored_now"] == c2["stored_now"] == 3 and c2["workers"] == 2 and len(c2["run_dirs"]) == 2
    assert sorted(seen) == sorted(s.sample_id for s in one.samples)
    a, b = _by_id(tmp_path / "one"), _by_id(tmp_path / "two")
    assert a.keys() == b.keys() and len(a) == 3
    for sid in a:
        assert a[sid][0] == b[sid][0]
        # the same cycle (seed, offset) on another sim process, bit for bit: every command
        # lands at the driver time of the tick that decided it, and each cycle starts where the
        # reset sim is held (docs/sim.md "Time, lock-step, watchdog")
        assert np.array_equal(np.array(a[sid][1]), np.array(b[sid][1])), (sid, a[sid], b[sid])
    again = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "two")
    assert again.todo == 0 and again.collect(workers=2)["stored_now"] == 0


def test_worker_endpoints_follow_the_given_port() -> None:
    assert worker_endpoints(3, "tcp/127.0.0.1:7450") == ["tcp/127.0.0.1:7450", "tcp/127.0.0.1:7451", "tcp/127.0.0.1:7452"]
    free = worker_endpoints(2, None)
    assert len(set(free)) == 2 and all(e.startswith("tcp/127.0.0.1:") for e in free)


def test_a_profiled_campaign_keeps_each_samples_draws(tmp_path: Path) -> None:
    import json

    from controller.cellfile import load_cell
    from controller.simproc import sim_config, with_profile
    from experiments.campaign import DRAWS_FILE
    from sim.config import from_dict

    cell = with_profile(load_cell(CELL), "realistic")
    c = Campaign.open(cell, task="orientation", samples=2, seed=2, out=tmp_path / "ds")
    assert c.collect(runs_root=tmp_path / "runs", workers=2)["stored_now"] == 2  # the workers run it too
    kept = {k["sample_id"]: k for k in map(json.loads, (tmp_path / "ds" / DRAWS_FILE).read_text().splitlines())}
    sim = from_dict(sim_config(cell))
    for s in c.samples:
        assert kept[s.sample_id]["seed"] == s.seed
        want = sim.sim.profile.draw(s.seed, [x.name for x in sim.sensors]).flat()
        assert kept[s.sample_id]["draws"] == {k: list(v) for k, v in want.items()}


def test_the_workers_of_a_killed_collection_stop(tmp_path: Path) -> None:
    """SIGKILL of ``cell collect --workers 2`` (no handler runs): each worker sees its parent gone
    before its next sample and stops its simulator; nothing of the campaign keeps running."""
    import contextlib
    import signal
    import subprocess
    import sys
    import time

    import psutil

    from classifiers.dataset import DatasetWriter
    from tests.waiting import wait_until

    out = tmp_path / "ds"
    family: list[psutil.Process] = []
    p = subprocess.Popen([sys.executable, "-m", "controller.cli.main", "collect", str(CELL), "--campaign", "seed002",
                          "--out", str(out), "--samples", "200", "--seed", "3", "--workers", "2",
                          "--runs", str(tmp_path / "runs")], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_until(lambda: (out / "manifest.json").exists() and len(DatasetWriter.open(out).load()) >= 2, 120,
                   "two stored samples")
        family = psutil.Process(p.pid).children(recursive=True)
        assert len(family) >= 4  # two workers, each with its simulator (and maybe a recorder)
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        deadline = time.monotonic() + 60
        alive = family
        while alive and time.monotonic() < deadline:
            alive = [q for q in alive if q.is_running() and q.status() != psutil.STATUS_ZOMBIE]
            time.sleep(0.2)
        assert not alive, [q.cmdline() for q in alive]
    finally:
        if p.poll() is None:
            p.kill()
        for q in family:
            with contextlib.suppress(psutil.Error):
                q.kill()
