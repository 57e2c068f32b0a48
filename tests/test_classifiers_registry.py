"""The classifier registry: built-in names, errors, abstract hooks, schema, a third-party entry point."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers import CLASSIFIERS
from classifiers.base import check_shape
from classifiers.synthetic import error_position_wrenches

ROOT = Path(__file__).resolve().parents[1]

BUILTIN = ["centering_dnn", "decision_tree", "dnn", "knn", "mlp", "random_forest", "threshold"]

PLUGIN = '''
"""A third-party classifier: nearest class centroid."""
import numpy as np
from classifiers.base import GuardClassifier, check_shape


class NearestCentroid(GuardClassifier):
    def __init__(self, features=None):
        self.features = features

    def _fit(self, X, y):
        self.centroids_ = np.stack([X[y == c].mean(0) for c in range(len(self.classes_))])

    def _proba(self, X):
        d = ((X[:, None, :] - self.centroids_) ** 2).sum(2)
        e = np.exp(-(d - d.min(1, keepdims=True)))
        return e / e.sum(1, keepdims=True)

    def _weights(self):
        return {"centroids": self.centroids_}

    def _set_weights(self, arrays):
        self.centroids_ = check_shape(arrays, "centroids", (len(self.classes_), self.n_features_in_))
'''


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Install a plugin distribution (module + dist-info with an entry point) on sys.path."""
    site = tmp_path / "site"
    (site / "petricell_demo_plugin").mkdir(parents=True)
    (site / "petricell_demo_plugin" / "__init__.py").write_text(textwrap.dedent(PLUGIN))
    info = site / "petricell_demo_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: petricell-demo-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[petricell.classifiers]\nnearest_centroid = petricell_demo_plugin:NearestCentroid\n"
        "broken = petricell_demo_plugin:DoesNotExist\n"
    )
    monkeypatch.syspath_prepend(str(site))
    CLASSIFIERS.refresh()
    yield
    CLASSIFIERS.refresh()
    sys.modules.pop("petricell_demo_plugin", None)


def test_builtin_names() -> None:
    assert set(BUILTIN) <= set(classifiers.names())
    for name in BUILTIN:
        model = classifiers.create(name)
        assert model.kind == name
        assert isinstance(model, classifiers.GuardClassifier)


def test_create_passes_parameters() -> None:
    assert classifiers.create("dnn", epochs=3).get_params()["epochs"] == 3


def test_unknown_name_and_parameter() -> None:
    with pytest.raises(classifiers.UnknownClassifierError, match=r"unknown classifier type 'svm'.*threshold"):
        classifiers.create("svm")
    with pytest.raises(classifiers.ClassifierError, match=r"unknown parameter\(s\) \['epoch'\]"):
        classifiers.create("dnn", epoch=3)
    with pytest.raises(classifiers.UnknownClassifierError, match=r"did you mean 'knn'\?"):
        classifiers.create("kmn")
    with pytest.raises(classifiers.ClassifierError, match=r"did you mean 'epochs'\?"):
        classifiers.create("dnn", epoch=3)


def test_threshold_does_not_import_torch() -> None:
    """A threshold guard must not pay for torch: built-ins are imported on first use only."""
    code = ("import sys, classifiers; assert 'dnn' in classifiers.names(); "
            "classifiers.create('threshold'); assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)


def test_hooks_are_abstract() -> None:
    class Half(classifiers.GuardClassifier):
        def __init__(self, features=None):
            self.features = features

        def _fit(self, X, y):
            pass

    with pytest.raises(TypeError, match="abstract"):
        Half()


def test_schema_of_every_type() -> None:
    schema = classifiers.schema()
    assert set(BUILTIN) <= set(schema)
    assert schema["dnn"]["properties"]["epochs"]["default"] == 180
    assert schema["threshold"]["additionalProperties"] is False
    assert schema["knn"]["description"]


def test_entry_point_plugin_trains_saves_and_loads(plugin, tmp_path: Path) -> None:
    assert "nearest_centroid" in classifiers.names()
    X, y, features = error_position_wrenches(10, moment_noise_nm=0.005)
    model = classifiers.create("nearest_centroid", features=features).fit(X, y)
    assert model.kind == "nearest_centroid"
    assert model.predict(X).shape == y.shape
    loaded = classifiers.load(classifiers.save(model, tmp_path / "m"))
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    assert loaded.predict_one(X[0]) == model.predict_one(X[0])


def test_broken_entry_point_is_a_clear_error(plugin) -> None:
    with pytest.raises(classifiers.ClassifierError, match=r"'broken' .*failed to load"):
        classifiers.create("broken")


def test_register_in_process() -> None:
    class Majority(classifiers.GuardClassifier):
        def __init__(self, features=None):
            self.features = features

        def _fit(self, X, y):
            self.p_ = np.bincount(y, minlength=len(self.classes_)) / len(y)

        def _proba(self, X):
            return np.tile(self.p_, (len(X), 1))

        def _weights(self):
            return {"p": self.p_}

        def _set_weights(self, arrays):
            self.p_ = check_shape(arrays, "p", (len(self.classes_),))

    try:
        classifiers.register("majority_test", Majority)
        assert Majority.kind == "majority_test"
        model = classifiers.create("majority_test").fit(np.zeros((4, 2)), [1, 1, 1, 0])
        assert model.predict_one(np.zeros(2)) == (1, 0.75)
        with pytest.raises(classifiers.ClassifierError, match="already taken"):
            classifiers.register("dnn", Majority)
        with pytest.raises(classifiers.ClassifierError, match="not a GuardClassifier"):
            classifiers.register("x", object)  # type: ignore[arg-type]
    finally:
        CLASSIFIERS.unregister("majority_test")
    assert "majority_test" not in classifiers.names()
