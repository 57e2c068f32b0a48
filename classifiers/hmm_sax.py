"""``hmm_sax``: contact states from F/T series, an HMM over SAX symbols (seed 004).

Pipeline (section 3), every stage fitted on the training series and applied unchanged to new
ones (the paper's "normalization coefficients of the training stage"):

1. double-threshold filter (DTF) against spikes, then an FIR low-pass (35 Hz; the paper's
   31-tap-ish filter at 500 Hz: the tap count scales with the rate, so the filter spans the same
   time at any rate). The DTF runs first so the low-pass does not smear a spike into its
   neighbours.
2. normalisation: each channel divided by its training standard deviation (not centred: the
   norm in step 4 is then the magnitude of the wrench, zero at zero force, as the paper reads it).
3. PCA to 90% of the variance (components from the training set).
4. segmentation of the norm of the reduced vector (the "modified PAA", eq. 4): PAA into
   ``n_segments`` equal parts per series (default 30) or k-means over (time, norm) (default 10).
5. SAX: each segment's mean, standardised with the training segments' mean and sd, mapped to one
   of ``n_breakpoints + 1`` symbols by the N(0, 1) breakpoints (12 breakpoints).
6. a supervised HMM: states are the labels; start, transition and emission probabilities are
   counted from the labelled training segments (majority label per segment) with additive
   ``smoothing``, and set on hmmlearn's ``CategoricalHMM`` (``init_params=""``, ``n_features`` =
   the alphabet so a symbol unseen in training cannot crash decoding, hmmlearn #464).
7. (not the paper's; ``substates > 1``) each label a left-to-right chain of hidden sub-states,
   a training segment's sub-state its place in its label's run: the HMM then counts segments
   instead of drawing a geometric duration per label. Outputs stay per label.

PAA and SAX are a few lines of numpy here: ``pyts`` compiles its numba kernels eagerly at every
import (~18 s of CPU, ~50 s on a loaded machine), too much for a guard a controller loads.

Offline (``predict``) each series gets ``n_segments`` segments, as in the paper, and Viterbi
decoding (or ``algorithm="map"``). The stream cannot know a series' length: its segments have a
fixed length, the mean training segment length, and the state is the forward algorithm's most
probable one after the last completed symbol (the FIR is causal there, too).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from hmmlearn.hmm import CategoricalHMM
from scipy import signal, stats

from classifiers.base import check_shape
from classifiers.errors import ModelFormatError
from classifiers.sequence import DEFAULT_RATE_HZ, SequenceModel, StreamCore

#: taps of the paper's FIR at 500 Hz (a ~60 ms span); scaled with the rate
PAPER_TAPS_AT_500HZ = 31


def fir_taps(rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """The low-pass: ``cutoff_hz`` (kept below 0.9 of Nyquist), an odd tap count spanning the
    same time as the paper's filter at 500 Hz."""
    n = max(3, round(PAPER_TAPS_AT_500HZ * rate_hz / 500.0)) | 1
    return signal.firwin(n, min(cutoff_hz, 0.45 * rate_hz), fs=rate_hz)


