"""Sequence models: one label per sample of a time series, offline and as a causal stream.

The snapshot classifiers (:mod:`classifiers.base`) label one feature vector. A sequence model
labels the *course* of a series: which contact state the peg is in at every F/T sample (seed
004), which task primitive a demonstration performs (seed 003)::

    import classifiers
    model = classifiers.SEQUENCES.create("hmm_sax", sample_rate_hz=500.0)
    model.fit(series, labels)            # series: list of (T_i, C) arrays, labels: list of (T_i,)
    model.predict(series)                # list of (T_i,) label arrays (offline, may look ahead)
    model.predict(other, sample_rate_hz=1000.0)   # input of another rate: resampled
    stream = model.streamer()            # causal: no look-ahead
    label, confidence = stream.push(sample)       # one (C,) sample at the sensor rate

:data:`SEQUENCES` is a second :class:`petri.registry.Registry` beside
:data:`classifiers.CLASSIFIERS`, with the same verbs: a sequence model's contract (``fit`` on a
list of series, ``streamer``) is not a snapshot classifier's (``fit(X, y)`` on rows,
``predict_one``), and everything that walks ``CLASSIFIERS`` (``cell train``, the guards'
``classify``, the scikit-learn checks) relies on the latter. Names are unique across both.

Models are saved pickle-free as a directory (``model.json`` + ``weights.npz``, the format
``petricell.sequence``): :func:`save_sequence`, :func:`load_sequence`.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator

from classifiers import safeload
from classifiers.errors import (
    ClassifierError,
    ClassifierInputError,
    ModelFormatError,
    UnknownClassifierError,
)
from classifiers.modeldir import replace_directory
from classifiers.spec import InputSpec, default_features
from petri import limits
from petri.registry import Registry

Label = Any

#: The cell's F/T sample rate (the simulator's and the shipped cells' sensors): the default
#: ``sample_rate_hz`` of every sequence model.
DEFAULT_RATE_HZ = 1000.0

MODEL_FORMAT = "petricell.sequence"
FORMAT_VERSION = 1
MODEL_FILE = "model.json"
WEIGHTS_FILE = "weights.npz"


class SeriesInputError(ClassifierInputError):
    """A series (or its labels) given to a sequence model is unusable; ``index`` is its position
    in the list (``None`` for the list as a whole, or a streamed sample)."""

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


# -- input checks --------------------------------------------------------------------------------


def check_series(series: Any, width: int | None = None) -> list[np.ndarray]:
    """``series`` as a list of finite float64 ``(T_i, C)`` arrays (a 1-D series is one channel).

    ``width``: the channel count every series must have (``None``: that of the first). Raises
    :class:`SeriesInputError` naming the index of the first bad series.
    """
    if isinstance(series, np.ndarray):
        if series.ndim != 3:
            raise SeriesInputError(
                f"series must be a list of (T, C) arrays (or one (n, T, C) array), got an array of shape {series.shape}")
        series = list(series)
    if isinstance(series, str | bytes) or not isinstance(series, Sequence):
        raise SeriesInputError(f"series must be a list of (T, C) arrays, got {type(series).__name__}")
    if len(series) == 0:
        raise SeriesInputError("no series given (an empty list)")
    out = []
    for i, s in enumerate(series):
        try:
            a = np.asarray(s, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            kind = "ragged (rows of different lengths)" if "inhomogeneous" in str(exc) else "not numeric"
            raise SeriesInputError(f"series[{i}] is {kind}: {exc}", i) from None
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise SeriesInputError(f"series[{i}] has shape {a.shape}, expected (T, C)", i)
        if a.shape[0] == 0:
            raise SeriesInputError(f"series[{i}] is empty (no samples)", i)
        want = width if width is not None else (out[0].shape[1] if out else None)
        if want is not None and a.shape[1] != want:
            whose = "the model reads" if width is not None else "series[0] has"
            raise SeriesInputError(f"series[{i}] has {a.shape[1]} channels, {whose} {want}", i)
        bad = ~np.isfinite(a)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise SeriesInputError(f"series[{i}] has NaN or infinity at sample {row}, channel {col}", i)
        out.append(a)
    return out


def check_labels(labels: Any, series: Sequence[np.ndarray]) -> list[np.ndarray]:
    """``labels`` as one 1-D array per series, each as long as its series."""
    if isinstance(labels, str | bytes) or not isinstance(labels, Sequence | np.ndarray):
        raise SeriesInputError(f"labels must be a list of (T,) arrays, got {type(labels).__name__}")
    if len(labels) != len(series):
        raise SeriesInputError(f"{len(labels)} label arrays for {len(series)} series")
    out = []
    for i, (y, s) in enumerate(zip(labels, series, strict=True)):
        a = np.asarray(y)
        if a.ndim != 1:
            raise SeriesInputError(f"labels[{i}] has shape {a.shape}, expected ({len(s)},)", i)
        if len(a) != len(s):
            raise SeriesInputError(f"labels[{i}] has {len(a)} labels, series[{i}] has {len(s)} samples", i)
        if a.dtype == object or a.dtype.kind not in "iubUS":
            if a.dtype.kind == "f" and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise SeriesInputError(f"labels[{i}] must be integers or strings, got dtype {a.dtype}", i)
        out.append(a)
    return out


def _check_rate(rate: float | None, default: float) -> float:
    r = default if rate is None else float(rate)
    if not (math.isfinite(r) and r > 0):
        raise ClassifierInputError(f"sample_rate_hz must be a positive number, got {rate!r}")
    return r


# -- resampling ------------------------------------------------------------------------------------


class Resampler:
    """From ``rate_in`` to ``rate_out``: an anti-alias low-pass (4th-order Butterworth at 0.45 of
    the output rate, only when downsampling), then linear interpolation at the output times
    ``k / rate_out``. Causal and chunk-invariant: :meth:`push` on any split of a series gives
    what :meth:`run` gives on the whole (output ``k`` leaves once the input sample after its
    time has arrived). ``zero_phase`` (offline only) filters forward and backward instead."""

    def __init__(self, rate_in: float, rate_out: float, channels: int) -> None:
        self.rate_in, self.rate_out, self.channels = float(rate_in), float(rate_out), channels
        self.identity = abs(self.rate_in - self.rate_out) <= 1e-9 * self.rate_in
        self.ratio = self.rate_in / self.rate_out  # input samples per output sample
        self.sos = None
        if self.rate_out < self.rate_in and not self.identity:
            from scipy import signal  # ~1 s to import: only a downsampling resampler pays for it

            self.sos = signal.butter(4, 0.45 * self.rate_out, fs=self.rate_in, output="sos")
        self.reset()

    def reset(self) -> None:
        self._zi: np.ndarray | None = None
        self._n_in = 0  # input samples seen
        self._n_out = 0  # outputs emitted
        self._last: np.ndarray | None = None  # last filtered input sample

    def _times(self, n_out_total: int) -> np.ndarray:
        return np.arange(self._n_out, n_out_total) * self.ratio  # in input-sample units

    def push(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feed input samples ``x`` (n, C); returns ``(outputs (m, C), emitted (n,))``, where
        ``emitted[i]`` is the count of outputs emitted so far once input ``i`` is in."""
        n = len(x)
        if self.identity:
            start = self._n_in
            self._n_in += n
            self._n_out += n
            return x, np.arange(start + 1, start + n + 1)
        if self.sos is not None:
            from scipy import signal

            if self._zi is None:
                # start at rest on the first sample (no step from zero)
                self._zi = signal.sosfilt_zi(self.sos)[:, :, None] * x[0][None, None, :]
            y, self._zi = signal.sosfilt(self.sos, x, axis=0, zi=self._zi)
        else:
            y = x
        # input index j (global) is at time j; output k at time k * ratio needs input ceil(k*ratio)
        prev = self._last if self._last is not None else y[0]
        ext = np.vstack([prev[None, :], y])  # ext[0] is global input index n_in - 1 (or 0)
        base = self._n_in - 1 if self._last is not None else -1
        last_index = self._n_in + n - 1
        n_out_total = math.floor(last_index / self.ratio + 1e-9) + 1
        t = self._times(n_out_total)
        out = np.empty((len(t), self.channels))
        if len(t):
            pos = t - base  # position inside ext, in (0, n]
            lo = np.clip(np.floor(pos).astype(np.intp), 0, n)
            hi = np.minimum(lo + 1, n)
            frac = (pos - lo)[:, None]
            out = ext[lo] * (1.0 - frac) + ext[hi] * frac
        idx = np.arange(self._n_in, self._n_in + n)
        emitted = np.floor(idx / self.ratio + 1e-9).astype(np.int64) + 1
        self._n_in += n
        self._n_out = n_out_total
        self._last = y[-1].copy()
        return out, emitted

    def run(self, x: np.ndarray, zero_phase: bool = False) -> np.ndarray:
        """The whole series at once (a fresh state)."""
        if self.identity:
            return x
        if zero_phase:
            from scipy import signal

            y = signal.sosfiltfilt(self.sos, x, axis=0) if self.sos is not None and len(x) > 27 else x
            t = np.arange(math.floor((len(x) - 1) / self.ratio + 1e-9) + 1) * self.ratio
            grid = np.arange(len(x))
            return np.stack([np.interp(t, grid, y[:, c]) for c in range(x.shape[1])], axis=1)
        self.reset()
        out, _ = self.push(x)
        self.reset()
        return out

    def back_index(self, n_in: int) -> np.ndarray:
        """For each of ``n_in`` input samples, the index of the newest output at or before it."""
        if self.identity:
            return np.arange(n_in)
        return np.floor(np.arange(n_in) / self.ratio + 1e-9).astype(np.intp)

    def label_index(self, n_out: int, n_in: int) -> np.ndarray:
        """For each output sample, the input sample nearest in time (to carry labels over)."""
        if self.identity:
            return np.arange(n_out)
        return np.clip(np.round(np.arange(n_out) * self.ratio).astype(np.intp), 0, n_in - 1)


