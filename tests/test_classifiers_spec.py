"""Input specs: feature names ``sensor.channel``, default names by width, sensor readings."""

from __future__ import annotations

import numpy as np
import pytest

from classifiers import ClassifierInputError, InputSpec, default_features, wrench_features
from classifiers.spec import split_feature


def test_default_names_by_width() -> None:
    assert default_features(6) == wrench_features("wrist")
    assert default_features(12) == wrench_features("wrist", "fixture")
    assert default_features(12)[:3] == ("wrist.fx", "wrist.fy", "wrist.fz")
    assert default_features(12)[-1] == "fixture.mz"
    assert default_features(3) == ("input.x0", "input.x1", "input.x2")


@pytest.mark.parametrize("name", ["fx", "wrist.", ".fx", "a.b.c", ""])
def test_bad_feature_names(name: str) -> None:
    with pytest.raises(ValueError, match=r"is not 'sensor\.channel'"):
        split_feature(name)


def test_spec_rejects_duplicates_and_empty() -> None:
    with pytest.raises(ValueError, match="duplicate"):
        InputSpec(("wrist.fx", "wrist.fx"))
    with pytest.raises(ValueError, match="at least one"):
        InputSpec(())


def test_spec_sensors_channels_and_json() -> None:
    spec = InputSpec(("wrist.mx", "wrist.my", "fixture.mx", "fixture.my"))
    assert spec.sensors == ("wrist", "fixture")
    assert spec.channels("fixture") == ("mx", "my")
    assert spec.shape == (4,)
    assert spec.to_json() == {
        "shape": [4],
        "features": ["wrist.mx", "wrist.my", "fixture.mx", "fixture.my"],
        "sensors": {"wrist": ["mx", "my"], "fixture": ["mx", "my"]},
    }
    row = spec.assemble({"wrist": [0, 0, 0, 1, 2, 3], "fixture": {"mx": 4.0, "my": 5.0, "fz": 9.0}})
    np.testing.assert_array_equal(row, [1, 2, 4, 5])


def test_non_wrench_channels_need_a_mapping() -> None:
    spec = InputSpec(("camera.area",))
    assert spec.assemble({"camera": {"area": 3.0}}).tolist() == [3.0]
    with pytest.raises(ClassifierInputError, match="needs a mapping"):
        spec.assemble({"camera": [3.0]})
