"""hmm_sax (seed 004): the pipeline's stages, accuracy on synthetic contact-state series, PAA and
k-means segmentation, the causal stream equal to its batch form, unseen symbols."""

from __future__ import annotations

import numpy as np
import pytest

import classifiers
from classifiers.hmm_sax import dtf, fir_taps
from sequences import STATES, campaign


@pytest.fixture(scope="module")
def data():
    return campaign(range(12), 500.0), campaign(range(100, 104), 500.0)


@pytest.fixture(scope="module")
def paa(data):
    (X, Y), _ = data
    return classifiers.SEQUENCES.create("hmm_sax", sample_rate_hz=500.0).fit(X, Y)


def test_paa30_recognises_the_contact_states(paa, data) -> None:
    _, (Xt, Yt) = data
    assert paa.labels == sorted(STATES)
    assert paa.score(Xt, Yt) > 0.9
    sym = paa.symbols(Xt)
    assert all(len(s) == 30 for s in sym) and all(s.max() <= 12 for s in sym)
    assert paa.components_.shape[1] == 6 and paa.components_.shape[0] < 6  # PCA reduced
    proba = paa.predict_proba(Xt)
    assert all(np.allclose(p.sum(axis=1), 1.0) for p in proba)


def test_kmeans10_segmentation(data) -> None:
    (X, Y), (Xt, Yt) = data
    m = classifiers.SEQUENCES.create("hmm_sax", sample_rate_hz=500.0, segmentation="kmeans").fit(X[:6], Y[:6])
    assert all(len(s) <= 10 for s in m.symbols(Xt))
    assert m.score(Xt, Yt) > 0.8


def test_the_stream_is_the_causal_batch_decoding(paa, data) -> None:
    _, (Xt, Yt) = data
    x = Xt[0]
    labels, conf = paa.predict_causal([x])[0]
    stream = paa.streamer()
    pushed = [stream.push(row) for row in x]
    assert [p[0] for p in pushed] == labels.tolist()
    np.testing.assert_array_equal([p[1] for p in pushed], conf)
    # batches of any size: the same states
    s2 = paa.streamer()
    out = []
    for chunk in np.array_split(x, 23):
        s2.extend(chunk)
        out.append(s2.state[0])
    ends = np.cumsum([len(c) for c in np.array_split(x, 23)]) - 1
    assert out == labels[ends].tolist()
    # causal: the state after sample i never changes when later samples change
    cut = len(x) // 2
    early = paa.predict_causal([x[:cut]])[0][0]
    assert early.tolist() == labels[:cut].tolist()
    # and it follows the course (a lag of about one segment, no look-ahead)
    assert np.mean(labels == Yt[0]) > 0.7


def test_unseen_symbols_do_not_crash(paa) -> None:
    x = np.full((400, 6), 500.0)  # far beyond any training level: the extreme symbol
    (pred,) = paa.predict([x])
    assert len(pred) == 400
    stream = paa.streamer()
    assert stream.extend(x)[0] in paa.labels


def test_filters() -> None:
    taps500, taps1k = fir_taps(500.0, 35.0), fir_taps(1000.0, 35.0)
    assert len(taps500) == 31 and len(taps1k) == 63  # the same span at twice the rate
    x = np.zeros((50, 1))
    x[20] = 100.0  # a one-sample spike
    x[30:] = 50.0  # a real step
    y, _ = dtf(x, np.array([1.0]), np.array([10.0]), hold=2)
    assert y[20, 0] == 0.0 and y[40, 0] == 50.0