def rational(rate_in: float, rate_out: float) -> Fraction:
    """``rate_out / rate_in`` as a small fraction (for reports)."""
    return Fraction(rate_out / rate_in).limit_denominator(1000)


# -- the model base --------------------------------------------------------------------------------


class SequenceModel(BaseEstimator, ABC):
    """Base of every sequence model; see the module doc.

    Subclasses define ``__init__`` with explicit keyword parameters, among them
    ``sample_rate_hz`` (the rate of the data ``fit``/``predict`` get by default) and
    ``features`` (``sensor.channel`` names, or ``None``). They implement :meth:`_fit`,
    :meth:`_proba`, :meth:`_core` (the causal per-sample engine), :meth:`_weights` and
    :meth:`_set_weights`; everything runs at :meth:`model_rate_hz`, inputs of another rate are
    resampled before and the outputs carried back to the input's samples.
    """

    kind: ClassVar[str] = ""
    type_version: ClassVar[int] = 1
    #: whether ``predict``/``predict_proba`` may resample without phase delay (offline); a model
    #: whose offline predictions are its causal ones (cnn_lstm) sets False
    offline_zero_phase: ClassVar[bool] = True

    sample_rate_hz: float
    features: Sequence[str] | None

    # -- API -------------------------------------------------------------------------------------

    def model_rate_hz(self) -> float:
        """The rate the model works at inside (default: ``sample_rate_hz``)."""
        return float(self.sample_rate_hz)

    def fit(self, series: Any, labels: Any, *, sample_rate_hz: float | None = None) -> SequenceModel:
        """Fit on a list of ``(T_i, C)`` series with one label per sample; returns ``self``.

        ``sample_rate_hz``: the rate of these series (default: the model's ``sample_rate_hz``).
        """
        rate0 = _check_rate(self.sample_rate_hz, DEFAULT_RATE_HZ)
        rate = _check_rate(sample_rate_hz, rate0)
        xs = check_series(series)
        ys = check_labels(labels, xs)
        classes = np.unique(np.concatenate(ys))
        if len(classes) < 2:
            raise SeriesInputError(f"{type(self).__name__} needs at least 2 labels to train, got {classes.tolist()}")
        self.classes_ = classes
        self.n_features_in_ = xs[0].shape[1]
        self.input_spec_ = self._spec_for(self.n_features_in_)
        self._bind()
        res = Resampler(rate, self.model_rate_hz(), self.n_features_in_)
        xm, ym = [], []
        for x, y in zip(xs, ys, strict=True):
            r = res.run(x, zero_phase=self.offline_zero_phase)
            xm.append(r)
            ym.append(np.searchsorted(classes, y[res.label_index(len(r), len(x))]).astype(np.intp))
        self._fit(xm, ym)
        self._bind()
        return self

    def predict_proba(self, series: Any, *, sample_rate_hz: float | None = None) -> list[np.ndarray]:
        """Per-sample class probabilities, one ``(T_i, n_classes)`` array per series (columns in
        ``classes_`` order); offline: a model may use the whole series (look-ahead)."""
        xs, res = self._prepare(series, sample_rate_hz)
        xm = [res.run(x, zero_phase=self.offline_zero_phase) for x in xs]
        return [p[res.back_index(len(x))] for p, x in zip(self._proba(xm), xs, strict=True)]

    def predict(self, series: Any, *, sample_rate_hz: float | None = None) -> list[np.ndarray]:
        """The label of every sample, one ``(T_i,)`` array per series (offline)."""
        xs, res = self._prepare(series, sample_rate_hz)
        xm = [res.run(x, zero_phase=self.offline_zero_phase) for x in xs]
        return [self.classes_[i[res.back_index(len(x))]] for i, x in zip(self._decode(xm), xs, strict=True)]

    def predict_causal(self, series: Any, *, sample_rate_hz: float | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """What a :meth:`streamer` fed each series sample by sample would answer after every
        sample: ``(labels (T_i,), confidences (T_i,))`` per series (no look-ahead)."""
        xs, _ = self._prepare(series, sample_rate_hz)
        out = []
        for x in xs:
            s = self.streamer(sample_rate_hz=sample_rate_hz)
            idx, conf = s.feed(x)
            out.append((self.classes_[idx], conf))
        return out

    def score(self, series: Any, labels: Any, *, sample_rate_hz: float | None = None) -> float:
        """Per-sample accuracy of :meth:`predict` over all samples of all series."""
        xs = check_series(series, getattr(self, "n_features_in_", None))
        ys = check_labels(labels, xs)
        pred = self.predict(xs, sample_rate_hz=sample_rate_hz)
        hits = sum(int((p == y).sum()) for p, y in zip(pred, ys, strict=True))
        return hits / sum(len(y) for y in ys)

    def streamer(self, *, sample_rate_hz: float | None = None) -> Streamer:
        """A fresh causal stream: :meth:`Streamer.push` one sample (at ``sample_rate_hz``,
        default the model's) and get the current state and its confidence."""
        self._check_fitted()
        rate = _check_rate(sample_rate_hz, _check_rate(self.sample_rate_hz, DEFAULT_RATE_HZ))
        return Streamer(self, Resampler(rate, self.model_rate_hz(), self.n_features_in_), self._core())

    @property
    def input_spec(self) -> InputSpec:
        """What the model reads (``sensor.channel`` per column, fixed at fit time)."""
        self._check_fitted()
        return self.input_spec_

    @property
    def labels(self) -> list[Label]:
        """The labels it can output, as plain Python values, in ``classes_`` order."""
        self._check_fitted()
        return list(self.labels_)

    # -- what subclasses implement ---------------------------------------------------------------

    @abstractmethod
    def _fit(self, series: list[np.ndarray], labels: list[np.ndarray]) -> None:
        """Train on series at the model rate and class indices per sample."""

    @abstractmethod
    def _proba(self, series: list[np.ndarray]) -> list[np.ndarray]:
        """Per-sample probabilities of series at the model rate (offline)."""

    def _decode(self, series: list[np.ndarray]) -> list[np.ndarray]:
        """Per-sample class indices (offline; default: the most probable class)."""
        return [p.argmax(axis=1) for p in self._proba(series)]

    @abstractmethod
    def _core(self) -> StreamCore:
        """A fresh causal engine at the model rate."""

    @abstractmethod
    def _weights(self) -> dict[str, np.ndarray]:
        """The arrays that determine predictions (saved as ``weights.npz``)."""

    @abstractmethod
    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Restore from :meth:`_weights`; raise ``ModelFormatError`` on wrong shapes."""

    def _default_features(self, width: int) -> tuple[str, ...]:
        return default_features(width)

    # -- helpers ---------------------------------------------------------------------------------

    def _spec_for(self, width: int) -> InputSpec:
        if self.features is None:
            return InputSpec(self._default_features(width))
        names = tuple(self.features)
        if len(names) != width:
            raise SeriesInputError(f"features names {len(names)} channels but the series have {width}")
        try:
            return InputSpec(names)
        except ValueError as exc:
            raise SeriesInputError(f"features: {exc}") from None

    def _check_fitted(self) -> None:
        if not hasattr(self, "classes_"):
            raise ClassifierError(f"{type(self).__name__} is not fitted")

    def _prepare(self, series: Any, rate: float | None) -> tuple[list[np.ndarray], Resampler]:
        self._check_fitted()
        xs = check_series(series, self.n_features_in_)
        r = _check_rate(rate, _check_rate(self.sample_rate_hz, DEFAULT_RATE_HZ))
        return xs, Resampler(r, self.model_rate_hz(), self.n_features_in_)

    def _bind(self) -> None:
        self.labels_ = [c.item() if isinstance(c, np.generic) else c for c in self.classes_]


class StreamCore(ABC):
    """A model's causal engine at its own rate: fed samples in any chunks, it answers the same."""

    @abstractmethod
    def feed(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Samples ``x`` (m, C) at the model rate -> ``(class index, confidence)`` after each."""

    @abstractmethod
    def current(self) -> tuple[int, float]:
        """The state before any (more) sample: ``(class index, confidence)``."""


class Streamer:
    """A causal stream over one model (see :meth:`SequenceModel.streamer`).

    :meth:`push` takes one ``(C,)`` sample, :meth:`extend` a batch ``(n, C)``; both return the
    state after the last sample as ``(label, confidence)``. No sample is ever looked ahead of:
    the state after sample ``i`` depends on samples ``0..i`` only.
    """

    def __init__(self, model: SequenceModel, resampler: Resampler, core: StreamCore) -> None:
        self.model = model
        self._res = resampler
        self._core = core
        self._width = model.n_features_in_
        self._labels = model.labels_
        self._idx, self._conf = core.current()
        self.samples = 0  #: input samples pushed

    @property
    def state(self) -> tuple[Label, float]:
        """The current ``(label, confidence)``."""
        return self._labels[self._idx], self._conf

    def push(self, sample: Any) -> tuple[Label, float]:
        """One sample ``(C,)``; returns the state after it."""
        try:
            row = np.asarray(sample, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise SeriesInputError(f"sample is not a numeric vector: {exc}") from None
        if row.shape != (self._width,):
            raise SeriesInputError(f"sample has shape {row.shape}, the model reads ({self._width},)")
        return self.extend(row[None, :])

    def extend(self, samples: Any) -> tuple[Label, float]:
        """A batch ``(n, C)`` in time order; returns the state after the last."""
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self._width:
            raise SeriesInputError(f"batch has shape {x.shape}, the model reads (n, {self._width})")
        if len(x) == 0:
            return self.state
        if not np.isfinite(x).all():
            raise SeriesInputError("batch contains NaN or infinity")
        self.feed(x)
        return self.state

    def feed(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checked samples ``(n, C)`` -> ``(class index, confidence)`` after each of them."""
        before_out = self._res._n_out
        out, emitted = self._res.push(x)
        if len(out):
            idx, conf = self._core.feed(out)
        else:
            idx, conf = np.empty(0, np.intp), np.empty(0)
        # input i's state: that after output emitted[i]-1 (global), i.e. local emitted[i]-1-before_out
        local = emitted - 1 - before_out
        seen = local >= 0
        idx_in = np.full(len(x), self._idx, dtype=np.intp)
        conf_in = np.full(len(x), self._conf)
        idx_in[seen] = idx[local[seen]]
        conf_in[seen] = conf[local[seen]]
        self._idx, self._conf = int(idx_in[-1]), float(conf_in[-1])
        self.samples += len(x)
        return idx_in, conf_in


# -- the registry ----------------------------------------------------------------------------------

BUILTIN: dict[str, str] = {
    "hmm_sax": "classifiers.hmm_sax:HMMSAXModel",
    "cnn_lstm": "classifiers.cnn_lstm:CNNLSTMModel",
    "window_rf": "classifiers.window_rf:WindowRFModel",
}

#: Every sequence model type, by ``kind`` (entry-point group ``petricell.sequences``).
SEQUENCES: Registry[SequenceModel] = Registry(
    "sequence model", SequenceModel, group="petricell.sequences", builtins=BUILTIN,
    error=ClassifierError, unknown=UnknownClassifierError, duplicate=ClassifierError,
)


# -- saving and loading ----------------------------------------------------------------------------


def _jsonable(value: Any, key: str) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ClassifierError(f"parameter {key}={value} cannot be saved (not finite)")
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v, key) for v in value]
    raise ClassifierError(f"parameter {key}={value!r} cannot be saved in model.json")


