"""The contact-state cell variant and its campaign (issue 17), against the real simulator.

``cells/pih_single_arm_contact.yaml`` ends the insertion when its ``contact`` stream (the
shipped ``window_rf`` model on the wrist F/T) says ``full_insertion``: one cycle must fire
that state-guarded transition and succeed by the sim's ground truth. The campaign's extraction
turns a recorded run into per-sample labelled series: two short cycles at seed 004's tight
clearance, labels held from the newest truth at or before each sample.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bus.testing import free_port
from controller.observe.recording.reader import read_messages
from controller.runner import run_cell
from experiments.contact_campaign import (
    CLEARANCES,
    CONTACT_STATES,
    ContactCampaignError,
    configure,
    extract,
    load_series,
    main,
    run_campaign,
    store,
)

ROOT = Path(__file__).resolve().parents[1]
VARIANT = ROOT / "cells" / "pih_single_arm_contact.yaml"
SHIPPED = ROOT / "cells" / "pih_single_arm.yaml"

pytestmark = pytest.mark.slow


def events(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]


def test_the_variant_ends_the_insertion_on_the_streamed_contact_state(tmp_path: Path) -> None:
    summary = run_cell(VARIANT, cycles=1, seed=0, endpoint=f"tcp/127.0.0.1:{free_port()}",
                       runs_root=tmp_path / "runs", record=False)
    assert summary.ended == "completed", summary.reason
    evs = events(Path(summary.run_dir))
    firings = [e["name"] for e in evs if e["type"] == "firing"]
    # S5 ended on the stream, not on the skill's travel or its jam
    assert "t5_full_insertion" in firings, firings
    assert not {"t5_inserted", "t5_inserted_seen", "t8_jammed", "t8_jammed_seen"} & set(firings), firings
    fired = next(e for e in evs if e["type"] == "firing" and e["name"] == "t5_full_insertion")
    assert fired["consumed"].keys() == {"s5_insert", "s5_full"} and fired["produced"].keys() == {"inserted"}
    assert fired["event"] is None  # no event: the guard on the stream (and its timeout) fired it
    # the watcher saw the stream say full_insertion a tick (10 ms) before at least, no break since
    seen = [e for e in evs if e["type"] == "firing" and e["name"] in ("t5_says_full", "t5_says_other")
            and e["seq"] < fired["seq"]]
    assert seen and seen[-1]["name"] == "t5_says_full" and fired["t"] - seen[-1]["t"] >= 0.01 - 1e-6
    # the stream said so just before (its last logged change before the firing; by seq, as a
    # change logged after it within the same tick carries the same t)
    said = [e for e in evs if e["type"] == "log" and e["name"] == "stream.state" and e["seq"] < fired["seq"]]
    assert said and said[-1]["stream"] == "contact" and said[-1]["label"] == "full_insertion"
    # and the sim's ground truth judges the cycle a success: the peg is fully in
    end = next(e for e in evs if e["type"] == "cycle.end")
    assert end["success"] is True and end["outcome"] == "success", end.get("reason")
    assert end["truth"]["inserted"] is True and end["truth"]["contact"] == "full_insertion"
    assert summary.success_ratio == 1.0


def test_the_campaign_labels_every_sample_with_the_held_truth(tmp_path: Path) -> None:
    cell = configure(SHIPPED, CLEARANCES["tight"])
    assert cell.spec.hardware.sim.hole.clearance == 0.00011
    assert configure(SHIPPED, None).spec.hardware.sim.hole.clearance == 0.0004  # the file is untouched
    run_dir, results = run_campaign(cell, cycles=2, seed=3, runs_root=tmp_path / "runs",
                                    endpoint=f"tcp/127.0.0.1:{free_port()}")
    mcap = run_dir / "run.mcap"
    series = extract(mcap)
    assert len(series) == len(results) == 2
    truth = [m.data for m in read_messages(mcap, ["/sim/truth"])]
    assert {d["injection"]["clearance_m"] for d in truth if d["cycle"] >= 1} == {0.00011}  # reached the sim
    for s in series:
        assert len(s.t) == len(s.wrench) == len(s.labels) > 1000 and s.wrench.shape[1] == 6
        assert set(s.labels) <= set(CONTACT_STATES)
        assert np.all(np.diff(s.t) > 0) and np.allclose(np.diff(s.t), 0.001, atol=1e-6)  # 1 kHz, one cycle
        # sample-and-hold: each state begins at the first sample at or after the truth said it
        cyc = [d for d in truth if d["cycle"] == s.cycle]
        changes = [(d["t"], d["contact"]) for i, d in enumerate(cyc) if i == 0 or d["contact"] != cyc[i - 1]["contact"]]
        assert [c for _, c in changes][:1] == ["none"]
        for tc, state in changes[1:]:
            first = s.t[np.flatnonzero((s.labels == state) & (s.t >= tc - 1e-6))[0]]
            assert tc - 1e-6 <= first <= tc + 0.001 + 1e-6, (state, tc, first)
            assert s.labels[s.t < tc - 1e-6][-1] != state
        assert s.t[0] >= cyc[0]["t"] - 1e-6  # nothing before the cycle's first truth
        if results[series.index(s)].success:  # a successful cycle goes through all four, in order
            order = [c for _, c in changes]
            assert [c for c in CONTACT_STATES if c in order] == list(CONTACT_STATES)
            assert order.index("full_insertion") > order.index("insertion") > order.index("chamfer")
    # stored and read back as series, in time order; a second store appends after them
    out = tmp_path / "data"
    store(out, series, seed=3, clearance=0.00011, protocol={"test": True})
    store(out, series[:1], seed=4, clearance=0.00011, protocol={"test": True})
    X, Y, info = load_series(out)
    assert [i["series"] for i in info] == [0, 1, 2] and [i["seed"] for i in info] == [3, 3, 4]
    for a, b in zip(series + series[:1], zip(X, Y, strict=True), strict=True):
        assert np.array_equal(a.wrench, b[0]) and list(a.labels) == list(b[1])
    assert len(load_series(out, seeds=[4])[0]) == 1


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["collect", "--clearance", "wide", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--clearance 'wide'" in err
    junk = tmp_path / "run.mcap"
    junk.write_bytes(b"not a recording")
    with pytest.raises(ContactCampaignError, match=r"run\.mcap"):
        extract(junk)
    assert main(["train", "--data", str(tmp_path / "none"), "--test-seeds", "1"]) == 2
    assert "contact_campaign: error:" in capsys.readouterr().err
