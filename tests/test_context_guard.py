"""``context('pct')``: a hierarchical classifier's failure context as a guard, bound per
transition like ``classify``, checked against the model's hierarchy, fail safe."""

from __future__ import annotations

import numpy as np
import pytest

import classifiers
import petri
from classifiers.pct import PCTClassifier, pih_hierarchy
from controller.guards import CONTEXT, GuardBank, scan
from fastcell import shipped_cell_text
from petri.expr import EvalContext
from skills import Readings

FEATURES = ("contact.rx", "contact.ry", "contact.rz", "peg.cx", "peg.cy", "peg.area")


def context_data(n_per: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Feature rows whose contact point and mask centre move with the x/y error (mm)."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    cases = [("none", 0, 0)] * 6 + [
        (f"{a}/{a}{s}/{m}", (m if s == "+" else -m) * (a == "x"), (m if s == "+" else -m) * (a == "y"))
        for a in "xy" for s in "+-" for m in range(1, 11)
    ]
    for label, ex, ey in cases:
        for _ in range(n_per):
            clean = np.array([0.001 * ex, 0.001 * ey, 0.045, 320 + 4 * ex, 240 + 4 * ey, 900 + 10 * abs(ex + ey)])
            X.append(clean + rng.normal(0, [2e-4, 2e-4, 1e-4, 0.8, 0.8, 5]))
            y.append(label)
    return np.asarray(X), np.asarray(y)


@pytest.fixture(scope="module")
def models() -> dict[str, classifiers.GuardClassifier]:
    X, y = context_data(4, seed=0)
    pct = PCTClassifier(hierarchy=pih_hierarchy().nodes, features=FEATURES).fit(X, y)
    other = PCTClassifier(n_estimators=10, features=FEATURES, random_state=1).fit(X, y)
    flat = classifiers.create("knn", features=FEATURES).fit(X, [p.split("/")[0] for p in y])
    return {"pct": pct, "other": other, "flat": flat}


NET = """
net: n
uses: {events: [fail], functions: [context]}
places: {failed: {tokens: 1}, x_err: {}, y_err: {}, ok: {}}
transitions:
  tx: {in: [failed], out: [x_err], on: fail, guard: "context('pct', event.f).level[1] == 'x'",
       set: {path: "context('pct', event.f).path", p2: "context('pct', event.f).prob[2]"}}
  ty: {in: [failed], out: [y_err], on: fail, guard: "context('pct', event.f, level=1) == 'y'"}
  tn: {in: [failed], out: [ok], on: fail,
       guard: "context('pct', event.f).path == 'none' and context('pct', event.f).proba['none'] > 0.5"}
"""


def features(label: str, seed: int = 7) -> list[float]:
    X, y = context_data(1, seed)
    return X[list(y).index(label)].tolist()


def test_scan_reads_paths_levels_and_labels() -> None:
    calls = [c for c in scan(petri.loads_yaml(NET)) if c.function == CONTEXT]
    uses = {(c.transition, u[0], u[1], u[2]) for c in calls for u in c.uses}
    assert ("tx", "level", 1, ("x",)) in uses
    assert ("ty", "level", 1, ("y",)) in uses
    assert ("tn", "path", None, ("none",)) in uses
    assert ("tn", "proba", "none", (0.5,)) in uses
    assert all(c.has_data and c.classifier == "pct" for c in calls)


def test_guards_route_on_the_context_in_an_engine(models) -> None:
    decisions, errors = [], []
    bank = GuardBank(models, Readings(["wrist"]), on_decision=lambda *a: decisions.append(a),
                     on_error=lambda *a: errors.append(a))
    net = petri.loads_yaml(NET)
    assert bank.check(scan(net), ["wrist"]) == []
    env = petri.Environment().event("fail")
    env.function("context", bank.context, context=True)
    for label, place in (("x/x-/6", "x_err"), ("y/y+/3", "y_err"), ("none", "ok")):
        e = petri.Engine(net, env)
        e.post("fail", {"f": features(label)})
        e.run_until_idle()
        assert e.marking() == {place: 1}, label
        if place == "x_err":
            token = e.tokens("x_err")[0]
            assert token["path"] == "x/x-/6" and 0.5 <= token["p2"] <= 1.0
    assert {d[1] for d in decisions} == {"pct"} and any(d[2] == "x/x-/6" for d in decisions)
    assert errors == []


