"""Reachability-graph benchmark: petricell against pm4py and SNAKES on MCC nets, in one run.

Every tool explores the same PNML nets from ``tests/data/mcc/models`` (P/T nets, no
guards); the state and edge counts must agree (the run fails otherwise), and the JSON gives
each tool's seconds and the ratio to petricell. Peers run only on nets up to
``--peer-max-states`` states (SNAKES needs about a second per thousand states); a peer that
is not installed is skipped with a note (``pip install -r bench/requirements.txt``).

Timing: exploration only (every tool gets an already-built net in its own object model);
petricell's figure is the best of ``--repeat`` runs of :func:`petri.reachability` (which also
does the boundedness proof and the statistics), peers' the best of ``--peer-repeat`` runs.
``petricell-reference`` is our plain-Python dictionary BFS, for scale.

    .venv/bin/python bench/petri_reachability.py            # default set, JSON on stdout
    .venv/bin/python bench/petri_reachability.py --models Peterson-PT-2 --peer-max-states 1e9
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from petri._analysis_compile import compile_net  # noqa: E402
from petri._analysis_reference import reference_graph  # noqa: E402
from petri.analysis import reachability  # noqa: E402
from petri.model import Net  # noqa: E402
from petri.pnml import load_pnml  # noqa: E402

MODELS = ROOT / "tests" / "data" / "mcc" / "models"  # in the repository (tests/data/mcc/README.md)

#: peers run on the small ones; the large ones measure petricell's edges per second
DEFAULT_MODELS = [
    "ResAllocation-PT-R003C002",
    "CircadianClock-PT-000001",
    "RwMutex-PT-r0010w0010",
    "IBM703-PT-none",
    "Peterson-PT-2",
    "Anderson-PT-04",
    "Philosophers-PT-000010",
    "HypertorusGrid-PT-d2k1p8b00",
    "TriangularGrid-PT-1200",
    "AutoFlight-PT-03a",
    "Szymanski-PT-b02",
    "SmartHome-PT-03",
]
HEADLINE = "Peterson-PT-2"
LARGE = 100_000  # "larger nets": at least this many states


def _arcs(net: Net) -> tuple[dict[str, dict[str, int]], dict[str, dict[str, int]]]:
    """Summed input and output weights per transition (several arcs add up)."""
    pre: dict[str, dict[str, int]] = {}
    post: dict[str, dict[str, int]] = {}
    for t in net.transitions.values():
        pre[t.id] = {}
        post[t.id] = {}
        for a in t.inputs:
            pre[t.id][a.place] = pre[t.id].get(a.place, 0) + a.weight
        for a in t.outputs:
            post[t.id][a.place] = post[t.id].get(a.place, 0) + a.weight
    return pre, post


def pm4py_runner() -> Callable[[Net], Callable[[], tuple[int, int]]] | str:
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            import pm4py  # noqa: F401  (prints a licence banner on import)
            from pm4py.objects.petri_net.obj import Marking, PetriNet
            from pm4py.objects.petri_net.utils import petri_utils, reachability_graph
    except ImportError:
        return "pm4py not installed: pip install -r bench/requirements.txt"

    def build(net: Net) -> Callable[[], tuple[int, int]]:
        pn = PetriNet(net.id)
        places = {}
        for pid in net.places:
            places[pid] = PetriNet.Place(pid)
            pn.places.add(places[pid])
        pre, post = _arcs(net)
        for tid in net.transitions:
            t = PetriNet.Transition(tid, tid)
            pn.transitions.add(t)
            for p, w in pre[tid].items():
                petri_utils.add_arc_from_to(places[p], t, pn, weight=w)
            for p, w in post[tid].items():
                petri_utils.add_arc_from_to(t, places[p], pn, weight=w)
        im = Marking({places[p.id]: p.initial_count for p in net.places.values() if p.initial})

        def run() -> tuple[int, int]:
            g = reachability_graph.construct_reachability_graph(pn, im)
            return len(g.states), len(g.transitions)

        return run

    return build


def snakes_runner() -> Callable[[Net], Callable[[], tuple[int, int]]] | str:
    try:
        from snakes.nets import MultiArc, PetriNet, Place, StateGraph, Transition, Value, dot
    except ImportError:
        return "SNAKES not installed: pip install -r bench/requirements.txt"

    def arc(w: int) -> Any:
        return Value(dot) if w == 1 else MultiArc([Value(dot)] * w)

    def build(net: Net) -> Callable[[], tuple[int, int]]:
        sn = PetriNet(net.id)
        for p in net.places.values():
            sn.add_place(Place(p.id, [dot] * p.initial_count))
        pre, post = _arcs(net)
        for tid in net.transitions:
            sn.add_transition(Transition(tid))
            for p, w in pre[tid].items():
                sn.add_input(p, tid, arc(w))
            for p, w in post[tid].items():
                sn.add_output(p, tid, arc(w))

        def count_edges(g: Any) -> int:
            return sum(1 for s in g for _ in g.successors(s))

        def run_and_count() -> tuple[int, int]:
            g = StateGraph(sn)
            t0 = time.perf_counter()
            g.build()
            build_s = time.perf_counter() - t0
            run_and_count.build_s = build_s  # type: ignore[attr-defined]
            return len(g), count_edges(g)

        return run_and_count

    return build


def timed(fn: Callable[[], tuple[int, int]], repeat: int) -> tuple[float, tuple[int, int]]:
    best = float("inf")
    result = (0, 0)
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        dt = time.perf_counter() - t0
        dt = getattr(fn, "build_s", dt)  # SNAKES: graph building only, not our edge count
        best = min(best, dt)
    return best, result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", default=DEFAULT_MODELS, help="MCC model names")
    ap.add_argument("--repeat", type=int, default=3, help="petricell runs per net (best kept)")
    ap.add_argument("--peer-repeat", type=int, default=1, help="peer runs per net (best kept)")
    # 25,000 takes in Peterson-PT-2 (20,754) and keeps `make bench` to a couple of minutes
    ap.add_argument("--peer-max-states", type=float, default=25_000, help="peers run on nets up to this size")
    ap.add_argument("--reference-max-states", type=float, default=30_000)
    args = ap.parse_args(argv)

    peers: dict[str, Any] = {"pm4py": pm4py_runner(), "snakes": snakes_runner()}
    rows = []
    ok = True
    for name in args.models:
        path = MODELS / f"{name}.pnml.gz"
        net = load_pnml(path)
        r = reachability(net)
        states, edges = r.num_states, r.num_edges

        def ours(net: Net = net) -> tuple[int, int]:
            res = reachability(net)
            return res.num_states, res.num_edges

        sec, _ = timed(ours, args.repeat)
        row: dict[str, Any] = {
            "model": name,
            "places": len(net.places),
            "transitions": len(net.transitions),
            "states": states,
            "edges": edges,
            "petricell": {"seconds": round(sec, 4), "edges_per_second": round(edges / sec)},
        }
        if states <= args.reference_max_states:
            c = compile_net(net)

            def ref(c: Any = c) -> tuple[int, int]:
                g = reference_graph(c)
                return len(g.markings), len(g.edges)

            rsec, rcounts = timed(ref, 1)
            agree = rcounts == (states, edges)
            ok &= agree
            row["petricell-reference"] = {"seconds": round(rsec, 4), "ratio": round(rsec / sec, 1), "agree": agree}
        for peer, runner in peers.items():
            if isinstance(runner, str):
                row[peer] = {"skipped": runner}
                continue
            if states > args.peer_max_states:
                row[peer] = {"skipped": f"more than --peer-max-states {int(args.peer_max_states)} states"}
                continue
            with contextlib.redirect_stdout(io.StringIO()):
                psec, counts = timed(runner(net), args.peer_repeat)
            agree = counts == (states, edges)
            ok &= agree
            row[peer] = {
                "seconds": round(psec, 4),
                "ratio": round(psec / sec, 1),
                "states": counts[0],
                "edges": counts[1],
                "agree": agree,
            }
        rows.append(row)
        print(f"{name}: {json.dumps(row)}", file=sys.stderr, flush=True)

    head = next((r for r in rows if r["model"] == HEADLINE), None)
    large = [r for r in rows if r["states"] >= LARGE]
    summary: dict[str, Any] = {
        "all_counts_agree": ok,
        "goals": "Peterson-PT-2: >= 20x pm4py, >= 100x SNAKES; >= 1M edges/s on the larger nets",
    }
    if head:
        for peer in peers:
            if "ratio" in head.get(peer, {}):
                summary[f"{HEADLINE} speedup vs {peer}"] = head[peer]["ratio"]
    if large:
        summary["larger nets (>= 100k states): edges per second"] = {
            r["model"]: r["petricell"]["edges_per_second"] for r in large
        }
        summary["larger nets: total edges per second"] = round(
            sum(r["edges"] for r in large) / sum(r["petricell"]["seconds"] for r in large)
        )
    out = {
        "benchmark": "petri_reachability",
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "command": "python bench/petri_reachability.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "summary": summary,
        "models": rows,
    }
    print(json.dumps(out, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
