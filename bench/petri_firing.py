"""Live firing rate of the petri engine with trivial guards.

A ring of N places and N transitions carries one data token round and round; every
transition has a trivial guard (``token.n >= 0``). The engine runs ``run_until_idle`` with
a firing budget, on a wall clock, so the figure includes everything a live firing costs:
choosing the transition, evaluating its guard against the merged token, moving the token
and re-examining the affected transitions. A second variant also evaluates a binding
(``set: {n: token.n + 1}``), a third attaches an observer (as the monitor does). The peer is
the same ring as a pytransitions state machine (``Machine`` with conditions), the library
our users write hand-made sequences in.

    .venv/bin/python bench/petri_firing.py [--firings 300000] [--ring 8] [--repeat 3]

Each figure is the best of ``--repeat`` runs (the machine is shared; the best run is the one
least disturbed). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from petri import Engine, Net, Observer, Place, Transition, WallClock
from petri.model import Arc


def ring(n: int, binding: bool) -> Net:
    net = Net("ring")
    for i in range(n):
        net.places[f"p{i}"] = Place(f"p{i}", initial=[{"n": 0}] if i == 0 else [])
    for i in range(n):
        net.transitions[f"t{i}"] = Transition(
            f"t{i}",
            inputs=[Arc(f"p{i}")],
            outputs=[Arc(f"p{(i + 1) % n}")],
            guard="token.n >= 0",
            bindings={"n": "token.n + 1"} if binding else {},
        )
    return net


class Counter(Observer):
    def __init__(self) -> None:
        self.n = 0

    def on_fire(self, firing) -> None:  # type: ignore[no-untyped-def]
        self.n += 1


def measure_petri(n: int, firings: int, binding: bool, observe: bool) -> float:
    engine = Engine(ring(n, binding), clock=WallClock(), observers=[Counter()] if observe else [])
    engine.run_until_idle(max_firings=1000)  # warm up
    t0 = time.perf_counter()
    done = engine.run_until_idle(max_firings=firings)
    dt = time.perf_counter() - t0
    assert done == firings
    return firings / dt


def measure_transitions(n: int, firings: int) -> float:
    from transitions import Machine

    class Model:
        def ok(self) -> bool:
            return True

    model = Model()
    states = [f"p{i}" for i in range(n)]
    trans = [
        {"trigger": "advance", "source": f"p{i}", "dest": f"p{(i + 1) % n}", "conditions": "ok"}
        for i in range(n)
    ]
    Machine(model=model, states=states, transitions=trans, initial="p0", auto_transitions=False)
    fire = model.advance  # type: ignore[attr-defined]
    for _ in range(1000):
        fire()
    t0 = time.perf_counter()
    for _ in range(firings):
        fire()
    return firings / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--firings", type=int, default=300_000)
    ap.add_argument("--ring", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    best = lambda f: max(f() for _ in range(max(args.repeat, 1)))  # noqa: E731
    guard_only = best(lambda: measure_petri(args.ring, args.firings, binding=False, observe=False))
    with_binding = best(lambda: measure_petri(args.ring, args.firings, binding=True, observe=False))
    observed = best(lambda: measure_petri(args.ring, args.firings // 3, binding=False, observe=True))
    peer = best(lambda: measure_transitions(args.ring, args.firings // 3))
    print(
        json.dumps(
            {
                "benchmark": "petri_firing",
                "ring": args.ring,
                "firings": args.firings,
                "repeat": args.repeat,
                "petri_firings_per_s": round(guard_only),
                "petri_with_binding_per_s": round(with_binding),
                "petri_with_observer_per_s": round(observed),
                "peer": "pytransitions Machine, one condition per transition",
                "peer_firings_per_s": round(peer),
                "ratio": round(guard_only / peer, 2),
                "goal_firings_per_s": 200_000,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
