"""``cell collect --scheduler ADDRESS``: a real Dask scheduler and two worker processes on
loopback collect a small campaign, the same samples as a local collection of the same seeds
(ids, labels, cycles and F/T rows, bit for bit)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bus.testing import free_port
from experiments import cluster
from experiments.campaign import Campaign, CampaignError

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"

pytestmark = pytest.mark.slow


def _by_id(path: Path) -> dict[int, tuple[int, int, tuple[float, ...]]]:
    ds = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=path).writer.load()
    return {int(i): (int(y), int(c), tuple(x)) for i, y, c, x in zip(ds.sample_id, ds.y, ds.extra["cycle"], ds.X, strict=True)}


def test_a_dask_cluster_collects_the_same_samples_as_one_local_pair(tmp_path: Path) -> None:
    local = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "local")
    assert local.collect(endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs")["stored_now"] == 3
    with cluster.local_cluster(2, tmp_path, cwd=ROOT) as address:
        seen: list[int] = []
        remote = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "remote")
        out = cluster.collect_on(remote, address, runs_root=tmp_path / "runs",
                                 on_sample=lambda s, ok: seen.append(s.sample_id))
        assert out["stored_now"] == 3 and out["workers"] == 2 and out["scheduler"] == address
        assert sorted(seen) == sorted(s.sample_id for s in local.samples)
        # resumed: nothing left to run, nothing stored twice
        again = Campaign.open(CELL, task="orientation", samples=3, seed=5, out=tmp_path / "remote")
        assert again.todo == 0 and cluster.collect_on(again, address)["stored_now"] == 0
    # both workers ran pairs of their own (one run directory each)
    assert len([p for p in (tmp_path / "runs").iterdir() if p.is_dir()]) == 3
    a, b = _by_id(tmp_path / "local"), _by_id(tmp_path / "remote")
    assert a.keys() == b.keys() and len(a) == 3
    for sid in a:  # bit for bit: the same seeds give the same samples wherever they run
        assert a[sid] == b[sid], (sid, a[sid], b[sid])


def test_a_bad_or_absent_scheduler_is_a_one_line_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    c = Campaign.open(CELL, task="orientation", samples=1, seed=5, out=tmp_path / "ds")
    with pytest.raises(CampaignError, match=r"--scheduler 'localhost': not a Dask scheduler address"):
        cluster.collect_on(c, "localhost")
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)
    with pytest.raises(CampaignError, match=r"--scheduler tcp://127\.0\.0\.1:\d+: cannot connect") as err:
        cluster.collect_on(c, f"tcp://127.0.0.1:{free_port()}")
    assert "\n" not in str(err.value)
    assert len(c.writer.load()) == 0


def test_cell_collect_refuses_a_bad_scheduler_address_in_one_line(tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "controller.cli.main", "collect", str(CELL), "--campaign", "seed002",
                        "--out", str(tmp_path / "ds"), "--samples", "1", "--scheduler", "nowhere"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert p.stderr.count("\n") == 1 and "--scheduler 'nowhere': not a Dask scheduler address" in p.stderr, p.stderr
    p = subprocess.run([sys.executable, "-m", "controller.cli.main", "collect", str(CELL), "--campaign", "seed002",
                        "--out", str(tmp_path / "ds"), "--samples", "1", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and p.stderr.count("\n") == 1 and "--workers and --scheduler" in p.stderr, p.stderr
