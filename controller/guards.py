"""Classifiers as guards: the ``classify`` function nets call, bound per transition.

A net names a classifier instance in its guards and bindings (``classify('orient')``). The
function is registered as a *contextual* function of the net's environment: the engine hands it
the evaluation context, whose ``transition`` says which transition is asking, so the classifier
a transition uses can be swapped on its own, atomically between two firings (the ``swap``
command, or ``bindings:`` in the cell file). Inputs come from the sensors (the mean over the
classifier's window, taken once per snapshot) or from an argument: a feature vector, or
``{sensor: wrench}`` such as a skill's ``event.wrench``.

Every classifier is called at most once per snapshot for the same input; a classifier that
cannot classify (bad input, unknown sensor) makes the guard fail safe: the call raises, the
engine treats the guard as false and reports a fault, and a ``classifier.error`` is logged.

``context('pct')`` is the same for hierarchical classifiers (``pct``): it returns the failure
context, a label path with probabilities (``.path == 'x/x-/6'``, ``.level[1] == 'x'``,
``.prob[2]``, ``.proba['x/x-']``, ``.confidence``), or with ``level=k`` that level's label
(``context('pct', level=1) == 'x'``). Load-time checks compare every path, level and label a
guard uses with the model's hierarchy. A model saved with a feature recipe
(:mod:`classifiers.context_input`) also takes an ``observe`` skill's observation,
``context('pih_context', event.observation)``: the recipe turns its wrench and snapshot into the
contact point and mask features the model was trained on.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from classifiers import ClassifierError, GuardModel, check_binding
from petri.expr import syntax_tree
from petri.model import Net
from skills.readings import Readings

FUNCTION = "classify"
#: the hierarchical context function (``pct`` models): see module doc
CONTEXT = "context"
#: what ``context(...)`` results offer a net
CONTEXT_FIELDS = ("path", "level", "prob", "proba", "depth", "confidence")


@dataclass(frozen=True)
class ClassifyCall:
    """One ``classify('name', ...)`` in a transition, with the labels it is compared with."""

    transition: str
    classifier: str
    labels: tuple[Any, ...]
    where: str  # "guard" or "set.<field>"
    function: str = FUNCTION
    #: context calls: what the expression reads of the result and compares it with,
    #: ``(field, key, constants)``: ``("path", None, ("x/x-/6",))``, ``("level", 1, ("x",))``
    uses: tuple[tuple[str, Any, tuple[Any, ...]], ...] = ()
    #: whether the call passes its input (then the model's sensors need not be the cell's)
    has_data: bool = False


def _calls(source: str, function: str = FUNCTION) -> Iterable[tuple[ast.Call, ast.Constant]]:
    tree = syntax_tree(source)
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == function
                and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            yield node, node.args[0]


def _compared_labels(source: str, call: ast.Call) -> tuple[Any, ...]:
    """Constants a call's result is compared with (``==``, ``!=``, ``in [...]``)."""
    tree = syntax_tree(source)
    target = ast.dump(call)
    found: list[Any] = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Compare):
            continue
        sides = [node.left, *node.comparators]
        dumps = [ast.dump(s) for s in sides]
        if target not in dumps:
            continue
        for side, op in zip(sides[1:], node.ops, strict=True):
            if isinstance(op, ast.In | ast.NotIn) and isinstance(side, ast.List | ast.Tuple | ast.Set):
                found += [e.value for e in side.elts if isinstance(e, ast.Constant)]
        for side in sides:
            if isinstance(side, ast.Constant):
                found.append(side.value)
    return tuple(found)


def _constants(node: ast.Compare, side: int) -> tuple[Any, ...]:
    """The constants ``node``'s side ``side`` is compared with (``==``, ``!=``, ``in [...]``)."""
    sides = [node.left, *node.comparators]
    found: list[Any] = []
    for i, other in enumerate(sides):
        if i == side:
            continue
        op = node.ops[max(i, side) - 1] if abs(i - side) == 1 else None
        if isinstance(other, ast.Constant):
            found.append(other.value)
        elif isinstance(op, ast.In | ast.NotIn) and isinstance(other, ast.List | ast.Tuple | ast.Set):
            found += [e.value for e in other.elts if isinstance(e, ast.Constant)]
    return tuple(found)


