"""Saving and loading classifiers as a model directory, without pickle.

A model directory holds two files (and optionally a third)::

    model.json      type, versions, parameters, input spec, labels, feature scaling,
                    the weights' file name, sha256 and array shapes/dtypes
    weights.npz     the arrays of the model (numpy .npz, loaded with allow_pickle=False)
    validation.npz  a few held-out rows ``X``, ``y`` (``cell train`` writes it)

:func:`load` checks everything before it returns a model: the JSON parses (bounded in size and
depth) and has every key with the right type, the type is registered, the weights file's sha256
matches, every array has the declared and the expected shape and is finite, and the model does
not answer all its validation rows alike. Every file is read as untrusted
(:mod:`classifiers.safeload`). Any failure is one :class:`ModelFormatError` naming the file and
the key.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from classifiers import registry, safeload
from classifiers.base import GuardClassifier
from classifiers.errors import ClassifierError, ModelFormatError
from classifiers.modeldir import replace_directory
from classifiers.spec import InputSpec
from petri import limits

MODEL_FORMAT = "petricell.classifier"
FORMAT_VERSION = 1
MODEL_FILE = "model.json"
WEIGHTS_FILE = "weights.npz"


def _jsonable(value: Any, key: str) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if not np.isfinite(value):
            raise ClassifierError(f"parameter {key}={value} cannot be saved (not finite)")
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v, key) for v in value]
    raise ClassifierError(f"parameter {key}={value!r} cannot be saved in model.json")


def _label_json(label: Any) -> Any:
    return label.item() if isinstance(label, np.generic) else label


def describe(model: GuardClassifier) -> dict[str, Any]:
    """The ``model.json`` content of a fitted model (without the weights' hash)."""
    if not hasattr(model, "classes_"):
        raise ClassifierError(f"{type(model).__name__} is not fitted: nothing to save")
    if not model.kind:
        raise ClassifierError(f"{type(model).__name__} has no registered type name")
    params = {k: _jsonable(v, k) for k, v in model.get_params(deep=False).items()}
    spec = model.input_spec_.to_json()
    names = getattr(model, "feature_names_in_", None)
    if names is not None:
        spec["feature_names_in"] = [str(n) for n in names]
    labels = [_label_json(c) for c in model.classes_]
    for label in labels:
        if not isinstance(label, str | int | float | bool):
            raise ClassifierError(f"label {label!r} cannot be saved in model.json")
    return {
        "format": MODEL_FORMAT,
        "format_version": FORMAT_VERSION,
        "type": model.kind,
        "type_version": model.type_version,
        "params": params,
        "input": spec,
        "labels": labels,
        "scaling": model._scaling(),
    }


def save(
    model: GuardClassifier, directory: str | os.PathLike[str], extra_files: Mapping[str, bytes] | None = None
) -> Path:
    """Write ``model`` to ``directory`` (created, or replaced if it holds a model); returns it.

    The new directory is built beside the target and renamed into place, so a reader never
    sees a half-written model and a crash leaves the previous one intact. ``extra_files``
    (plain names -> content, e.g. reports and plots) go into the same directory, atomically
    with the model.
    """
    extra_files = dict(extra_files or {})
    for name in extra_files:
        if Path(name).name != name or name in (MODEL_FILE, WEIGHTS_FILE, "", ".", ".."):
            raise ClassifierError(f"extra file name {name!r} is not a plain file name other than the model's")
    target = Path(directory)
    if target.exists() and (not target.is_dir() or (any(target.iterdir()) and not (target / MODEL_FILE).exists())):
        raise ClassifierError(f"{target}: exists and is not a model directory; not replacing it")
    meta = describe(model)
    arrays = {k: np.ascontiguousarray(v) for k, v in model._weights().items()}
    for name, a in arrays.items():
        if a.dtype == object:
            raise ClassifierError(f"weights array {name!r} has dtype object; cannot save without pickle")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    blob = buffer.getvalue()
    meta["weights"] = {
        "file": WEIGHTS_FILE,
        "sha256": hashlib.sha256(blob).hexdigest(),
        "arrays": {k: {"shape": list(a.shape), "dtype": a.dtype.str} for k, a in arrays.items()},
    }
    files = {WEIGHTS_FILE: blob, MODEL_FILE: (json.dumps(meta, indent=2) + "\n").encode(), **extra_files}
    return replace_directory(target, files)


def read_meta(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse and check ``model.json`` of ``directory`` (not the weights)."""
    path = Path(directory) / MODEL_FILE
    # bounded, regular files only, located depth and syntax errors (classifiers.safeload)
    meta = safeload.read_model_json(Path(directory), ModelFormatError, MODEL_FILE)
    if not isinstance(meta, dict):
        raise ModelFormatError(f"{path}: top level must be an object")
    if not safeload.finite_numbers(meta):
        raise ModelFormatError(f"{path}: holds NaN or Infinity: every number of a model must be finite")

    need = safeload.key_reader(meta, path, ModelFormatError)

    if need("format", str) != MODEL_FORMAT:
        raise ModelFormatError(f"{path}: key 'format' is {meta['format']!r}, expected {MODEL_FORMAT!r}")
    if need("format_version", int) != FORMAT_VERSION:
        raise ModelFormatError(
            f"{path}: key 'format_version' is {meta['format_version']}, this petricell reads {FORMAT_VERSION}"
        )
    need("type", str)
    need("type_version", int)
    need("params", dict)
    spec = need("input", dict)
    shape = need("shape", list, spec, "input.")
    features = need("features", list, spec, "input.")
    if len(shape) != 1 or not isinstance(shape[0], int) or shape[0] < 1 or len(features) != shape[0]:
        raise ModelFormatError(f"{path}: key 'input': shape {shape} does not match {len(features)} features")
    labels = need("labels", list)
    if len(labels) < 2 or len({json.dumps(v) for v in labels}) != len(labels):
        raise ModelFormatError(f"{path}: key 'labels' must list at least 2 distinct labels")
    if len({type(v) for v in labels}) != 1 or not isinstance(labels[0], str | int | float | bool):
        raise ModelFormatError(f"{path}: key 'labels' must be all strings or all numbers")
    if meta.get("scaling") is not None and not isinstance(meta["scaling"], dict):
        raise ModelFormatError(f"{path}: key 'scaling' must be an object or null")
    weights = need("weights", dict)
    file = need("file", str, weights, "weights.")
    if Path(file).name != file or file in ("", ".", ".."):
        raise ModelFormatError(f"{path}: key 'weights.file' must be a plain file name, got {file!r}")
    sha = need("sha256", str, weights, "weights.")
    if len(sha) != 64:
        raise ModelFormatError(f"{path}: key 'weights.sha256' is not a sha256 hex digest")
    need("arrays", dict, weights, "weights.")
    return meta


def load(directory: str | os.PathLike[str]) -> GuardClassifier:
    """Load a model saved by :func:`save`; raises :class:`ModelFormatError` on any defect."""
    directory = Path(directory)
    meta = read_meta(directory)
    meta_path = directory / MODEL_FILE
    try:
        cls = registry.CLASSIFIERS.get(meta["type"])
    except ClassifierError as exc:
        raise ModelFormatError(f"{meta_path}: key 'type': {exc}") from None
    if meta["type_version"] != cls.type_version:
        raise ModelFormatError(
            f"{meta_path}: key 'type_version' is {meta['type_version']}, "
            f"{meta['type']} here reads version {cls.type_version}"
        )
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["params"].items()}
    unknown = sorted(set(params) - set(cls._get_param_names()))
    if unknown:
        raise ModelFormatError(f"{meta_path}: key 'params': unknown parameter(s) {unknown} for {meta['type']}")
    model = cls(**params)
    try:
        spec = InputSpec(tuple(meta["input"]["features"]))
    except (TypeError, ValueError) as exc:
        raise ModelFormatError(f"{meta_path}: key 'input.features': {exc}") from None
    model.n_features_in_ = spec.width
    model.input_spec_ = spec
    names = meta["input"].get("feature_names_in")
    if names is not None:
        if not isinstance(names, list) or len(names) != spec.width:
            raise ModelFormatError(f"{meta_path}: key 'input.feature_names_in' must list {spec.width} names")
        model.feature_names_in_ = np.asarray(names, dtype=object)
    model.classes_ = np.asarray(meta["labels"])

    arrays = _read_weights(directory, meta, getattr(cls, "infinite_ok", ()))
    try:
        model._set_scaling(meta.get("scaling"))
    except ModelFormatError as exc:
        raise ModelFormatError(f"{meta_path}: {exc}") from None
    try:
        model._set_weights(arrays)
    except ModelFormatError as exc:
        raise ModelFormatError(f"{directory / meta['weights']['file']}: {exc}") from None
    model._bind()
    safeload.check_not_constant(model, directory, ModelFormatError)
    return model


def _read_weights(
    directory: Path, meta: Mapping[str, Any], infinite_ok: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    spec = meta["weights"]
    path = directory / spec["file"]
    max_bytes = limits.limit("WEIGHTS_BYTES")
    try:
        blob = safeload.read_blob(path, max_bytes, ModelFormatError, "the weights file")
    except FileNotFoundError:
        raise ModelFormatError(f"{path}: weights file missing") from None
    digest = hashlib.sha256(blob).hexdigest()
    if digest != spec["sha256"]:
        raise ModelFormatError(
            f"{path}: sha256 {digest[:12]}... does not match model.json ({spec['sha256'][:12]}...): "
            "corrupted or replaced weights"
        )
    # every array's header checked before it is allocated, no pickle
    arrays = safeload.read_npz(blob, path, max_bytes, ModelFormatError)
    safeload.check_finite(arrays, path, ModelFormatError, infinite_ok)
    declared = spec["arrays"]
    if set(declared) != set(arrays):
        raise ModelFormatError(
            f"{path}: holds arrays {sorted(arrays)}, model.json declares {sorted(declared)}"
        )
    for name, a in arrays.items():
        d = declared[name]
        if not isinstance(d, dict) or list(a.shape) != d.get("shape") or a.dtype.str != d.get("dtype"):
            raise ModelFormatError(
                f"{path}: array {name!r} is {a.dtype.str}{list(a.shape)}, model.json declares {d}"
            )
    return arrays
