"""The failure-context cell variant (issue 15), against the real simulator and its camera.

``cells/pih_single_arm_context.yaml`` runs seed 000's policy: down to 10 N, ``observe`` (a
camera snapshot over the bus and the wrenches), then ``context('failure_context',
event.observation)``: the shipped ``pct`` forest computes the contact point and the peg's mask
features with its saved recipe and names the failure; the net moves the peg by the classified
offset. A ``swap`` over the bus between cycles binds the F/T-only forest to the decisions.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bus.keys import CellKeys
from bus.messages import ControllerCommand
from bus.rpc import CommandClient
from bus.testing import free_port
from classifiers import load
from classifiers.context_input import ContextFeatures, attach_recipe
from controller.runner import CellRun
from skills.camera import Observation

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm_context.yaml"
MODEL = ROOT / "models" / "pih_single_arm" / "pct_context"

pytestmark = pytest.mark.slow


def events(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]


def test_the_cell_names_the_context_corrects_it_and_takes_a_swap(tmp_path: Path) -> None:
    with CellRun(CELL, endpoint=f"tcp/127.0.0.1:{free_port()}", runs_root=tmp_path / "runs", record=False) as run:
        first = run.cycle(0, 0, (-0.006, 0.0), reason="test")
        assert run.controller is not None
        client = CommandClient(run.controller.session, CellKeys("pih_single_arm_context").ctl_cmd, timeout=5.0)
        for t in ("t2_in", "t2_correct", "t2_search", "t2_give_up"):
            ack = client.call(ControllerCommand(id=0, command="swap", transition=t, classifier="failure_context_ft"))
            assert ack.detail == {"transition": t, "classifier": "failure_context_ft"}
        second = run.cycle(1, 1, (0.0, 0.004), reason="test")
        client.close()
        run_dir = run.run_dir
    evs = events(run_dir)
    decisions = [e for e in evs if e["type"] == "decision"]
    firings = [(e["cycle"], e["name"]) for e in evs if e["type"] == "firing"]
    # cycle 0: the hole 6 mm toward -x; the forest names it from the snapshot, the net moves the
    # peg by it and the second press goes in (the sim's ground truth says so)
    c0 = [d for d in decisions if d["cycle"] == 0]
    assert c0 and c0[0]["classifier"] == "failure_context" and c0[0]["label"] == "x/x-/6", c0
    assert (0, "t2_correct") in firings and (0, "t4_shifted") in firings
    assert first.success and first.truth["inserted"], first.reason
    shift = next(s for s in first.skills if s["name"] == "shift")
    assert shift["data"]["pose"][0] == pytest.approx(-0.006, abs=0.0015)  # moved by the context, not by the truth
    # the observation went to the log as one line, never as the image
    logged = [e for e in evs if e["type"] == "skill" and e["name"] == "observe" and e.get("what") == "done"]
    assert logged and all(len(json.dumps(e)) < 2000 for e in logged)
    # cycle 1: after the swap the F/T-only forest decides
    c1 = [d for d in decisions if d["cycle"] == 1]
    assert c1 and {d["classifier"] for d in c1} == {"failure_context_ft"}, c1
    assert c1[0]["label"].startswith("y"), c1  # the direction at least: the contact point knows it
    assert second.outcome in ("success", "failed")


def test_the_shipped_model_carries_its_recipe_and_reads_an_observation() -> None:
    model = attach_recipe(load(MODEL), MODEL)
    recipe = model.context_recipe
    assert isinstance(recipe, ContextFeatures) and recipe.kind == "all"
    assert recipe.names() == list(model.input_spec.features)
    shape = recipe.mean_masks["peg"].shape
    labels = np.zeros(shape, dtype=np.int64)
    labels[100:120, 150:175] = 3
    obs = Observation(t=0.0, camera="camera", rgb=np.zeros((*shape, 3), dtype=np.uint8), labels=labels,
                      names={3: "peg"}, wrench={"wrist": np.array([0.0, 0.0, -10.0, 0.1, 0.0, 0.0])})
    x = recipe.from_observation(obs)
    assert x.shape == (len(recipe.names()),) and np.isfinite(x).all()
    ctx = model.context_one(x)
    assert ctx.path in model.class_hierarchy.nodes
    assert "observation camera" in str(obs) and len(str(obs)) < 200


def test_a_bad_observation_fails_safe_with_a_classifier_error() -> None:
    """NaN wrenches, a snapshot of another size, a missing sensor: the guard is false, the engine
    reports a guard fault and the bank a classifier.error naming the classifier."""
    import petri
    from controller.guards import GuardBank
    from skills import Readings

    model = attach_recipe(load(MODEL), MODEL)
    errors: list[tuple] = []
    bank = GuardBank({"failure_context": model}, Readings(["wrist"]), on_error=lambda *a: errors.append(a))
    env = petri.Environment().event("seen")
    env.function("context", bank.context, context=True)
    net = petri.loads_yaml("""
net: n
uses: {events: [seen], functions: [context]}
places: {observed: {tokens: 1}, ok: {}, err: {}}
transitions:
  t_ok: {in: [observed], out: [ok], on: seen, guard: "context('failure_context', event.o).path == 'none'"}
  t_err: {in: [observed], out: [err], on: seen, guard: "context('failure_context', event.o).path != 'none'"}
""")
    shape = model.context_recipe.mean_masks["peg"].shape
    good = {"wrist": np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])}

    def obs(wrench: dict, size: tuple[int, int] = shape) -> Observation:
        return Observation(t=0.0, camera="camera", rgb=np.zeros((*size, 3), dtype=np.uint8),
                           labels=np.zeros(size, dtype=np.int64), names={}, wrench=wrench)

    bad = [obs({"wrist": np.array([np.nan] * 6)}), obs(good, (10, 10)), obs({"fixture": good["wrist"]})]
    for o in bad:
        rec = petri.Recorder()
        e = petri.Engine(net, env, observers=[rec])
        e.post("seen", {"o": o})
        e.run_until_idle()
        assert e.marking() == {"observed": 1}
        assert rec.faults and rec.faults[0].kind == "guard"
    assert len(errors) >= 3 and all(err[1] == "failure_context" for err in errors)
    text = " | ".join(err[2] for err in errors)
    assert "6 finite" in text and "the model's images" in text and "no wrist wrench" in text


def test_the_cell_files_hierarchy_must_be_the_models() -> None:
    from controller.validate import hierarchy_problem

    model = attach_recipe(load(MODEL), MODEL)
    mags = list(range(1, 11))
    tree = {"none": None, "x": {"x+": mags, "x-": mags}, "y": {"y+": mags, "y-": mags}}
    assert hierarchy_problem(tree, model) is None
    short = {"none": None, "x": {"x+": mags[1:], "x-": mags}, "y": {"y+": mags, "y-": mags}}
    assert hierarchy_problem(short, model) == "the model also has x/x+/1"
    ring = {**tree, "bad_part": None}
    assert hierarchy_problem(ring, model) == "the model lacks bad_part"
    assert "not a class hierarchy" in hierarchy_problem({"x": 3}, model)
    assert "not hierarchical" in hierarchy_problem(["a", "b"], object())
