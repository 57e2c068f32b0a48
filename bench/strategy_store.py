"""The strategy store: how soon a demonstration is usable, and what ``synchronous=FULL`` costs.

1. Usable: this process adds a strategy (a 2,000-sample demonstration, two 3x30 DMP weight
   arrays) to a SqliteStore; another process polls ``near`` on the same file and notes when
   it sees it (``demos=False``, as LWR asks). Latency = seen - add began (same machine, same clock). Goal: 1 s.
2. ``near`` over N stored strategies, whole and with ``demos=False`` (what LWR needs).
3. Cost of durability: ``add`` with ``synchronous=FULL`` (the store's setting: every commit
   fsynced) against ``synchronous=NORMAL`` (WAL without an fsync per commit) on the same disk,
   interleaved in the same run.

    .venv/bin/python bench/strategy_store.py [--n 40] [--dir DIR]

``--dir``: where the store files go (default: a temporary directory; give a directory on the
disk the cell will use, /tmp may be a RAM disk). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from skills.learning.store import Demonstration, SqliteStore, Strategy  # noqa: E402

WATCHER = """
import sys, time
sys.path.insert(0, sys.argv[2])
from skills.learning.store import SqliteStore
store = SqliteStore(sys.argv[1], create=False)
seen = set()
print("ready", flush=True)
want = int(sys.argv[3])
while len(seen) < want:
    for n in store.near("bench", "insert", [0.0] * 6, demos=False):  # as LWR asks
        if n.strategy.id not in seen:
            seen.add(n.strategy.id)
            print(n.strategy.id, time.time(), flush=True)
    time.sleep(0.002)
"""


def _strategy(rng: np.random.Generator, T: int = 2000) -> Strategy:
    q = rng.normal(size=(T, 4))
    demo = Demonstration(np.arange(T) * 1e-3, rng.normal(size=(T, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))
    return Strategy.new(cell="bench", task="insert", context=rng.normal(size=6), labels=["x", "-", "6"],
                        dmp={"w_pos": rng.normal(size=(3, 30)), "w_rot": rng.normal(size=(3, 30)),
                             "tau": np.array(2.0)}, demo=demo, meta={"basis": 30})


def _pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(values) * 1000, q)), 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--dir", type=Path, default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        db = Path(tmp) / "usable.sqlite"
        SqliteStore(db).close()
        watcher = subprocess.Popen([sys.executable, "-c", WATCHER, str(db), str(ROOT), str(args.n)],
                                   stdout=subprocess.PIPE, text=True)
        assert watcher.stdout is not None and watcher.stdout.readline().strip() == "ready"
        began: dict[str, float] = {}
        with SqliteStore(db) as store:
            for _ in range(args.n):
                s = _strategy(rng)
                began[s.id] = time.time()
                store.add(s)
                time.sleep(0.05)
        out, _ = watcher.communicate(timeout=120)
        usable = [float(t) - began[sid] for sid, t in (line.split() for line in out.strip().splitlines())]

        with SqliteStore(db) as store:
            near_whole, near_light = [], []
            for _ in range(20):
                for demos, times in ((True, near_whole), (False, near_light)):
                    t0 = time.perf_counter()
                    store.near("bench", "insert", [0.0] * 6, k=5, demos=demos)
                    times.append(time.perf_counter() - t0)

        full_db, normal_db = SqliteStore(Path(tmp) / "full.sqlite"), SqliteStore(Path(tmp) / "normal.sqlite")
        normal_db._db.execute("PRAGMA synchronous = NORMAL")
        add_full, add_normal = [], []
        for _ in range(args.n):
            for store, times in ((full_db, add_full), (normal_db, add_normal)):
                s = _strategy(rng)
                t0 = time.perf_counter()
                store.add(s)
                times.append(time.perf_counter() - t0)
        full_db.close()
        normal_db.close()
    goal = 1.0
    print(json.dumps({
        "n": args.n,
        "strategy_kib": round(sum(a.nbytes for a in _strategy(rng).demo.arrays().values()) / 1024, 1),
        "usable_in_other_process_ms": {"p50": _pct(usable, 50), "p99": _pct(usable, 99), "max": _pct(usable, 100)},
        "goal_ms": goal * 1000,
        "goal_over_max": round(goal / max(usable), 1),
        "near_ms_whole": {"p50": _pct(near_whole, 50), "p99": _pct(near_whole, 99)},
        "near_ms_without_demos": {"p50": _pct(near_light, 50), "p99": _pct(near_light, 99)},
        "whole_over_without_demos_p50": round(float(np.median(near_whole) / np.median(near_light)), 1),
        "add_ms_synchronous_full": {"p50": _pct(add_full, 50), "p99": _pct(add_full, 99)},
        "add_ms_synchronous_normal": {"p50": _pct(add_normal, 50), "p99": _pct(add_normal, 99)},
        "full_over_normal_p50": round(float(np.median(add_full) / np.median(add_normal)), 2),
    }, indent=2))


if __name__ == "__main__":
    main()
