"""What a classifier reads: named features ``sensor.channel`` in a fixed order.

A classifier's :class:`InputSpec` is fixed at fit time. The controller checks a guard against it
when a net is loaded (do the sensors exist in the cell?) and builds the input vector from sensor
readings with :meth:`InputSpec.assemble`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from classifiers.errors import ClassifierInputError

#: The channels of one force/torque sensor, in the order of seed 002 eq. 8.
WRENCH_CHANNELS: tuple[str, ...] = ("fx", "fy", "fz", "mx", "my", "mz")
#: The two sensors of the cell: the F/T sensor at the wrist (peg side) and under the fixture.
DEFAULT_SENSORS: tuple[str, ...] = ("wrist", "fixture")

_UNITS = {"fx": "N", "fy": "N", "fz": "N", "mx": "Nm", "my": "Nm", "mz": "Nm"}


def wrench_features(*sensors: str) -> tuple[str, ...]:
    """Feature names of full wrenches: ``wrench_features("wrist")`` is ``wrist.fx .. wrist.mz``."""
    return tuple(f"{s}.{c}" for s in sensors for c in WRENCH_CHANNELS)


def default_features(width: int) -> tuple[str, ...]:
    """Names given to ``width`` unnamed columns.

    6 -> the wrist wrench, 12 -> the dual F/T vector of eq. 8 (wrist then fixture); any other
    width -> ``input.x0 .. input.x{width-1}`` (a generic vector from one pseudo-sensor ``input``).
    """
    if width == len(WRENCH_CHANNELS):
        return wrench_features(DEFAULT_SENSORS[0])
    if width == 2 * len(WRENCH_CHANNELS):
        return wrench_features(*DEFAULT_SENSORS)
    return tuple(f"input.x{i}" for i in range(width))


def split_feature(name: str) -> tuple[str, str]:
    """``"wrist.fx"`` -> ``("wrist", "fx")``; raises ``ValueError`` for a name without one dot."""
    sensor, dot, channel = name.partition(".")
    if not dot or not sensor or not channel or "." in channel:
        raise ValueError(f"feature name {name!r} is not 'sensor.channel'")
    return sensor, channel


def feature_unit(name: str) -> str | None:
    """The unit of a feature, ``N``/``Nm`` for wrench channels, else ``None``."""
    return _UNITS.get(split_feature(name)[1])


@dataclass(frozen=True)
class InputSpec:
    """The features a classifier reads, in column order, each ``sensor.channel``."""

    features: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.features:
            raise ValueError("an input spec needs at least one feature")
        for name in self.features:
            split_feature(name)
        if len(set(self.features)) != len(self.features):
            raise ValueError(f"duplicate feature names in {list(self.features)}")

    @property
    def width(self) -> int:
        """Number of features (the ``n_features_in_`` of the classifier)."""
        return len(self.features)

    @property
    def shape(self) -> tuple[int]:
        """Shape of one sample: ``(width,)``."""
        return (self.width,)

    @property
    def sensors(self) -> tuple[str, ...]:
        """Sensors the classifier reads, in order of first use."""
        return tuple(dict.fromkeys(split_feature(f)[0] for f in self.features))

    def channels(self, sensor: str) -> tuple[str, ...]:
        """Channels read from ``sensor``, in column order."""
        return tuple(c for s, c in map(split_feature, self.features) if s == sensor)

    def to_json(self) -> dict[str, object]:
        """JSON form stored in ``model.json`` under ``input``."""
        return {
            "shape": list(self.shape),
            "features": list(self.features),
            "sensors": {s: list(self.channels(s)) for s in self.sensors},
        }

    def assemble(self, readings: Mapping[str, Mapping[str, float] | Sequence[float]]) -> np.ndarray:
        """Build one input row from sensor readings.

        ``readings`` maps a sensor name to either a mapping ``channel -> value`` or a sequence of
        the six wrench values in :data:`WRENCH_CHANNELS` order. A sensor the spec needs but the
        readings lack, a sensor the spec does not know, a missing channel, or a non-finite value
        raises :class:`ClassifierInputError`.
        """
        unknown = sorted(set(readings) - set(self.sensors))
        if unknown:
            raise ClassifierInputError(
                f"unknown sensor(s) {unknown}: this classifier reads {list(self.sensors)}"
            )
        row = np.empty(self.width, dtype=np.float64)
        for i, name in enumerate(self.features):
            sensor, channel = split_feature(name)
            if sensor not in readings:
                raise ClassifierInputError(f"no reading from sensor {sensor!r} (needed for {name})")
            reading = readings[sensor]
            row[i] = _channel_value(reading, sensor, channel)
        return row


def _channel_value(reading: Mapping[str, float] | Sequence[float], sensor: str, channel: str) -> float:
    if isinstance(reading, Mapping):
        if channel not in reading:
            raise ClassifierInputError(f"reading of sensor {sensor!r} has no channel {channel!r}")
        value = reading[channel]
    else:
        if channel not in WRENCH_CHANNELS:
            raise ClassifierInputError(
                f"channel {channel!r} of sensor {sensor!r} needs a mapping reading, not a sequence"
            )
        if len(reading) != len(WRENCH_CHANNELS):
            raise ClassifierInputError(
                f"reading of sensor {sensor!r} has {len(reading)} values, expected 6 (fx..mz)"
            )
        value = reading[WRENCH_CHANNELS.index(channel)]
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ClassifierInputError(f"{sensor}.{channel} is not a number: {value!r}") from None
    if not math.isfinite(value):
        raise ClassifierInputError(f"{sensor}.{channel} is not finite: {value}")
    return value
