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


def _twins(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Quiet, then two states of one force level (``press`` then ``hold``), each ~1/3 of the
    series: only the count of segments tells the second from the first."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(900, 1100, size=3)
    level = np.r_[0.0, 0.0, -10.0, 0.0, 0.0, 0.0]
    x = np.vstack([np.zeros((lengths[0], 6)), np.tile(level, (lengths[1] + lengths[2], 1))])
    x += rng.normal(size=x.shape) * 0.2
    y = np.repeat(np.array(["quiet", "press", "hold"]), lengths)
    return x, y


def test_substate_chains_count_segments_where_emissions_agree() -> None:
    """The paper's HMM has one hidden state a label, so a label's duration is geometric and
    ``press`` and ``hold`` (one force level) cannot be told apart; chains of sub-states count
    segments and find where one ends. Probabilities stay per label; the stream stays causal."""
    X, Y = zip(*(_twins(s) for s in range(16)), strict=True)
    Xt, Yt = zip(*(_twins(s) for s in range(100, 104)), strict=True)
    plain = classifiers.make("hmm_sax", sample_rate_hz=500.0).fit(list(X), list(Y))
    chain = classifiers.make("hmm_sax", sample_rate_hz=500.0, substates=10).fit(list(X), list(Y))
    assert plain.score(list(Xt), list(Yt)) < 0.85 < 0.95 < chain.score(list(Xt), list(Yt))
    assert chain.startprob_.shape == (30,) and chain.transmat_.shape == (30, 30)
    proba = chain.predict_proba(list(Xt))
    assert all(p.shape == (len(x), 3) and np.allclose(p.sum(axis=1), 1.0) for p, x in zip(proba, Xt, strict=True))
    labels, conf = chain.predict_causal([Xt[0]])[0]
    stream = chain.streamer()
    assert [stream.push(row)[0] for row in Xt[0]] == labels.tolist()
    assert conf.min() > 0.0 and conf.max() <= 1.0 + 1e-12


def test_substates_are_saved_and_checked(tmp_path) -> None:
    from classifiers.sequence import load_sequence, save_sequence

    X, Y = zip(*(_twins(s) for s in range(6)), strict=True)
    chain = classifiers.make("hmm_sax", sample_rate_hz=500.0, substates=4).fit(list(X), list(Y))
    back = load_sequence(save_sequence(chain, tmp_path / "m"))
    assert back.substates == 4
    assert [p.tolist() for p in back.predict(list(X[:2]))] == [p.tolist() for p in chain.predict(list(X[:2]))]
    with pytest.raises(ValueError, match="substates must be a positive integer"):
        classifiers.make("hmm_sax", substates=0).fit(list(X), list(Y))
    # a crafted model.json: one line naming the file and key, never a bare ValueError
    import json

    from classifiers.errors import ModelFormatError

    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    for bad, why in ((0, "substates must be a positive integer"), ("x", "invalid literal"),
                     (3, r"'startprob' has shape \(12,\), expected \(9,\)")):
        meta["params"]["substates"] = bad
        (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
        with pytest.raises(ModelFormatError, match=why):
            load_sequence(tmp_path / "m")
