"""The sequence-model API (classifiers.sequence): registry, input checks with the series index,
resampling between rates, the causal resampler's chunk invariance, save/load round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import classifiers
from classifiers.sequence import Resampler, SeriesInputError, check_labels, check_series
from sequences import campaign


@pytest.fixture(scope="module")
def data():
    return campaign(range(12), 500.0), campaign(range(100, 104), 500.0)


@pytest.fixture(scope="module")
def model(data):
    (X, Y), _ = data
    return classifiers.SEQUENCES.create("hmm_sax", sample_rate_hz=500.0).fit(X, Y)


def test_sequence_registry_is_separate_and_has_the_builtins() -> None:
    assert {"hmm_sax", "cnn_lstm", "window_rf"} <= set(classifiers.SEQUENCES.names())
    assert not set(classifiers.SEQUENCES.names()) & set(classifiers.names())
    with pytest.raises(classifiers.ClassifierError, match="unknown parameter"):
        classifiers.SEQUENCES.create("hmm_sax", n_segmnets=3)
    with pytest.raises(classifiers.UnknownClassifierError, match="hmm_sax"):
        classifiers.SEQUENCES.create("hmm_sx")


def test_make_builds_a_sequence_model_or_a_classifier(data) -> None:
    """``classifiers.make`` (issue 17's name): either registry, one error naming both lists."""
    (X, Y), (Xt, _) = data
    hmm = classifiers.make("hmm_sax", sample_rate_hz=500.0)
    assert isinstance(hmm, classifiers.SequenceModel)
    out = hmm.fit(X, Y).predict(Xt)
    assert [len(o) for o in out] == [len(x) for x in Xt]
    assert isinstance(classifiers.make("threshold"), classifiers.GuardClassifier)
    with pytest.raises(classifiers.UnknownClassifierError, match=r"sequence models: .*hmm_sax"):
        classifiers.make("hmm_sx")
    with pytest.raises(classifiers.ClassifierError, match="unknown parameter"):
        classifiers.make("cnn_lstm", n_segmnets=3)


@pytest.mark.parametrize(("series", "labels", "index", "message"), [
    ([np.zeros((5, 6)), np.zeros((5, 5))], None, 1, "5 channels, series.0. has 6"),
    ([np.zeros((5, 6)), np.array([[0.0] * 6, [0.0] * 5], dtype=object)], None, 1, "ragged|not numeric"),
    ([np.zeros((5, 6)), np.zeros((4, 6)), np.full((3, 6), np.nan)], None, 2, "NaN or infinity at sample 0"),
    ([np.zeros((5, 6)), np.zeros((0, 6))], None, 1, "empty"),
    ([np.zeros((5, 6)), np.zeros((4, 6))], [np.zeros(5, int), np.zeros(3, int)], 1, "3 labels, series.1. has 4"),
])
def test_bad_input_names_the_series(series, labels, index, message) -> None:
    with pytest.raises(SeriesInputError, match=message) as err:
        xs = check_series(series)
        check_labels(labels, xs)
    assert err.value.index == index
    assert isinstance(err.value, classifiers.ClassifierInputError)


def test_fit_and_predict_raise_the_input_error(model) -> None:
    with pytest.raises(classifiers.ClassifierInputError, match="no series"):
        model.predict([])
    with pytest.raises(SeriesInputError, match=r"series\[1\] has 5 channels, the model reads 6"):
        model.predict([np.zeros((9, 6)), np.zeros((9, 5))])
    with pytest.raises(SeriesInputError, match=r"labels\[0\] has 3 labels"):
        classifiers.SEQUENCES.create("hmm_sax").fit([np.zeros((4, 6))], [np.array(["a", "b", "a"])])
    with pytest.raises(SeriesInputError, match="at least 2 labels"):
        classifiers.SEQUENCES.create("hmm_sax").fit([np.zeros((4, 6))], [np.array(["a"] * 4)])
    with pytest.raises(SeriesInputError, match="sample has shape"):
        model.streamer().push(np.zeros(5))


def test_a_500hz_model_labels_1khz_input(model, data) -> None:
    _, (Xt, Yt) = data
    fast_x, fast_y = campaign(range(100, 104), 1000.0)
    pred = model.predict(fast_x, sample_rate_hz=1000.0)
    assert [len(p) for p in pred] == [len(x) for x in fast_x]
    acc_fast = model.score(fast_x, fast_y, sample_rate_hz=1000.0)
    acc_native = model.score(Xt, Yt)
    assert acc_native > 0.9 and acc_fast > 0.9 and abs(acc_fast - acc_native) < 0.05
    # the stream resamples too
    labels, _ = model.predict_causal(fast_x[:1], sample_rate_hz=1000.0)[0]
    assert len(labels) == len(fast_x[0])


def test_the_resampler_is_causal_and_chunk_invariant() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(1000, 3)).cumsum(axis=0)
    for rate_in, rate_out in ((1000.0, 62.0), (1000.0, 500.0), (500.0, 1000.0)):
        whole = Resampler(rate_in, rate_out, 3).run(x)
        r = Resampler(rate_in, rate_out, 3)
        parts, counts = [], []
        for chunk in np.array_split(x, 37):
            out, emitted = r.push(chunk)
            parts.append(out)
            counts.append(emitted)
        np.testing.assert_allclose(np.vstack(parts), whole, rtol=0, atol=1e-9)
        emitted = np.concatenate(counts)
        assert emitted[-1] == len(whole) and np.all(np.diff(emitted) >= 0)
        # an output never needs an input that has not arrived: output k leaves at input ceil(k*ratio)
        k = np.arange(len(whole))
        first_in = np.searchsorted(emitted, k + 1)
        assert np.all(first_in <= np.ceil(k * rate_in / rate_out) + 1e-9)
    # 2x down then up keeps a slow signal
    slow = np.sin(np.linspace(0, 6, 2000))[:, None]
    half = Resampler(1000.0, 500.0, 1).run(slow, zero_phase=True)
    assert len(half) == 1000 and np.abs(half[:, 0] - slow[::2, 0]).max() < 1e-2