def dtf(x: np.ndarray, low: np.ndarray, high: np.ndarray, hold: int,
        state: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Double-threshold filter (Wu et al. 2014) per channel: a change from the last output below
    ``low`` passes, one above ``high`` is a spike and is held off (unless it lasts more than
    ``hold`` samples: then it is a real step), one in between is halved. ``state`` continues a
    stream; returns ``(y, state)``."""
    y = np.empty_like(x)
    prev, run = (x[0].copy(), np.zeros(x.shape[1], dtype=np.int64)) if state is None else (state[0].copy(), state[1].copy())
    for i in range(len(x)):
        xi = x[i]
        d = np.abs(xi - prev)
        spike = d >= high
        run = np.where(spike, run + 1, 0)
        accept = spike & (run > hold)
        out = np.where(d <= low, xi, np.where(spike, prev, 0.5 * (xi + prev)))
        out = np.where(accept, xi, out)
        run = np.where(accept, 0, run)
        y[i] = out
        prev = out
    return y, (prev, run)


def _norms(xs: np.ndarray, comp: np.ndarray) -> np.ndarray:
    # elementwise (no BLAS): the same arithmetic for a block and a single row, so a stream
    # fed in any chunks gives bit-identical norms
    z = (xs[:, :, None] * comp.T[None, :, :]).sum(axis=1)
    return np.sqrt((z * z).sum(axis=1))


class HMMSAXModel(SequenceModel):
    """Contact states from F/T series: DTF + FIR, normalisation, PCA, PAA/k-means, SAX, HMM.

    Parameters
    ----------
    sample_rate_hz: rate of the series (default: the cell's F/T rate, 1 kHz; the paper: 500 Hz).
    cutoff_hz: FIR low-pass cutoff (paper: 35 Hz).
    dtf_low, dtf_high: the DTF thresholds in units of each channel's training noise (the robust
        sd of its sample-to-sample differences); dtf_hold_s: how long a jump must last to pass.
    pca_variance: cumulative variance the PCA keeps (paper: 0.9).
    segmentation: ``"paa"`` (paper's choice) or ``"kmeans"``.
    n_segments: segments per series (default 30 for PAA, 10 for k-means).
    n_breakpoints: SAX breakpoints (paper: 12; the alphabet has one symbol more).
    smoothing: pseudo-count added to every start, transition and emission count.
    algorithm: offline decoding, ``"viterbi"`` or ``"map"`` (per-segment posterior).
    random_state: seed of the k-means initialisation.
    substates: hidden states a label (default 1, the paper's HMM): a chain of them models how
        many segments a label lasts.
    features: ``sensor.channel`` names of the columns (default: the wrist wrench for 6).
    """

    kind = "hmm_sax"

    def __init__(
        self,
        sample_rate_hz: float = DEFAULT_RATE_HZ,
        cutoff_hz: float = 35.0,
        dtf_low: float = 4.0,
        dtf_high: float = 12.0,
        dtf_hold_s: float = 0.004,
        pca_variance: float = 0.9,
        segmentation: str = "paa",
        n_segments: int | None = None,
        n_breakpoints: int = 12,
        smoothing: float = 1.0,
        algorithm: str = "viterbi",
        random_state: int = 0,
        substates: int = 1,
        features: Sequence[str] | None = None,
    ) -> None:
        self.sample_rate_hz = sample_rate_hz
        self.cutoff_hz = cutoff_hz
        self.dtf_low = dtf_low
        self.dtf_high = dtf_high
        self.dtf_hold_s = dtf_hold_s
        self.pca_variance = pca_variance
        self.segmentation = segmentation
        self.n_segments = n_segments
        self.n_breakpoints = n_breakpoints
        self.smoothing = smoothing
        self.algorithm = algorithm
        self.random_state = random_state
        self.substates = substates
        self.features = features

    # -- parameters ------------------------------------------------------------------------------

    def _m(self) -> int:
        if self.segmentation not in ("paa", "kmeans"):
            raise ValueError(f"segmentation must be 'paa' or 'kmeans', got {self.segmentation!r}")
        if self.algorithm not in ("viterbi", "map"):
            raise ValueError(f"algorithm must be 'viterbi' or 'map', got {self.algorithm!r}")
        m = self.n_segments if self.n_segments is not None else (30 if self.segmentation == "paa" else 10)
        if int(m) != m or m < 1:
            raise ValueError(f"n_segments must be a positive integer, got {m!r}")
        return int(m)

    def _n_sub(self) -> int:
        n = self.substates
        if int(n) != n or n < 1:
            raise ValueError(f"substates must be a positive integer, got {n!r}")
        return int(n)

    def _substates(self, lab: np.ndarray) -> np.ndarray:
        """Hidden state of every segment: its label's chain, entered at the first sub-state and
        left from the last; a run of ``R`` segments of one label spends ``R / n`` in each."""
        n = self._n_sub()
        out = lab * n
        if n == 1:
            return out
        starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
        ends = np.r_[starts[1:], len(lab)]
        for b, e in zip(starts, ends, strict=True):
            out[b:e] += (np.arange(e - b) * n) // (e - b)
        return out

    def _hold(self) -> int:
        return max(0, round(self.dtf_hold_s * self.model_rate_hz()))

    # -- the stages ------------------------------------------------------------------------------

    def _filter(self, x: np.ndarray) -> np.ndarray:
        """DTF then the zero-phase (centred) FIR: the offline pre-processing."""
        y, _ = dtf(x, self.dtf_lo_, self.dtf_hi_, self._hold())
        h = (len(self.taps_) - 1) // 2
        pad = np.pad(y, ((h, h), (0, 0)), mode="edge")
        return signal.lfilter(self.taps_, 1.0, pad, axis=0)[2 * h:]

    def _segments(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment id of every sample and each segment's mean norm, segments in time order."""
        n = len(r)
        m = min(self._m(), n)
        if self.segmentation == "paa":
            bounds = np.round(np.linspace(0, n, m + 1)).astype(np.intp)
            seg = np.repeat(np.arange(m), np.diff(bounds))
        else:
            from sklearn.cluster import KMeans

            t = np.arange(n) / max(n - 1, 1)
            sd = r.std() or 1.0
            pts = np.column_stack([t, (r - r.mean()) / sd])
            raw = KMeans(n_clusters=m, n_init=3, random_state=self.random_state).fit_predict(pts)
            order = np.argsort([np.mean(np.nonzero(raw == c)[0]) if (raw == c).any() else np.inf for c in range(m)])
            rank = np.empty(m, dtype=np.intp)
            rank[order] = np.arange(m)
            seg = rank[raw]
            present = np.unique(seg)
            seg = np.searchsorted(present, seg)
            m = len(present)
        values = np.bincount(seg, weights=r, minlength=m) / np.bincount(seg, minlength=m)
        return seg, values

    def _symbols(self, values: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.breakpoints_, (values - self.sax_mean_) / self.sax_sd_).astype(np.intp)

    def _encode(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offline: (segment id per sample, symbol per segment)."""
        r = _norms(self._filter(x) / self.scale_, self.components_)
        seg, values = self._segments(r)
        return seg, self._symbols(values)

    # -- training --------------------------------------------------------------------------------

    def _fit(self, series: list[np.ndarray], labels: list[np.ndarray]) -> None:
        self._m()
        rate = self.model_rate_hz()
        self.taps_ = fir_taps(rate, float(self.cutoff_hz))
        diffs = np.concatenate([np.diff(x, axis=0) for x in series if len(x) > 1] or [np.zeros((1, series[0].shape[1]))])
        noise = 1.4826 * np.median(np.abs(diffs - np.median(diffs, axis=0)), axis=0) / np.sqrt(2.0)
        noise[~(noise > 0)] = np.maximum(np.abs(diffs).max(axis=0)[~(noise > 0)], 1e-12)
        self.dtf_lo_ = float(self.dtf_low) * noise
        self.dtf_hi_ = float(self.dtf_high) * noise
        filtered = [self._filter(x) for x in series]
        allf = np.concatenate(filtered)
        scale = allf.std(axis=0)
        scale[~(scale > 0)] = 1.0
        self.scale_ = scale
        xs = allf / scale
        cov = np.cov(xs, rowvar=False).reshape(xs.shape[1], xs.shape[1])
        w, v = np.linalg.eigh(cov)
        order = np.argsort(w)[::-1]
        w, v = np.clip(w[order], 0, None), v[:, order]
        frac = np.cumsum(w) / w.sum() if w.sum() > 0 else np.ones_like(w)
        d = int(np.searchsorted(frac, float(self.pca_variance) - 1e-12) + 1)
        self.components_ = np.ascontiguousarray(v[:, :d].T)
        segs, vals, seg_labels = [], [], []
        for f, y in zip(filtered, labels, strict=True):
            seg, values = self._segments(_norms(f / scale, self.components_))
            segs.append(seg)
            vals.append(values)
            k = len(self.classes_)
            counts = np.zeros((len(values), k))
            np.add.at(counts, (seg, y), 1)
            seg_labels.append(counts.argmax(axis=1))
        allv = np.concatenate(vals)
        self.sax_mean_ = np.array([allv.mean()])
        self.sax_sd_ = np.array([allv.std() or 1.0])
        nb = int(self.n_breakpoints)
        self.breakpoints_ = stats.norm.ppf(np.arange(1, nb + 1) / (nb + 1))
        n_sub = self._n_sub()
        n_sym, k, a = nb + 1, len(self.classes_) * n_sub, float(self.smoothing)
        # a row of start or transition pseudo-counts weighs what it does without sub-states:
        # spread over n_sub sub-states a label, it would otherwise drown the counted transitions
        start = np.full(k, a / n_sub)
        trans = np.full((k, k), a / n_sub)
        emit = np.full((k, n_sym), a)
        for v_, lab in zip(vals, seg_labels, strict=True):
            sym = self._symbols(v_)
            s_ = self._substates(lab)
            start[s_[0]] += 1
            np.add.at(trans, (s_[:-1], s_[1:]), 1)
            np.add.at(emit, (s_, sym), 1)
        # a state never seen gets uniform rows (the smoothing alone), never a zero row
        self.startprob_ = start / start.sum()
        self.transmat_ = trans / trans.sum(axis=1, keepdims=True)
        self.emissionprob_ = emit / emit.sum(axis=1, keepdims=True)
        self.segment_length_ = np.array([max(1, round(np.mean([len(x) for x in series]) / self._m()))])
        self._prepare_hmm()

    def _prepare_hmm(self) -> None:
        hmm = CategoricalHMM(n_components=len(self.startprob_), n_features=len(self.breakpoints_) + 1,
                             init_params="", params="", algorithm=self.algorithm)
        hmm.startprob_ = self.startprob_
        hmm.transmat_ = self.transmat_
        hmm.emissionprob_ = self.emissionprob_
        self.hmm_ = hmm

    # -- offline inference -----------------------------------------------------------------------

    def _proba(self, series: list[np.ndarray]) -> list[np.ndarray]:
        out, n_sub = [], self._n_sub()
        for x in series:
            seg, sym = self._encode(x)
            p = self.hmm_.predict_proba(sym[:, None])
            out.append(p.reshape(len(p), -1, n_sub).sum(axis=2)[seg])
        return out

    def _decode(self, series: list[np.ndarray]) -> list[np.ndarray]:
        out, n_sub = [], self._n_sub()
        for x in series:
            seg, sym = self._encode(x)
            _, states = self.hmm_.decode(sym[:, None], algorithm=self.algorithm)
            out.append(states[seg] // n_sub)
        return out

    def symbols(self, series: Any) -> list[np.ndarray]:
        """The SAX string of each series (offline segmentation), as symbol indices."""
        xs, res = self._prepare(series, None)
        return [self._encode(res.run(x, zero_phase=True))[1] for x in xs]

    # -- streaming -------------------------------------------------------------------------------

    def _core(self) -> StreamCore:
        return _HMMCore(self)

    # -- weights ---------------------------------------------------------------------------------

    def _weights(self) -> dict[str, np.ndarray]:
        return {"taps": self.taps_, "dtf_low": self.dtf_lo_, "dtf_high": self.dtf_hi_, "scale": self.scale_,
                "components": self.components_, "sax_mean": self.sax_mean_, "sax_sd": self.sax_sd_,
                "breakpoints": self.breakpoints_, "startprob": self.startprob_, "transmat": self.transmat_,
                "emissionprob": self.emissionprob_, "segment_length": self.segment_length_}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        c, k, nb = self.n_features_in_, len(self.classes_) * self._n_sub(), int(self.n_breakpoints)
        self.taps_ = check_shape(arrays, "taps", (None,)).astype(np.float64)
        self.dtf_lo_ = check_shape(arrays, "dtf_low", (c,)).astype(np.float64)
        self.dtf_hi_ = check_shape(arrays, "dtf_high", (c,)).astype(np.float64)
        self.scale_ = check_shape(arrays, "scale", (c,)).astype(np.float64)
        self.components_ = check_shape(arrays, "components", (None, c)).astype(np.float64)
        self.sax_mean_ = check_shape(arrays, "sax_mean", (1,)).astype(np.float64)
        self.sax_sd_ = check_shape(arrays, "sax_sd", (1,)).astype(np.float64)
        self.breakpoints_ = check_shape(arrays, "breakpoints", (nb,)).astype(np.float64)
        self.startprob_ = check_shape(arrays, "startprob", (k,)).astype(np.float64)
        self.transmat_ = check_shape(arrays, "transmat", (k, k)).astype(np.float64)
        self.emissionprob_ = check_shape(arrays, "emissionprob", (k, nb + 1)).astype(np.float64)
        self.segment_length_ = check_shape(arrays, "segment_length", (1,)).astype(np.int64)
        if len(self.taps_) % 2 != 1 or self.segment_length_[0] < 1 or not len(self.components_):
            raise ModelFormatError("weights: taps must be odd in number, segment_length >= 1, components not empty")
        self._prepare_hmm()


class _HMMCore(StreamCore):
    """Causal: DTF, causal FIR, normalisation, PCA norm, fixed-length segments, forward filter."""

    def __init__(self, m: HMMSAXModel) -> None:
        self.m = m
        self.hold = m._hold()
        self.L = int(m.segment_length_[0])
        self.dtf_state: tuple[np.ndarray, np.ndarray] | None = None
        self.zi: np.ndarray | None = None
        self.pending: list[float] = []
        self.alpha: np.ndarray | None = None
        self.n_sub = m._n_sub()
        self._report(m.startprob_)

    def current(self) -> tuple[int, float]:
        return self.idx, self.conf

    def feed(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.m
        y, self.dtf_state = dtf(x, m.dtf_lo_, m.dtf_hi_, self.hold, self.dtf_state)
        if self.zi is None:
            self.zi = signal.lfilter_zi(m.taps_, 1.0)[:, None] * y[0][None, :]
        f, self.zi = signal.lfilter(m.taps_, 1.0, y, axis=0, zi=self.zi)
        r = _norms(f / m.scale_, m.components_)
        idx = np.empty(len(x), dtype=np.intp)
        conf = np.empty(len(x))
        for i, v in enumerate(r.tolist()):
            self.pending.append(v)
            if len(self.pending) >= self.L:
                self._symbol(float(np.mean(np.asarray(self.pending))))
                self.pending = []
            idx[i], conf[i] = self.idx, self.conf
        return idx, conf

    def _symbol(self, value: float) -> None:
        m = self.m
        s = int(m._symbols(np.array([value]))[0])
        a = m.startprob_ if self.alpha is None else self.alpha @ m.transmat_
        a = a * m.emissionprob_[:, s]
        total = a.sum()
        self.alpha = a / total if total > 0 else np.full(len(a), 1.0 / len(a))
        self._report(self.alpha)

    def _report(self, p: np.ndarray) -> None:
        # the label's probability is that of its whole chain of sub-states
        labels = p.reshape(-1, self.n_sub).sum(axis=1)
        self.idx, self.conf = int(labels.argmax()), float(labels.max())
