"""The engine: firing rule, events, timers, data tokens, actions, subnets, step mode."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from petri import (
    ActionRun,
    Engine,
    Environment,
    NetError,
    Observer,
    Recorder,
    VirtualClock,
    WallClock,
    load,
    loads_yaml,
)
from petri.model import Arc, ArcKind, Net, Place, Transition

DATA = Path(__file__).parent / "data"


def engine(text: str, env: Environment | None = None, **kw: Any) -> tuple[Engine, Recorder]:
    rec = Recorder()
    return Engine(loads_yaml(text), env, observers=[rec], **kw), rec


def test_priority_then_declaration_order_resolves_conflicts() -> None:
    e, rec = engine(
        """
net: n
places: {p: {tokens: 1}, a: {}, b: {}, c: {}}
transitions:
  ta: {in: [p], out: [a]}
  tb: {in: [p], out: [b], priority: 2}
  tc: {in: [p], out: [c], priority: 2}
"""
    )
    e.run_until_idle()
    assert rec.fired == ["tb"]
    assert e.marking() == {"b": 1}


def test_fires_one_at_a_time_until_none_enabled() -> None:
    e, rec = engine(
        """
net: n
places: {p: {tokens: 3}, q: {}, r: {}}
transitions:
  t1: {in: [p], out: [q]}
  t2: {in: {q: 3}, out: [r]}
"""
    )
    assert e.run_until_idle() == 4
    assert rec.fired == ["t1", "t1", "t1", "t2"]
    assert e.marking() == {"r": 1}
    assert rec.markings[0] == ("n", {"p": 2, "q": 1})
    assert rec.markings[-1] == ("n", {"r": 1})


def test_observers_only_pay_for_what_they_override() -> None:
    class FiringsOnly(Observer):
        def __init__(self) -> None:
            self.seen: list[str] = []

        def on_fire(self, firing: Any) -> None:
            self.seen.append(firing.transition)

    obs = FiringsOnly()
    e = Engine(loads_yaml("net: n\nplaces: {p: {tokens: 2}, q: {}}\ntransitions: {t: {in: [p], out: [q]}}"))
    e.add_observer(obs)
    e.run_until_idle()
    assert obs.seen == ["t", "t"]
    e.remove_observer(obs)
    e.post("nothing")
    e.run_until_idle()


def test_inhibitor_read_and_capacity() -> None:
    e, rec = engine(
        """
net: n
places: {src: {tokens: 5}, cap: {capacity: 2}, lock: {tokens: 1}, stop: {}}
transitions:
  fill: {in: [src], out: [cap], read: [lock], inhibit: [stop]}
  drain: {in: [cap], out: [stop], priority: -1}
"""
    )
    e.run_until_idle()
    # fill runs until capacity 2 blocks it; then drain puts a token in stop, which inhibits fill
    assert rec.fired == ["fill", "fill", "drain", "drain"]
    assert e.marking() == {"src": 3, "lock": 1, "stop": 2}


def test_event_transitions_fire_only_on_their_event_once_each() -> None:
    env = Environment().event("go").event("other")
    e, rec = engine(
        """
net: n
uses: {events: [go]}
places: {a: {tokens: 2}, b: {}, c: {}}
transitions:
  t1: {in: [a], out: [b], on: go}
  t2: {in: [b], out: [c], on: go}
""",
        env,
    )
    e.run_until_idle()
    assert rec.fired == []
    e.post("other")
    e.run_until_idle()
    assert rec.fired == []
    e.post("go")
    e.run_until_idle()
    # t1 fires once per event even with 2 tokens; t2 was not enabled when the event came
    assert rec.fired == ["t1"]
    e.post("go")
    e.run_until_idle()
    assert rec.fired == ["t1", "t1", "t2"]
    assert rec.events == [("other", 0), ("go", 1), ("go", 2)]


def test_event_is_offered_to_every_receptive_transition_conflicts_by_priority() -> None:
    env = Environment().event("resume")
    e, rec = engine(
        """
net: n
places: {arm1: {tokens: 1}, arm2: {tokens: 1}, x: {}, y: {}, z: {}}
transitions:
  a: {in: [arm1], out: [x], on: resume}
  b: {in: [arm2], out: [y], on: resume}
  c: {in: [arm2], out: [z], on: resume, priority: 1}
