"""``pct``: hierarchical multi-label PCT forest (seed 000 section 3.7): hierarchy, variance
reduction, hierarchy-consistent probabilities, the path rule, flat single-row inference,
pickle-free save/load."""

from __future__ import annotations

import json

import numpy as np
import pytest

import classifiers
from classifiers.errors import ClassifierInputError, ModelFormatError
from classifiers.pct import Hierarchy, PCTClassifier, grow_tree, pih_hierarchy, ring_hierarchy


def pih_data(n_per: int = 3, seed: int = 0, noise: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Rows whose first two columns are the x and y error (mm) plus noise, 4 distractors."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    cases = [("none", 0.0, 0.0)] * 8
    for axis in "xy":
        for sign in "+-":
            for m in range(1, 11):
                v = m if sign == "+" else -m
                cases.append((f"{axis}/{axis}{sign}/{m}", v if axis == "x" else 0.0, v if axis == "y" else 0.0))
    for label, ex, ey in cases:
        for _ in range(n_per):
            X.append([ex + rng.normal(0, noise), ey + rng.normal(0, noise), *rng.normal(0, 1, 4)])
            y.append(label)
    return np.asarray(X), np.asarray(y)


@pytest.fixture(scope="module")
def fitted() -> tuple[PCTClassifier, np.ndarray, np.ndarray]:
    X, y = pih_data(4, seed=1)
    return PCTClassifier(hierarchy=pih_hierarchy().nodes).fit(X, y), X, y


def test_hierarchy_as_data() -> None:
    h = pih_hierarchy()
    assert len(h) == 3 + 4 + 40 and h.max_depth == 3
    assert h.nodes[:3] == ("none", "x", "y") and h.level_names[2] == {"x+", "x-", "y+", "y-"}
    assert h.level_names[3] == {str(m) for m in range(1, 11)}
    assert h.nodes[h.parent[h.index["x/x-/6"]]] == "x/x-"
    assert "bad_part" in ring_hierarchy().level_names[1]
    Y = h.label_matrix(["x/x-/6", "none"])
    assert Y[0, [h.index["x"], h.index["x/x-"], h.index["x/x-/6"]]].tolist() == [1, 1, 1] and Y[0].sum() == 3
    assert Y[1].sum() == 1
    assert h.weights(0.75)[h.index["x/x-/6"]] == pytest.approx(0.75**3)
    assert Hierarchy.from_tree({"a": ["1", "2"], "b": None}).nodes == ("a", "b", "a/1", "a/2")
    with pytest.raises(ValueError, match="not a class"):
        h.label_matrix(["z/z+/1"])
    with pytest.raises(ValueError, match="non-empty"):
        Hierarchy(["x//1"])


def test_split_is_the_weighted_variance_reduction() -> None:
    """One feature separates 'a' from 'b' at 0.5; another separates a/1 from a/2. With w0^depth
    weights, the level-1 split reduces the variance more and comes first."""
    h = Hierarchy(["a/1", "a/2", "b"])
    X = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    y = ["a/1", "a/2", "b", "b"]
    Y = h.label_matrix(y)
    t = grow_tree(X, Y, h.weights(0.75), np.arange(4), 2, 1, None, np.random.default_rng(0))
    assert t["feature"][0] == 0 and t["threshold"][0] == 0.5
    # the brute-force eq. 13-14 for both candidate root splits
    w = h.weights(0.75)

    def ss(rows: list[int]) -> float:
        m = Y[rows].mean(0)
        return float(sum(((Y[r] - m) ** 2 * w).sum() for r in rows))

    assert ss([0, 1]) + ss([2, 3]) < ss([0, 2]) + ss([1, 3])


def test_probabilities_are_hierarchy_consistent(fitted) -> None:
    model, X, _ = fitted
    h = model.class_hierarchy
    X_new = np.random.default_rng(5).normal(0, 6, (300, X.shape[1]))
    P = model.predict_proba(X_new)
    assert P.shape == (300, len(h))
    child = np.flatnonzero(h.parent >= 0)
    assert (P[:, child] <= P[:, h.parent[child]]).all()
    # level-1 classes partition the examples: they sum to 1
    assert np.allclose(P[:, h.top].sum(1), 1.0)
    # and without the clamp too (by construction): the raw tree average
    raw = model._value[model._walk(X_new)].mean(axis=1)
    assert (raw[:, child] <= raw[:, h.parent[child]]).all()
    for x in X_new[:20]:
        p = model._proba_one(x)
        assert (p[child] <= p[h.parent[child]]).all()


def test_path_rule_and_accuracy(fitted) -> None:
    model, _, _ = fitted
    X, y = pih_data(2, seed=9)
    full = model.predict(X, threshold=0.0)
    for k in (1, 2):
        prefix = np.array(["/".join(p.split("/")[:k]) for p in y])
        pred = np.array(["/".join(p.split("/")[:k]) for p in full])
        assert (prefix == pred).mean() >= 0.95, k
    assert (full == y).mean() >= 0.6
    # the default rule stops where the child is not probable enough
    ctx = [model.context_one(x) for x in X]
    for c in ctx:
        assert c.path.count("/") + 1 == c.depth and c.confidence == c.prob[c.depth]
        assert c.depth == 1 or c.confidence >= 0.5
        assert c.level[1] in {"none", "x", "y"}
        assert c.level(1) == c.level[1]
    none = model.context_one(np.array([0, 0, 0, 0, 0, 0.0]))
    assert none.path == "none" and none.level[2] is None and none.level[3] is None
    with pytest.raises(IndexError):
        none.level[4]
    assert sum(none.proba[n] for n in ("none", "x", "y")) == pytest.approx(1.0)


def test_single_row_matches_batch(fitted) -> None:
    model, X, _ = fitted
    P = model.predict_proba(X[:30])
    paths = model.predict(X[:30])
    for i in range(30):
        assert np.allclose(model._proba_one(X[i]), P[i])
        label, conf = model.predict_one(X[i])
        assert label == paths[i] and model.context_one(X[i]).path == label
        assert conf == pytest.approx(P[i, model.class_hierarchy.index[label]])


def test_bad_inputs_are_refused(fitted) -> None:
    model, X, _ = fitted
    for bad in (np.full(6, np.nan), np.zeros(5), "abc"):
        with pytest.raises(ClassifierInputError):
            model.context_one(bad)
        with pytest.raises(ClassifierInputError):
            model.predict_one(bad)
    with pytest.raises(ClassifierInputError):
        model.predict_proba(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="not a class"):
        PCTClassifier(hierarchy=("none", "x/x+/1")).fit(X, ["x/x+/2"] * len(X))


def test_registered_and_saved_without_pickle(fitted, tmp_path) -> None:
    model, X, _ = fitted
    assert "pct" in classifiers.names()
    assert isinstance(classifiers.create("pct", n_estimators=3), PCTClassifier)
    d = classifiers.save(model, tmp_path / "pct")
    meta = json.loads((d / "model.json").read_text())
    assert meta["type"] == "pct" and meta["labels"] == list(pih_hierarchy().nodes)
    with np.load(d / "weights.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    loaded = classifiers.load(d)
    assert np.array_equal(loaded.predict_proba(X), model.predict_proba(X))
    assert loaded.context_one(X[3]).path == model.context_one(X[3]).path
    meta["labels"] = ["x/x+", "x"]  # a child before its parent
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFormatError):
        classifiers.load(d)


def test_deterministic_for_a_seed() -> None:
    X, y = pih_data(2, seed=2)
    a = PCTClassifier(n_estimators=5, random_state=3).fit(X, y).predict_proba(X)
    b = PCTClassifier(n_estimators=5, random_state=3).fit(X, y).predict_proba(X)
    assert np.array_equal(a, b)
