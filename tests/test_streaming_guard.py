"""Streaming guards: a sequence model bound in a CellRuntime gets every F/T sample as it comes,
and a net's guard tests its state (``state('contact') == 'contact'``), in-process on the
recorded seed-002 cycle (tests/recorded.py)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import classifiers
from controller.cellfile import load_cell
from controller.ports import LocalPorts
from controller.runlog import RunLog
from controller.runtime import CellRuntime
from controller.streams import scan_states
from controller.validate import check_loaded
from recorded import RecordedCycle

ROOT = Path(__file__).resolve().parents[1]
CELL = ROOT / "cells" / "pih_single_arm.yaml"
FREE_N = 2.0  # the recording's wrist force below this: no contact


@pytest.fixture(scope="module")
def recording() -> RecordedCycle:
    return RecordedCycle()


def wrist(recording: RecordedCycle) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([s.ft["wrist"][0] for s in recording.steps if "wrist" in s.ft])
    w = np.concatenate([s.ft["wrist"][1] for s in recording.steps if "wrist" in s.ft])
    return t, w


@pytest.fixture(scope="module")
def contact_model(recording: RecordedCycle):
    _, w = wrist(recording)
    labels = np.where(np.linalg.norm(w[:, :3], axis=1) > FREE_N, "contact", "free")
    assert {"contact", "free"} == set(labels)
    model = classifiers.SEQUENCES.create("window_rf", sample_rate_hz=1000.0, window_s=0.02, n_estimators=10)
    return model.fit([w], [labels])


@pytest.fixture(scope="module")
def cell_and_models():
    cell = load_cell(CELL)
    models, problems = check_loaded(cell)
    assert problems == []
    return cell, models


def net_with(tmp_path: Path, guard: str) -> Path:
    nets = tmp_path / "nets"
    shutil.copytree(ROOT / "cells" / "nets", nets)
    main = nets / "pih_insert.yaml"
    text = main.read_text()
    old = 't1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}'
    assert old in text
    main.write_text(text.replace(old, old.replace('"event.contact"', f'"{guard}"')))
    return main


def start(cell, models, net: Path, tmp_path: Path, recording: RecordedCycle):
    ports = LocalPorts()
    log = RunLog.create(tmp_path / "runs", cell.spec.cell)
    rt = CellRuntime(cell, models, ports, log, net=net)
    rt.start_run(1, 5)
    rt.new_epoch(recording.cycle_t)
    rt.begin_cycle(0, recording.run["seed"], recording.run["injection"])
    return rt, ports, log


def test_a_guard_fires_on_the_streamed_state(cell_and_models, contact_model, recording, tmp_path: Path) -> None:
    cell, models = cell_and_models
    net = net_with(tmp_path, "event.contact and state('contact') == 'contact'")
    rt, ports, log = start(cell, {**models, "contact": contact_model}, net, tmp_path, recording)
    try:
        seen: list[tuple[float, str]] = []
        fed = []

        def each(step) -> None:
            seen.append((step.t, rt.streams.state("contact")))
            fed.append(len(step.ft["wrist"][0]) if "wrist" in step.ft else 0)

        recording.play(rt, ports, each=each)
        result = rt.finish_cycle(time.monotonic())
        assert result.outcome == "success", result.reason
        assert [e.name for e in ports.events("firing")] == recording.run["firings"]
        # every wrist sample played went to the stream, none refused
        n_wrist = sum(fed)
        assert n_wrist > 0.9 * len(wrist(recording)[0])
        assert rt.streams.samples == n_wrist and rt.streams.rejected == 0
        assert rt.streams.bound["contact"].streamer.samples == n_wrist
        counts = rt.input_counts()  # as the run log's cycle.end records it
        assert counts["streamed_samples"] == counts["ft"]["wrist"]["samples"] == n_wrist
        # the stream's state changes were logged, and it was 'contact' when t1_contact fired
        changes = [e for e in ports.events("log") if e.name == "stream.state"]
        assert changes and {e.data["label"] for e in changes} == {"contact", "free"}
        fired = next(e.t for e in ports.events("firing") if e.name == "t1_contact")
        before = [e.data["label"] for e in changes if e.t <= fired]
        assert before[-1] == "contact"
        assert {s for _, s in seen} == {"contact", "free"}
    finally:
        rt.close()
        log.close()


def test_the_guard_holds_while_the_stream_says_otherwise(cell_and_models, contact_model, recording,
                                                         tmp_path: Path) -> None:
    cell, models = cell_and_models
    # the same contact, but the guard wants the stream to say 'free': it never fires
    net = net_with(tmp_path, "event.contact and state('contact') == 'free'")
    rt, ports, log = start(cell, {**models, "contact": contact_model}, net, tmp_path, recording)
    try:
        recording.play(rt, ports, until=lambda: rt.t > recording.cycle_t + 3.0)
        assert "t1_contact" not in [e.name for e in ports.events("firing")]
        assert rt.streams.state("contact") == "contact"
    finally:
        rt.close()
        log.close()


def test_the_runtime_refuses_unknown_streams_and_labels(cell_and_models, contact_model, recording,
                                                        tmp_path: Path) -> None:
    cell, models = cell_and_models
    net = net_with(tmp_path / "a", "event.contact and state('contact') == 'chamfer'")
    with pytest.raises(ValueError, match=r"compares state\('contact'\) with \['chamfer'\]"):
        start(cell, {**models, "contact": contact_model}, net, tmp_path / "a", recording)
    net = net_with(tmp_path / "b", "state('nothing') == 'x'")
    with pytest.raises(ValueError, match=r"state\('nothing'\), which the cell does not stream"):
        start(cell, {**models, "contact": contact_model}, net, tmp_path / "b", recording)
    from petri import load

    calls = scan_states(load(net))
    assert [(c.transition, c.stream, c.labels) for c in calls] == [("t1_contact", "nothing", ("x",))]


def with_stream(cell, model_dir: Path, net: Path):  # type: ignore[no-untyped-def]
    """``cell`` with a ``contact`` instance of the saved sequence model and another main net."""
    import copy

    from controller.cellfile import ClassifierSpec

    spec = cell.spec
    out = copy.copy(cell)
    out.spec = spec.model_copy(update={
        "classifiers": {**spec.classifiers, "contact": ClassifierSpec(type="window_rf", model=str(model_dir))},
        "nets": spec.nets.model_copy(update={"main": str(net)}),
        # as a cell file naming a net elsewhere must: its directory among the cell's roots
        "paths": spec.paths.model_copy(update={"roots": [*spec.paths.roots, str(net.parent)]}),
    })
    return out


def test_a_cell_file_binds_a_stream(cell_and_models, contact_model, recording, tmp_path: Path) -> None:
    cell, _ = cell_and_models
    saved = classifiers.save_sequence(contact_model, tmp_path / "models" / "contact")
    good = with_stream(cell, saved, net_with(tmp_path / "good", "event.contact and state('contact') == 'contact'"))
    models, problems = check_loaded(good)
    assert problems == []
    assert isinstance(models["contact"], classifiers.SequenceModel)
    rt, ports, log = start(good, models, Path(good.spec.nets.main), tmp_path, recording)
    try:
        recording.play(rt, ports)
        assert rt.finish_cycle(time.monotonic()).outcome == "success"
        assert [e.name for e in ports.events("firing")] == recording.run["firings"]
    finally:
        rt.close()
        log.close()
    bad = with_stream(cell, saved, net_with(tmp_path / "bad", "event.contact and state('contact') == 'chamfer'"))
    _, problems = check_loaded(bad)
    assert any("compares state('contact') with ['chamfer']" in p for p in problems), problems
