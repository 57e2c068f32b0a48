"""``MaskNet``: the parts' masks from the camera's RGB image, a compact U-Net (seed 000 section 3.5).

Seed 000 segments its snapshots with YOLACT (ResNet-50, 8 h on a GPU) and takes the image
features of section 3.6 (:mod:`classifiers.context_features`) from the masks. The cell's parts
are few and always the same (the peg, the plate, the arm), so a semantic segmentation, one
class per part, gives the same masks at a fraction of the cost: a small encoder-decoder
trained on the simulator's rendered images, whose instance labels are the training targets::

    from classifiers.segmentation import MaskNet, class_map, mask_iou
    y = class_map(snap.labels, snap.names, classes=("peg", "plate", "arm"))  # (H, W) int64
    net = MaskNet(classes=("peg", "plate", "arm"), random_state=0).fit(images, targets)
    masks = net.predict_masks(rgb)          # {"peg": bool (H, W), "plate": ..., "arm": ...}
    net.save("models/masks"); net = MaskNet.load("models/masks")

The network: ``depth`` encoder stages (two 3x3 convolutions, each with batch normalisation
and a ReLU, then a 2x2 max-pool; ``width``, ``2 width``, ``4 width``... channels), a
bottleneck, and as many decoder stages (2x2 transposed convolution, concatenation with the
encoder's skip, two 3x3 convolutions), then a 1x1 convolution to ``1 + len(classes)`` logits
per pixel (0: background). Batch normalisation made it converge in a few hundred Adam steps
where the same net without it had not started (inference uses its running statistics; group
normalisation learnt the peg but not the plate in the same steps). Fully convolutional, so it
takes any image size; an
image whose sides are not multiples of ``2**depth`` is padded (edge pixels repeated) and the
answer cropped back.

Training: Adam on random ``crop`` x ``crop`` windows (half of them centred near a pixel of a
class drawn uniformly among those present, so the peg, a few hundred pixels of 76,800, is in
many batches), loss = class-weighted cross-entropy (weights ``1 / sqrt(frequency)``,
normalised to mean 1) + ``dice_weight`` x the mean soft Dice loss of the part classes. Each
crop is augmented for the sim's lighting and camera noise: brightness x ``1 +- brightness``,
contrast about the crop's mean x ``1 +- contrast``, a gain per colour channel ``1 +- colour``,
Gaussian noise of a standard deviation drawn in ``[0, noise_std]`` grey levels (the realistic
profile's ``camera_rgb_std`` is 1-4). torch, CPU, ``n_threads`` threads, deterministic for a
``random_state``. Weights are saved as numpy arrays of the module's ``state_dict`` (no
pickle), read back through :mod:`classifiers.safeload` like every other model.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator
from torch import nn
from torch.nn import functional as F

from classifiers import safeload
from classifiers.errors import ClassifierError, ClassifierInputError, ModelFormatError
from classifiers.modeldir import replace_directory
from classifiers.torchutil import threads
from petri import limits

MODEL_FORMAT = "petricell.segmentation"
FORMAT_VERSION = 1
MODEL_TYPE = "masknet"
TYPE_VERSION = 1
MODEL_FILE = "model.json"
WEIGHTS_FILE = "weights.npz"
#: the parts of the shipped PiH cells the network is meant for (sim/world.py's part names)
DEFAULT_CLASSES: tuple[str, ...] = ("peg", "plate", "arm")
#: bounds on the architecture, so that a hostile ``model.json`` cannot ask for a huge network
MAX_WIDTH = 128
MAX_DEPTH = 5
IGNORE = -100  # target of padded pixels: no loss


class ImageInputError(ClassifierInputError):
    """An image (or its class map) given to :class:`MaskNet` is unusable; ``index`` is its
    position in the list (``None`` for a single image or the list as a whole)."""

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


# -- labels and scores -------------------------------------------------------------------------


def _check_classes(classes: Any) -> tuple[str, ...]:
    if isinstance(classes, str) or not isinstance(classes, Sequence) or not classes:
        raise ValueError(f"classes must be a non-empty sequence of part names, got {classes!r}")
    out = tuple(classes)
    if any(not isinstance(c, str) or not c for c in out) or len(set(out)) != len(out):
        raise ValueError(f"classes must be distinct non-empty strings, got {list(out)!r}")
    if "background" in out:
        raise ValueError("'background' is class 0 of every map; it cannot be a part name")
    return out


def class_map(labels: Any, names: Mapping[Any, str], classes: Sequence[str] = DEFAULT_CLASSES) -> np.ndarray:
    """The training target of one snapshot: its instance ids ``labels`` (H, W) and their part
    names ``names`` (id -> name, as :class:`sim.camera.Snapshot` and the bus's camera message
    give them) as a class map (H, W) int64: 0 background, ``k`` where the part is
    ``classes[k - 1]``. Ids named by no class (and ids missing from ``names``) are background.
    ``names`` may have string keys (a snapshot read back from JSON)."""
    classes = _check_classes(classes)
    lab = np.asarray(labels)
    if lab.ndim != 2 or lab.dtype.kind not in "iu":
        raise ClassifierInputError(f"labels must be a 2-D integer array (rows, columns), got {lab.dtype} {lab.shape}")
    out = np.zeros(lab.shape, dtype=np.int64)
    index = {c: k for k, c in enumerate(classes, start=1)}
    for key, name in names.items():
        try:
            ident = int(key)
        except (TypeError, ValueError):
            raise ClassifierInputError(f"instance id {key!r} is not an integer") from None
        k = index.get(name)
        if k is not None and ident != 0:
            out[lab == ident] = k
    return out


def mask_iou(pred: Any, truth: Any, classes: Sequence[str] = DEFAULT_CLASSES) -> dict[str, float]:
    """Intersection over union of each part class, ``{class: IoU}``, between predicted and true
    class maps (``(H, W)`` each, or stacks ``(n, H, W)`` pooled over the images: the sums of
    intersections over the sum of unions). A class absent from both gets 1.0 (nothing to find,
    nothing found)."""
    classes = _check_classes(classes)
    p, t = np.asarray(pred), np.asarray(truth)
    if p.shape != t.shape or p.ndim not in (2, 3):
        raise ClassifierInputError(f"class maps must have the same (H, W) or (n, H, W) shape, got {p.shape} and {t.shape}")
    out: dict[str, float] = {}
    for k, c in enumerate(classes, start=1):
        a, b = p == k, t == k
        union = int(np.count_nonzero(a | b))
        out[c] = 1.0 if union == 0 else int(np.count_nonzero(a & b)) / union
    return out


# -- the network -------------------------------------------------------------------------------




def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class _UNet(nn.Module):
    def __init__(self, n_out: int, width: int, depth: int) -> None:
        super().__init__()
        chans = [width * 2**i for i in range(depth)]
        self.down = nn.ModuleList()
        c = 3
        for ch in chans:
            self.down.append(_block(c, ch))
            c = ch
        self.mid = _block(c, c)
        self.up = nn.ModuleList()
        self.dec = nn.ModuleList()
        for ch in reversed(chans):
            self.up.append(nn.ConvTranspose2d(c, ch, 2, stride=2))
            self.dec.append(_block(2 * ch, ch))
            c = ch
        self.head = nn.Conv2d(c, n_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, 3, H, W) in [0, 1] -> (B, K, H, W) logits
        x = x - 0.5
        skips = []
        for block in self.down:
            x = block(x)
            skips.append(x)
            x = F.max_pool2d(x, 2)
        x = self.mid(x)
        for up, dec, skip in zip(self.up, self.dec, reversed(skips), strict=True):
            x = dec(torch.cat([up(x), skip], dim=1))
        return self.head(x)


# -- input checks ------------------------------------------------------------------------------


def _check_image(image: Any, index: int | None) -> np.ndarray:
    where = "image" if index is None else f"image {index}"
    try:
        a = image if isinstance(image, np.ndarray) else np.asarray(image)
    except (ValueError, TypeError) as exc:
        raise ImageInputError(f"{where}: not an array: {str(exc).splitlines()[0][:80]}", index) from None
    if a.dtype.kind not in "uif":
        raise ImageInputError(f"{where}: must be numeric RGB (H, W, 3), got dtype {a.dtype}", index)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ImageInputError(f"{where}: must have shape (H, W, 3), got {a.shape}", index)
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ImageInputError(f"{where}: has NaN or infinite values", index)
    if a.size and (a.min() < 0 or a.max() > 255):
        raise ImageInputError(f"{where}: values must be grey levels in 0..255, got {a.min()}..{a.max()}", index)
    return a


def _check_target(target: Any, shape: tuple[int, int], n_classes: int, index: int) -> np.ndarray:
    try:
        t = np.asarray(target)
    except (ValueError, TypeError) as exc:
        raise ImageInputError(f"target {index}: not an array: {str(exc).splitlines()[0][:80]}", index) from None
    if t.dtype.kind not in "iu":
        raise ImageInputError(f"target {index}: must be an integer class map, got dtype {t.dtype}", index)
    if t.shape != shape:
        raise ImageInputError(f"target {index}: shape {t.shape} differs from its image's {shape}", index)
    if t.size and (t.min() < 0 or t.max() > n_classes):
        raise ImageInputError(f"target {index}: classes must be in 0..{n_classes}, got {t.min()}..{t.max()}", index)
    return t.astype(np.int64)


def _pad_to(a: np.ndarray, h: int, w: int, value: float | None) -> np.ndarray:
    """``a`` (H, W[, C]) grown to (h, w) at the bottom and right: edge pixels repeated
    (``value=None``) or ``value``."""
    ph, pw = h - a.shape[0], w - a.shape[1]
    if ph == 0 and pw == 0:
        return a
    pad = [(0, ph), (0, pw)] + [(0, 0)] * (a.ndim - 2)
    if value is None:
        return np.pad(a, pad, mode="edge")
    return np.pad(a, pad, mode="constant", constant_values=value)


# -- the model ---------------------------------------------------------------------------------


class MaskNet(BaseEstimator):
    """Per-pixel part classes from an RGB image: a compact U-Net (see the module docstring).

    Parameters
    ----------
    classes: the part names, class ``k`` is ``classes[k - 1]`` (0 is the background).
    width: channels of the first stage (doubled at each stage); depth: encoder stages.
    epochs: passes over the training images; crops_per_image: crops drawn per image per epoch;
        batch_size: crops per Adam step; crop: side of the training crops (pixels, rounded up
        to a multiple of ``2**depth``; ``None``: whole images).
    learning_rate, weight_decay: Adam's (the rate decays by cosine to 5% over the training).
    dice_weight: weight of the soft Dice term beside the cross-entropy.
    brightness, contrast, colour, noise_std: augmentation (fractions; grey levels).
    random_state: seed of initialisation, crops and augmentation (same seed, same model).
    n_threads: torch threads (the machine is shared).
    """

    def __init__(
        self,
        classes: Sequence[str] = DEFAULT_CLASSES,
        width: int = 8,
        depth: int = 3,
        epochs: int = 30,
        crops_per_image: int = 4,
        batch_size: int = 8,
        crop: int | None = 96,
        learning_rate: float = 1e-2,
        weight_decay: float = 0.0,
        dice_weight: float = 1.0,
        brightness: float = 0.25,
        contrast: float = 0.25,
        colour: float = 0.08,
        noise_std: float = 6.0,
        random_state: int = 0,
        n_threads: int = 1,
    ) -> None:
        self.classes = classes
        self.width = width
        self.depth = depth
        self.epochs = epochs
        self.crops_per_image = crops_per_image
        self.batch_size = batch_size
        self.crop = crop
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.dice_weight = dice_weight
        self.brightness = brightness
        self.contrast = contrast
        self.colour = colour
        self.noise_std = noise_std
        self.random_state = random_state
        self.n_threads = n_threads

    # -- parameters --------------------------------------------------------------------------

    def _check_params(self) -> None:
        """``ValueError`` for a parameter out of its range (before any work)."""
        _check_classes(self.classes)

        def integer(name: str, lo: int, hi: int | None = None) -> int:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo or (hi is not None and v > hi):
                raise ValueError(f"{name} must be an integer in {lo}..{hi if hi is not None else 'inf'}, got {v!r}")
            return int(v)

        def number(name: str, lo: float, hi: float | None = None) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number) or not math.isfinite(v) \
                    or v < lo or (hi is not None and v > hi):
                raise ValueError(f"{name} must be a number in [{lo}, {hi if hi is not None else 'inf'}], got {v!r}")
            return float(v)

        integer("width", 1, MAX_WIDTH)
        integer("depth", 1, MAX_DEPTH)
        integer("epochs", 0)
        integer("crops_per_image", 1)
        integer("batch_size", 1)
        integer("n_threads", 1, 256)
        integer("random_state", 0)
        if self.crop is not None:
            integer("crop", 8, 4096)
        if number("learning_rate", 0.0) == 0.0:
            raise ValueError("learning_rate must be positive")
        number("weight_decay", 0.0)
        number("dice_weight", 0.0)
        number("brightness", 0.0, 0.9)
        number("contrast", 0.0, 0.9)
        number("colour", 0.0, 0.9)
        number("noise_std", 0.0, 128.0)

    @property
    def labels(self) -> tuple[str, ...]:
        """The names of the map's values: ``("background", *classes)``."""
        return ("background", *tuple(self.classes))

    def _multiple(self) -> int:
        return 2 ** int(self.depth)

    def _network(self) -> _UNet:
        return _UNet(1 + len(self.classes), int(self.width), int(self.depth))

    def _check_fitted(self) -> None:
        if not hasattr(self, "network_"):
            raise ClassifierError("MaskNet is not fitted: call fit() or MaskNet.load() first")

    # -- training ----------------------------------------------------------------------------

    def fit(self, images: Sequence[Any], targets: Sequence[Any], *,
            on_epoch: Callable[[int, MaskNet], None] | None = None) -> MaskNet:
        """Train on RGB images ``(H, W, 3)`` (uint8, or floats in 0..255) and their class maps
        ``(H, W)`` (:func:`class_map`); sizes may differ between images. Bad input raises
        :class:`ImageInputError` naming the index of the first bad item.

        ``on_epoch(epoch, self)``, if given, is called after each epoch with the network as it
        is (usable for ``predict``): to follow held-out IoU while training. It changes nothing
        of the training."""
        try:
            self._check_params()
        except ValueError as exc:
            raise ClassifierInputError(f"MaskNet: {exc}") from None
        if isinstance(images, np.ndarray) and images.ndim == 4:
            images = list(images)
        if isinstance(targets, np.ndarray) and targets.ndim == 3:
            targets = list(targets)
        if not isinstance(images, Sequence) or not isinstance(targets, Sequence):
            raise ImageInputError("images and targets must be lists (or stacks) of arrays")
        if len(images) == 0 or len(images) != len(targets):
            raise ImageInputError(f"need as many targets as images, and at least one: got {len(images)} images "
                                  f"and {len(targets)} targets")
        k = len(self.classes)
        xs = [_check_image(im, i) for i, im in enumerate(images)]
        ys = [_check_target(t, x.shape[:2], k, i) for i, (x, t) in enumerate(zip(xs, targets, strict=True))]
        m = self._multiple()
        if self.crop is None:
            h = max(x.shape[0] for x in xs)
            w = max(x.shape[1] for x in xs)
            ch, cw = -(-h // m) * m, -(-w // m) * m
        else:
            ch = cw = -(-int(self.crop) // m) * m
        # every image at least one crop large, padded at its bottom and right (no loss there)
        xs = [_pad_to(x.astype(np.float32) / 255.0, max(ch, x.shape[0]), max(cw, x.shape[1]), None) for x in xs]
        ys = [_pad_to(y, max(ch, y.shape[0]), max(cw, y.shape[1]), IGNORE) for y in ys]
        counts = np.zeros(k + 1)
        for y in ys:
            counts += np.bincount(y[y >= 0].ravel(), minlength=k + 1)[: k + 1]
        present = counts > 0
        weight = np.where(present, 1.0 / np.sqrt(np.maximum(counts, 1) / max(counts.sum(), 1)), 0.0)
        weight = weight / weight[present].mean()
        # per image, the (row, col) of each present class's pixels, for the centred crops
        where = [{c: np.flatnonzero(y.ravel() == c) for c in range(k + 1) if (y == c).any()} for y in ys]

        rng = np.random.default_rng(int(self.random_state))
        n_crops = len(xs) * int(self.crops_per_image)
        steps_per_epoch = max(1, -(-n_crops // int(self.batch_size)))
        total = steps_per_epoch * int(self.epochs)
        history: list[float] = []
        with torch.random.fork_rng(devices=[]), threads(int(self.n_threads)):
            torch.manual_seed(int(self.random_state))
            net = self._network()
            opt = torch.optim.Adam(net.parameters(), lr=float(self.learning_rate), weight_decay=float(self.weight_decay))
            sched = torch.optim.lr_scheduler.LambdaLR(
                opt, lambda s: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(s, total) / max(total, 1))))
            w_t = torch.from_numpy(weight.astype(np.float32))
            for _ in range(int(self.epochs)):
                net.train()
                picks = np.tile(np.arange(len(xs)), int(self.crops_per_image))
                rng.shuffle(picks)
                running = 0.0
                for s in range(steps_per_epoch):
                    batch = picks[s * int(self.batch_size):(s + 1) * int(self.batch_size)]
                    if batch.size == 0:
                        batch = rng.integers(0, len(xs), size=int(self.batch_size))
                    xb, yb = self._batch(rng, xs, ys, where, batch, ch, cw)
                    opt.zero_grad()
                    logits = net(xb)
                    loss = F.cross_entropy(logits, yb, weight=w_t, ignore_index=IGNORE)
                    if float(self.dice_weight) > 0:
                        loss = loss + float(self.dice_weight) * _dice_loss(logits, yb, k)
                    loss.backward()
                    opt.step()
                    sched.step()
                    running += float(loss.detach())
                history.append(running / steps_per_epoch)
                if on_epoch is not None:
                    net.eval()
                    self.network_, self.history_ = net, {"train_loss": list(history)}
                    on_epoch(len(history), self)
        net.eval()
        self.network_ = net
        self.history_ = {"train_loss": history}
        self.class_weights_ = weight
        return self

    def _batch(self, rng: np.random.Generator, xs: list[np.ndarray], ys: list[np.ndarray],
               where: list[dict[int, np.ndarray]], batch: np.ndarray, ch: int, cw: int) -> tuple[torch.Tensor, torch.Tensor]:
        xb = np.empty((len(batch), 3, ch, cw), dtype=np.float32)
        yb = np.empty((len(batch), ch, cw), dtype=np.int64)
        for j, i in enumerate(batch):
            x, y = xs[i], ys[i]
            h, w = y.shape
            if rng.random() < 0.5:
                # centred near a pixel of a class drawn among those present (the small parts too)
                cls = list(where[i])
                c = cls[rng.integers(len(cls))]
                p = int(where[i][c][rng.integers(len(where[i][c]))])
                r0 = p // w - ch // 2 + int(rng.integers(-ch // 4, ch // 4 + 1))
                c0 = p % w - cw // 2 + int(rng.integers(-cw // 4, cw // 4 + 1))
            else:
                r0, c0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
            r0, c0 = min(max(r0, 0), h - ch), min(max(c0, 0), w - cw)
            xb[j] = self._augment(rng, x[r0:r0 + ch, c0:c0 + cw]).transpose(2, 0, 1)
            yb[j] = y[r0:r0 + ch, c0:c0 + cw]
        return torch.from_numpy(xb), torch.from_numpy(yb)

    def _augment(self, rng: np.random.Generator, x: np.ndarray) -> np.ndarray:
        """One crop (h, w, 3) in [0, 1] under another light and camera: brightness, contrast,
        colour gains, sensor noise."""
        b = 1 + rng.uniform(-1, 1) * float(self.brightness)
        c = 1 + rng.uniform(-1, 1) * float(self.contrast)
        g = 1 + rng.uniform(-1, 1, size=3) * float(self.colour)
        mean = float(x.mean())
        out = ((x - mean) * c + mean) * b * g
        std = rng.uniform(0, float(self.noise_std)) / 255.0
        if std > 0:
            out = out + rng.normal(0.0, std, size=x.shape)
        return np.clip(out, 0.0, 1.0).astype(np.float32)

    # -- inference ---------------------------------------------------------------------------

    def predict_proba(self, image: Any) -> np.ndarray:
        """Per-pixel class probabilities ``(H, W, 1 + len(classes))`` (column 0: background)."""
        self._check_fitted()
        x = _check_image(image, None)
        h, w = x.shape[:2]
        m = self._multiple()
        xp = _pad_to(x.astype(np.float32) / 255.0, -(-h // m) * m, -(-w // m) * m, None)
        with torch.inference_mode(), threads(int(self.n_threads)):
            logits = self.network_(torch.from_numpy(np.ascontiguousarray(xp.transpose(2, 0, 1)))[None])
            p = torch.softmax(logits[0], dim=0).numpy()
        return p[:, :h, :w].transpose(1, 2, 0).astype(np.float64)

    def predict(self, image: Any) -> np.ndarray:
        """The class map ``(H, W)`` int64 of one RGB image ``(H, W, 3)``: 0 background, ``k``
        for ``classes[k - 1]``."""
        return self.predict_proba(image).argmax(axis=2).astype(np.int64)

    def predict_masks(self, image: Any) -> dict[str, np.ndarray]:
        """One boolean mask ``(H, W)`` per class, ``{name: mask}``: what
        :func:`classifiers.context_features.mask_features` takes."""
        y = self.predict(image)
        return {c: y == k for k, c in enumerate(self.classes, start=1)}

    # -- storage -----------------------------------------------------------------------------

    def _params_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in self.get_params(deep=False).items():
            if isinstance(v, np.generic):
                v = v.item()
            out[k] = list(v) if isinstance(v, tuple | list) else v
        return out

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write the fitted network to ``directory`` (created, or replaced if it holds a model):
        ``model.json`` (type, parameters, classes, the weights' sha256 and shapes) and
        ``weights.npz`` (the ``state_dict`` as numpy arrays), built beside it and renamed into
        place."""
        self._check_fitted()
        target = Path(directory)
        if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not (target / MODEL_FILE).exists())):
            raise ClassifierError(f"{target}: exists and is not a model directory; not replacing it")
        arrays = {k: v.detach().numpy().copy() for k, v in self.network_.state_dict().items()}
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        blob = buffer.getvalue()
        meta = {
            "format": MODEL_FORMAT, "format_version": FORMAT_VERSION, "type": MODEL_TYPE,
            "type_version": TYPE_VERSION, "params": self._params_json(), "labels": list(self.labels),
            "history": {"train_loss": [float(v) for v in self.history_.get("train_loss", [])]},
            "weights": {"file": WEIGHTS_FILE, "sha256": hashlib.sha256(blob).hexdigest(),
                        "arrays": {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()}},
        }
        return replace_directory(target, {WEIGHTS_FILE: blob, MODEL_FILE: (json.dumps(meta, indent=2) + "\n").encode()})

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> MaskNet:
        """A network saved by :meth:`save`. Every file is read as untrusted (bounded, no pickle,
        sha256 and shapes checked); any defect is one :class:`ModelFormatError` naming the file
        and key."""
        directory = Path(directory)
        path = directory / MODEL_FILE
        meta = safeload.read_model_json(directory, ModelFormatError, MODEL_FILE)
        if not isinstance(meta, dict):
            raise ModelFormatError(f"{path}: top level must be an object")
        if not safeload.finite_numbers(meta):
            raise ModelFormatError(f"{path}: holds NaN or Infinity: every number of a model must be finite")

        need = safeload.key_reader(meta, path, ModelFormatError)

        if need("format", str) != MODEL_FORMAT:
            raise ModelFormatError(f"{path}: key 'format' is {str(meta['format'])[:40]!r}, expected {MODEL_FORMAT!r}")
        if need("format_version", int) != FORMAT_VERSION:
            raise ModelFormatError(f"{path}: key 'format_version' is {meta['format_version']}, "
                                   f"this petricell reads {FORMAT_VERSION}")
        if need("type", str) != MODEL_TYPE:
            raise ModelFormatError(f"{path}: key 'type' is {str(meta['type'])[:40]!r}, expected {MODEL_TYPE!r}")
        if need("type_version", int) != TYPE_VERSION:
            raise ModelFormatError(f"{path}: key 'type_version' is {meta['type_version']}, "
                                   f"{MODEL_TYPE} here reads {TYPE_VERSION}")
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in need("params", dict).items()}
        unknown = sorted(set(params) - set(cls._get_param_names()))
        if unknown:
            raise ModelFormatError(f"{path}: key 'params': unknown parameter(s) {unknown[:5]} for {MODEL_TYPE}")
        model = cls(**params)
        try:
            model._check_params()
        except ValueError as exc:
            raise ModelFormatError(f"{path}: key 'params': {exc}") from None
        if need("labels", list) != list(model.labels):
            raise ModelFormatError(f"{path}: key 'labels' must be {list(model.labels)} (background, then params.classes)")
        w = need("weights", dict)
        file = need("file", str, w, "weights.")
        if Path(file).name != file or file in ("", ".", ".."):
            raise ModelFormatError(f"{path}: key 'weights.file' must be a plain file name, got {file[:40]!r}")
        sha = need("sha256", str, w, "weights.")
        declared = need("arrays", dict, w, "weights.")
        blob_path = directory / file
        max_bytes = limits.limit("WEIGHTS_BYTES")
        try:
            blob = safeload.read_blob(blob_path, max_bytes, ModelFormatError, "the weights file")
        except FileNotFoundError:
            raise ModelFormatError(f"{blob_path}: weights file missing") from None
        if hashlib.sha256(blob).hexdigest() != sha:
            raise ModelFormatError(f"{blob_path}: sha256 does not match model.json: corrupted or replaced weights")
        arrays = safeload.read_npz(blob, blob_path, max_bytes, ModelFormatError)  # headers before allocation
        safeload.check_finite(arrays, blob_path, ModelFormatError)
        if set(declared) != set(arrays):
            raise ModelFormatError(f"{blob_path}: holds arrays {sorted(arrays)[:4]}..., model.json declares "
                                   f"{sorted(declared)[:4]}...")
        net = model._network()
        want = net.state_dict()
        if set(arrays) != set(want):
            raise ModelFormatError(f"{blob_path}: arrays {sorted(arrays)[:4]}... are not the weights of a "
                                   f"{MODEL_TYPE} of these params ({sorted(want)[:4]}...)")
        for name, a in arrays.items():
            d = declared[name]
            if not isinstance(d, dict) or list(a.shape) != d.get("shape") or a.dtype.str != d.get("dtype"):
                raise ModelFormatError(f"{blob_path}: array {name!r} is {a.dtype.str}{list(a.shape)}, "
                                       f"model.json declares {str(d)[:80]}")
            expected = want[name].numpy()
            if tuple(a.shape) != expected.shape or a.dtype.kind != expected.dtype.kind:
                raise ModelFormatError(f"{blob_path}: array {name!r} is {a.dtype.str}{list(a.shape)}, "
                                       f"expected {expected.dtype.str}{list(expected.shape)}")
        net.load_state_dict({k: torch.from_numpy(np.array(a, dtype=want[k].numpy().dtype)) for k, a in arrays.items()})
        net.eval()
        model.network_ = net
        hist = meta.get("history", {})
        losses = hist.get("train_loss", []) if isinstance(hist, dict) else []
        model.history_ = {"train_loss": [float(v) for v in losses if isinstance(v, int | float)]}
        return model


def _dice_loss(logits: torch.Tensor, target: torch.Tensor, k: int) -> torch.Tensor:
    """Mean soft Dice loss ``1 - 2|P T| / (|P| + |T|)`` of the part classes 1..k over the batch
    (padded pixels excluded); a class absent from both prediction and target adds 0."""
    valid = (target != IGNORE).unsqueeze(1).float()
    p = torch.softmax(logits, dim=1)[:, 1:] * valid
    t = F.one_hot(target.clamp(min=0), k + 1).permute(0, 3, 1, 2)[:, 1:].float() * valid
    inter = (p * t).sum(dim=(0, 2, 3))
    denom = p.sum(dim=(0, 2, 3)) + t.sum(dim=(0, 2, 3))
    return (1 - (2 * inter + 1.0) / (denom + 1.0)).mean()
