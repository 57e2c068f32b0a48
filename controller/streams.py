"""Sequence models as streaming guards: the ``state`` function nets call.

A cell binds a sequence model (``classifiers.SEQUENCES``: ``hmm_sax``, ``cnn_lstm``,
``window_rf``) under an instance name; the runtime feeds it every F/T sample of the sensor it
reads, as the samples arrive (:meth:`StreamBank.on_wrench`, called after the readings take the
batch), and a guard asks for the current state::

    state('contact') == 'chamfer'

``state`` answers the streamer's label after the newest sample (causal: the model never looks
ahead). A model reads one sensor (its input spec's channels of that sensor's wrench); a cell
sensor of another name is mapped with the classifier instance's ``inputs``. At load time
:meth:`StreamBank.check` refuses a net that asks for a stream the cell lacks, or compares a
stream with a label its model can never return.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from classifiers import ClassifierInputError, SequenceModel, Streamer
from classifiers.spec import WRENCH_CHANNELS
from petri.expr import syntax_tree
from petri.model import Net

FUNCTION = "state"


@dataclass(frozen=True)
class StateCall:
    """One ``state('name')`` in a transition, with the labels it is compared with."""

    transition: str
    stream: str
    labels: tuple[Any, ...]


def scan_states(net: Net) -> list[StateCall]:
    """Every ``state('name')`` call in ``net`` and its subnets."""
    out: list[StateCall] = []
    stack, seen = [net], set()
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        stack += list(n.subnets.values())
        for t in n.transitions.values():
            for src in ([t.guard] if t.guard else []) + list(t.bindings.values()):
                try:
                    tree = syntax_tree(src)
                except SyntaxError:
                    continue  # petri's validation reports it
                out += _calls(t.id, tree)
    return out


def _calls(transition: str, tree: ast.AST) -> list[StateCall]:
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Compare):
            continue
        sides = [node.left, *node.comparators]
        for s in sides:
            if (isinstance(s, ast.Call) and isinstance(s.func, ast.Name) and s.func.id == FUNCTION and s.args
                    and isinstance(s.args[0], ast.Constant) and isinstance(s.args[0].value, str)):
                labels = [c.value for c in sides if isinstance(c, ast.Constant)]
                for c in sides:
                    if isinstance(c, ast.List | ast.Tuple | ast.Set):
                        labels += [e.value for e in c.elts if isinstance(e, ast.Constant)]
                found.append(StateCall(transition, s.args[0].value, tuple(labels)))
    for node in ast.walk(tree):  # calls not compared with anything: no labels to check
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == FUNCTION
                and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
                and not any(c.stream == node.args[0].value for c in found)):
            found.append(StateCall(transition, node.args[0].value, ()))
    return found


class _Bound:
    """One streaming model: its streamer, the cell sensor it reads and which wrench columns."""

    def __init__(self, name: str, model: SequenceModel, inputs: Mapping[str, str], rate_hz: float | None) -> None:
        spec = model.input_spec
        if len(spec.sensors) != 1:
            raise ValueError(f"stream {name!r}: a streaming model reads one sensor, this one reads "
                             f"{list(spec.sensors)}")
        own = spec.sensors[0]
        bad = [c for c in spec.channels(own) if c not in WRENCH_CHANNELS]
        if bad:
            raise ValueError(f"stream {name!r}: the model reads channels {bad} of {own!r}, not F/T channels")
        self.name = name
        self.model = model
        self.sensor = inputs.get(own, own)
        self.columns = np.array([WRENCH_CHANNELS.index(c) for c in spec.channels(own)], dtype=np.intp)
        self.rate_hz = rate_hz
        self.streamer: Streamer = model.streamer(sample_rate_hz=rate_hz)

    def reset(self) -> None:
        self.streamer = self.model.streamer(sample_rate_hz=self.rate_hz)


class StreamBank:
    """The cell's streaming models (see the module doc).

    ``inputs`` maps, per instance, the model's sensor name to the cell's; ``rate_hz`` the F/T
    rate the samples come at (default: each model's ``sample_rate_hz``). ``on_change(name,
    label, confidence)`` reports each change of a stream's state.
    """

    def __init__(
        self,
        models: Mapping[str, SequenceModel],
        *,
        inputs: Mapping[str, Mapping[str, str]] | None = None,
        rate_hz: float | None = None,
        on_change: Callable[[str, Any, float], None] | None = None,
    ) -> None:
        inputs = inputs or {}
        self.models = dict(models)
        self.bound = {n: _Bound(n, m, inputs.get(n, {}), rate_hz) for n, m in self.models.items()}
        self._by_sensor: dict[str, list[_Bound]] = {}
        for b in self.bound.values():
            self._by_sensor.setdefault(b.sensor, []).append(b)
        self._on_change = on_change
        self._last: dict[str, Any] = {}
        self.samples = 0  #: samples fed to streamers, over all streams
        self.rejected = 0  #: samples refused (not finite)

    def check(self, calls: Iterable[StateCall], sensors: Iterable[str]) -> list[str]:
        """Problems of the nets' ``state`` calls against the bound models."""
        sensors = list(sensors)
        problems = [f"stream {b.name!r} reads sensor {b.sensor!r}, which the cell does not have"
                    for b in self.bound.values() if b.sensor not in sensors]
        for c in calls:
            b = self.bound.get(c.stream)
            if b is None:
                problems.append(f"transition {c.transition}: calls state({c.stream!r}), which the cell does not stream")
                continue
            unknown = [v for v in c.labels if v not in b.model.labels]
            if unknown:
                problems.append(f"transition {c.transition}: compares state({c.stream!r}) with {unknown}, which "
                                f"the model never answers (labels {b.model.labels})")
        return problems

    def reset(self) -> None:
        """Fresh streamers (a new cycle: the course starts again)."""
        for b in self.bound.values():
            b.reset()
        self._last.clear()

    def on_wrench(self, sensor: str, wrench: np.ndarray) -> None:
        """An F/T batch ``(n, 6)`` of ``sensor``: every sample goes to the streams reading it."""
        for b in self._by_sensor.get(sensor, ()):
            try:
                label, conf = b.streamer.extend(wrench[:, b.columns])
            except ClassifierInputError:
                self.rejected += len(wrench)  # NaN/inf: the state stays (safety trips on it)
                continue
            self.samples += len(wrench)
            if self._on_change is not None and self._last.get(b.name, self) != label:
                self._last[b.name] = label
                self._on_change(b.name, label, conf)

    def state(self, name: str) -> Any:
        """The ``state`` function of the nets: the current label of stream ``name``."""
        b = self.bound.get(name)
        if b is None:
            raise KeyError(f"no stream {name!r}")
        return b.streamer.state[0]

    def confidence(self, name: str) -> float:
        """The current state's confidence of stream ``name``."""
        return self.bound[name].streamer.state[1]
