"""Every classifier is a scikit-learn estimator: estimator_checks, cross_val_score, Pipeline, GridSearchCV."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_val_score
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer
from sklearn.utils.estimator_checks import parametrize_with_checks

import classifiers
from classifiers.dnn import CENTERING_ACTIONS
from classifiers.synthetic import error_position_wrenches

# Small but real configurations: the suite fits each estimator dozens of times.
FAST = {
    "threshold": {},
    "dnn": {"epochs": 30, "learning_rate": 0.01},
    "centering_dnn": {"epochs": 30, "learning_rate": 0.01},
    "random_forest": {"n_estimators": 10},
    "decision_tree": {},
    "knn": {},
    "mlp": {"max_iter": 100},
}
GRIDS = {
    "threshold": {"k": [1.0, 2.0]},
    "dnn": {"learning_rate": [0.01, 0.02]},
    "centering_dnn": {"learning_rate": [0.01, 0.02]},
    "random_forest": {"max_depth": [3, None]},
    "decision_tree": {"max_depth": [3, None]},
    "knn": {"n_neighbors": [3, 5]},
    "mlp": {"alpha": [1e-4, 1e-2]},
}


# estimator_checks feed generic columns (no sensor names, hence no "mx"/"my" channels), so the
# threshold model runs them with channels=None (all features). centering_dnn is left out: its
# label set is fixed to the five actions, which the checks' integer labels are not; it is the
# DNN class with that one restriction, and the DNN passes the whole suite.
@parametrize_with_checks(
    [
        classifiers.create("threshold", channels=None),
        classifiers.create("dnn", **FAST["dnn"]),
        classifiers.create("random_forest", **FAST["random_forest"]),
        classifiers.create("decision_tree"),
        classifiers.create("knn"),
        classifiers.create("mlp", **FAST["mlp"]),
    ]
)
def test_sklearn_estimator_checks(estimator, check) -> None:
    check(estimator)


def _data(name: str, sensors: tuple[str, ...] = ("wrist", "fixture")):
    labels = CENTERING_ACTIONS if name == "centering_dnn" else tuple(f"p{i}" for i in range(8))
    X, y, features = error_position_wrenches(
        16, labels=labels, sensors=sensors, force_noise_n=0.3, moment_noise_nm=0.005
    )
    return X, y, features


@pytest.mark.parametrize("name", sorted(FAST))
def test_cross_val_score_with_string_labels(name: str) -> None:
    X, y, features = _data(name)
    scores = cross_val_score(classifiers.create(name, features=features, **FAST[name]), X, y, cv=StratifiedKFold(3))
    assert scores.shape == (3,)
    assert scores.mean() > 0.5, scores  # chance is 1/8 (1/5 for centering)


@pytest.mark.parametrize("name", sorted(FAST))
def test_pipeline_and_grid_search(name: str) -> None:
    X, y, features = _data(name)
    pipe = Pipeline([("identity", FunctionTransformer()), ("clf", classifiers.create(name, features=features, **FAST[name]))])
    grid = {f"clf__{k}": v for k, v in GRIDS[name].items()}
    search = GridSearchCV(pipe, grid, cv=StratifiedKFold(2)).fit(X, y)
    best = search.best_estimator_.named_steps["clf"]
    assert set(best.classes_) == set(y)
    assert search.predict(X[:5]).dtype.kind in "UO"


@pytest.mark.parametrize("sensors", [("wrist",), ("wrist", "fixture")])
@pytest.mark.parametrize("name", ["threshold", "dnn", "random_forest", "knn", "mlp"])
def test_width_is_taken_from_X(name: str, sensors: tuple[str, ...]) -> None:
    X, y, _ = _data(name, sensors)
    model = classifiers.create(name, **FAST[name]).fit(X, y)
    assert model.n_features_in_ == 6 * len(sensors)
    assert model.input_spec.features == classifiers.wrench_features(*sensors)
    assert model.input_spec.sensors == sensors


def test_dataframe_columns_name_the_features() -> None:
    pd = pytest.importorskip("pandas")
    X, y, features = _data("knn")
    frame = pd.DataFrame(X[:, :6], columns=[f.replace("wrist", "arm") for f in features[:6]])
    model = classifiers.create("knn").fit(frame, y)
    assert model.input_spec.sensors == ("arm",)


def test_centering_dnn_refuses_labels_outside_the_five_actions() -> None:
    X, y, _ = _data("dnn")
    with pytest.raises(ValueError, match="labels must be among"):
        classifiers.create("centering_dnn", epochs=1).fit(X, y)


def test_threshold_needs_moment_channels_or_channels_none() -> None:
    X, y = np.random.default_rng(0).normal(size=(20, 3)), np.repeat([0, 1], 10)
    with pytest.raises(ValueError, match="channels=None"):
        classifiers.create("threshold").fit(X, y)
    assert classifiers.create("threshold", channels=None).fit(X, y).columns_.tolist() == [0, 1, 2]
