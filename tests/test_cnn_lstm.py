"""cnn_lstm (seed 003): geometry, training on synthetic demonstrations, the ablations,
determinism, the stream equal to the offline prediction, save/load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import classifiers
from sequences import PRIMITIVES, demonstration

SMALL = {"sample_rate_hz": 200.0, "window_s": 0.6, "conv_channels": (8, 8, 8, 8), "epochs": 30,
         "batches_per_epoch": 12, "batch_size": 32, "learning_rate": 3e-3}


@pytest.fixture(scope="module")
def data():
    train = [demonstration(s) for s in range(6)]
    test = [demonstration(s) for s in range(50, 52)]
    return ([t[0] for t in train], [t[1] for t in train]), ([t[0] for t in test], [t[1] for t in test])


@pytest.fixture(scope="module")
def mixed(data):
    (X, Y), _ = data
    return classifiers.SEQUENCES.create("cnn_lstm", **SMALL).fit(X, Y)


def test_the_papers_geometry() -> None:
    m = classifiers.SEQUENCES.create("cnn_lstm")
    assert m.geometry() == (67, 60, 307)  # 5 s at 62 Hz = 310 samples, 5 sub-windows, 10% overlap
    assert m.model_rate_hz() == 62.0


def test_mixed_learns_the_primitives(mixed, data) -> None:
    _, (Xt, Yt) = data
    assert set(mixed.labels) <= set(PRIMITIVES)
    assert mixed.input_spec.features[:3] == ("tcp.vx", "tcp.vy", "tcp.vz")
    assert list(mixed._divisors()) == [0.5] * 3 + [50.0] * 3 + [5.0] * 3
    assert mixed.score(Xt, Yt) > 0.8
    h = mixed.history_["train_loss"]
    assert h[-1] < h[0]


def test_the_stream_is_the_offline_prediction(mixed, data) -> None:
    _, (Xt, _) = data
    x = Xt[0][:400]
    offline = mixed.predict([x])[0]
    proba = mixed.predict_proba([x])[0]
    stream = mixed.streamer()
    got = [stream.extend(chunk) for chunk in np.array_split(x, 37)]
    ends = np.cumsum([len(c) for c in np.array_split(x, 37)]) - 1
    assert [g[0] for g in got] == offline[ends].tolist()
    np.testing.assert_allclose([g[1] for g in got], proba.max(axis=1)[ends], atol=1e-5)


@pytest.mark.parametrize("arch", ["cnn_only", "lstm_only"])
def test_the_ablations_train(arch, data) -> None:
    (X, Y), (Xt, Yt) = data
    m = classifiers.SEQUENCES.create("cnn_lstm", architecture=arch, **{**SMALL, "epochs": 8}).fit(X[:3], Y[:3])
    assert m.score(Xt, Yt) > 0.4


def test_deterministic_and_round_trips(mixed, data, tmp_path: Path) -> None:
    (X, Y), (Xt, _) = data
    again = classifiers.SEQUENCES.create("cnn_lstm", **{**SMALL, "epochs": 2}).fit(X[:2], Y[:2])
    twice = classifiers.SEQUENCES.create("cnn_lstm", **{**SMALL, "epochs": 2}).fit(X[:2], Y[:2])
    for a, b in zip(again.predict_proba(Xt), twice.predict_proba(Xt), strict=True):
        np.testing.assert_array_equal(a, b)
    loaded = classifiers.load_sequence(classifiers.save_sequence(mixed, tmp_path / "prims"))
    for a, b in zip(mixed.predict_proba(Xt), loaded.predict_proba(Xt), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(classifiers.ModelFormatError, match="unknown parameter"):
        import json

        meta = json.loads((tmp_path / "prims" / "model.json").read_text())
        meta["params"]["bogus"] = 1
        (tmp_path / "prims" / "model.json").write_text(json.dumps(meta))
        classifiers.load_sequence(tmp_path / "prims")