""",
        env,
    )
    e.post("resume")
    e.run_until_idle()
    assert rec.fired == ["c", "a"]
    assert e.marking() == {"x": 1, "z": 1}


def test_guard_sees_event_data_and_token_data() -> None:
    env = Environment().event("contact")
    e, rec = engine(
        """
net: n
places: {p: {tokens: [{try: 1}]}, hi: {}, lo: {}}
transitions:
  hard: {in: [p], out: [hi], on: contact, guard: "event.force > 10 and token.try < 2"}
  soft: {in: [p], out: [lo], on: contact, guard: "event.force <= 10"}
""",
        env,
    )
    e.post("contact", {"force": 12.5})
    e.run_until_idle()
    assert rec.fired == ["hard"]


def test_token_data_merges_inputs_in_arc_order_then_bindings() -> None:
    e, _rec = engine(
        """
net: n
places:
  a: {tokens: [{x: 1, y: 1}]}
  b: {tokens: [{y: 2, z: 2}]}
  out: {}
transitions:
  join: {in: [a, b], out: {out: 2}, set: {s: "token.x + token.y + token.z", a_y: "tokens.a.y"}}
"""
    )
    e.run_until_idle()
    assert e.tokens("out") == [{"x": 1, "y": 2, "z": 2, "s": 5, "a_y": 1}] * 2


def test_host_functions_memoised_per_step_and_variables_snapshotted() -> None:
    calls: list[str] = []
    reads = iter(range(100))

    def classify(sensor: str) -> str:
        calls.append(sensor)
        return "x+"

    env = Environment().event("done")
    env.function("classify", classify)
    env.variable("wrist", lambda: {"force": next(reads)})
    e, rec = engine(
        """
net: n
places: {p: {tokens: 1}, a: {}, b: {}}
transitions:
  ta: {in: [p], out: [a], on: done, guard: "classify('ft') == 'x-' and wrist.force >= 0"}
  tb: {in: [p], out: [b], on: done, guard: "classify('ft') == 'x+' and wrist.force == 0"}
""",
        env,
    )
    e.post("done")
    e.run_until_idle()
    assert rec.fired == ["tb"]
    assert calls == ["ft"]  # both guards asked; the classifier ran once


def test_guard_error_fails_safe_and_is_reported() -> None:
    env = Environment().event("go")
    env.function("boom", lambda: 1 / 0)
    e, rec = engine(
        """
net: n
places: {p: {tokens: [{n: 1}]}, a: {}, b: {}}
transitions:
  ta: {in: [p], out: [a], on: go, guard: "boom() > 0", priority: 1}
  tb: {in: [p], out: [b], on: go, guard: "token.missing > 0"}
""",
        env,
    )
    e.post("go")
    e.run_until_idle()
    assert rec.fired == []
    assert e.marking() == {"p": 1}
    assert [(f.kind, f.element) for f in rec.faults] == [("guard", "ta"), ("guard", "tb")]
    assert "ZeroDivisionError" in rec.faults[0].message


def test_failing_binding_leaves_marking_untouched() -> None:
    e, rec = engine(
        """
net: n
places: {p: {tokens: 1}, a: {}}
transitions:
  t: {in: [p], out: [a], set: {x: "1 / 0"}}
"""
    )
    assert e.run_until_idle() == 0
    assert e.marking() == {"p": 1}
    assert rec.faults[0].kind == "binding"


def test_timeout_fires_in_virtual_time() -> None:
    clock = VirtualClock()
    e, rec = engine(
        """
net: n
places: {wait: {tokens: 1}, late: {final: timeout}}
transitions:
  t: {in: [wait], out: [late], after: 30}
""",
        clock=clock,
    )
    t0 = time.perf_counter()
    assert e.run() == "timeout"
    assert time.perf_counter() - t0 < 1.0
    assert clock.now() == 30.0
    assert rec.firings[0].time == 30.0


def test_timeout_measured_from_enabling_and_reset_by_disabling() -> None:
    env = Environment().event("reset")
    e, rec = engine(
        """
net: n
places: {a: {tokens: 1}, b: {}, out: {final: late}}
transitions:
  back: {in: [a], out: [b], on: reset}
  fwd: {in: [b], out: [a]}
  expire: {in: [a], out: [out], after: 5}
""",
        env,
    )
    assert e.run(until=4) is None
    e.post("reset")  # a -> b -> a: the timeout restarts at t=4
    assert e.run(until=8.5) is None
    assert e.run() == "late"
    assert e.clock.now() == 9.0
    assert rec.fired == ["back", "fwd", "expire"]


def test_until_stops_before_a_later_timer() -> None:
    e, _ = engine(
        """