def _context_uses(source: str, call: ast.Call) -> tuple[tuple[str, Any, tuple[Any, ...]], ...]:
    """What an expression reads of a ``context(...)`` result: ``(field, key, compared)``.

    ``field`` is an attribute (``path``, ``level``, ...), ``key`` the constant index of
    ``.level[k]``/``.prob[k]``/``.proba['a/b']`` (else ``None``); ``context(n, level=k)``
    reads ``("level", k)`` and ``context(n)`` compared as a whole reads ``("", None)``.
    """
    tree = syntax_tree(source)
    target = ast.dump(call)
    level = next((kw.value for kw in call.keywords if kw.arg == "level"), None)
    reads: dict[str, tuple[str, Any]] = {
        target: ("level", level.value if isinstance(level, ast.Constant) else "?") if level is not None else ("", None)
    }
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and ast.dump(node.value) == target:
            reads.setdefault(ast.dump(node), (node.attr, None))
        elif (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute)
              and ast.dump(node.value.value) == target):
            key = node.slice.value if isinstance(node.slice, ast.Constant) else "?"
            reads[ast.dump(node)] = (node.value.attr, key)
            reads.pop(ast.dump(node.value), None)
    found: dict[tuple[str, Any], list[Any]] = {}
    for d, (attr, key) in reads.items():
        if d != target or level is not None:
            found.setdefault((attr, key), [])
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            for i, side in enumerate([node.left, *node.comparators]):
                read = reads.get(ast.dump(side))
                if read is not None:
                    found.setdefault(read, []).extend(_constants(node, i))
    return tuple((attr, key, tuple(cs)) for (attr, key), cs in found.items())


def context_problems(model: Any, name: str, uses: Iterable[tuple[str, Any, tuple[Any, ...]]]) -> list[str]:
    """Problems of a ``context(name)`` call's uses against ``model``'s class hierarchy."""
    hierarchy = getattr(model, "class_hierarchy", None)
    if hierarchy is None:
        return [f"context({name!r}): classifier {name!r} is not hierarchical (a pct model is)"]
    out = []
    levels = range(1, hierarchy.max_depth + 1)
    for attr, key, constants in uses:
        if attr == "":
            if constants:
                out.append(f"context({name!r}) is compared with {constants[0]!r}: compare its .path or .level[k]")
            continue
        if attr not in CONTEXT_FIELDS:
            out.append(f"context({name!r}) has no field {attr!r} (fields: {', '.join(CONTEXT_FIELDS)})")
            continue
        if attr in ("level", "prob") and key is not None and key not in levels:
            out.append(f"context({name!r}).{attr}[{key!r}]: the hierarchy has levels 1..{hierarchy.max_depth}")
            continue
        if attr == "proba" and key is not None and key not in hierarchy.index:
            out.append(f"context({name!r}).proba[{key!r}]: not a class of its hierarchy")
        known = (set(hierarchy.nodes) if attr == "path"
                 else hierarchy.level_names.get(key, set()) if attr == "level" and key is not None else None)
        if known is None:
            continue
        for c in constants:
            if c is not None and c not in known:
                where = "class path" if attr == "path" else f"level-{key} label"
                sample = sorted(known)[:6]
                out.append(f"a guard compares context({name!r}).{attr}{'' if key is None else f'[{key}]'} "
                           f"with {c!r}, which is not a {where} of its hierarchy (e.g. {', '.join(map(repr, sample))})")
    return out


def scan(net: Net) -> list[ClassifyCall]:
    """Every ``classify`` and ``context`` call in ``net`` and its subnets, with compared labels."""
    out: list[ClassifyCall] = []
    for n in _all_nets(net):
        for t in n.transitions.values():
            sources = ([("guard", t.guard)] if t.guard else []) + [(f"set.{k}", v) for k, v in t.bindings.items()]
            for where, src in sources:
                try:
                    calls = list(_calls(src))
                    contexts = list(_calls(src, CONTEXT))
                except SyntaxError:
                    continue  # petri's validation reports it
                out += [ClassifyCall(t.id, c.value, _compared_labels(src, call), where) for call, c in calls]
                out += [ClassifyCall(t.id, c.value, (), where, CONTEXT, _context_uses(src, call),
                                     len(call.args) > 1 or any(kw.arg == "data" for kw in call.keywords))
                        for call, c in contexts]
    return out


