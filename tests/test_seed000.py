"""Seed 000's context campaign (experiments.context_campaign) and its figures (experiments.seed000),
on a small real campaign: the single-arm cell's simulator on a free port, its camera."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments import context_campaign as cc
from experiments import seed000

CELL = Path(__file__).resolve().parents[1] / "cells" / "pih_single_arm.yaml"


def test_plan_covers_every_case_and_spreads_the_successes() -> None:
    p = cc.plan(0, attempts=3, successes=60, max_mm=10)
    assert len(p) == 180  # the paper's 40 cases x 3 + 60 successes
    labels = [a.label for a in p]
    assert labels.count("none") == 60
    assert {lab for lab in labels if lab != "none"} == {f"{a}/{a}{s}/{m}" for a in "xy" for s in "+-" for m in range(1, 11)}
    assert all(labels.count(f"x/x-/{m}") == 3 for m in range(1, 11))
    assert len({a.attempt_id for a in p}) == 180 and p == cc.plan(0, attempts=3, successes=60, max_mm=10)
    first_round = labels[:60]  # a campaign stopped after one round has every case once
    assert len(set(first_round) - {"none"}) == 40 and first_round.count("none") == 20
    x6 = next(a for a in p if a.label == "x/x-/6")
    assert x6.offset == (-0.006, 0.0)
    y3 = next(a for a in p if a.label == "y/y+/3")
    assert y3.offset == (0.0, 0.003)
    with pytest.raises(ValueError):
        cc.plan(0, attempts=0)


def _collect_cmd(out: Path, *more: str) -> list[str]:
    return [sys.executable, "-m", "controller.cli.main", "collect", str(CELL), "--campaign", "seed000",
            "--out", str(out), *more]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The issue's command, ``cell collect CELL --campaign seed000``, on a small campaign (its
    counts, printed as JSON, beside it in counts.json): one simulator start for the module."""
    out = tmp_path_factory.mktemp("seed000") / "pih"
    proc = subprocess.run(_collect_cmd(out, "--attempts", "2", "--successes", "4", "--max-mm", "2"),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    counts = json.loads(proc.stdout)
    assert counts["attempts"] == 20 and counts["stored_now"] + counts["missed"] == 20
    (out.parent / "counts.json").write_text(proc.stdout, encoding="utf-8")
    return out


def test_the_campaign_keeps_wrenches_snapshot_and_truth(campaign: Path) -> None:
    records = cc.load(campaign)
    assert len(records) == 20
    r = next(x for x in records if x.label == "x/x-/2")
    assert set(r.meta["wrench"]) == {"wrist", "fixture"}
    assert r.meta["peg"]["size"] == pytest.approx(0.030)
    assert r.rgb.shape == (240, 320, 3) and r.rgb.dtype == np.uint8
    assert r.labels.shape == (240, 320)
    assert set(r.names.values()) == {"peg", "plate", "arm"}
    assert r.mask("peg").sum() > 100
    none = [x for x in records if x.label == "none"]
    assert all(x.meta["inserted"] for x in none)  # no offset: the peg goes in
    assert not any(x.meta["inserted"] for x in records if x.label.endswith("/2"))  # 2 mm: it does not
    # the camera sees the outcome: a peg in the hole shows less of itself than one on the chamfer
    shown_in = max(x.mask("peg").sum() for x in none)
    assert all(x.mask("peg").sum() > shown_in + 50 for x in records if x.label.endswith("/2"))
    # the cycle's F/T series, at 1 kHz from the reset to the stop: it ends pressed at the settled wrench
    for x in records[:4]:
        t, w = x.ft("wrist")
        assert t[0] < 0.05 and np.all(np.diff(t) > 0) and np.allclose(np.diff(t), 0.001, atol=1e-6)
        assert len(t) > 500 and w.shape == (len(t), 6)
        assert np.abs(w[-50:].mean(axis=0)[2] - x.wrench("wrist")[2]) < 2.0, (w[-50:].mean(axis=0), x.wrench("wrist"))
        assert x.ft("fixture")[0].shape == t.shape
    with pytest.raises(cc.ContextCampaignError, match="no F/T series"):
        records[0].ft("elbow")


def test_a_campaign_resumes_and_survives_a_torn_line(campaign: Path, tmp_path: Path) -> None:
    again = cc.collect(CELL, campaign, attempts=2, successes=4, max_mm=2)
    assert again["stored_now"] == 0 and again["attempts"] == 20
    with open(campaign / cc.ATTEMPTS_FILE, "a", encoding="utf-8") as f:
        f.write('{"id": 12')  # a kill mid-append
    assert len(cc.load(campaign)) == 20
    assert len(cc.stored_ids(campaign)) == 20
    with pytest.raises(cc.ContextCampaignError, match="holds another campaign"):
        cc.collect(CELL, campaign, attempts=3, successes=4, max_mm=2)


def _copy(campaign: Path, dest: Path) -> Path:
    import shutil

    shutil.copytree(campaign, dest)
    text = (dest / cc.ATTEMPTS_FILE).read_text(encoding="utf-8")
    (dest / cc.ATTEMPTS_FILE).write_text(text[: text.rfind("\n") + 1], encoding="utf-8")  # drop the torn line
    return dest


def test_bad_campaign_files_fail_in_one_line(campaign: Path, tmp_path: Path) -> None:
    bad = _copy(campaign, tmp_path / "bad")
    lines = (bad / cc.ATTEMPTS_FILE).read_text(encoding="utf-8").splitlines()
    victim = json.loads(lines[3])["id"]
    (bad / "attempts" / f"{victim}.npz").write_bytes(b"root:x:0:0:root:/root:/bin/bash\n")
    with pytest.raises(cc.ContextCampaignError) as e:
        cc.load(bad)
    assert f"{victim}.npz" in str(e.value) and "root:" not in str(e.value) and "\n" not in str(e.value)
    # an object array needs pickle to read: refused
    np.savez(bad / "attempts" / f"{victim}.npz", header=np.frombuffer(b"{}", dtype=np.uint8),
             rgb=np.array([{"a": 1}], dtype=object), labels=np.zeros((2, 2)))
    with pytest.raises(cc.ContextCampaignError, match="not a campaign attempt"):
        cc.load(bad)
    bad2 = _copy(campaign, tmp_path / "bad2")
    lines = (bad2 / cc.ATTEMPTS_FILE).read_text(encoding="utf-8").splitlines()
    lines[2] = "secret line of another file"
    (bad2 / cc.ATTEMPTS_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(cc.ContextCampaignError, match=r"attempts.jsonl:3: not an attempt record") as e:
        cc.load(bad2)
    assert "secret" not in str(e.value)
    with pytest.raises(cc.ContextCampaignError, match="not a context campaign"):
        cc.load(tmp_path)


def tiny_net() -> object:
    return seed000.mask_net(epochs=1)


def test_the_figures_come_out_with_the_issue_keys(campaign: Path) -> None:
    figures, text = seed000.run(campaign, splits=2, clus=False, unseen_mm=2, net_factory=tiny_net)
    pub = seed000.public_results(figures)["seed000"]["pih"]
    for kind in ("all", "vision", "ft"):
        acc = pub[kind]["level_accuracy"]
        assert len(acc) == 3 and all(0.0 <= a <= 1.0 for a in acc)
        assert pub[kind]["over_splits"]["n"] == 2
    u = pub["unseen_5mm"]
    assert 0.0 <= u["direction_accuracy"] <= 1.0
    assert u["rmse_x_mm"] is not None and u["rmse_x_mm"] >= 0.0
    assert pub["clus"]["level_accuracy"] is None and "not asked" in pub["clus"]["reason"]
    assert figures["levels"]["all"]["test"] >= 5  # one test attempt per level-2 class at least
    assert "| all |" in text and "paper" in text
    # pressed on the hole's bottom, the contact point is on the peg's end face (45 mm past the
    # TCP, the sensor 105 mm behind it) near its axis
    r = seed000.ft_features([x for x in cc.load(campaign) if x.label == "none"])
    assert np.median(r[:, 2]) == pytest.approx(150.0, abs=1.0)
    assert np.all(np.abs(r[:, :2]) < 6.0)
    assert not any(math.isnan(v) for v in pub["all"]["level_accuracy"])
    nm = pub["network_masks"]  # the vision rows again, the masks from a (one-epoch) network
    assert set(nm["test_iou"]) == {"arm", "peg", "plate"} and all(0.0 <= v <= 1.0 for v in nm["test_iou"].values())
    assert len(nm["all"]["level_accuracy"]) == 3 and "network masks" in text


def test_a_model_saved_with_its_mask_network_reads_a_live_observation(campaign: Path, tmp_path: Path) -> None:
    """The shipped kind of model: the forest, its recipe and the mask network in one directory;
    the controller's loader attaches them and an observation's masks come from the network."""
    from classifiers import load
    from classifiers.context_input import attach_recipe
    from skills.camera import Observation

    records = cc.load(campaign)
    net = tiny_net().fit([r.rgb for r in records], [seed000._class_map(r) for r in records])
    where = seed000.train_model(campaign, tmp_path / "ctx", net=net)
    model = attach_recipe(load(where), where)
    recipe = model.context_recipe
    assert recipe.masks == "network" and recipe.net is not None
    r = next(x for x in records if x.label == "x/x-/2")
    # the observation carries no instance labels at all: a real camera's
    obs = Observation(t=0.0, camera="camera", rgb=r.rgb, labels=np.zeros(r.labels.shape, dtype=np.int64), names={},
                      wrench={"wrist": r.wrench("wrist")})
    x = recipe.from_observation(obs)
    assert x.shape == (len(recipe.names()),) and np.isfinite(x).all()
    assert model.context_one(x).path in model.class_hierarchy.nodes


def test_the_path_rules() -> None:
    assert seed000.signed_mm("x/x-/6", "x") == -6.0
    assert seed000.signed_mm("x/x-/6", "y") == 0.0
    assert seed000.signed_mm("y/y+", "y") == 0.0
    assert seed000.signed_mm("none", "x") == 0.0


def test_cell_collect_runs_the_campaign_and_refuses_what_it_cannot(campaign: Path) -> None:
    labels = {r.label for r in cc.load(campaign)}
    assert labels == {"none"} | {f"{a}/{a}{s}/{mm}" for a in "xy" for s in "+-" for mm in (1, 2)}
    cmd = _collect_cmd(campaign, "--attempts", "2", "--successes", "4", "--max-mm", "2")
    bad = subprocess.run([*cmd, "--scheduler", "tcp://127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and len(bad.stderr.strip().splitlines()) == 1 and "--scheduler" in bad.stderr
    zero = subprocess.run([*cmd, "--workers", "0"], capture_output=True, text=True, timeout=60)
    assert zero.returncode == 2 and len(zero.stderr.strip().splitlines()) == 1 and "--workers" in zero.stderr
    other = subprocess.run([*cmd[:-2], "--max-mm", "3"], capture_output=True, text=True, timeout=120)
    assert other.returncode != 0 and "holds another campaign" in other.stderr
    assert "Traceback" not in bad.stderr + other.stderr + zero.stderr


def test_two_workers_collect_what_one_collected(campaign: Path, tmp_path: Path) -> None:
    """The module's campaign again with two simulator + controller pairs: the same attempts,
    the same settled wrenches and outcomes (an attempt's cycle is a function of its seed)."""
    out = tmp_path / "two"
    counts = cc.collect(CELL, out, attempts=2, successes=4, max_mm=2, workers=2)
    assert counts["workers"] == 2 and counts["stored_now"] + counts["missed"] == 20
    one = {r.meta["id"]: r for r in cc.load(campaign)}
    two = {r.meta["id"]: r for r in cc.load(out)}
    assert set(two) == set(one)
    for aid, r in two.items():
        assert r.label == one[aid].label and r.meta["inserted"] == one[aid].meta["inserted"]
        for sensor in ("wrist", "fixture"):
            assert np.allclose(r.wrench(sensor), one[aid].wrench(sensor), atol=1e-6), (aid, sensor)
        t1, w1 = one[aid].ft("wrist")
        t2, w2 = r.ft("wrist")
        assert np.array_equal(t1, t2) and np.allclose(w1, w2, atol=1e-5), aid
    assert [r.meta["index"] for r in cc.load(out)] == sorted(r.meta["index"] for r in cc.load(out))


# -- a task with bad parts (the copper ring's protocol, section 3.3) ------------------------------


def test_plan_with_bad_parts_spreads_them_like_the_successes() -> None:
    p = cc.plan(0, attempts=3, successes=60, max_mm=10, bad_parts=20)
    assert len(p) == 200
    labels = [a.label for a in p]
    assert labels.count("bad_part") == 20 and labels.count("none") == 60
    bad = [a for a in p if a.bad_part]
    assert [a.label for a in bad] == ["bad_part"] * 20 and all(a.offset == (0.0, 0.0) for a in bad)
    assert not any(a.bad_part for a in p if a.label != "bad_part")
    # every round has its share (7, 7, 6), and within a round they are apart, not bunched
    rounds = [labels[:67], labels[67:134], labels[134:]]
    assert [r.count("bad_part") for r in rounds] == [7, 7, 6]
    at = [i for i, lab in enumerate(rounds[0]) if lab == "bad_part"]
    assert np.diff(at).min() >= 5
    assert len({a.attempt_id for a in p}) == 200 and len({a.seed for a in p}) == 200
    assert p == cc.plan(0, attempts=3, successes=60, max_mm=10, bad_parts=20)
    assert {a.attempt_id for a in cc.plan(1, bad_parts=20)}.isdisjoint(a.attempt_id for a in p)
    # no bad parts: the plan campaigns had before (their ids, so their directories resume)
    assert cc.plan(0, attempts=2, successes=4, max_mm=2, bad_parts=0) == cc.plan(0, attempts=2, successes=4, max_mm=2)
    assert [a.label for a in cc.plan(0, attempts=1, successes=2, max_mm=1, bad_parts=2)] == [
        "x/x-/1", "x/x+/1", "none", "bad_part", "y/y-/1", "y/y+/1", "none", "bad_part"]
    with pytest.raises(ValueError, match="bad_parts"):
        cc.plan(0, bad_parts=-1)


@pytest.fixture(scope="module")
def ring_campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``cell collect CELL --campaign seed000 --bad-parts 2`` on the single-arm cell (its bad part
    is the sim's default, oversize): 2 rounds of the 4 one-mm cases, a success and a bad part."""
    out = tmp_path_factory.mktemp("seed000-bad") / "bad"
    proc = subprocess.run(_collect_cmd(out, "--attempts", "2", "--successes", "2", "--max-mm", "1", "--bad-parts", "2"),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["attempts"] == 12
    return out


def test_a_campaign_with_bad_parts_labels_and_flags_them(ring_campaign: Path) -> None:
    records = cc.load(ring_campaign)
    assert [r.label for r in records] == [a.label for a in cc.plan(0, attempts=2, successes=2, max_mm=1, bad_parts=2)]
    bad = [r for r in records if r.label == "bad_part"]
    assert len(bad) == 2 and all(r.bad_part and r.meta["bad_part"] is True for r in bad)
    assert not any(r.bad_part for r in records if r.label != "bad_part")
    assert all(r.meta["offset_m"] == [0.0, 0.0] for r in bad)
    assert not any(r.meta["inserted"] for r in bad)  # the oversize peg stops on the plate
    assert all(r.meta["inserted"] for r in records if r.label == "none")
    # the camera sees it: the bad peg out of the hole shows more of itself than a good one in it
    assert min(r.mask("peg").sum() for r in bad) > max(r.mask("peg").sum() for r in records if r.label == "none") + 50
    assert json.loads((ring_campaign / cc.MANIFEST).read_text())["protocol"]["bad_parts"] == 2
    with pytest.raises(cc.ContextCampaignError, match="holds another campaign"):
        cc.collect(CELL, ring_campaign, attempts=2, successes=2, max_mm=1, bad_parts=3)


def test_a_manifest_from_before_bad_parts_still_resumes(campaign: Path, tmp_path: Path) -> None:
    old = _copy(campaign, tmp_path / "old")
    manifest = json.loads((old / cc.MANIFEST).read_text())
    del manifest["protocol"]["bad_parts"]
    (old / cc.MANIFEST).write_text(json.dumps(manifest), encoding="utf-8")
    again = cc.collect(CELL, old, attempts=2, successes=4, max_mm=2)  # nothing to do: no simulator
    assert again["stored_now"] == 0 and again["attempts"] == 20
    assert not any(r.bad_part for r in cc.load(old))  # its records have no flag: not bad
    with pytest.raises(cc.ContextCampaignError, match="holds another campaign"):
        cc.collect(CELL, old, attempts=2, successes=4, max_mm=2, bad_parts=1)


def test_bad_parts_minus_one_fails_in_one_line(tmp_path: Path) -> None:
    for cmd in (_collect_cmd(tmp_path / "a", "--bad-parts", "-1"),
                [sys.executable, "-m", "experiments.context_campaign", str(CELL), "--out", str(tmp_path / "b"),
                 "--bad-parts", "-1"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "bad" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_figures_of_a_campaign_with_bad_parts_use_the_ring_hierarchy(ring_campaign: Path, campaign: Path,
                                                                          tmp_path: Path) -> None:
    from classifiers import load
    from classifiers.context_input import attach_recipe

    records = cc.load(ring_campaign)
    h = seed000.hierarchy_of(records)
    assert h.level_names[1] == {"none", "bad_part", "x", "y"}
    assert "bad_part" not in seed000.hierarchy_of(cc.load(campaign)).index  # no bad part: the PiH's
    figures, text = seed000.run(ring_campaign, splits=2, clus=False, task="ring")
    assert figures["hierarchy"] == "ring" and figures["bad_parts"] == 2
    pub = seed000.public_results(figures)["seed000"]
    assert set(pub) == {"ring"}
    ring = pub["ring"]
    for kind in ("all", "vision", "ft"):
        acc = ring[kind]["level_accuracy"]
        assert len(acc) == 3 and all(0.0 <= a <= 1.0 for a in acc)
    assert "bad_part" in figures["levels"]["all"]["level1_by_class"]
    assert 0.0 <= ring["bad_part_level1"] <= 1.0
    assert ring["clus"]["level_accuracy"] is None and "not asked" in ring["clus"]["reason"]
    # no 5 mm case in this campaign: not measured, and said so (the paper measured it for PiH alone)
    assert ring["unseen_5mm"]["direction_accuracy"] is None and "5 mm" in ring["unseen_5mm"]["reason"]
    assert "Figure 14" in text and "88.0% / 88.0% / 81.0%" in text and "Not measured" in text
    assert "Goals (issue 15, PiH)" not in text
    # the model --save-model writes knows the bad part as a class
    where = seed000.train_model(ring_campaign, tmp_path / "ring_model")
    model = attach_recipe(load(where), where)
    assert "bad_part" in model.class_hierarchy.nodes
    bad = next(r for r in records if r.label == "bad_part")
    x = model.context_recipe.vector(bad.wrench("wrist"), {o: bad.mask(o) for o in model.context_recipe.objects})
    assert model.context_one(x).path in model.class_hierarchy.nodes
    with pytest.raises(seed000.Seed000Error, match="task"):
        seed000.run(ring_campaign, task="cranfield")
    # the report's entry when the ring's cell is missing: the same keys, null, and why
    missing = seed000.public_results_profiles({}, {"skipped": "cells/ring_insertion.yaml: no such cell"})["seed000"]["ring"]
    assert missing["all"]["level_accuracy"] is None and "no such cell" in missing["clus"]["reason"]


def test_the_reports_ring_part(ring_campaign: Path, tmp_path: Path) -> None:
    """The report's seed000 part's ring task: skipped, and said so, without its cell; on a
    campaign already collected (no simulator), its figures and docs/results.json's keys."""
    from experiments import report

    said: list[str] = []
    scale = report.ExtraScale(seed000_attempts=2, seed000_successes=2, seed000_bad_parts=2, seed000_splits=2)
    skipped = report._seed000_ring(tmp_path / "ring", scale, said.append, tmp_path / "ring_insertion.yaml")
    assert "no such cell" in skipped["skipped"] and any("skipped" in m for m in said)
    assert not (tmp_path / "ring").exists()
    figures = report._seed000_ring(ring_campaign, scale, said.append, CELL, max_mm=1, net_factory=tiny_net)
    assert figures["task"] == "ring" and figures["levels"]["all"]["over_splits"]["n"] == 2
    assert "network_masks" in figures
    for ring in (figures, skipped):
        pub = report.public_extra("seed000", {"figures": {}, "ring": ring, "section": ""})["seed000"]["ring"]
        assert all(k in pub for k in ("all", "vision", "ft", "clus"))
        assert pub["clus"]["level_accuracy"] is not None or pub["clus"]["reason"]
    assert "ring" not in report.public_extra("seed000", {"figures": {}, "section": ""})["seed000"]  # an older run's
    with pytest.raises(report.ReportError, match=r"seed000 \(ring\).*holds another campaign"):
        report._seed000_ring(ring_campaign, scale, said.append, CELL)  # the report's max_mm is 10
