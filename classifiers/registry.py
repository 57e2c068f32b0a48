"""Named classifier types: ``classifiers.make("dnn", epochs=20)``.

Built-in types are imported only when first asked for (``dnn`` pulls in torch, which a
threshold guard should not pay for). Third-party packages add types through the entry-point
group ``petricell.classifiers``; an entry point's name is the type name and its object a
subclass of :class:`classifiers.base.GuardClassifier`::

    [project.entry-points."petricell.classifiers"]
    my_svm = "my_package.svm:SVMClassifier"
"""

from __future__ import annotations

import importlib
import inspect
from importlib.metadata import entry_points
from typing import Any

from classifiers.base import GuardClassifier
from classifiers.errors import ClassifierError, UnknownClassifierError

ENTRY_POINT_GROUP = "petricell.classifiers"

_BUILTIN: dict[str, str] = {
    "threshold": "classifiers.threshold:ThresholdClassifier",
    "dnn": "classifiers.dnn:DNNClassifier",
    "centering_dnn": "classifiers.dnn:CenteringDNNClassifier",
    "random_forest": "classifiers.trees:RandomForestClassifier",
    "decision_tree": "classifiers.trees:DecisionTreeClassifier",
    "knn": "classifiers.neighbors:KNeighborsClassifier",
    "mlp": "classifiers.mlp:MLPClassifier",
}

_registered: dict[str, type[GuardClassifier]] = {}
_entry_points: dict[str, Any] | None = None


def register(name: str, cls: type[GuardClassifier]) -> type[GuardClassifier]:
    """Register ``cls`` under ``name`` (sets ``cls.kind`` if unset); returns ``cls``."""
    if not (inspect.isclass(cls) and issubclass(cls, GuardClassifier)):
        raise ClassifierError(f"classifier {name!r}: {cls!r} is not a GuardClassifier subclass")
    if name in _BUILTIN or (name in _registered and _registered[name] is not cls):
        raise ClassifierError(f"classifier name {name!r} is already taken")
    if cls.kind and cls.kind != name:
        raise ClassifierError(f"classifier {name!r}: class {cls.__name__} declares kind {cls.kind!r}")
    cls.kind = name
    _registered[name] = cls
    return cls


def _discovered() -> dict[str, Any]:
    global _entry_points
    if _entry_points is None:
        _entry_points = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    return _entry_points


def refresh() -> None:
    """Forget discovered entry points (after installing a plugin in a running process)."""
    global _entry_points
    _entry_points = None
    for name in [n for n, c in _registered.items() if getattr(c, "_from_entry_point", False)]:
        del _registered[name]


def available() -> list[str]:
    """Names of every known type: built-in, registered, and from entry points."""
    return sorted({*_BUILTIN, *_registered, *_discovered()})


def get(name: str) -> type[GuardClassifier]:
    """The class registered as ``name``; :class:`UnknownClassifierError` if none."""
    if name in _BUILTIN:
        module, _, attr = _BUILTIN[name].partition(":")
        return getattr(importlib.import_module(module), attr)
    if name in _registered:
        return _registered[name]
    ep = _discovered().get(name)
    if ep is None:
        raise UnknownClassifierError(f"unknown classifier type {name!r} (known: {', '.join(available())})")
    try:
        cls = ep.load()
    except Exception as exc:
        raise ClassifierError(f"classifier {name!r} (entry point {ep.value}) failed to load: {exc}") from exc
    register(name, cls)
    cls._from_entry_point = True  # type: ignore[attr-defined]
    return cls


def make(name: str, **params: Any) -> GuardClassifier:
    """A new, unfitted classifier of type ``name`` with ``params``."""
    cls = get(name)
    valid = cls._get_param_names()
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ClassifierError(f"{name}: unknown parameter(s) {unknown}; parameters are {valid}")
    return cls(**params)