net: n
places: {a: {tokens: 1}, b: {final: done}}
transitions: {t: {in: [a], out: [b], after: 10}}
"""
    )
    assert e.run(timeout=3) is None
    assert e.clock.now() == 3
    assert e.next_timer() == 10
    assert e.run() == "done"


ACTION_NET = """
net: n
uses: {events: [skill.done], actions: [move]}
places:
  start: {tokens: [{dir: x}]}
  moving: {action: {name: move, params: {f_max: 10, dir: "=token.dir"}}}
  done: {final: ok}
  aborted: {final: aborted}
transitions:
  go: {in: [start], out: [moving]}
  arrived: {in: [moving], out: [done], on: skill.done, guard: "event.ok"}
  abort: {in: [moving], out: [aborted], after: 5}
"""


def action_env(runs: list[ActionRun], cancelled: list[ActionRun]) -> Environment:
    env = Environment().event("skill.done")
    env.action("move", start=runs.append, cancel=cancelled.append)
    return env


def test_action_starts_on_arrival_and_its_completion_fires() -> None:
    runs: list[ActionRun] = []
    cancelled: list[ActionRun] = []
    e, rec = engine(ACTION_NET, action_env(runs, cancelled))
    e.run_until_idle()
    (run,) = runs
    assert (run.place, run.action, run.params) == ("moving", "move", {"f_max": 10, "dir": "x"})
    assert run.finish("skill.done", {"ok": True})
    assert not run.finish("skill.done", {"ok": True})  # only once
    assert e.run() == "ok"
    assert cancelled == []
    assert rec.started == [run]


def test_action_cancelled_when_its_token_leaves() -> None:
    runs: list[ActionRun] = []
    cancelled: list[ActionRun] = []
    e, _rec = engine(ACTION_NET, action_env(runs, cancelled))
    assert e.run() == "aborted"
    assert cancelled == runs and not runs[0].active
    assert not runs[0].finish("skill.done", {"ok": True})  # stale: nothing happens


def test_external_event_of_action_type_does_not_consume_targeted_token() -> None:
    env = Environment().event("skill.done")
    env.action("move")
    e, rec = engine(
        """
net: n
places:
  a: {tokens: 1, action: move}
  b: {tokens: 1, action: move}
  a_done: {}
  b_done: {}
transitions:
  ta: {in: [a], out: [a_done], on: skill.done}
  tb: {in: [b], out: [b_done], on: skill.done}
""",
        env,
    )
    e.run_until_idle()
    run_b = next(r for r in rec.started if r.place == "b")
    run_b.finish("skill.done")
    e.run_until_idle()
    assert rec.fired == ["tb"]  # only the transition consuming b's token reacted


def test_action_start_failure_posts_action_error() -> None:
    def broken(run: ActionRun) -> None:
        raise RuntimeError("arm offline")

    env = Environment()
    env.action("move", start=broken)
    e, rec = engine(
        """
net: n
uses: {actions: [move]}
places: {a: {tokens: 1, action: move}, err: {final: error}}
transitions:
  t: {in: [a], out: [err], on: action.error, guard: "'offline' in event.error"}
""",
        env,
    )
    assert e.run() == "error"
    assert rec.faults[0].kind == "action"


SUBNET_NET = """
net: main
uses: {events: [go]}
places:
  start: {tokens: [{try: 0}]}
  recovering: {subnet: recovery}
  ok: {final: success}
  aborted: {final: aborted}
transitions:
  enter: {in: [start], out: [recovering]}
  recovered: {in: [recovering], out: [ok], on: recovered, guard: "event.try == 1"}
  abort: {in: [recovering], out: [aborted], after: 100}
subnets:
  recovery:
    places: {a: {tokens: 1}, b: {}, good: {final: recovered}}
    transitions:
      step: {in: [a], out: [b], on: go, set: {try: "token.try + 1"}}
      finish: {in: [b], out: [good], after: 1}
