"""The controller's decimated F/T recording (``ft.jsonl``) over real Zenoh on loopback."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from bus.keys import CellKeys
from bus.messages import WrenchBatch
from bus.pubsub import Publisher
from bus.testing import loopback_pair
from controller.ftrecord import FtRecorder, enabled, read_ft
from controller.runplot import add_stream, collect

KEYS = CellKeys("ftrec")


def test_every_batch_becomes_one_row(tmp_path: Path) -> None:
    with loopback_pair() as (a, b, _port):
        rec = FtRecorder(b, KEYS, tmp_path)
        pub = Publisher(a, KEYS.ft("wrist"), WrenchBatch)
        time.sleep(0.5)  # the subscriber's declaration reaches the publisher's side
        for i in range(20):
            w = np.zeros((10, 6))
            w[:, 2] = float(i)
            w[3, 0] = 100.0  # one spike per batch: the peak keeps it, the mean smooths it
            pub.put(WrenchBatch(seq=i, t=np.arange(10) * 0.001 + i * 0.01, wrench=w))
            time.sleep(0.03)  # slower than the 100 Hz rows: every batch is recorded
        for i in range(50):  # a burst: the newest batch per 10 ms wake-up, the rest never decoded
            pub.put(WrenchBatch(seq=100 + i, t=np.array([1.0 + i * 1e-4]), wrench=np.zeros((1, 6))))
        deadline = time.monotonic() + 5
        while rec.rows < 21 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.05)
        pub.close()
        rec.close()
    rows = read_ft(tmp_path)
    # one row per batch while batches come slower than the wake-ups (a loaded machine may
    # oversleep one), and the burst's newest batch last
    slow = [r for r in rows if r["n"] == 10]
    assert len(slow) >= 15 and len(rows) - len(slow) <= 10, len(rows)
    assert rows[-1]["t"] == pytest.approx(1.0049)
    for r in slow:
        i = round((r["t"] - 0.009) / 0.01)  # batch i: fz = i, one 100 N fx spike
        assert r["sensor"] == "wrist"
        assert r["mean"][:3] == [10.0, 0.0, float(i)]
        assert r["peak_n"] == pytest.approx(float(np.hypot(100.0, i)), abs=1e-3)


def test_read_ft_skips_a_cut_last_line_and_names_a_bad_one(tmp_path: Path) -> None:
    assert read_ft(tmp_path) == []
    row = {"wall": 1.0, "t": 0.5, "sensor": "wrist", "n": 1, "mean": [0, 0, 1, 0, 0, 0], "peak_n": 1.0}
    (tmp_path / "ft.jsonl").write_text(json.dumps(row) + "\n" + '{"wall": 2')
    assert read_ft(tmp_path) == [row]
    (tmp_path / "ft.jsonl").write_text("{bad\n" + json.dumps(row) + "\n")
    with pytest.raises(ValueError, match=r"ft\.jsonl:1"):
        read_ft(tmp_path)


def test_env_turns_it_on(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("PETRICELL_RECORD_FT", raising=False)
    assert not enabled()
    monkeypatch.setenv("PETRICELL_RECORD_FT", "1")
    assert enabled()
    monkeypatch.setenv("PETRICELL_RECORD_FT", "0")
    assert not enabled()


def test_stream_rows_land_in_their_cycle_on_the_plot_axis() -> None:
    events = [
        {"type": "cycle", "cycle": 0, "t": 1.0, "wall": 100.0},
        {"type": "cycle.end", "cycle": 0, "t": 3.0, "wall": 102.0, "outcome": "success"},
        {"type": "cycle", "cycle": 1, "t": 0.5, "wall": 103.0},
        {"type": "cycle.end", "cycle": 1, "t": 1.5, "wall": 104.0, "outcome": "failed"},
    ]
    rows = [
        {"wall": 99.0, "t": 9.0, "sensor": "s", "mean": [1, 0, 0]},     # before: left out
        {"wall": 101.0, "t": 2.0, "sensor": "s", "mean": [3, 4, 0]},    # cycle 0, x = 1
        {"wall": 103.1, "t": 2.9, "sensor": "s", "mean": [1, 0, 0]},    # old epoch after reset: out
        {"wall": 103.5, "t": 1.0, "sensor": "s", "mean": [0, 0, 2]},    # cycle 1, x = 2 + 0.5
    ]
    series = collect(events, ["s"])
    add_stream(series, events, rows)
    assert series.stream == {"s": [(1.0, 5.0), (2.5, 2.0)]}