def save_sequence(model: SequenceModel, directory: str | os.PathLike[str]) -> Path:
    """Write a fitted sequence model to ``directory`` (created, or replaced if it holds a model):
    ``model.json`` and ``weights.npz``, built beside it and renamed into place."""
    model._check_fitted()
    if not model.kind:
        raise ClassifierError(f"{type(model).__name__} has no registered type name")
    target = Path(directory)
    if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not (target / MODEL_FILE).exists())):
        raise ClassifierError(f"{target}: exists and is not a model directory; not replacing it")
    arrays = {k: np.array(v, order="C") for k, v in model._weights().items()}  # keeps 0-d arrays 0-d
    for name, a in arrays.items():
        if a.dtype == object:
            raise ClassifierError(f"weights array {name!r} has dtype object; cannot save without pickle")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    blob = buffer.getvalue()
    labels = list(model.labels_)
    meta = {
        "format": MODEL_FORMAT, "format_version": FORMAT_VERSION, "type": model.kind,
        "type_version": model.type_version,
        "params": {k: _jsonable(v, k) for k, v in model.get_params(deep=False).items()},
        "input": model.input_spec_.to_json(), "labels": labels,
        "weights": {"file": WEIGHTS_FILE, "sha256": hashlib.sha256(blob).hexdigest(),
                    "arrays": {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()}},
    }
    return replace_directory(target, {WEIGHTS_FILE: blob, MODEL_FILE: (json.dumps(meta, indent=2) + "\n").encode()})