"""


def test_subnet_outcome_becomes_the_parents_event() -> None:
    env = Environment().event("go")
    e, rec = engine(SUBNET_NET, env)
    e.run_until_idle()
    assert e.instances() == ["main", "main/recovering"]
    assert e.marking("main/recovering") == {"a": 1}
    assert e.tokens("a", "main/recovering") == [{"try": 0}]  # the entering token's data
    assert e.snapshot() == {
        "time": 0.0,
        "outcome": None,
        "instances": {
            "main": {"net": "main", "tokens": {"recovering": [{"try": 0}]}, "enabled": ["recovered", "abort"]},
            "main/recovering": {"net": "recovery", "tokens": {"a": [{"try": 0}]}, "enabled": ["step"]},
        },
    }
    e.post("go")  # external events reach subnets too
    assert e.run() == "success"
    assert rec.outcomes == [("main/recovering", "recovered"), ("main", "success")]
    assert e.clock.now() == 1.0


def test_leaving_a_subnet_place_cancels_the_subnet() -> None:
    e, rec = engine(SUBNET_NET, Environment().event("go"))
    assert e.run() == "aborted"
    assert e.instances() == []  # the run ended; nothing is running
    assert rec.subnets == [("main/recovering", "recovery")]


def test_step_fires_exactly_one_transition() -> None:
    e, rec = engine(
        """
net: n
places: {p: {tokens: 2}, q: {}}
transitions: {t: {in: [p], out: [q]}}
"""
    )
    first = e.step()
    assert first is not None and first.transition == "t" and first.consumed == {"p": [{}]}
    assert e.marking() == {"p": 1, "q": 1}
    assert e.step() is not None
    assert e.step() is None
    assert len(rec.firings) == 2


def test_step_takes_queued_events() -> None:
    e, _ = engine(
        """
net: n
uses: {events: [go]}
places: {p: {tokens: 1}, q: {}}
transitions: {t: {in: [p], out: [q], on: go}}
"""
    )
    assert e.step() is None
    e.post("go")
    fired = e.step()
    assert fired is not None and fired.event == "go"


def test_wall_clock_run_waits_for_events_from_other_threads() -> None:
    e, _ = engine(
        """
net: n
uses: {events: [go]}
places: {p: {tokens: 1}, q: {final: done}}
transitions: {t: {in: [p], out: [q], on: go}}
""",
        clock=WallClock(),
    )
    poster = threading.Timer(0.05, lambda: e.post("go"))
    poster.start()
    try:
        assert e.run(timeout=5) == "done"
    finally:
        poster.cancel()


def test_wall_clock_timeout_and_stop() -> None:
    e, _ = engine(
        """
