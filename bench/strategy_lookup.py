"""Strategy lookup + LWR generalisation (seed 001 eqs. 13-17) on a store of 1,000 strategies:
``skills.learning.lwr.StrategyTable.generalise`` (numpy over the strategies) vs a brute-force
loop over the same store in the same run.

Store: ``--strategies`` (1000) corrective motions (1.0-2.0 s at 100 Hz, random start offsets of
+-10 mm, turns of 0-20 degrees), each fitted as a Cartesian DMP with 30 weights per dimension,
with a random context uniform in [-1, 1]^d (``--dim``, 8: seed 001's PCA context of 6 F/T
values or seed 000's context features are of that size). Fitting and the table's one-off
preparation are timed apart; they are not part of a lookup.

Queries: ``--queries`` random contexts from the same box, in two cases:

- ``typical``: h such that a query has about ``--neighbours`` (10) strategies within h
  (the median over the queries of the distance to the 10th nearest context);
- ``all``: h larger than any distance, so every strategy is a neighbour (the worst case).

Brute force: a Python loop over every stored strategy (distance and tricube weight in pure
Python, the means of eqs. 15-17 accumulated in Python floats), then, per neighbour, the same
normal-equation terms of eq. 13 summed one strategy at a time (numpy for each strategy's
30x30 and 30xT products: a pure-Python matrix product would measure only Python). Both answers
are checked to agree before anything is timed.

    .venv/bin/python bench/strategy_lookup.py [--strategies 1000] [--dim 8] [--queries 300]

Prints JSON: per case, p50/p99/mean in ms for both, the mean neighbour count, the ratios
brute/vectorised, and the goal (vectorised p99 under 5 ms) with whether it was met.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from skills.learning import quaternion as quat
from skills.learning.dmp import CartesianDemo, CartesianDmp
from skills.learning.lwr import StrategyTable

GOAL_MS = 5.0
TOOL_DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def random_motion(rng: np.random.Generator) -> CartesianDemo:
    duration = rng.uniform(1.0, 2.0)
    n = round(duration * 100.0) + 1
    t = np.linspace(0.0, duration, n)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    start = np.array([0.4, 0.0, 0.3]) + rng.uniform(-0.01, 0.01, 3)
    move = np.array([0.03, -0.02, -0.05]) + rng.uniform(-0.01, 0.01, 3)
    positions = start + mj[:, None] * move + np.outer(np.sin(np.pi * mj) * rng.uniform(0, 0.01), [0, 1, 0])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    turns = quat.exp_rotvec(np.outer(np.deg2rad(rng.uniform(0, 20)) * mj, axis))
    return CartesianDemo(t, positions, quat.mul(turns, TOOL_DOWN))


def brute_force(table: StrategyTable, contexts: list[list[float]], query: list[float], h: float):
    """Eqs. 13-17 by a loop over the store, one strategy at a time."""
    weights = []
    for i, c in enumerate(contexts):
        d = math.sqrt(sum((a - b) ** 2 for a, b in zip(c, query, strict=True)))
        if d < h:
            weights.append((i, (1.0 - (d / h) ** 3) ** 3))
    if not weights:
        return None
    total = sum(k for _, k in weights)
    tau0 = sum(k * table.tau0[i] for i, k in weights) / total
    gp = [sum(k * table.goal_position[i][j] for i, k in weights) / total for j in range(3)]
    heaviest = max(weights, key=lambda ik: ik[1])[0]
    ref = table.goal_orientation[heaviest]
    go = [0.0] * 4
    for i, k in weights:
        q = table.goal_orientation[i]
        sign = -1.0 if sum(q[j] * ref[j] for j in range(4)) < 0.0 else 1.0
        for j in range(4):
            go[j] += k * sign * q[j] / total
    norm = math.sqrt(sum(v * v for v in go))
    go = np.array([v / norm for v in go])
    gp = np.array(gp)
    ab = table.alpha_z * table.beta_z
    offsets = np.concatenate(([0], np.cumsum(table._lengths)))
    lhs = np.zeros((table.n_weights, table.n_weights))
    rhs_p = np.zeros((table.n_weights, 3))
    rhs_o = np.zeros((table.n_weights, 3))
    for i, k in weights:
        x = table._x[offsets[i]:offsets[i + 1]]
        q = table._q[offsets[i]:offsets[i + 1]]
        lhs += k * table.gram[i]
        rhs_p += k * (table.xp[i] - ab * np.outer(table.x1[i], gp))
        rhs_o += k * (table.xo[i] - ab * x.T @ quat.rotvec(quat.mul(go, quat.conj(q))))
    inv = np.linalg.pinv(lhs)
    return tau0, gp, go, (inv @ rhs_p).T, (inv @ rhs_o).T, len(weights)


def percentiles(samples: list[float]) -> dict[str, float]:
    ms = np.array(samples) * 1e3
    return {"p50_ms": round(float(np.percentile(ms, 50)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4),
            "mean_ms": round(float(ms.mean()), 4)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strategies", type=int, default=1000)
    ap.add_argument("--dim", type=int, default=8)
    ap.add_argument("--queries", type=int, default=300)
    ap.add_argument("--neighbours", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    t0 = time.perf_counter()
    dmps = [CartesianDmp.fit(random_motion(rng), n_weights=30) for _ in range(args.strategies)]
    fit_s = time.perf_counter() - t0
    contexts = rng.uniform(-1.0, 1.0, (args.strategies, args.dim))
    t0 = time.perf_counter()
    table = StrategyTable(contexts, dmps)
    build_s = time.perf_counter() - t0
    queries = rng.uniform(-1.0, 1.0, (args.queries, args.dim))
    dists = np.sort(np.linalg.norm(contexts[None] - queries[:, None], axis=2), axis=1)
    cases = {
        "typical": float(np.median(dists[:, args.neighbours - 1])),
        "all": float(dists.max() * 1.01),
    }
    ctx_list = contexts.tolist()
    out: dict = {
        "benchmark": "strategy_lookup", "strategies": args.strategies, "context_dim": args.dim,
        "n_weights": 30, "demo_samples_mean": round(float(table._lengths.mean()), 1),
        "queries": args.queries, "fit_all_s": round(fit_s, 2), "table_build_s": round(build_s, 3),
        "load_avg": [round(v, 2) for v in os.getloadavg()], "python": platform.python_version(),
        "cases": {},
    }
    for name, h in cases.items():
        # the two must agree before either is timed
        for q in queries[:5]:
            g = table.generalise(q, h)
            ref = brute_force(table, ctx_list, q.tolist(), h)
            if g is None or ref is None:
                assert g is None and ref is None
                continue
            assert abs(g.tau0 - ref[0]) < 1e-9 and np.allclose(g.goal_position, ref[1])
            assert np.allclose(g.goal_orientation, ref[2])
            assert np.allclose(g.weights_position, ref[3], rtol=1e-6, atol=1e-6 * np.abs(ref[3]).max())
            assert np.allclose(g.weights_orientation, ref[4], rtol=1e-6, atol=1e-6 * np.abs(ref[4]).max())
        vec, brute, counts = [], [], []
        for q in queries:
            ql = q.tolist()
            t0 = time.perf_counter()
            g = table.generalise(q, h)
            vec.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            brute_force(table, ctx_list, ql, h)
            brute.append(time.perf_counter() - t0)
            counts.append(0 if g is None else len(g.neighbours))
        v, b = percentiles(vec), percentiles(brute)
        out["cases"][name] = {
            "h": round(h, 4), "neighbours_mean": round(float(np.mean(counts)), 1),
            "none_close_enough": int(sum(c == 0 for c in counts)),
            "vectorised": v, "brute_force": b,
            "ratio_p50": round(b["p50_ms"] / v["p50_ms"], 1), "ratio_p99": round(b["p99_ms"] / v["p99_ms"], 1),
            "goal_p99_ms": GOAL_MS, "goal_met": v["p99_ms"] < GOAL_MS,
        }
    out["book"] = book_case(dmps, rng, args, ctx_list)
    out["load_avg_end"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(out, indent=2))


def book_case(dmps: list[CartesianDmp], rng: np.random.Generator, args: argparse.Namespace,
              _ctx: list[list[float]]) -> dict:
    """The lookup as a cell makes it: ``StrategyBook.lookup`` on a SQLite store of the same
    strategies (12-D contexts: two sensors' wrenches), which reads the store's list (another
    process may have taught something), projects on the stored contexts' principal directions
    and generalises; and how soon a new demonstration is usable: ``add`` then the first lookup
    (which rebuilds the table). Brute force on the same projected contexts, same queries."""
    import tempfile

    from skills.learning.book import StrategyBook
    from skills.learning.store import Demonstration, Strategy

    dim = 12
    contexts = rng.uniform(-1.0, 1.0, (len(dmps), dim))
    with tempfile.TemporaryDirectory() as tmp:
        book = StrategyBook.open(Path(tmp) / "s.sqlite", cell="bench", task="insert", h=1.0,
                                 sensors=("wrist", "fixture"))
        keep = ("demo_times", "demo_positions", "demo_quaternions")
        rows = []
        for c, d in zip(contexts, dmps, strict=True):
            arrays = {k: v for k, v in d.to_arrays().items() if k not in keep}
            demo = Demonstration(times=d.demo.times, positions=d.demo.positions, quaternions=d.demo.quaternions)
            rows.append(Strategy.new(cell="bench", task="insert", context=c, labels=[], dmp=arrays, demo=demo))
        book.store.import_strategies(rows)
        queries = rng.uniform(-1.0, 1.0, (args.queries, dim))
        t0 = time.perf_counter()
        book.lookup(queries[0])  # the first: builds the table
        first_s = time.perf_counter() - t0
        proj = book._proj
        projected = book._table.contexts
        qp = [(q - proj[0]) @ proj[1] if proj is not None else q for q in queries]
        dists = np.sort(np.linalg.norm(projected[None] - np.array(qp)[:, None], axis=2), axis=1)
        book.h = float(np.median(dists[:, args.neighbours - 1]))
        vec, brute, found = [], [], 0
        ctx_list = projected.tolist()
        for q, p in zip(queries, qp, strict=True):
            t0 = time.perf_counter()
            a = book.lookup(q)
            vec.append(time.perf_counter() - t0)
            found += a is not None
            t0 = time.perf_counter()
            book.store.revision()  # the same check for another process's writes
            brute_force(book._table, ctx_list, list(p), book.h)
            brute.append(time.perf_counter() - t0)
        # a new demonstration: stored, then usable by the next lookup
        demo = Demonstration(times=dmps[0].demo.times, positions=dmps[0].demo.positions,
                             quaternions=dmps[0].demo.quaternions)
        t0 = time.perf_counter()
        book.add(queries[0], demo)
        added_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        answer = book.lookup(queries[0])
        usable_s = time.perf_counter() - t0
        book.close()
    v, b = percentiles(vec), percentiles(brute)
    return {"strategies": len(dmps), "context_dim": dim, "pca_dims": None if proj is None else int(proj[1].shape[1]),
            "h": round(book.h, 4), "answered": found, "book_lookup": v, "brute_force": b,
            "ratio_p50": round(b["p50_ms"] / v["p50_ms"], 1), "ratio_p99": round(b["p99_ms"] / v["p99_ms"], 1),
            "goal_p99_ms": GOAL_MS, "goal_met": v["p99_ms"] < GOAL_MS,
            "first_lookup_s": round(first_s, 3), "add_demonstration_s": round(added_s, 3),
            "next_lookup_after_add_s": round(usable_s, 3), "usable_within_1s": added_s + usable_s < 1.0,
            "new_strategy_found": answer is not None and len(answer.strategy_ids) >= 1}


if __name__ == "__main__":
    main()
