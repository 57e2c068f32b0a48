"""What the controller needs to bind a classifier to a guard, and the checks it runs at load time.

A guard such as ``classify('dual_ft') == '+x'`` names a classifier instance (``dual_ft``, a
model directory the cell YAML points to) and compares its label with a constant. At load time
the controller calls :func:`check_binding` with the cell's sensors and the constants the net
compares against; at run time it calls ``predict_readings`` (or ``predict_one``) and treats a
:class:`~classifiers.errors.ClassifierInputError` as "guard false" plus a
``classifier.error`` event.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

from classifiers.errors import ClassifierError
from classifiers.spec import InputSpec


@runtime_checkable
class GuardModel(Protocol):
    """The minimal protocol a guard uses; every :class:`GuardClassifier` satisfies it."""

    @property
    def input_spec(self) -> InputSpec:
        """Features ``sensor.channel`` read, in column order."""
        ...

    @property
    def labels(self) -> list[Any]:
        """Labels it can return."""
        ...

    def predict_one(self, x: Any) -> tuple[Any, float]:
        """``(label, confidence)`` of one feature vector of shape ``input_spec.shape``."""
        ...

    def predict_readings(self, readings: Mapping[str, Mapping[str, float] | Sequence[float]]) -> tuple[Any, float]:
        """``(label, confidence)`` from ``{sensor: wrench}`` readings."""
        ...


def check_binding(
    model: GuardModel,
    *,
    sensors: Mapping[str, Iterable[str]] | Iterable[str],
    labels: Iterable[Any] = (),
    name: str = "classifier",
) -> None:
    """Raise :class:`ClassifierError` if ``model`` cannot serve the guards that use it.

    ``sensors``: the cell's sensors, either names (each assumed to give a full wrench) or a
    mapping ``sensor -> channels``. ``labels``: the constants the net compares the output with.
    """
    spec = model.input_spec
    if isinstance(sensors, Mapping):
        available = {s: set(ch) for s, ch in sensors.items()}
    else:
        from classifiers.spec import WRENCH_CHANNELS

        available = {s: set(WRENCH_CHANNELS) for s in sensors}
    for sensor in spec.sensors:
        if sensor not in available:
            raise ClassifierError(
                f"classifier {name!r} reads sensor {sensor!r}, which the cell does not have "
                f"(it has: {', '.join(sorted(available)) or 'none'})"
            )
        missing = [c for c in spec.channels(sensor) if c not in available[sensor]]
        if missing:
            raise ClassifierError(f"classifier {name!r} reads {sensor}.{missing[0]}, which sensor {sensor!r} does not give")
    known = list(model.labels)
    for label in labels:
        if label not in known:
            raise ClassifierError(f"a guard compares classifier {name!r} with {label!r}, which is not one of its labels {known}")
