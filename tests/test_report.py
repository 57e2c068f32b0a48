"""The results report (experiments.report): its tables on small real datasets, and docs/results.md."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers.dataset import create_dataset, load_dataset
from classifiers.synthetic import error_position_wrenches
from controller.runner import prepare
from experiments import report

REPO = Path(__file__).resolve().parent.parent


def _dataset(path: Path, n_per_class: int, seed: int) -> classifiers.dataset.Dataset:
    X, y, features = error_position_wrenches(n_per_class, seed=seed)
    w = create_dataset(path, features=features, labels=list(range(8)), task="orientation",
                       protocol={"synthetic": True}, seeds=[seed], extra_columns={"cycle": "int64"})
    n = len(y)
    # stored out of collection order, as a resumed campaign can leave them
    order = np.arange(n)[::-1]
    w.append(X[order], y[order], sample_id=seed * 1000 + order, cycle=order, seeds=[seed])
    return load_dataset(path)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict], Path, Path]:
    root = tmp_path_factory.mktemp("report")
    ds = _dataset(root / "train", 15, seed=0)
    rows = report.table3(ds, root / "models", epochs=40)
    return rows, root / "models", root


def test_first_samples_takes_collection_order(tmp_path: Path) -> None:
    ds = _dataset(tmp_path / "d", 3, seed=4)
    sub = report.first_samples(ds, 10)
    assert len(sub) == 10
    assert list(sub.extra["cycle"]) == list(range(10))
    assert len(report.first_samples(ds, 1000)) == len(ds)


@pytest.mark.slow  # trains all 12 models of Table 3 (with their plots): ~6-12 s here
def test_table3_all_algorithms_one_vs_two_sensors(trained: tuple[list[dict], Path, Path]) -> None:
    rows, models, _ = trained
    assert [r["algorithm"] for r in rows] == list(report.ALGORITHMS)
    for r in rows:
        for config in report.CONFIGS:
            assert 0.0 <= r[config]["accuracy"] <= 1.0 and 0.0 <= r[config]["f1"] <= 1.0
            assert r[config]["n_test"] == 36 and r[config]["n_train"] == 84  # the paper's 70/30 of 120
    one = classifiers.load(models / "dnn_one")
    two = classifiers.load(models / "dnn_two")
    assert one.input_spec.sensors == ("wrist",)
    assert two.input_spec.sensors == ("wrist", "fixture")
    forest = next(r for r in rows if r["algorithm"] == "random_forest")
    assert forest["two"]["accuracy"] > 0.5  # the synthetic positions are learnable


def test_table4_is_exact_match_on_other_seeds(trained: tuple[list[dict], Path, Path]) -> None:
    _, models, root = trained
    val = _dataset(root / "val", 4, seed=7)
    dnns = {c: classifiers.load(models / f"dnn_{c}") for c in report.CONFIGS}
    rows = report.table4(dnns, [val])
    assert rows[0]["samples"] == 32 and rows[0]["seeds"] == [7]
    X_two = val.X
    expected = float(np.mean(dnns["two"].predict(X_two) == val.y))
    assert rows[0]["two"] == pytest.approx(expected)
    expected_one = float(np.mean(dnns["one"].predict(X_two[:, :6]) == val.y))
    assert rows[0]["one"] == pytest.approx(expected_one)


def test_centering_dnn_reads_the_moments_of_its_sensors(tmp_path: Path) -> None:
    X, _, features = error_position_wrenches(12, labels=("+x", "+y", "-x", "-y"), seed=3)
    labels = np.array(["+x", "+y", "-x", "-y"] * 12)
    w = create_dataset(tmp_path / "c", features=features, labels=["+x", "-x", "+y", "-y", "insert"],
                       task="centering", protocol={}, seeds=[0])
    w.append(X, labels, sample_id=np.arange(len(labels)))
    ds = load_dataset(tmp_path / "c")
    report.train_centering(ds, tmp_path / "one", "one", epochs=5)
    report.train_centering(ds, tmp_path / "two", "two", epochs=5)
    assert classifiers.load(tmp_path / "one").input_spec.features == ("wrist.mx", "wrist.my")
    assert classifiers.load(tmp_path / "two").input_spec.features == (
        "wrist.mx", "wrist.my", "fixture.mx", "fixture.my")


def test_guard_models_bind_the_dnns_in_memory() -> None:
    models = REPO / "models" / "pih_single_arm"
    override, bindings = report.guard_models(models / "dnn_orientation", models / "dnn_centering")
    cell, loaded = prepare(REPO / "cells" / "pih_single_arm.yaml", models=override, bindings=bindings)
    assert cell.spec.bindings == {"t1_classified": "report_orientation", "r_classified": "report_centering"}
    assert {"report_orientation", "report_centering"} <= set(loaded)  # every check of cell validate passed
    assert cell.spec.classifiers["report_centering"].type == "centering_dnn"


@pytest.mark.slow  # one real 3-sample campaign and two 1-cycle runs of the simulated cell: ~30 s
def test_a_tiny_report_runs_in_process(trained: tuple[list[dict], Path, Path], tmp_path: Path) -> None:
    """Tables 4 and 6 at a tiny scale through the public APIs: a real campaign collects a
    validation set, two real runs use the DNNs bound in memory; no cell file is written."""
    _, models, _ = trained
    data = tmp_path / "data"
    root = data / "pih_single_arm" / "nominal"
    shutil.copytree(models, root / "models")
    # the centering set is on disk already (synthetic): the report resumes it instead of collecting
    labels = ["+x", "-x", "+y", "-y", "insert"]
    X, y, features = error_position_wrenches(6, labels=labels, seed=2)
    w = create_dataset(root / "centering", features=features, labels=labels, task="centering",
                       protocol={"synthetic": True}, seeds=[0], extra_columns={"cycle": "int64"})
    w.append(X, y, sample_id=np.arange(len(y)), cycle=np.arange(len(y)), seeds=[0])
    lines: list[str] = []
    scale = report.Scale(train_samples=1, centering_samples=len(y), validation=(3,), cycles=1, epochs=5)
    results = report.build(["pih_single_arm"], scale, data, cells_dir=REPO / "cells", tables=(4, 6),
                           log=lines.append, record=False)
    r = results["cells"]["pih_single_arm"]["nominal"]
    # Table 4 validates on the cell's drifted profile ("the same cell weeks later")
    assert [ln for ln in lines if ln.startswith("collect")] == [
        f"collect pih_single_arm orientation seed 1: 0 -> 3 samples into {root / 'validation-drifted-seed1'}"]
    val = load_dataset(root / "validation-drifted-seed1")
    assert len(val) == 3 and val.manifest["protocol"]["campaign"] == "seed002"
    drawn = [json.loads(line) for line in (root / "validation-drifted-seed1" / "profile_draws.jsonl").read_text().splitlines()]
    assert len(drawn) == 3 and all(0.4 <= d["draws"]["friction"][0] <= 0.6 for d in drawn)
    assert r["table4"][0]["samples"] == 3 and 0.0 <= r["table4"][0]["two"] <= 1.0
    assert r["validation_profile"] == "drifted"
    for config in report.CONFIGS:
        row = r["table6"][config]
        assert row["cycles"] == 1 and 0.0 <= row["success_ratio"] <= 1.0 and row["mean_steps"] > 0
        run_dir = Path(row["run_dir"])
        assert run_dir.parent == root / "runs"
        overrides = json.loads((run_dir / "overrides.json").read_text())
        assert overrides["models"]["report_orientation"] == str(root / "models" / f"dnn_{config}")
        assert overrides["models"]["report_centering"] == str(root / "models" / f"centering_dnn_{config}")
    assert sorted(p.name for p in tmp_path.rglob("*.y*ml")) == ["cell.yaml"] * 3  # the run logs' copies
    # a second report resumes: nothing more to collect
    lines.clear()
    assert len(report.collect(REPO / "cells" / "pih_single_arm.yaml", "orientation", 3, 1,
                              root / "validation-drifted-seed1", lines.append)) == 3
    assert lines == []


def test_results_md_has_the_three_tables_beside_the_paper(trained: tuple[list[dict], Path, Path],
                                                          tmp_path: Path) -> None:
    rows, _, _ = trained
    results = {
        "scale": {"train_samples": 120, "centering_samples": 10, "validation": [32], "cycles": 3, "epochs": 40},
        "generated": "now", "commit": "abc", "wall_s": 1.0, "command": "python -m experiments.report --x",
        "cells": {"pih_single_arm": {
            "table3": rows,
            "table4": [{"samples": 32, "seeds": [7], "one": 0.5, "two": 0.75}],
            "table6": {"one": {"cycles": 3, "success_ratio": 2 / 3, "mean_steps": 17.0},
                       "two": {"cycles": 3, "success_ratio": 1.0, "mean_steps": 14.0}},
        }},
    }
    out = tmp_path / "docs" / "results.md"
    report.write_results(results, out)
    text = out.read_text()
    assert "## pih_single_arm" in text and "`python -m experiments.report --x`" in text
    for title in ("### Table 3", "### Table 4", "### Table 6"):
        assert title in text
    forest = next(r for r in rows if r["algorithm"] == "random_forest")
    assert f"| Random Forest | {100 * forest['one']['accuracy']:.1f}% |" in text
    assert "| 94.9% | 94.8% |" in text  # the paper's two-sensor forest beside ours
    assert "| 1 (7) | 32 | 50.0% | 75.0% | 159 | 63% | 93% |" in text
    assert "| two | 3 | 14.000 | 100.0% | 40 | 14.975 | 98% |" in text
    assert "| one (wrist) | 3 | 17.000 | 66.7% | 40 | 17.65 | 68% |" in text
    assert not (tmp_path / "docs" / "results.md.tmp").exists()
    assert "two sensor(s) 100.0% in 14.00 steps" in text  # the discussion quotes the measured figures
    dnn = next(r for r in rows if r["algorithm"] == "dnn")
    assert f"Two sensors {100 * dnn['two']['accuracy']:.1f}%" in text


def test_render_only_rewrites_from_saved_json(tmp_path: Path) -> None:
    results = {"scale": {"train_samples": 1, "centering_samples": 1, "validation": [], "cycles": 1, "epochs": 1},
               "generated": "g", "command": "c", "cells": {"c1": {"table6": {
                   "two": {"cycles": 1, "success_ratio": 1.0, "mean_steps": 9.0}}}}}
    src = tmp_path / "r.json"
    src.write_text(json.dumps(results))
    assert report.main(["--render-only", str(src), "--out", str(tmp_path / "r.md")]) == 0
    assert "| two | 1 | 9.000 | 100.0% |" in (tmp_path / "r.md").read_text()
    src.write_text("{")
    assert report.main(["--render-only", str(src), "--out", str(tmp_path / "r.md")]) == 2


def test_bad_arguments_are_one_line_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        report.main(["--validation-samples", "10,x"])
    assert exc.value.code == 2
    assert "comma-separated sample counts" in capsys.readouterr().err
    assert report.main(["--cells", "no_such_cell", "--data", "/nonexistent/x"]) == 2
    assert "no such cell file" in capsys.readouterr().err


def test_train_with_named_features_checks_them(tmp_path: Path) -> None:
    from classifiers.training import train

    ds = _dataset(tmp_path / "d", 3, seed=5)
    with pytest.raises(classifiers.DatasetError, match="no feature"):
        train("threshold", ds, tmp_path / "m", params={"features": ["wrist.nope"]})
    with pytest.raises(classifiers.ClassifierError, match="non-empty list"):
        train("threshold", ds, tmp_path / "m", params={"features": "wrist.mx"})
    assert not (tmp_path / "m").exists()


def test_failure_causes_from_a_run_log(tmp_path: Path) -> None:
    events = [
        {"type": "firing", "name": "t1_contact", "cycle": 0, "path": "pih_insert"},
        {"type": "firing", "name": "t8_jammed", "cycle": 0, "path": "pih_insert"},
        {"type": "firing", "name": "r_classified", "cycle": 0, "path": "pih_insert/s8_adjust"},
        {"type": "firing", "name": "t9_gave_up", "cycle": 0, "path": "pih_insert"},
        {"type": "cycle.end", "cycle": 0, "success": False},
        {"type": "firing", "name": "t5_inserted", "cycle": 1, "path": "pih_insert"},
        {"type": "cycle.end", "cycle": 1, "success": True},
        {"type": "firing", "name": "t6_give_up", "cycle": 2, "path": "pih_insert"},
        {"type": "cycle.end", "cycle": 2, "success": False},
    ]
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    assert report.failure_causes(tmp_path) == {"t9_gave_up": 1, "t6_give_up": 1}


def test_a_report_measured_in_parts_keeps_the_other_tables_and_says_which_run_made_which(tmp_path: Path) -> None:
    scale = {"train_samples": 2000, "centering_samples": 400, "validation": [159], "cycles": 40, "epochs": 180}
    old = {"scale": scale, "generated": "t1", "commit": "aaa", "command": "first", "wall_s": 10.0,
           "cells": {"c1": {"table3": [], "table4": [{"samples": 159, "seeds": [1], "one": 0.8, "two": 0.9}],
                            "table6": {"two": {"cycles": 40, "success_ratio": 0.5, "mean_steps": 20.0}}}}}
    new = {"scale": scale, "generated": "t2", "commit": "bbb", "command": "second", "wall_s": 5.0,
           "cells": {"c1": {"table6": {"two": {"cycles": 40, "success_ratio": 0.9, "mean_steps": 14.0}}}}}
    merged = report.merge_results(old, new, (6,))
    c1 = merged["cells"]["c1"]["nominal"]  # results from before profiles are the nominal section
    assert c1["table4"] == old["cells"]["c1"]["table4"]
    assert c1["table6"]["two"]["success_ratio"] == 0.9
    assert merged["provenance"]["c1 nominal 4"]["commit"] == "aaa"
    assert merged["provenance"]["c1 nominal 6"]["commit"] == "bbb"
    out = tmp_path / "r.md"
    report.write_results(merged, out)
    text = out.read_text()
    assert "Measured in parts:" in text and "- c1 nominal Table 6: t2 at commit `bbb`" in text
    assert "- c1 nominal Table 3, 4: t1 at commit `aaa`" in text
    # a later run measures the realistic profile: the nominal section stays
    newer = {"scale": scale, "generated": "t3", "commit": "ccc", "command": "third", "wall_s": 5.0,
             "cells": {"c1": {"realistic": {"table6": {"two": {"cycles": 40, "success_ratio": 0.7, "mean_steps": 16.0}}}}}}
    again = report.merge_results(merged, newer, (6,))
    assert again["cells"]["c1"]["nominal"]["table6"]["two"]["success_ratio"] == 0.9
    assert again["cells"]["c1"]["realistic"]["table6"]["two"]["success_ratio"] == 0.7
    assert again["provenance"]["c1 realistic 6"]["commit"] == "ccc"
    pub = report.public_results(again)["seed002"]["c1"]
    assert pub["nominal"]["table6"]["measured"] == {"command": "second", "commit": "bbb", "date": "t2"}
    assert pub["nominal"]["table4"]["measured"]["commit"] == "aaa"
    assert pub["realistic"]["table6"]["two"]["mean_steps"] == 16.0
    assert old["cells"]["c1"]["table6"]["two"]["success_ratio"] == 0.5  # the earlier results untouched


def test_tables_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        report.main(["--tables", "5"])
    assert exc.value.code == 2 and "tables must be among 3, 4, 6" in capsys.readouterr().err
    assert report.main(["--tables", "6", "--json", str(tmp_path / "none.json")]) == 2
    assert "needs --json naming an earlier run's results" in capsys.readouterr().err


def test_results_json_keys_every_cell_profile_and_table(trained: tuple[list[dict], Path, Path], tmp_path: Path) -> None:
    """docs/results.json: seed002.CELL.PROFILE.table3.dnn_two.accuracy and the like, fractions,
    each table with the command, commit and date that measured it; results.md has both profiles."""
    rows, _, _ = trained
    section = {"table3": rows, "table4": [{"samples": 32, "seeds": [1], "one": 0.5, "two": 0.75}],
               "validation_profile": "drifted",
               "table6": {"one": {"cycles": 3, "success_ratio": 2 / 3, "mean_steps": 17.0, "run_dir": "/x"},
                          "two": {"cycles": 3, "success_ratio": 1.0, "mean_steps": 14.0, "run_dir": "/y"}}}
    results = {"scale": {"train_samples": 120, "centering_samples": 10, "validation": [32], "cycles": 3, "epochs": 40},
               "generated": "2026-12-18 12:00 UTC", "commit": "abc", "wall_s": 1.0, "command": "python -m experiments.report",
               "cells": {"pih_single_arm": {"nominal": section, "realistic": section}}}
    src = tmp_path / "raw.json"
    src.write_text(json.dumps(results))
    assert report.main(["--render-only", str(src), "--out", str(tmp_path / "r.md"),
                        "--results-json", str(tmp_path / "results.json")]) == 0
    pub = json.loads((tmp_path / "results.json").read_text())
    dnn = next(r for r in rows if r["algorithm"] == "dnn")
    for profile in ("nominal", "realistic"):
        t = pub["seed002"]["pih_single_arm"][profile]
        assert t["table3"]["dnn_two"]["accuracy"] == dnn["two"]["accuracy"]
        assert t["table3"]["dnn_one"]["accuracy"] == dnn["one"]["accuracy"]
        assert t["table6"]["two"] == {"cycles": 3, "success_ratio": 1.0, "mean_steps": 14.0}
        assert t["table6"]["measured"] == {"command": "python -m experiments.report", "commit": "abc",
                                           "date": "2026-12-18 12:00 UTC"}
        assert t["table4"]["validation_profile"] == "drifted" and t["table4"]["sets"][0]["two"] == 0.75
        assert all(0.0 <= v["accuracy"] <= 1.0 for k, v in t["table3"].items() if k != "measured")
    text = (tmp_path / "r.md").read_text()
    assert "## pih_single_arm, profile `nominal`" in text and "## pih_single_arm, profile `realistic`" in text
    assert "validation sets (other seeds, profile `drifted`)" in text
    assert "drawn from the `drifted` profile" in text


def test_an_unknown_profile_is_a_one_line_error(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(REPO)  # --cells are names under ./cells
    assert report.main(["--cells", "pih_single_arm", "--profiles", "nominal,windy", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--profile windy: no such profile" in err and "realistic" in err, err
    assert not any(tmp_path.iterdir())  # nothing collected before the check


def test_failure_draws_name_the_parameters_that_set_failed_cycles_apart(tmp_path: Path) -> None:
    def end(cycle: int, success: bool, friction: float, bias: list[float]) -> dict:
        return {"type": "cycle.end", "cycle": cycle, "success": success, "truth": {"injection": {
            "hole_offset_m": [0.004, 0.0], "profile": {"friction": [friction], "ft_bias_force_n": bias,
                                                       "restitution": [0.1]}}}}
    events = [end(0, False, 0.5, [1.0, 0.0, 0.0]), end(1, False, 0.48, [1.0, 0.1, 0.0]),
              end(2, True, 0.21, [1.0, 0.0, 0.1]), end(3, True, 0.25, [0.9, 0.0, 0.0])]
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    rows = report.failure_draws(tmp_path)
    assert rows[0]["parameter"] == "friction" and rows[0]["failed_mean"] == pytest.approx(0.49)
    assert rows[0]["succeeded_mean"] == pytest.approx(0.23) and rows[0]["effect"] > 1.0
    assert {r["parameter"] for r in rows} <= {"friction", "|ft_bias_force_n|"}  # equal in all: not drawn
    (tmp_path / "events.jsonl").write_text(json.dumps(end(0, True, 0.3, [0.0, 0.0, 0.0])) + "\n")
    assert report.failure_draws(tmp_path) == []  # nothing failed