def model_type(directory: str | os.PathLike[str]) -> str:
    """The registered type of the trained model in ``directory``, a snapshot classifier's or a
    sequence model's, from its ``model.json`` alone (read bounded; the weights are not read:
    loading checks them). :class:`ModelFormatError` if it is neither."""
    from classifiers.storage import MODEL_FORMAT as SNAPSHOT_FORMAT

    path = Path(directory) / MODEL_FILE
    meta = safeload.read_model_json(Path(directory), ModelFormatError, MODEL_FILE)
    if not isinstance(meta, dict) or meta.get("format") not in (MODEL_FORMAT, SNAPSHOT_FORMAT):
        raise ModelFormatError(f"{path}: not a petricell model (key 'format' must be {SNAPSHOT_FORMAT!r} "
                               f"or {MODEL_FORMAT!r})")
    kind = meta.get("type")
    if not isinstance(kind, str) or not kind:
        raise ModelFormatError(f"{path}: key 'type' must be a registered type name")
    return kind


def load_sequence(directory: str | os.PathLike[str]) -> SequenceModel:
    """Load a model saved by :func:`save_sequence`; any defect -> one :class:`ModelFormatError`
    naming the file and key."""
    directory = Path(directory)
    path = directory / MODEL_FILE
    # read as an untrusted file, with the snapshot models' limits (classifiers.safeload)
    try:
        meta = safeload.read_json(path, ModelFormatError, MODEL_FILE)
    except FileNotFoundError:
        raise ModelFormatError(f"{path}: missing (not a model directory)") from None
    if not safeload.finite_numbers(meta):
        raise ModelFormatError(f"{path}: a NaN or an infinity: a model must be finite")

    need = safeload.key_reader(meta, path, ModelFormatError)

    if need("format", str) != MODEL_FORMAT:
        raise ModelFormatError(f"{path}: key 'format' is {meta['format']!r}, expected {MODEL_FORMAT!r}")
    if need("format_version", int) != FORMAT_VERSION:
        raise ModelFormatError(f"{path}: key 'format_version' is {meta['format_version']}, this petricell reads {FORMAT_VERSION}")
    try:
        cls = SEQUENCES.get(need("type", str))
    except ClassifierError as exc:
        raise ModelFormatError(f"{path}: key 'type': {exc}") from None
    if need("type_version", int) != cls.type_version:
        raise ModelFormatError(f"{path}: key 'type_version' is {meta['type_version']}, {meta['type']} here reads {cls.type_version}")
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in need("params", dict).items()}
    unknown = sorted(set(params) - set(cls._get_param_names()))
    if unknown:
        raise ModelFormatError(f"{path}: key 'params': unknown parameter(s) {unknown} for {meta['type']}")
    labels = need("labels", list)
    if len(labels) < 2 or len({type(v) for v in labels}) != 1 or not isinstance(labels[0], str | int):
        raise ModelFormatError(f"{path}: key 'labels' must list at least 2 labels, all strings or all integers")
    try:
        spec = InputSpec(tuple(need("features", list, need("input", dict), "input.")))
    except (TypeError, ValueError) as exc:
        raise ModelFormatError(f"{path}: key 'input.features': {exc}") from None
    w = need("weights", dict)
    file = need("file", str, w, "weights.")
    if Path(file).name != file or file in ("", ".", ".."):
        raise ModelFormatError(f"{path}: key 'weights.file' must be a plain file name, got {file!r}")
    blob_path = directory / file
    max_bytes = limits.limit("WEIGHTS_BYTES")
    try:
        blob = safeload.read_blob(blob_path, max_bytes, ModelFormatError, "the weights file")
    except FileNotFoundError:
        raise ModelFormatError(f"{blob_path}: missing") from None
    if hashlib.sha256(blob).hexdigest() != need("sha256", str, w, "weights."):
        raise ModelFormatError(f"{blob_path}: sha256 does not match model.json: corrupted or replaced weights")
    arrays = safeload.read_npz(blob, blob_path, max_bytes, ModelFormatError)  # headers before allocation
    safeload.check_finite(arrays, blob_path, ModelFormatError, getattr(cls, "infinite_ok", ()))
    declared = need("arrays", dict, w, "weights.")
    if set(declared) != set(arrays):
        raise ModelFormatError(f"{blob_path}: holds arrays {sorted(arrays)}, model.json declares {sorted(declared)}")
    for name, a in arrays.items():
        d = declared[name]
        if not isinstance(d, dict) or list(a.shape) != d.get("shape") or a.dtype.str != d.get("dtype"):
            raise ModelFormatError(f"{blob_path}: array {name!r} is {a.dtype.str}{list(a.shape)}, model.json declares {d}")
    model = cls(**params)
    model.classes_ = np.asarray(labels)
    model.n_features_in_ = spec.width
    model.input_spec_ = spec
    model._bind()
    try:
        model._set_weights(arrays)
    except ModelFormatError as exc:
        raise ModelFormatError(f"{blob_path}: {exc}") from None
    except (TypeError, ValueError) as exc:  # a parameter the weights are shaped by is unusable
        raise ModelFormatError(f"{path}: key 'params': {exc}") from None
    return model
