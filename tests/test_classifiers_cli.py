"""``cell train`` and ``cell eval`` end to end on small dataset files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers.dataset import create_dataset
from classifiers.synthetic import error_position_wrenches
from controller.cli.main import main

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    X, y, features = error_position_wrenches(15, moment_noise_nm=0.005, force_noise_n=0.3, seed=4)
    path = tmp_path / "positions"
    create_dataset(path, features=features, labels=list(range(8)), task="error_position", seeds=[4]).append(X, y)
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_train_dnn_writes_model_report_and_plots(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "models" / "dual"
    code, stdout, err = run(capsys, "train", "--model", "dnn", "--data", str(dataset), "--out", str(out), "--epochs", "20", "--param", "learning_rate=0.01")
    assert code == 0, err
    report = json.loads(stdout)
    assert report["split"] == {"test_fraction": 0.3, "seed": 0, "n_train": 84, "n_test": 36}
    test = report["test"]
    for key in ("accuracy", "f1_macro", "exact_match_ratio"):
        assert 0.0 <= test[key] <= 1.0
    assert test["exact_match_ratio"] == test["accuracy"]
    assert len(test["confusion"]["matrix"]) == 8
    assert sum(map(sum, test["confusion"]["matrix"])) == 36
    assert set(test["per_class"]) == {str(i) for i in range(8)}
    for name in ("confusion.png", "training_curve.png"):
        assert (out / name).read_bytes().startswith(PNG)
    saved = json.loads((out / "train_report.json").read_text())
    assert len(saved["history"]["val_accuracy"]) == 20
    model = classifiers.load(out)
    assert model.get_params()["epochs"] == 20 and model.get_params()["learning_rate"] == 0.01


def test_train_one_sensor_then_eval_on_the_dual_dataset(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "rf"
    code, _, err = run(capsys, "train", "--model", "random_forest", "--data", str(dataset), "--out", str(out), "--sensors", "wrist", "--param", "n_estimators=10")
    assert code == 0, err
    assert not (out / "training_curve.png").exists()  # only models that record a curve
    assert classifiers.load(out).input_spec.sensors == ("wrist",)
    code, stdout, err = run(capsys, "eval", str(out), "--data", str(dataset))
    assert code == 0, err
    report = json.loads(stdout)
    assert report["features"] == list(classifiers.wrench_features("wrist"))
    assert report["evaluation"]["n_samples"] == 120
    assert Path(report["out"]) == out / "eval-positions"
    assert (out / "eval-positions" / "confusion.png").read_bytes().startswith(PNG)
    saved = json.loads((out / "eval-positions" / "eval_report.json").read_text())
    assert saved == {k: v for k, v in report.items() if k != "out"}


def test_eval_report_matches_the_model(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "knn"
    assert run(capsys, "train", "--model", "knn", "--data", str(dataset), "--out", str(out), "--test-fraction", "0")[0] == 0
    code, stdout, _ = run(capsys, "eval", str(out), "--data", str(dataset), "--out", str(tmp_path / "ev"))
    assert code == 0
    ev = json.loads(stdout)["evaluation"]
    from classifiers.dataset import load_dataset

    ds = load_dataset(dataset)
    assert ev["accuracy"] == pytest.approx(float(np.mean(classifiers.load(out).predict(ds.X) == ds.y)))
    assert (tmp_path / "ev" / "eval_report.json").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--model", "dnn", "--data", "{tmp}/absent", "--out", "{tmp}/m"], "absent: no such dataset"),
        (["train", "--model", "svm", "--data", "{ds}", "--out", "{tmp}/m"], "unknown classifier type 'svm'"),
        (["train", "--model", "dnn", "--data", "{ds}", "--out", "{tmp}/m", "--param", "epoch=3"], "unknown parameter"),
        (["train", "--model", "dnn", "--data", "{ds}", "--out", "{tmp}/m", "--param", "oops"], "not KEY=VALUE"),
        (["train", "--model", "dnn", "--data", "{ds}", "--out", "{tmp}/m", "--sensors", "elbow"], "no sensor(s) ['elbow']"),
        (["train", "--model", "dnn", "--data", "{ds}", "--out", "{tmp}/m", "--test-fraction", "1.5"], "test fraction"),
        (["train", "--model", "centering_dnn", "--data", "{ds}", "--out", "{tmp}/m", "--epochs", "1"], "labels must be among"),
        (["eval", "{tmp}/absent", "--data", "{ds}"], "not a model directory"),
        (["eval", "{ds}", "--data", "{ds}"], "model.json: missing"),
    ],
)
def test_bad_input_is_one_line_exit_2(dataset: Path, tmp_path: Path, capsys, argv, message: str) -> None:
    argv = [a.format(tmp=tmp_path, ds=dataset) for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("cell: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not (tmp_path / "m").exists()  # no half-done run


def test_corrupted_model_dir_as_a_process(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "dt"
    assert main(["train", "--model", "decision_tree", "--data", str(dataset), "--out", str(out)]) == 0
    (out / "weights.npz").write_bytes(b"garbage")
    proc = subprocess.run(
        [sys.executable, "-m", "controller.cli.main", "eval", str(out), "--data", str(dataset)],
        capture_output=True, text=True, timeout=120, cwd=Path(__file__).resolve().parent.parent,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "sha256" in proc.stderr and "Traceback" not in proc.stderr


def test_train_refuses_to_replace_a_non_model_directory(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "notes"
    out.mkdir()
    (out / "todo.txt").write_text("keep me")
    code, _, err = run(capsys, "train", "--model", "knn", "--data", str(dataset), "--out", str(out))
    assert code == 2 and "not a model directory" in err
    assert [p.name for p in out.iterdir()] == ["todo.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes", "positions"]  # no staging left
