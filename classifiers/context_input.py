"""One failure's context feature vector (seed 000 eq. 2 and 10), as a model was trained on it.

:class:`ContextFeatures` turns what the cell has at a failure, the wrist wrench and the instance
masks of a camera snapshot, into the vector a ``pct`` model classifies: the contact point
``(r_x, r_y, r_z)`` in mm (eq. 1-2, on the grasped peg's box) and, per object of interest, the
mask features of eq. 10 against the mean no-error mask of the training data (eq. 8). The same
object computes the campaign's training features (``experiments.seed000``) and the live ones
(the controller's ``context`` guard), so the two cannot drift apart. It is saved beside the
model it belongs to (:meth:`files`, :meth:`load`; :func:`attach_recipe` after loading the model): ``context_features.json`` and
``context_masks.npz`` (no pickle), and, when its live masks come from a mask network, the
network in ``masknet/``.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from classifiers.context_features import (
    contact_features,
    mask_feature_names,
    mask_features,
    mean_mask,
)
from classifiers.errors import ClassifierInputError, ModelFormatError

KINDS = ("all", "vision", "ft")
MASK_SOURCES = ("camera", "network")
NET_DIR = "masknet"
META_FILE = "context_features.json"
MASKS_FILE = "context_masks.npz"
FT_NAMES = ("contact.r_x_mm", "contact.r_y_mm", "contact.r_z_mm")
#: the largest mean-mask file :meth:`ContextFeatures.load` reads (a 1920x1080 float mask is 16 MB)
MAX_MASKS_BYTES = 64 * 1024 * 1024


@dataclass
class ContextFeatures:
    """Seed 000's features of one attempt: ``kind`` is ``all``, ``vision`` or ``ft``.

    ``box_min``/``box_max``: the peg's box in the wrist sensor frame (m,
    :func:`classifiers.context_features.peg_box`); ``objects``: the parts whose masks count;
    ``mean_masks``: each object's mean no-error mask (:meth:`with_means` from training masks).
    """

    kind: str
    box_min: np.ndarray
    box_max: np.ndarray
    sensor: str = "wrist"
    objects: tuple[str, ...] = ("peg",)
    mean_masks: dict[str, np.ndarray] = field(default_factory=dict)
    #: where live masks come from: ``camera`` (the snapshot's own instance labels, as the
    #: simulator sends them) or ``network`` (:attr:`net`, a mask network saved with the model)
    masks: str = "camera"
    net: Any = None

    def __post_init__(self) -> None:
        if self.masks not in MASK_SOURCES:
            raise ValueError(f"mask source {self.masks!r} is not one of {', '.join(MASK_SOURCES)}")
        if self.kind not in KINDS:
            raise ValueError(f"feature kind {self.kind!r} is not one of {', '.join(KINDS)}")
        self.box_min = np.asarray(self.box_min, dtype=np.float64).reshape(3)
        self.box_max = np.asarray(self.box_max, dtype=np.float64).reshape(3)

    @property
    def uses_ft(self) -> bool:
        return self.kind in ("all", "ft")

    @property
    def uses_vision(self) -> bool:
        return self.kind in ("all", "vision")

    def names(self) -> list[str]:
        """Feature names, in vector order."""
        out = list(FT_NAMES) if self.uses_ft else []
        if self.uses_vision:
            out += [n for o in self.objects for n in mask_feature_names(o)]
        return out

    def with_means(self, no_error_masks: Mapping[str, Sequence[np.ndarray]]) -> ContextFeatures:
        """This recipe with each object's mean mask (eq. 8) from masks of attempts with no error."""
        means = {}
        for o in self.objects:
            masks = list(no_error_masks.get(o, ()))
            if not masks:
                raise ClassifierInputError(f"no no-error mask of {o!r}: the mean mask (eq. 8) needs one")
            means[o] = mean_mask(masks)
        return ContextFeatures(self.kind, self.box_min, self.box_max, self.sensor, self.objects, means,
                               self.masks, self.net)

    def ft(self, wrench: Any) -> np.ndarray:
        """Eq. 2: the contact point of one settled wrench, in mm."""
        w = np.asarray(wrench, dtype=np.float64)
        if w.shape != (6,) or not np.isfinite(w).all():
            raise ClassifierInputError(f"{self.sensor} wrench must be 6 finite numbers, got shape {w.shape}")
        return 1000.0 * contact_features(w[None, :], self.box_min, self.box_max, window=1)

    def vision(self, masks: Mapping[str, Any]) -> np.ndarray:
        """Eq. 10 for every object of interest, from its boolean mask."""
        if not self.mean_masks:
            raise ClassifierInputError("no mean masks: build the recipe with with_means() first")
        out = []
        for o in self.objects:
            if o not in masks:
                raise ClassifierInputError(f"no mask of {o!r}")
            m = np.asarray(masks[o])
            if m.shape != self.mean_masks[o].shape:
                raise ClassifierInputError(f"mask of {o!r} is {m.shape}, the model's images {self.mean_masks[o].shape}")
            out.append(mask_features(m.astype(bool), self.mean_masks[o]))
        return np.concatenate(out)

    def vector(self, wrench: Any = None, masks: Mapping[str, Any] | None = None) -> np.ndarray:
        """The feature vector: the contact point of ``wrench`` and/or the mask features of ``masks``."""
        parts = []
        if self.uses_ft:
            if wrench is None:
                raise ClassifierInputError(f"the {self.kind} features need the {self.sensor} wrench")
            parts.append(self.ft(wrench))
        if self.uses_vision:
            if masks is None:
                raise ClassifierInputError(f"the {self.kind} features need a camera snapshot's masks")
            parts.append(self.vision(masks))
        return np.concatenate(parts)

    def from_observation(self, obs: Any) -> np.ndarray:
        """The vector of a live observation (``skills.camera.Observation``: ``wrench`` per
        sensor, ``rgb``, ``mask(part)``), its masks from :attr:`masks`' source."""
        wrench = obs.wrench.get(self.sensor) if self.uses_ft else None
        if self.uses_ft and wrench is None:
            raise ClassifierInputError(f"the observation has no {self.sensor} wrench")
        masks = None
        if self.uses_vision:
            if self.masks == "network":
                if self.net is None:
                    raise ClassifierInputError("the recipe's mask network is not loaded")
                masks = self.net.predict_masks(np.asarray(obs.rgb))
            else:
                masks = {o: obs.mask(o) for o in self.objects}
        return self.vector(wrench, masks)

    # -- storage --------------------------------------------------------------------------------

    def files(self) -> dict[str, bytes]:
        """The recipe as files to save beside its model (``classifiers.storage.save``'s ``extra_files``)."""
        meta = {"format": "petricell-context-features/1", "kind": self.kind, "sensor": self.sensor,
                "objects": list(self.objects), "masks": self.masks, "box_min": self.box_min.tolist(), "box_max": self.box_max.tolist(),
                "names": self.names()}
        buf = io.BytesIO()
        np.savez_compressed(buf, **{o: m.astype(np.float32) for o, m in self.mean_masks.items()})
        return {META_FILE: (json.dumps(meta, indent=1) + "\n").encode(), MASKS_FILE: buf.getvalue()}

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> ContextFeatures:
        """The recipe saved in a model directory; :class:`ModelFormatError` (one line, naming the
        file) for anything that is not what :meth:`files` writes."""
        d = Path(directory)
        meta_path, masks_path = d / META_FILE, d / MASKS_FILE
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            if not isinstance(meta, dict) or meta.get("format") != "petricell-context-features/1":
                raise ModelFormatError(f"{meta_path}: not a context-features recipe")
            objects = tuple(str(o) for o in meta["objects"])
            recipe = cls(str(meta["kind"]), meta["box_min"], meta["box_max"], str(meta["sensor"]), objects,
                         masks=str(meta.get("masks", "camera")))
            if meta.get("names") != recipe.names():
                raise ModelFormatError(f"{meta_path}: feature names do not match kind {recipe.kind!r}")
        except ModelFormatError:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ModelFormatError(f"{meta_path}: not a context-features recipe ({type(exc).__name__})") from None
        if not recipe.uses_vision:
            return recipe
        if recipe.masks == "network":
            from classifiers.segmentation import MaskNet  # torch: only for a recipe that needs it

            recipe.net = MaskNet.load(d / NET_DIR)
        try:
            if masks_path.stat().st_size > MAX_MASKS_BYTES:
                raise ModelFormatError(f"{masks_path}: larger than {MAX_MASKS_BYTES} bytes")
            with np.load(masks_path, allow_pickle=False) as z:
                for o in objects:
                    m = np.asarray(z[o], dtype=np.float64)
                    if m.ndim != 2 or not np.isfinite(m).all() or m.min() < 0 or m.max() > 1:
                        raise ModelFormatError(f"{masks_path}: mean mask of {o!r} is not an image of values in [0, 1]")
                    recipe.mean_masks[o] = m
        except ModelFormatError:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ModelFormatError(f"{masks_path}: not the recipe's mean masks ({type(exc).__name__})") from None
        return recipe

    @staticmethod
    def present(directory: str | os.PathLike[str]) -> bool:
        """Whether a model directory carries a recipe."""
        return (Path(directory) / META_FILE).is_file()


def attach_recipe(model: Any, directory: str | os.PathLike[str]) -> Any:
    """``model`` (loaded from ``directory``) with the directory's recipe as ``model.context_recipe``
    when it has one; :class:`ModelFormatError` if the recipe's features are not the model's."""
    if ContextFeatures.present(directory):
        recipe = ContextFeatures.load(directory)
        if recipe.names() != list(model.input_spec.features):
            raise ModelFormatError(f"{Path(directory) / META_FILE}: its features are not the model's input features")
        model.context_recipe = recipe
    return model
