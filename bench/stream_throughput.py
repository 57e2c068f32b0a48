"""Streaming sequence models at the sensor rate: can each keep up with two 1 kHz F/T streams?

Each model is trained briefly on synthetic series (tests/sequences.py: contact states for
hmm_sax and window_rf, 6 channels; primitives for cnn_lstm, 9 channels), then a streamer per
sensor is fed ``--seconds`` of 1 kHz samples in the bus's batches of 10 (as
``CellRuntime.on_wrench`` does), two streams at once. Reported per model: CPU seconds per
second of data for both streams together (``load``: below 1.0 it keeps up on one core; the
controller's other work shares that core) and the p50/p99 cost of one batch.

    .venv/bin/python bench/stream_throughput.py [--seconds 10] [--models hmm_sax,window_rf,cnn_lstm]

Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import classifiers
from sequences import campaign, demonstration

RATE = 1000.0
BATCH = 10


def trained(name: str):  # type: ignore[no-untyped-def]
    if name == "cnn_lstm":
        demos = [demonstration(s, rate_hz=RATE, n=4) for s in range(2)]
        m = classifiers.SEQUENCES.create("cnn_lstm", sample_rate_hz=RATE, epochs=1, batches_per_epoch=2)
        return m.fit([d[0] for d in demos], [d[1] for d in demos]), 9
    X, Y = campaign(range(6), RATE)
    kw = {"n_estimators": 50} if name == "window_rf" else {}
    return classifiers.SEQUENCES.create(name, sample_rate_hz=RATE, **kw).fit(X, Y), 6


def run(name: str, seconds: float) -> dict[str, float]:
    model, width = trained(name)
    rng = np.random.default_rng(0)
    streams = [model.streamer(), model.streamer()]
    n = int(seconds * RATE)
    data = [rng.normal(size=(n, width)) for _ in streams]
    costs = []
    cpu0 = time.process_time()
    for start in range(0, n, BATCH):
        for s, d in zip(streams, data, strict=True):
            t0 = time.perf_counter()
            s.extend(d[start:start + BATCH])
            costs.append(time.perf_counter() - t0)
    cpu = time.process_time() - cpu0
    c = np.array(costs) * 1e6
    return {"load_cpu_s_per_s": round(cpu / seconds, 4), "batch_p50_us": round(float(np.percentile(c, 50)), 1),
            "batch_p99_us": round(float(np.percentile(c, 99)), 1), "batches": len(costs),
            "keeps_up": bool(cpu / seconds < 1.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--models", default="hmm_sax,window_rf,cnn_lstm")
    args = ap.parse_args()
    out = {"machine": platform.processor() or platform.machine(), "rate_hz": RATE, "streams": 2,
           "batch": BATCH, "seconds": args.seconds}
    for name in args.models.split(","):
        out[name] = run(name, args.seconds)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
