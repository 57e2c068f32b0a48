"""The task-primitive campaign (experiments.primitive_campaign): demonstrators' styles and plans
drawn from their seeds, and a tiny real campaign against the sim (tests/conftest.py
``primitive_campaign``): the five primitives labelled, the documented channels at 62 Hz,
resumable, bad input as one line."""

from __future__ import annotations

import itertools
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from experiments import primitive_campaign as pc

pytestmark = pytest.mark.slow


def test_styles_and_plans_come_from_the_seeds() -> None:
    assert pc.style(0, 3) == pc.style(0, 3)
    assert pc.style(0, 3) != pc.style(0, 4) != pc.style(1, 3)
    a, b = asdict(pc.style(0, 0)), asdict(pc.style(0, 1))
    # two demonstrators differ in every drawn trait but their number
    assert all(a[k] != b[k] for k in a if k not in ("demonstrator", "via_points"))
    assert pc.plan(0, 2, 1, 20.0) == pc.plan(0, 2, 1, 20.0)
    assert pc.plan(0, 2, 1, 20.0) != pc.plan(0, 2, 2, 20.0)
    assert pc.cycle_seed(0, 2, 1) == pc.cycle_seed(0, 2, 1) != pc.cycle_seed(0, 2, 2)


def test_every_plan_holds_the_five_primitives_and_its_duration() -> None:
    for d in range(4):
        steps = pc.plan(0, d, 0, 30.0)
        prims = {s.params["primitive"] for s in steps if "primitive" in s.params}
        assert prims == set(pc.PRIMITIVES)
        assert sum(s.duration_s for s in steps) >= 30.0
        grips = [s.params["action"] for s in steps if s.skill == "demo_grip"]
        assert grips and grips[-1] == "close"  # ends holding the peg, as the next cycle starts
        assert all(a != b for a, b in itertools.pairwise(grips))  # open, close, open, ...
        net = pc.net(steps, "d")
        assert len(net["places"]) == len(steps) + 2 and set(net["uses"]["actions"]) <= set(pc.SKILLS)


def test_a_real_campaign(primitive_campaign: Path) -> None:
    X, Y, info = pc.load_series(primitive_campaign)
    assert [(i["demonstrator"], i["sequence"]) for i in info] == [(0, 0), (0, 1), (1, 0)]
    for x, y, i in zip(X, Y, info, strict=True):
        assert x.shape == (len(y), len(pc.FEATURES)) and len(y) > 10 * pc.RATE_HZ
        assert set(y) == set(pc.PRIMITIVES), (i, sorted(set(y)))
        assert np.isfinite(x).all()
        v = x[:, :3]
        assert 0.01 < np.abs(v).max() < 0.2  # m/s: the set-points ramp at up to 0.1 m/s
        # the peg is pushed down onto the plate during a place and into the hole: +z at the wrist
        assert np.abs(x[:, 5]).max() > 2.0
    _, _, first = pc.load_series(primitive_campaign, demonstrators=[1])
    assert [i["demonstrator"] for i in first] == [1]
    # 62 Hz: the stored sample times are a 1/62 s grid
    from classifiers.dataset import load_dataset

    ds = load_dataset(primitive_campaign)
    t = ds.extra["t"][ds.extra["series"] == 0]
    assert np.allclose(np.diff(np.sort(t)), 1.0 / pc.RATE_HZ)
    assert list(ds.features) == list(pc.FEATURES) and ds.labels == list(pc.PRIMITIVES)
    nets = sorted(p.name for p in (primitive_campaign / "nets").iterdir())
    assert nets == ["d0_s0.yaml", "d0_s1.yaml", "d1_s0.yaml"]


def test_a_second_collection_resumes(primitive_campaign: Path, tmp_path: Path) -> None:
    # everything asked for is stored: nothing runs (no sim is started), nothing is added
    before = pc.load_series(primitive_campaign)[2]
    summary = pc.collect(pc.DEFAULT_CELL, primitive_campaign, demonstrators=2, sequences=1, seed=0, duration_s=5.0)
    assert summary["ran"] == 0 and summary["series"] == 3
    assert pc.load_series(primitive_campaign)[2] == before
    with pytest.raises(pc.PrimitiveCampaignError, match="campaign seed 0, not 1"):
        pc.collect(pc.DEFAULT_CELL, primitive_campaign, demonstrators=1, sequences=1, seed=1)


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "manifest.json").write_text("{not json")
    with pytest.raises(pc.PrimitiveCampaignError):
        pc.load_series(tmp_path / "junk")
    assert pc.main(["collect", "--out", str(tmp_path / "junk"), "--demonstrators", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("primitive_campaign: error: ") and err.count("\n") == 1
    with pytest.raises(SystemExit):
        pc.main(["collect", "--out", str(tmp_path / "x"), "--duration", "1000"])
    assert pc.main(["show", "--demonstrator", "2", "--duration", "10"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["style"] == json.loads(json.dumps(asdict(pc.style(0, 2)))) and shown["planned_s"] >= 10
