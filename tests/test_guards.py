"""Classifiers bound to guards: the transition from the evaluation context, label checks, swap,
memo, fail safe."""

from __future__ import annotations

import numpy as np
import pytest

import classifiers
import petri
from classifiers.synthetic import error_position_wrenches
from controller.guards import GuardBank, scan
from petri.expr import EvalContext
from skills import Readings

NET = """
net: n
uses: {events: [go], functions: [classify]}
places: {a: {tokens: 1}, b: {}, c: {}}
transitions:
  t1: {in: [a], out: [b], on: go, guard: "classify('orient') == 3", set: {o: "classify('orient')"}}
  t2: {in: [b], out: [c], guard: "classify('other', token.x) in [1, 2]"}
"""


@pytest.fixture(scope="module")
def models() -> dict[str, classifiers.GuardClassifier]:
    X, y, _ = error_position_wrenches(20, seed=1)
    thr = classifiers.create("threshold").fit(X, y)
    knn = classifiers.create("knn").fit(X, y)
    X4, y4 = X[y < 4], y[y < 4] + 10  # labels 10..13: cannot give 3
    other = classifiers.create("knn").fit(X4, y4)
    return {"orient": thr, "alt": knn, "narrow": other}


def test_scan_finds_calls_and_compared_labels() -> None:
    calls = scan(petri.loads_yaml(NET))
    found = {(c.transition, c.classifier, c.where, c.labels) for c in calls}
    assert ("t1", "orient", "guard", (3,)) in found
    assert ("t1", "orient", "set.o", ()) in found
    assert ("t2", "other", "guard", (1, 2)) in found


def at(transition: str) -> EvalContext:
    """The evaluation context of a guard of ``transition``."""
    ctx = EvalContext()
    ctx.transition = transition
    return ctx


def test_each_transition_gets_its_own_binding_in_one_net(models) -> None:
    """Two transitions call classify('orient'); one is bound to another classifier. The engine
    tells the classifier which transition asks: each gets its own model's answer, and the
    net text is never rewritten."""
    X, _, _ = error_position_wrenches(3, seed=7)
    decisions: list[tuple] = []
    bank = GuardBank(models, Readings(["wrist", "fixture"]), bindings={"t2": "alt"},
                     on_decision=lambda *a: decisions.append(a))
    env = petri.Environment().event("go")
    env.function("classify", bank.classify, context=True)
    net = petri.loads_yaml("""
net: n
uses: {events: [go], functions: [classify]}
places: {a: {tokens: 1}, b: {}, c: {}}
transitions:
  t1: {in: [a], out: [b], on: go, set: {o: "classify('orient', event.x)", x: event.x}}
  t2: {in: [b], out: [c], set: {p: "classify('orient', token.x)"}}
""")
    source = net.transitions["t1"].bindings["o"]
    e = petri.Engine(net, env)
    e.post("go", {"x": X[0].tolist()})
    e.run_until_idle()
    assert e.marking() == {"c": 1}
    assert [(d[0], d[1]) for d in decisions] == [("t1", "orient"), ("t2", "alt")]
    assert net.transitions["t1"].bindings["o"] == source


def test_check_reports_unknown_classifier_and_label(models) -> None:
    bank = GuardBank(models, Readings(["wrist", "fixture"]), bindings={"t1": "narrow"})
    problems = bank.check(scan(petri.loads_yaml(NET)), ["wrist", "fixture"])
    assert any("'other'" in p and "does not define" in p for p in problems)
    assert any("t1" in p and "3" in p and "not one of its labels" in p for p in problems)


def test_check_reports_missing_sensor(models) -> None:
    bank = GuardBank(models, Readings(["wrist"]))
    problems = bank.check([c for c in scan(petri.loads_yaml(NET)) if c.classifier == "orient"], ["wrist"])
    assert problems and "fixture" in problems[0]


def test_swap_accepted_and_refused(models) -> None:
    bank = GuardBank(models, Readings(["wrist", "fixture"]))
    calls = [c for c in scan(petri.loads_yaml(NET)) if c.transition == "t1"]
    assert bank.check(calls, ["wrist", "fixture"]) == []
    bank.swap("t1", "alt", ["wrist", "fixture"])
    assert bank.bound("t1", "orient") == "alt"
    with pytest.raises(ValueError, match="not one of its labels"):
        bank.swap("t1", "narrow", ["wrist", "fixture"])
    assert bank.bound("t1", "orient") == "alt"  # a refused swap changes nothing
    with pytest.raises(ValueError, match="calls no classifier"):
        bank.swap("nope", "alt", ["wrist", "fixture"])


def test_classify_reads_sensors_once_per_snapshot(models) -> None:
    X, _, _ = error_position_wrenches(5, seed=3)
    readings = Readings(["wrist", "fixture"])
    readings.add("wrist", np.array([0.01]), X[:1, :6])
    readings.add("fixture", np.array([0.01]), X[:1, 6:])
    decisions = []
    bank = GuardBank(models, readings, on_decision=lambda *a: decisions.append(a))
    calls = 0
    real = models["orient"].predict_one

    def counting(x):
        nonlocal calls
        calls += 1
        return real(x)

    models["orient"].predict_one = counting  # type: ignore[method-assign]
    try:
        first = bank.classify(at("t1"), "orient")
        assert bank.classify(at("t1"), "orient") == first
        assert calls == 1
        bank.new_snapshot()
        bank.classify(at("t1"), "orient")
        assert calls == 2
    finally:
        del models["orient"].predict_one
    assert decisions[0][:2] == ("t1", "orient")
    assert first == models["orient"].predict(X[:1])[0]


def test_classify_from_event_wrench_and_fail_safe(models) -> None:
    X, _, _ = error_position_wrenches(3, seed=4)
    errors = []
    bank = GuardBank(models, Readings(["wrist", "fixture"]), on_error=lambda *a: errors.append(a))
    label = bank.classify(at("t1"), "orient", {"wrist": X[0, :6].tolist(), "fixture": X[0, 6:].tolist()})
    assert label == models["orient"].predict(X[:1])[0]
    with pytest.raises(classifiers.ClassifierInputError):
        bank.classify(at("t1"), "orient", [1.0, 2.0])  # wrong width
    with pytest.raises(classifiers.ClassifierInputError):
        bank.classify(at("t1"), "orient", [float("nan")] * 12)
    assert len(errors) == 2 and errors[0][:2] == ("t1", "orient")


def test_guard_error_fails_safe_in_the_engine(models) -> None:
    """A classifier that cannot classify makes the guard false; the transition does not fire."""
    bank = GuardBank(models, Readings(["wrist", "fixture"]))
    env = petri.Environment().event("go")
    env.function("classify", bank.classify, context=True)
    rec = petri.Recorder()
    net = petri.loads_yaml("""
net: n
uses: {events: [go], functions: [classify]}
places: {a: {tokens: 1}, b: {}}
transitions:
  t1: {in: [a], out: [b], on: go, guard: "classify('orient', event.x) == 3"}
""")
    e = petri.Engine(net, env, observers=[rec])
    e.post("go", {"x": [1.0]})
    e.run_until_idle()
    assert e.marking() == {"a": 1}
    assert rec.faults and rec.faults[0].kind == "guard"