def _all_nets(net: Net) -> list[Net]:
    seen: dict[int, Net] = {}
    stack = [net]
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen[id(n)] = n
        stack += list(n.subnets.values())
    return list(seen.values())


class GuardBank:
    """The cell's classifier instances and which transition uses which.

    ``inputs`` maps, per classifier, its sensor names to the cell's; ``windows`` the seconds
    of sensor history a call averages. ``on_decision(transition, classifier, label, conf)``
    and ``on_error(transition, classifier, message)`` report every call.
    """

    def __init__(
        self,
        models: Mapping[str, GuardModel],
        readings: Readings,
        *,
        inputs: Mapping[str, Mapping[str, str]] | None = None,
        windows: Mapping[str, float] | None = None,
        bindings: Mapping[str, str] | None = None,
        on_decision: Callable[[str, str, Any, float], None] | None = None,
        on_error: Callable[[str, str, str], None] | None = None,
    ) -> None:
        self.models = dict(models)
        self.readings = readings
        self.inputs = {k: dict(v) for k, v in (inputs or {}).items()}
        self.windows = dict(windows or {})
        self.bindings: dict[str, str] = dict(bindings or {})
        self._on_decision = on_decision
        self._on_error = on_error
        self._memo: dict[tuple[str, Any], Any] = {}
        self.calls: dict[str, list[ClassifyCall]] = {}

    # -- load-time checks --------------------------------------------------------------------

    def check(self, calls: Iterable[ClassifyCall], sensors: Iterable[str]) -> list[str]:
        """Problems with ``calls`` against the models: unknown names, unknown labels, missing
        sensors. Also remembers the calls, which :meth:`swap` checks against."""
        problems = []
        sensors = list(sensors)
        by_transition: dict[str, list[ClassifyCall]] = {}
        for c in calls:
            by_transition.setdefault(c.transition, []).append(c)
        self.calls = by_transition
        for tid, cs in by_transition.items():
            for c in cs:
                name = self.bindings.get(tid, c.classifier)
                problem = self._check_one(name, c, sensors)
                if problem:
                    problems.append(f"transition {tid}: {problem}")
        return problems

    def _check_one(self, name: str, call: ClassifyCall, sensors: list[str]) -> str | None:
        model = self.models.get(name)
        if model is None:
            return f"{call.where} calls classifier {name!r}, which the cell does not define"
        if call.function == CONTEXT:
            problems = context_problems(model, name, call.uses)
            if problems:
                return problems[0]
            if call.has_data:
                return None  # the net passes the features: the model's sensors are not the cell's
        mapping = self.inputs.get(name, {})
        cell_sensors = {model_sensor: mapping.get(model_sensor, model_sensor) for model_sensor in model.input_spec.sensors}
        missing = [f"{m} (cell sensor {c})" for m, c in cell_sensors.items() if c not in sensors]
        if missing:
            return f"classifier {name!r} reads {', '.join(missing)}, which the cell does not have"
        try:
            check_binding(model, sensors=list(cell_sensors), labels=call.labels, name=name)
        except ClassifierError as exc:
            return str(exc)
        return None

    def swap(self, transition: str, classifier: str, sensors: Iterable[str]) -> None:
        """Bind ``classifier`` to ``transition``'s calls; raise ``ValueError`` (changing
        nothing) if the transition calls no classifier or ``classifier`` cannot serve it."""
        calls = self.calls.get(transition)
        if not calls:
            raise ValueError(f"transition {transition!r} calls no classifier")
        sensors = list(sensors)
        for c in calls:
            problem = self._check_one(classifier, c, sensors)
            if problem:
                raise ValueError(problem)
            if not c.labels and (c.function == FUNCTION or c.where != "guard"):
                # the answer flows into token data: the net handles what the current classifier
                # answers, so the new one may answer only those labels
                current = self.models.get(self.bindings.get(transition, c.classifier))
                new = self.models[classifier]
                if current is not None:
                    extra = [v for v in new.labels if v not in list(current.labels)]
                    if extra:
                        raise ValueError(
                            f"classifier {classifier!r} can answer {extra[:3]}, which "
                            f"{c.where} of {transition} never received from "
                            f"{self.bindings.get(transition, c.classifier)!r} (labels {list(current.labels)[:8]})")
        self.bindings[transition] = classifier

    def bound(self, transition: str, default: str) -> str:
        return self.bindings.get(transition, default)

    # -- run time ---------------------------------------------------------------------------

    def new_snapshot(self) -> None:
        """Forget cached answers: the sensors moved on."""
        if self._memo:
            self._memo.clear()

    def classify(self, ctx: Any, default: str, data: Any = None) -> Any:
        """The ``classify`` function of the nets (see module doc), called by the engine with
        its evaluation context ``ctx`` first; returns the label."""
        transition = getattr(ctx, "transition", None) or ""
        name = self.bindings.get(transition, default)
        model = self.models.get(name)
        if model is None:
            self._error(transition, name, f"no classifier {name!r}")
            raise KeyError(f"no classifier {name!r}")
        try:
            x, key = self._input(name, model, data)
            hit = self._memo.get((name, key))
            if hit is None:
                hit = model.predict_one(x)
                self._memo[(name, key)] = hit
        except (ClassifierError, ValueError, KeyError, TypeError) as exc:
            self._error(transition, name, str(exc))
            raise
        label, confidence = hit
        if self._on_decision is not None:
            self._on_decision(transition, name, label, confidence)
        return label

    def context(self, ctx: Any, default: str, data: Any = None, level: int | None = None) -> Any:
        """The ``context`` function of the nets (see module doc): the label path of hierarchical
        classifier ``default`` (or the one bound to the asking transition) with its
        probabilities, or with ``level`` that level's label; fails safe like :meth:`classify`."""
        transition = getattr(ctx, "transition", None) or ""
        name = self.bindings.get(transition, default)
        model = self.models.get(name)
        if model is None:
            self._error(transition, name, f"no classifier {name!r}")
            raise KeyError(f"no classifier {name!r}")
        try:
            context_one = getattr(model, "context_one", None)
            if context_one is None:
                raise TypeError(f"classifier {name!r} is not hierarchical (a pct model is)")
            x, key = self._input(name, model, data)
            hit = self._memo.get((f"{CONTEXT}:{name}", key))
            if hit is None:
                hit = context_one(x)
                self._memo[(f"{CONTEXT}:{name}", key)] = hit
            answer = hit if level is None else hit.level[level]
        except IndexError as exc:
            self._error(transition, name, str(exc))
            raise ValueError(str(exc)) from None
        except (ClassifierError, ValueError, KeyError, TypeError) as exc:
            self._error(transition, name, str(exc))
            raise
        if self._on_decision is not None:
            self._on_decision(transition, name, hit.path, hit.confidence)
        return answer

    def _input(self, name: str, model: GuardModel, data: Any) -> tuple[np.ndarray, Any]:
        spec = model.input_spec
        mapping = self.inputs.get(name, {})
        recipe = getattr(model, "context_recipe", None)
        if recipe is not None and hasattr(data, "rgb") and hasattr(data, "wrench"):
            # an observe skill's snapshot + wrenches: the model's own feature recipe (seed 000);
            # its vector (a mask network's pass: ~0.1 s) is computed once per snapshot, however
            # many guards ask
            key = ("observation", id(data))
            vec = self._memo.get((f"features:{name}", key))
            if vec is None:
                vec = recipe.from_observation(data)
                self._memo[(f"features:{name}", key)] = vec
            return vec, key
        if data is None:
            window = self.windows.get(name, 0.1)
            readings = {s: self.readings.mean(mapping.get(s, s), window) for s in spec.sensors}
            x = spec.assemble(readings)
            return x, ("sensors",)
        if isinstance(data, Mapping):
            readings = {s: data[mapping.get(s, s)] for s in spec.sensors if mapping.get(s, s) in data}
            x = spec.assemble(readings)
        else:
            x = np.asarray(data, dtype=np.float64)
        return x, tuple(np.round(x, 12).tolist())

    def _error(self, transition: str, name: str, message: str) -> None:
        if self._on_error is not None:
            self._on_error(transition, name, message)