def test_bad_input_fails_safe_with_a_classifier_error(models) -> None:
    errors = []
    bank = GuardBank(models, Readings(["wrist"]), on_error=lambda *a: errors.append(a))
    env = petri.Environment().event("fail")
    env.function("context", bank.context, context=True)
    rec = petri.Recorder()
    net = petri.loads_yaml(NET)
    for bad in ([float("nan")] * 6, [1.0, 2.0]):
        e = petri.Engine(net, env, observers=[rec])
        e.post("fail", {"f": bad})
        e.run_until_idle()
        assert e.marking() == {"failed": 1}
    assert rec.faults and rec.faults[0].kind == "guard"
    assert errors and all(err[1] == "pct" for err in errors)
    assert any("NaN" in err[2] for err in errors) and any("shape" in err[2] for err in errors)
    ctx = EvalContext()
    ctx.transition = "tx"
    with pytest.raises(ValueError, match="level 4"):
        bank.context(ctx, "pct", features("none"), level=4)
    with pytest.raises(TypeError, match="not hierarchical"):
        bank.context(ctx, "flat", features("none"))


@pytest.mark.parametrize(
    ("guard", "message"),
    [
        ("context('pct', event.f).level[1] == 'z'", "not a level-1 label"),
        ("context('pct', event.f).level[2] in ['x+', 'q']", "'q'"),
        ("context('pct', event.f, level=3) == '11'", "not a level-3 label"),
        ("context('pct', event.f).path == 'x/x+/11'", "not a class path"),
        ("context('pct', event.f).level[4] == '1'", "levels 1..3"),
        ("context('pct', event.f).proba['x/q'] > 0.5", "not a class"),
        ("context('pct', event.f).lvl == 'x'", "no field 'lvl'"),
        ("context('pct', event.f) == 'x'", "compare its .path"),
        ("context('flat', event.f).path == 'x'", "not hierarchical"),
        ("context('pct').path == 'none'", "contact"),  # no input given: reads sensors the cell lacks
    ],
)
def test_check_refuses_what_the_hierarchy_cannot_answer(models, guard, message) -> None:
    net = petri.loads_yaml(f"""
net: n
uses: {{events: [fail], functions: [context]}}
places: {{a: {{tokens: 1}}, b: {{}}}}
transitions:
  t: {{in: [a], out: [b], on: fail, guard: "{guard}"}}
""")
    problems = GuardBank(models, Readings(["wrist"])).check(scan(net), ["wrist"])
    assert problems and message in problems[0], problems


def test_swap_checks_the_new_hierarchy(models) -> None:
    bank = GuardBank(models, Readings(["wrist"]))
    assert bank.check(scan(petri.loads_yaml(NET)), ["wrist"]) == []
    bank.swap("tx", "other", ["wrist"])
    assert bank.bound("tx", "pct") == "other"
    with pytest.raises(ValueError, match="not hierarchical"):
        bank.swap("ty", "flat", ["wrist"])
    assert bank.bound("ty", "pct") == "pct"
    ctx = EvalContext()
    ctx.transition = "tx"
    assert bank.context(ctx, "pct", features("x/x-/6")).level[1] == "x"


ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(("compare", "ok"), [("level[1] == 'x'", True), ("level[1] == 'z'", False),
                                             ("path == 'x/x-/11'", False)])
def test_cell_validate_checks_context_guards(models, tmp_path, compare, ok) -> None:
    """``cell validate`` on the shipped PiH cell with a pct bound and a context guard."""
    from controller.validate import check_cell

    classifiers.save(models["pct"], tmp_path / "pct")
    net = (ROOT / "cells/nets/pih_insert.yaml").read_text()
    assert "functions: [classify]" in net and 'guard: "event.contact"}' in net
    net = net.replace("functions: [classify]", "functions: [classify, context]", 1).replace(
        'guard: "event.contact"}', f'guard: "event.contact and context(\'failure\', event.features).{compare}"}}', 1)
    (tmp_path / "pih_recovery.yaml").write_text((ROOT / "cells/nets/pih_recovery.yaml").read_text())
    (tmp_path / "net.yaml").write_text(net)
    text = shipped_cell_text()
    assert "main: nets/pih_insert.yaml" in text and "classifiers:" in text
    text = text.replace("main: nets/pih_insert.yaml", f"main: {tmp_path / 'net.yaml'}")
    text = text.replace("../models/", str(ROOT / "models") + "/").replace("roots: [../models]", f"roots: [{ROOT}]")
    text = text.replace("classifiers:", f"classifiers:\n  failure: {{type: pct, model: {tmp_path / 'pct'}}}", 1)
    (tmp_path / "cell.yaml").write_text(text)
    problems = check_cell(tmp_path / "cell.yaml")
    if ok:
        assert problems == []
    else:
        assert any("failure" in p and ("not a level-1 label" in p or "not a class path" in p) for p in problems), problems