def test_save_and_load_give_identical_predictions(model, data, tmp_path: Path) -> None:
    _, (Xt, _) = data
    path = classifiers.save_sequence(model, tmp_path / "contact")
    assert sorted(p.name for p in path.iterdir()) == ["model.json", "weights.npz"]
    loaded = classifiers.load_sequence(path)
    assert loaded.kind == "hmm_sax" and loaded.labels == model.labels
    for a, b in zip(model.predict(Xt), loaded.predict(Xt), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(model.predict_proba(Xt), loaded.predict_proba(Xt), strict=True):
        np.testing.assert_array_equal(a, b)
    (path / "weights.npz").write_bytes(b"PK garbage")
    with pytest.raises(classifiers.ModelFormatError, match="sha256"):
        classifiers.load_sequence(path)
    (path / "model.json").write_text("{\n  \"format\": ")
    with pytest.raises(classifiers.ModelFormatError, match=r"model.json:2:\d+: invalid JSON"):
        classifiers.load_sequence(path)
    with pytest.raises(classifiers.ModelFormatError, match="missing"):
        classifiers.load_sequence(tmp_path / "nothing")


def test_nothing_in_the_sequence_models_unpickles() -> None:
    import re

    root = Path(classifiers.__file__).parent
    forbidden = re.compile(r"import pickle|pickle\.load|torch\.load|allow_pickle=True|joblib|cloudpickle")
    for name in ("sequence.py", "hmm_sax.py", "cnn_lstm.py", "window_rf.py"):
        assert not forbidden.search((root / name).read_text()), name


def test_window_rf_baseline_fits_streams_and_round_trips(data, tmp_path: Path) -> None:
    (X, Y), (Xt, Yt) = data
    rf = classifiers.SEQUENCES.create("window_rf", sample_rate_hz=500.0, n_estimators=20).fit(X, Y)
    assert rf.score(Xt, Yt) > 0.9
    # causal by construction: the stream, sample by sample, is the offline prediction
    stream = rf.streamer()
    pushed = [stream.push(row)[0] for row in Xt[0][:300]]
    assert pushed == rf.predict([Xt[0][:300]])[0].tolist()
    loaded = classifiers.load_sequence(classifiers.save_sequence(rf, tmp_path / "rf"))
    for a, b in zip(rf.predict_proba(Xt), loaded.predict_proba(Xt), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_tampered_sequence_model_is_refused_as_the_snapshot_models_are(model, tmp_path: Path) -> None:
    """Weights and model.json are untrusted files: bounded, checked before allocation, finite."""
    import hashlib
    import io
    import json

    path = classifiers.save_sequence(model, tmp_path / "contact")
    meta = json.loads((path / "model.json").read_text())

    def store(arrays: dict) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        blob = buf.getvalue()
        (path / "weights.npz").write_bytes(blob)
        meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
        (path / "model.json").write_text(json.dumps(meta))

    with np.load(path / "weights.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    name = next(k for k, a in arrays.items() if a.dtype.kind == "f" and a.size)
    poisoned = dict(arrays)
    poisoned[name] = arrays[name].copy()
    poisoned[name].flat[0] = np.nan
    store(poisoned)
    with pytest.raises(classifiers.ModelFormatError, match=f"array '{name}' has 1 NaN"):
        classifiers.load_sequence(path)
    meta["params"]["huge"] = float("inf")
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(classifiers.ModelFormatError, match="NaN or an infinity"):
        classifiers.load_sequence(path)
