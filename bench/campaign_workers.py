"""Campaign samples per wall second with ``--workers 2`` against ``--workers 1``, same run.

Collects the same small seed-002 orientation campaign (same campaign seed, so the same samples)
into fresh datasets, one worker then two, and reports each one's samples per wall second and
their ratio (the issue's goal: >= 1.7x on 2 cores). Wall time includes starting the
simulator(s), as ``cell collect`` does. With Dask's ``distributed`` installed it also collects
through a local Dask scheduler and two worker processes (``cell collect --scheduler``), started
before the clock runs (a cluster is up before a campaign uses it; the workers' simulators start
inside the measured time). Machine load changes every figure: the load average is printed beside
them.

    python bench/campaign_workers.py [--cell cells/pih_single_arm.yaml] [--samples 8] [--seed 0] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from experiments.campaign import Campaign  # noqa: E402


def rate(cell: Path, samples: int, seed: int, workers: int, out: Path) -> dict:
    c = Campaign.open(cell, task="orientation", samples=samples, seed=seed, out=out / f"w{workers}")
    t0 = time.monotonic()
    counts = c.collect(runs_root=out / "runs", workers=workers)
    wall = time.monotonic() - t0
    return {"workers": workers, "stored": counts["stored_now"], "missed": counts["missed"],
            "wall_s": round(wall, 1), "samples_per_s": round(counts["stored_now"] / wall, 4)}


def dask_rate(cell: Path, samples: int, seed: int, out: Path) -> dict | None:
    """The same campaign through a local Dask scheduler and two single-thread workers."""
    try:
        from experiments.cluster import collect_on, local_cluster
    except ImportError:
        return None
    with local_cluster(2, out, cwd=ROOT) as address:
        c = Campaign.open(cell, task="orientation", samples=samples, seed=seed, out=out / "dask2")
        t0 = time.monotonic()
        counts = collect_on(c, address, runs_root=out / "runs")
        wall = time.monotonic() - t0
    return {"workers": counts["workers"], "stored": counts["stored_now"], "missed": counts["missed"],
            "wall_s": round(wall, 1), "samples_per_s": round(counts["stored_now"] / wall, 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=Path, default=ROOT / "cells" / "pih_single_arm.yaml")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask cluster figure")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="petricell-bench-") as tmp:
        load0 = os.getloadavg()[0]
        one = rate(args.cell, args.samples, args.seed, 1, Path(tmp))
        two = rate(args.cell, args.samples, args.seed, 2, Path(tmp))
        dask2 = None if args.no_dask else dask_rate(args.cell, args.samples, args.seed, Path(tmp))
        load1 = os.getloadavg()[0]

    def ratio(x: dict | None) -> float | None:
        return round(x["samples_per_s"] / one["samples_per_s"], 3) if x and one["samples_per_s"] else None

    print(json.dumps({"cell": args.cell.name, "samples": args.samples, "cores": os.cpu_count(),
                      "loadavg_1min": [round(load0, 2), round(load1, 2)], "one": one, "two": two,
                      "ratio": ratio(two), "dask_two": dask2, "dask_ratio": ratio(dask2)}, indent=2))


if __name__ == "__main__":
    main()
