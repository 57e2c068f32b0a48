"""``cnn_lstm``: task primitives from velocity + wrench streams, a CNN-LSTM (seed 003).

Section IV: the series is resampled to 62 Hz and every sample is labelled from the 5 s window
that ends at it (310 samples; a sliding window moving one sample per step, trailing so the
stream is causal; the first samples repeat the series' first sample), split into five
sub-windows with 10% overlap. A time-distributed submodel turns each sub-window into features:
four convolutional blocks (two Conv1d each followed by batch norm and a leaky ReLU, then a
max-pool), dropout 0.5, an LSTM of 10 units; an LSTM of 64 units runs over the five feature
vectors, and a fully connected softmax gives the primitive. Inputs are divided by 50 (forces,
N), 5 (torques, Nm), 0.5 (velocities, m/s), by channel name (``*.fx``, ``*.mx``, ``*.vx``).
Training: Adam, categorical cross-entropy, classes balanced by rejection resampling (a window
of class c is kept with probability n_min / n_c, as TensorFlow's ``rejection_resample`` to a
uniform target). Ablations (``architecture``): ``cnn_only`` (the convolutional blocks of every
sub-window, flattened into the softmax) and ``lstm_only`` (the two LSTMs on the raw sub-windows).

torch, CPU, deterministic for a ``random_state``; weights are saved as numpy arrays of the
module's ``state_dict`` (no pickle) and inference runs the same torch module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from classifiers.errors import ModelFormatError
from classifiers.sequence import DEFAULT_RATE_HZ, SequenceModel, StreamCore
from classifiers.spec import split_feature, wrench_features
from classifiers.torchutil import threads

ARCHITECTURES = ("mixed", "cnn_only", "lstm_only")
#: seed 003's normalisation, by the channel's first letter: f (N), m or t (Nm), v (m/s)
DIVISORS = {"f": 50.0, "m": 5.0, "t": 5.0, "v": 0.5}




class _Net(nn.Module):
    def __init__(self, channels: int, classes: int, arch: str, conv: Sequence[int], kernel: int,
                 lstm_sub: int, lstm_top: int, dropout: float, length: int, n_sub: int) -> None:
        super().__init__()
        self.arch = arch
        self.n_sub = n_sub
        blocks: list[nn.Module] = []
        width, size = channels, length
        if arch != "lstm_only":
            for ch in conv:
                for _ in range(2):
                    blocks += [nn.Conv1d(width, ch, kernel, padding=kernel // 2), nn.BatchNorm1d(ch), nn.LeakyReLU()]
                    width = ch
                if size >= 2:
                    blocks.append(nn.MaxPool1d(2))
                    size //= 2
        self.cnn = nn.Sequential(*blocks)
        self.drop = nn.Dropout(dropout)
        if arch == "cnn_only":
            self.head = nn.Linear(n_sub * width * size, classes)
        else:
            self.sub = nn.LSTM(width, lstm_sub, batch_first=True)
            self.top = nn.LSTM(lstm_sub, lstm_top, batch_first=True)
            self.head = nn.Linear(lstm_top, classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: (B, n_sub, L, C) -> logits (B, K)
        b, n, length, c = x.shape
        z = x.reshape(b * n, length, c)
        if self.arch != "lstm_only":
            z = self.cnn(z.transpose(1, 2))  # (B*n, ch, L')
            z = self.drop(z)
            if self.arch == "cnn_only":
                return self.head(z.reshape(b, -1))
            z = z.transpose(1, 2)  # (B*n, L', ch)
        _, (h, _) = self.sub(z)
        feats = h[-1].reshape(b, n, -1)
        _, (h2, _) = self.top(feats)
        return self.head(h2[-1])


class CNNLSTMModel(SequenceModel):
    """Task primitives from velocity + wrench series: seed 003's CNN-LSTM (or its ablations).

    Parameters
    ----------
    sample_rate_hz: rate of the series given (default: the cell's F/T rate); resampled to
        ``window_rate_hz`` inside.
    window_rate_hz: the model's rate (paper: 62 Hz). window_s: the window (paper: 5 s).
    n_subwindows, overlap: sub-windows of a window and their overlap (paper: 5, 10%).
    architecture: ``"mixed"`` (the paper's), ``"cnn_only"`` or ``"lstm_only"``.
    conv_channels: filters of the four convolutional blocks; kernel_size: their kernel.
    lstm_sub, lstm_top: units of the sub-window LSTM and the window LSTM (paper: 10, 64).
    dropout: after the convolutional blocks (paper: 0.5).
    epochs, batches_per_epoch, batch_size, learning_rate: Adam training (paper: 800 epochs of
        2500 batches of 32, lr 1e-3: far beyond a test; the defaults are small).
    random_state: seed of weight init, dropout and sampling (same seed, same model).
    n_threads: torch threads (the machine is shared).
    features: ``sensor.channel`` names; default for 9 channels: ``tcp.vx..vz`` then the wrist
        wrench, for 6 the wrist wrench.
    """

    kind = "cnn_lstm"
    offline_zero_phase = False  # offline = the stream: trailing windows, causal resampling

    def __init__(
        self,
        sample_rate_hz: float = DEFAULT_RATE_HZ,
        window_rate_hz: float = 62.0,
        window_s: float = 5.0,
        n_subwindows: int = 5,
        overlap: float = 0.1,
        architecture: str = "mixed",
        conv_channels: Sequence[int] = (16, 16, 32, 32),
        kernel_size: int = 3,
        lstm_sub: int = 10,
        lstm_top: int = 64,
        dropout: float = 0.5,
        epochs: int = 30,
        batches_per_epoch: int = 50,
        batch_size: int = 32,
        learning_rate: float = 1e-3,
        random_state: int = 0,
        n_threads: int = 1,
        features: Sequence[str] | None = None,
    ) -> None:
        self.sample_rate_hz = sample_rate_hz
        self.window_rate_hz = window_rate_hz
        self.window_s = window_s
        self.n_subwindows = n_subwindows
        self.overlap = overlap
        self.architecture = architecture
        self.conv_channels = conv_channels
        self.kernel_size = kernel_size
        self.lstm_sub = lstm_sub
        self.lstm_top = lstm_top
        self.dropout = dropout
        self.epochs = epochs
        self.batches_per_epoch = batches_per_epoch
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.random_state = random_state
        self.n_threads = n_threads
        self.features = features

    def model_rate_hz(self) -> float:
        return float(self.window_rate_hz)

    def _default_features(self, width: int) -> tuple[str, ...]:
        if width == 9:
            return ("tcp.vx", "tcp.vy", "tcp.vz", *wrench_features("wrist"))
        return super()._default_features(width)

    # -- geometry ----------------------------------------------------------------------------------

    def geometry(self) -> tuple[int, int, int]:
        """``(sub-window length, stride, span)`` in model-rate samples (paper: 67, 60, 307)."""
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {self.architecture!r}")
        n, ov = int(self.n_subwindows), float(self.overlap)
        if n < 1 or not 0 <= ov < 1:
            raise ValueError(f"n_subwindows must be >= 1 and overlap in [0, 1), got {n}, {ov}")
        w = max(n, round(float(self.window_s) * self.model_rate_hz()))
        length = max(1, round(w / (n - (n - 1) * ov)))
        stride = max(1, round(length * (1 - ov)))
        return length, stride, (n - 1) * stride + length

    def _subindex(self) -> np.ndarray:
        length, stride, _ = self.geometry()
        return (np.arange(int(self.n_subwindows))[:, None] * stride + np.arange(length)[None, :]).astype(np.intp)

    def _divisors(self) -> np.ndarray:
        return np.array([DIVISORS.get(split_feature(f)[1][:1], 1.0) for f in self.input_spec_.features])

    def _padded(self, x: np.ndarray) -> np.ndarray:
        span = self.geometry()[2]
        xn = (x / self._divisors()).astype(np.float32)
        return np.vstack([np.repeat(xn[:1], span - 1, axis=0), xn])

    def _network(self) -> _Net:
        length = self.geometry()[0]
        return _Net(self.n_features_in_, len(self.classes_), self.architecture, tuple(map(int, self.conv_channels)),
                    int(self.kernel_size), int(self.lstm_sub), int(self.lstm_top), float(self.dropout), length,
                    int(self.n_subwindows))

    # -- training ----------------------------------------------------------------------------------

    def _fit(self, series: list[np.ndarray], labels: list[np.ndarray]) -> None:
        self.geometry()
        padded = [self._padded(x) for x in series]
        owner = np.concatenate([np.full(len(x), i) for i, x in enumerate(series)])
        end = np.concatenate([np.arange(len(x)) for x in series])
        y = np.concatenate(labels)
        counts = np.bincount(y, minlength=len(self.classes_)).astype(np.float64)
        present = counts > 0
        accept = np.where(present, counts[present].min() / np.maximum(counts, 1), 0.0)
        rng = np.random.default_rng(int(self.random_state))
        sub = self._subindex()
        with torch.random.fork_rng(devices=[]), threads(int(self.n_threads)):
            torch.manual_seed(int(self.random_state))
            net = self._network()
            opt = torch.optim.Adam(net.parameters(), lr=float(self.learning_rate))
            loss_fn = nn.CrossEntropyLoss()
            history = []
            for _ in range(int(self.epochs)):
                net.train()
                total = 0.0
                for _ in range(int(self.batches_per_epoch)):
                    pick = self._balanced(rng, accept[y], int(self.batch_size))
                    xb = torch.from_numpy(np.stack([padded[owner[i]][end[i] + sub] for i in pick]))
                    yb = torch.from_numpy(y[pick].astype(np.int64))
                    opt.zero_grad()
                    loss = loss_fn(net(xb), yb)
                    loss.backward()
                    opt.step()
                    total += float(loss.detach())
                history.append(total / max(1, int(self.batches_per_epoch)))
        net.eval()
        self.history_ = {"train_loss": history}
        self.network_ = net

    @staticmethod
    def _balanced(rng: np.random.Generator, accept: np.ndarray, size: int) -> np.ndarray:
        """``size`` windows drawn uniformly, each kept with its class's acceptance probability."""
        out: list[np.ndarray] = []
        have = 0
        while have < size:
            cand = rng.integers(0, len(accept), size=4 * size)
            kept = cand[rng.random(len(cand)) < accept[cand]]
            out.append(kept)
            have += len(kept)
        return np.concatenate(out)[:size]

    # -- inference ---------------------------------------------------------------------------------

    def _windows_proba(self, padded: np.ndarray, n: int) -> np.ndarray:
        """Probabilities for the ``n`` windows ending at the last ``n`` samples of ``padded``."""
        sub = self._subindex()
        first = len(padded) - n - (self.geometry()[2] - 1)
        out = []
        with torch.inference_mode(), threads(int(self.n_threads)):
            for s in range(0, n, 256):
                ends = np.arange(first + s, first + min(n, s + 256))
                xb = torch.from_numpy(np.ascontiguousarray(padded[ends[:, None, None] + sub[None]]))
                out.append(torch.softmax(self.network_(xb), dim=1).numpy().astype(np.float64))
        return np.vstack(out) if out else np.empty((0, len(self.classes_)))

    def _proba(self, series: list[np.ndarray]) -> list[np.ndarray]:
        return [self._windows_proba(self._padded(x), len(x)) for x in series]

    def _core(self) -> StreamCore:
        return _WindowCore(self)

    # -- weights -----------------------------------------------------------------------------------

    def _weights(self) -> dict[str, np.ndarray]:
        return {k: v.detach().numpy().copy() for k, v in self.network_.state_dict().items()}

    def _set_weights(self, arrays: Mapping[str, np.ndarray]) -> None:
        try:
            net = self._network()
        except ValueError as exc:
            raise ModelFormatError(str(exc)) from None
        want = net.state_dict()
        if set(arrays) != set(want):
            raise ModelFormatError(f"weights arrays are {sorted(arrays)[:4]}..., expected {sorted(want)[:4]}...")
        for k, v in want.items():
            if tuple(arrays[k].shape) != tuple(v.shape):
                raise ModelFormatError(f"weights array {k!r} has shape {arrays[k].shape}, expected {tuple(v.shape)}")
        net.load_state_dict({k: torch.from_numpy(np.array(a)) for k, a in arrays.items()})
        net.eval()
        self.network_ = net


class _WindowCore(StreamCore):
    """The trailing window as a buffer: the same windows, and so the same answers, as offline."""

    def __init__(self, m: CNNLSTMModel) -> None:
        self.m = m
        self.keep = m.geometry()[2] - 1
        self.history: np.ndarray | None = None

    def current(self) -> tuple[int, float]:
        return 0, 0.0  # nothing seen yet: no state (confidence 0)

    def feed(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xn = (x / self.m._divisors()).astype(np.float32)
        if self.history is None:
            self.history = np.repeat(xn[:1], self.keep, axis=0)
        ext = np.vstack([self.history, xn])
        p = self.m._windows_proba(ext, len(x))
        self.history = ext[len(ext) - self.keep:]
        return p.argmax(axis=1), p.max(axis=1)
