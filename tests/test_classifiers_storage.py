"""Model directories: save/load round trip, and clear errors for every kind of damage; no pickle."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers import ModelFormatError
from classifiers.dnn import CENTERING_ACTIONS
from classifiers.synthetic import error_position_wrenches

ROOT = Path(__file__).resolve().parent.parent

PARAMS = {
    "threshold": {},
    "dnn": {"epochs": 5},
    "centering_dnn": {"epochs": 5},
    "random_forest": {"n_estimators": 8},
    "decision_tree": {},
    "knn": {"n_neighbors": 3},
    "mlp": {"max_iter": 30},
}


def fitted(name: str, labels=tuple(range(8))):
    if name == "centering_dnn":
        labels = CENTERING_ACTIONS
    X, y, features = error_position_wrenches(10, labels=labels, seed=3)
    return classifiers.create(name, features=features, **PARAMS[name]).fit(X, y), X


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_round_trip_gives_identical_predictions(name: str, tmp_path: Path) -> None:
    model, X = fitted(name)
    path = classifiers.save(model, tmp_path / "m")
    assert sorted(p.name for p in path.iterdir()) == ["model.json", "weights.npz"]
    loaded = classifiers.load(path)
    assert type(loaded) is type(model)
    np.testing.assert_array_equal(loaded.predict_proba(X), model.predict_proba(X))
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    assert loaded.predict_one(X[0]) == model.predict_one(X[0])
    assert loaded.get_params() == model.get_params()
    assert loaded.input_spec == model.input_spec
    assert loaded.labels == model.labels


def test_model_json_declares_type_input_labels_scaling_and_hash(tmp_path: Path) -> None:
    model, _ = fitted("dnn")
    meta = json.loads((classifiers.save(model, tmp_path / "m") / "model.json").read_text())
    assert meta["type"] == "dnn"
    assert meta["input"]["shape"] == [12]
    assert meta["input"]["sensors"] == {"wrist": ["fx", "fy", "fz", "mx", "my", "mz"], "fixture": ["fx", "fy", "fz", "mx", "my", "mz"]}
    assert meta["labels"] == list(range(8))
    assert meta["scaling"]["method"] == "standard" and len(meta["scaling"]["mean"]) == 12
    assert re.fullmatch(r"[0-9a-f]{64}", meta["weights"]["sha256"])
    assert meta["weights"]["arrays"]["W0"] == {"shape": [12, 24], "dtype": "<f8"}
    assert meta["params"]["hidden_layer_sizes"] == [24, 48, 48, 24]


def test_string_labels_round_trip(tmp_path: Path) -> None:
    model, X = fitted("knn", labels=tuple(f"pos{i}" for i in range(8)))
    loaded = classifiers.load(classifiers.save(model, tmp_path / "m"))
    assert loaded.predict_one(X[0])[0] == model.predict_one(X[0])[0]
    assert isinstance(loaded.predict_one(X[0])[0], str)


def test_save_replaces_a_model_but_not_other_directories(tmp_path: Path) -> None:
    a, _ = fitted("decision_tree")
    b, _ = fitted("knn")
    classifiers.save(a, tmp_path / "m")
    classifiers.save(b, tmp_path / "m")
    assert classifiers.load(tmp_path / "m").kind == "knn"
    assert [p.name for p in tmp_path.iterdir()] == ["m"]  # no staging leftovers
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(classifiers.ClassifierError, match="not a model directory"):
        classifiers.save(a, other)
    assert (other / "keep.txt").exists()


def test_unfitted_model_cannot_be_saved(tmp_path: Path) -> None:
    with pytest.raises(classifiers.ClassifierError, match="not fitted"):
        classifiers.save(classifiers.create("knn"), tmp_path / "m")


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    model, _ = fitted("dnn")
    return classifiers.save(model, tmp_path / "m")


def _edit(path: Path, change) -> None:
    meta = json.loads((path / "model.json").read_text())
    change(meta)
    (path / "model.json").write_text(json.dumps(meta))


def test_corrupted_weights_fail_the_hash(saved: Path) -> None:
    blob = bytearray((saved / "weights.npz").read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    (saved / "weights.npz").write_bytes(bytes(blob))
    with pytest.raises(ModelFormatError, match=r"weights\.npz: sha256 .* does not match"):
        classifiers.load(saved)


def test_truncated_json(saved: Path) -> None:
    text = (saved / "model.json").read_text()
    (saved / "model.json").write_text(text[: len(text) // 2])
    with pytest.raises(ModelFormatError, match=r"model\.json:\d+:\d+: invalid JSON"):
        classifiers.load(saved)


def test_unknown_type(saved: Path) -> None:
    _edit(saved, lambda m: m.update(type="svm9000"))
    with pytest.raises(ModelFormatError, match="key 'type': unknown classifier type 'svm9000'"):
        classifiers.load(saved)


def test_wrong_shape_declared_and_stored(saved: Path) -> None:
    # Replace the weights by arrays of a wrong shape, with a matching hash and declaration:
    # the model's own shape check must catch it.
    with np.load(saved / "weights.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["W1"] = np.zeros((24, 47))
    np.savez(saved / "weights.npz", **arrays)
    import hashlib

    digest = hashlib.sha256((saved / "weights.npz").read_bytes()).hexdigest()

    def change(m):
        m["weights"]["sha256"] = digest
        m["weights"]["arrays"]["W1"]["shape"] = [24, 47]

    _edit(saved, change)
    with pytest.raises(ModelFormatError, match=r"array 'W1' has shape \(24, 47\), expected \(24, 48\)"):
        classifiers.load(saved)


def test_input_shape_disagreeing_with_weights(saved: Path) -> None:
    def change(m):
        m["input"]["features"] = m["input"]["features"][:6]
        m["input"]["shape"] = [6]
        m["scaling"]["mean"] = m["scaling"]["mean"][:6]
        m["scaling"]["scale"] = m["scaling"]["scale"][:6]

    _edit(saved, change)
    with pytest.raises(ModelFormatError, match=r"'W0' has shape \(12, 24\), expected \(6, 24\)"):
        classifiers.load(saved)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: m.pop("labels"), "missing key 'labels'"),
        (lambda m: m.update(format="other"), "key 'format'"),
        (lambda m: m.update(format_version=99), "key 'format_version' is 99"),
        (lambda m: m.update(type_version=7), "key 'type_version' is 7"),
        (lambda m: m["params"].update(bogus=1), r"unknown parameter\(s\) \['bogus'\]"),
        (lambda m: m["weights"].update(file="../x.npz"), "plain file name"),
        (lambda m: m["input"].update(shape=[5]), "does not match 12 features"),
        (lambda m: m.update(labels=[1, 1]), "distinct labels"),
        (lambda m: m.update(scaling=None), "key 'scaling'"),
    ],
)
def test_bad_model_json_keys(saved: Path, change, message: str) -> None:
    _edit(saved, change)
    with pytest.raises(ModelFormatError, match=message):
        classifiers.load(saved)


def test_missing_files(tmp_path: Path, saved: Path) -> None:
    with pytest.raises(ModelFormatError, match="no such directory"):
        classifiers.load(tmp_path / "absent")
    (saved / "weights.npz").unlink()
    with pytest.raises(ModelFormatError, match="weights file missing"):
        classifiers.load(saved)
    (saved / "model.json").unlink()
    with pytest.raises(ModelFormatError, match=r"model\.json: missing"):
        classifiers.load(saved)


def test_pickled_arrays_are_refused(saved: Path) -> None:
    # An object array in the .npz needs pickle to load; np.load(allow_pickle=False) refuses it.
    np.savez(saved / "weights.npz", W0=np.array([{"evil": 1}], dtype=object))
    import hashlib

    digest = hashlib.sha256((saved / "weights.npz").read_bytes()).hexdigest()
    _edit(saved, lambda m: m["weights"].update(sha256=digest))
    with pytest.raises(ModelFormatError, match=r"not a readable \.npz"):
        classifiers.load(saved)


def test_no_unpickling_anywhere_in_classifiers() -> None:
    source = "\n".join(p.read_text() for p in (ROOT / "classifiers").glob("*.py"))
    for forbidden in ("pickle.load", "joblib.load", "torch.load", "allow_pickle=True", "import pickle"):
        assert forbidden not in source
    assert source.count("allow_pickle=False") >= 2
