"""Named classifier types: ``classifiers.create("dnn", epochs=20)``.

:data:`CLASSIFIERS` is a :class:`petri.registry.Registry` (the same class, and so the same
verbs, as :data:`skills.registry.SKILLS`). Built-in types are imported only when first asked
for (``dnn`` pulls in torch, which a threshold guard should not pay for). Third-party packages
add types through the entry-point group ``petricell.classifiers``; an entry point's name is the
type name and its object a subclass of :class:`classifiers.base.GuardClassifier`::

    [project.entry-points."petricell.classifiers"]
    my_svm = "my_package.svm:SVMClassifier"

:func:`schema` gives the JSON Schema of every type's constructor parameters.
"""

from __future__ import annotations

import inspect
import typing
from typing import Any

from classifiers.base import GuardClassifier
from classifiers.errors import ClassifierError, UnknownClassifierError
from petri.registry import Registry

BUILTIN: dict[str, str] = {
    "threshold": "classifiers.threshold:ThresholdClassifier",
    "dnn": "classifiers.dnn:DNNClassifier",
    "centering_dnn": "classifiers.dnn:CenteringDNNClassifier",
    "random_forest": "classifiers.trees:RandomForestClassifier",
    "decision_tree": "classifiers.trees:DecisionTreeClassifier",
    "knn": "classifiers.neighbors:KNeighborsClassifier",
    "mlp": "classifiers.mlp:MLPClassifier",
    "pct": "classifiers.pct:PCTClassifier",
}


def _describe(cls: type[GuardClassifier]) -> dict[str, Any]:
    """JSON Schema of ``cls``'s constructor parameters (from its signature and type hints)."""
    from pydantic import ConfigDict, create_model  # only the schema needs pydantic

    hints = typing.get_type_hints(cls.__init__)
    fields: dict[str, Any] = {}
    for p in inspect.signature(cls).parameters.values():
        if p.kind in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD):
            continue
        default = ... if p.default is inspect.Parameter.empty else p.default
        fields[p.name] = (hints.get(p.name, Any), default)
    model = create_model(cls.__name__, __config__=ConfigDict(extra="forbid"), **fields)
    doc = (cls.__doc__ or "").strip()
    return {"description": doc.splitlines()[0] if doc else "", **model.model_json_schema()}


#: Every classifier type, by ``kind``.
CLASSIFIERS: Registry[GuardClassifier] = Registry(
    "classifier", GuardClassifier, group="petricell.classifiers", builtins=BUILTIN,
    error=ClassifierError, unknown=UnknownClassifierError, duplicate=ClassifierError,
    describe=_describe,
)

# The registry's verbs, as the package's functions.
register = CLASSIFIERS.register
get = CLASSIFIERS.get
names = CLASSIFIERS.names
create = CLASSIFIERS.create
schema = CLASSIFIERS.schema
refresh = CLASSIFIERS.refresh