net: n
uses: {events: [go]}
places: {p: {tokens: 1}, q: {final: done}}
transitions: {t: {in: [p], out: [q], on: go}}
""",
        clock=WallClock(),
    )
    t0 = time.monotonic()
    assert e.run(timeout=0.05) is None
    assert 0.04 <= time.monotonic() - t0 < 2
    stopper = threading.Timer(0.05, e.stop)
    stopper.start()
    try:
        assert e.run() is None
    finally:
        stopper.cancel()


def test_broken_observer_does_not_stop_the_run() -> None:
    class Broken(Recorder):
        def on_fire(self, firing: Any) -> None:
            raise ValueError("monitor crashed")

    rec = Recorder()
    e = Engine(
        loads_yaml("net: n\nplaces: {p: {tokens: 1}, q: {final: done}}\ntransitions: {t: {in: [p], out: [q]}}"),
        observers=[Broken(), rec],
    )
    assert e.run() == "done"
    assert rec.faults[0].kind == "observer"


def test_invalid_net_is_refused_with_positions() -> None:
    with pytest.raises(NetError) as err:
        Engine(loads_yaml("net: n\nplaces: {p: {}}\ntransitions:\n  t: {in: [nope], out: [p]}\n", "x.yaml"))
    assert str(err.value).startswith("x.yaml:4:12: transition 't': input arc to unknown place 'nope'")


# -- seed 002: the peg-in-hole sequence with recovery (Figs. 3-4, S7, S8, eq. 14) ----------


class Scripted:
    """Finishes each started action with the next scripted event for its place."""

    def __init__(self, script: dict[str, list[dict[str, Any]]]) -> None:
        self.script = {k: list(v) for k, v in script.items()}
        self.log: list[tuple[str, dict[str, Any]]] = []

    def start(self, run: ActionRun) -> None:
        self.log.append((run.place, dict(run.params)))
        outcomes = self.script.get(run.place, [])
        run.finish("skill.done", outcomes.pop(0) if outcomes else {})


def seed002(script: dict[str, list[dict[str, Any]]], classes: dict[str, list[Any]]) -> tuple[Engine, Scripted, Recorder]:
    driver = Scripted(script)
    env = Environment().event("skill.done").event("skill.failed")
    for name in ("move_max", "move_min", "orient", "align", "center"):
        env.action(name, start=driver.start)
    answers = {k: list(v) for k, v in classes.items()}
    env.function("classify", lambda model: answers[model].pop(0))
    rec = Recorder()
    return Engine(load(DATA / "petri_seed002.yaml"), env, observers=[rec]), driver, rec


def test_seed002_direct_success() -> None:
    e, driver, rec = seed002({"s3_lateral": [{"lateral": True}], "s5_insert": [{"force": 3}]}, {"dual_ft": [4]})
    assert e.run() == "inserted"
    assert rec.fired == ["t1_contact", "t2_oriented", "t3_lateral_contact", "t4_aligned", "t5_inserted"]
    assert ("s2_orient", {"o": 4}) in driver.log  # the class selected the orientation


def test_seed002_reorients_per_eq14_then_succeeds() -> None:
    e, driver, rec = seed002(
        {"s3_lateral": [{"lateral": False}, {"lateral": False}, {"lateral": True}], "s5_insert": [{"force": 1}]},
        {"dual_ft": [4]},
    )
    assert e.run() == "inserted"
    orientations = [p["o"] for place, p in driver.log if place == "s7_reorient"]
    assert orientations == [5, 3]  # o+1 on try 1, o-1 on try 2
    assert rec.fired.count("t6_wrong_class") == 2


def test_seed002_gives_up_after_two_retries() -> None:
    e, _driver, rec = seed002({"s3_lateral": [{"lateral": False}] * 3}, {"dual_ft": [0]})
    assert e.run() == "failed"
    assert rec.fired[-1] == "t6_give_up"


def test_seed002_centering_cycle_uses_second_classifier() -> None:
    e, driver, rec = seed002(
        {"s3_lateral": [{"lateral": True}], "s5_insert": [{"force": 35}, {"force": 25}, {"force": 2}]},
        {"dual_ft": [1], "center": ["+x", "-z"]},
    )
    assert e.run() == "inserted"
    assert [p["move"] for place, p in driver.log if place == "s8_adjust"] == ["+x", "-z"]
    assert rec.fired.count("t8_jammed") == 2


def test_seed002_timeout_without_contact() -> None:
    env = Environment().event("skill.done").event("skill.failed")
    for name in ("move_max", "move_min", "orient", "align", "center"):
        env.action(name)  # declared only: nothing finishes
    env.function("classify", lambda model: 0)
    e = Engine(load(DATA / "petri_seed002.yaml"), env)
    assert e.run() == "failed"
    assert e.clock.now() == 30.0


# -- property: the engine never fires a disabled transition ---------------------------------


@st.composite
def pt_nets(draw: st.DrawFn) -> Net:
    n_places = draw(st.integers(1, 5))
    n_trans = draw(st.integers(1, 5))
    pids = [f"p{i}" for i in range(n_places)]
    net = Net("random")
    for pid in pids:
        net.places[pid] = Place(
            pid,
            initial=[{}] * draw(st.integers(0, 3)),
            capacity=draw(st.one_of(st.none(), st.integers(3, 5))),
        )
    weight = st.integers(1, 3)
    for i in range(n_trans):
        ins = draw(st.lists(st.sampled_from(pids), min_size=1, max_size=3, unique=True))
        outs = draw(st.lists(st.sampled_from(pids), max_size=3, unique=True))
        inh = draw(st.lists(st.sampled_from(pids), max_size=2, unique=True))
        rd = draw(st.lists(st.sampled_from(pids), max_size=2, unique=True))
        net.transitions[f"t{i}"] = Transition(
            f"t{i}",
            inputs=[Arc(p, draw(weight)) for p in ins],
            outputs=[Arc(p, draw(weight)) for p in outs],
            inhibitors=[Arc(p, draw(weight), ArcKind.INHIBITOR) for p in inh],
            reads=[Arc(p, draw(weight), ArcKind.READ) for p in rd],
            priority=draw(st.integers(-1, 1)),
        )
    touched = {a.place for t in net.transitions.values() for a in (*t.inputs, *t.outputs, *t.inhibitors, *t.reads)}
    for pid in pids:
        if pid not in touched:
            del net.places[pid]
    return net


def oracle_enabled(net: Net, marking: dict[str, int], t: Transition) -> bool:
    m = lambda p: marking.get(p, 0)  # noqa: E731
    if any(m(a.place) < a.weight for a in (*t.inputs, *t.reads)):
        return False
    if any(m(a.place) >= a.weight for a in t.inhibitors):
        return False
    after = dict(marking)
    for a in t.inputs:
        after[a.place] = after.get(a.place, 0) - a.weight
    for a in t.outputs:
        after[a.place] = after.get(a.place, 0) + a.weight
    for a in t.outputs:
        cap = net.places[a.place].capacity
        if cap is not None and after[a.place] > cap and after[a.place] > m(a.place):
            return False
    return True


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pt_nets())
def test_never_fires_a_disabled_transition(net: Net) -> None:
    e = Engine(net)
    e.start()
    decl = list(net.transitions)
    for _ in range(25):
        before = e.marking()
        enabled = [t for t in net.transitions.values() if oracle_enabled(net, before, t)]
        fired = e.step()
        if fired is None:
            assert enabled == []
            break
        t = net.transitions[fired.transition]
        assert t in enabled
        best = min(enabled, key=lambda x: (-x.priority, decl.index(x.id)))
        assert t is best
        expected = dict(before)
        for a in t.inputs:
            expected[a.place] -= a.weight
        for a in t.outputs:
            expected[a.place] = expected.get(a.place, 0) + a.weight
        assert e.marking() == {p: n for p, n in expected.items() if n}


def test_run_can_be_bounded_for_nets_that_fire_forever() -> None:
    e, _ = engine("net: n\nplaces: {a: {tokens: 1}, b: {}}\ntransitions:\n  f: {in: [a], out: [b]}\n  g: {in: [b], out: [a]}\n")
    assert e.run(max_firings=1000) is None
    assert e.firings == 1000


@st.composite
def event_nets(draw: st.DrawFn) -> tuple[Net, list[tuple[str, float]]]:
    """Random nets mixing immediate, event-driven and timed transitions, and a script of
    events ("" = let time pass) to drive them."""
    net = draw(pt_nets())
    for t in net.transitions.values():
        kind = draw(st.sampled_from(["immediate", "event", "timed"]))
        if kind == "event":
            t.on = draw(st.sampled_from(["e1", "e2"]))
        elif kind == "timed":
            t.after = draw(st.sampled_from([0.0, 0.5, 2.0]))
    net.uses = {"events": ["e1", "e2"]}
    script = draw(st.lists(st.tuples(st.sampled_from(["", "e1", "e2"]), st.sampled_from([0.1, 1.0, 3.0])), max_size=8))
    return net, script


class EnablingChecker(Observer):
    """Checks every firing against the marking just before it (an independent oracle)."""

    def __init__(self, net: Net, initial: dict[str, int]) -> None:
        self.net = net
        self.marking = dict(initial)
        self.checked = 0

    def on_fire(self, firing: Any) -> None:
        t = self.net.transitions[firing.transition]
        assert oracle_enabled(self.net, self.marking, t), (firing.transition, self.marking)
        assert firing.event == t.on  # event transitions fire only on their event, others on none
        self.checked += 1

    def on_marking(self, path: str, marking: dict[str, int]) -> None:
        self.marking = dict(marking)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(event_nets())
def test_never_fires_a_disabled_transition_with_events_and_timers(case: tuple[Net, list[tuple[str, float]]]) -> None:
    net, script = case
    e = Engine(net)
    e.start()
    checker = EnablingChecker(net, e.marking())
    e.add_observer(checker)
    for event, dt in script:
        if event:
            e.post(event)
        e.run(timeout=dt, max_firings=200)
    assert checker.checked == e.firings


def test_targeted_event_whose_token_left_meanwhile_is_stale() -> None:
    env = Environment().event("skill.done")
    env.action("move")
    e, rec = engine(
        """
net: n
places:
  src: {tokens: 2}
  busy: {action: move}
  first: {}
  second: {}
transitions:
  enter: {in: [src], out: [busy]}
  take: {in: [busy], out: [first], on: skill.done, priority: 1}
  also: {in: [busy], out: [second], on: skill.done}
""",
        env,
    )
    e.run_until_idle()
    run_a, run_b = rec.started
    run_a.finish("skill.done")
    e.run_until_idle()
    # `take` consumed a's token; `also` was receptive too but must not take b's token,
    # whose action is still running
    assert rec.fired == ["enter", "enter", "take"]
    assert run_b.active and e.marking() == {"busy": 1, "first": 1}
    assert rec.cancelled == []
