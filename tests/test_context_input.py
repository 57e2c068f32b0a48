"""classifiers.context_input: one failure's seed 000 feature vector, saved beside its model."""

from __future__ import annotations

import numpy as np
import pytest

from classifiers.context_features import contact_point_on_box, mask_features, peg_box
from classifiers.context_input import MASKS_FILE, META_FILE, ContextFeatures
from classifiers.errors import ClassifierInputError, ModelFormatError

LO, HI = peg_box(0.030, 0.060, 0.015, (0.0, 0.0, -0.105))


def _mask(x0: int, y0: int, w: int = 6, h: int = 4, shape: tuple[int, int] = (24, 32)) -> np.ndarray:
    m = np.zeros(shape, dtype=bool)
    m[y0:y0 + h, x0:x0 + w] = True
    return m


def _recipe(kind: str = "all") -> ContextFeatures:
    return ContextFeatures(kind, LO, HI).with_means({"peg": [_mask(10, 10), _mask(11, 10)]})


def test_the_vector_is_the_contact_point_then_the_mask_features() -> None:
    # a 10 N push up the tool axis at a point 8 mm off centre on the end face: T = r x F
    r = np.array([0.008, 0.0, 0.150])
    F = np.array([0.0, 0.0, -10.0])
    wrench = np.concatenate([F, np.cross(r, F)])
    f = _recipe()
    mask = _mask(14, 12)
    v = f.vector(wrench, {"peg": mask})
    assert f.names()[:3] == ["contact.r_x_mm", "contact.r_y_mm", "contact.r_z_mm"]
    assert len(v) == len(f.names()) == 12
    assert v[:3] == pytest.approx(1000 * r, abs=1e-6)
    assert v[:3] == pytest.approx(1000 * contact_point_on_box(F, wrench[3:], LO, HI))
    mean = (_mask(10, 10).astype(float) + _mask(11, 10)) / 2
    assert v[3:] == pytest.approx(mask_features(mask, mean))
    assert ContextFeatures("ft", LO, HI).vector(wrench).shape == (3,)
    assert _recipe("vision").vector(masks={"peg": mask}).shape == (9,)


def test_bad_inputs_fail_in_one_line() -> None:
    f = _recipe()
    good = {"peg": _mask(14, 12)}
    with pytest.raises(ClassifierInputError, match="6 finite"):
        f.vector([0, 0, np.nan, 0, 0, 0], good)
    with pytest.raises(ClassifierInputError, match="6 finite"):
        f.vector([0, 0, 1], good)
    with pytest.raises(ClassifierInputError, match="mask of 'peg' is"):
        f.vector(np.ones(6), {"peg": np.zeros((5, 5), dtype=bool)})
    with pytest.raises(ClassifierInputError, match="no mask of 'peg'"):
        f.vector(np.ones(6), {"plate": _mask(1, 1)})
    with pytest.raises(ClassifierInputError, match="camera snapshot"):
        f.vector(np.ones(6))
    with pytest.raises(ClassifierInputError, match="mean mask"):
        ContextFeatures("all", LO, HI).with_means({"peg": []})
    with pytest.raises(ValueError, match="feature kind"):
        ContextFeatures("depth", LO, HI)


def test_save_and_load_round_trip_and_refuse_hostile_files(tmp_path) -> None:
    f = _recipe()
    for name, blob in f.files().items():
        (tmp_path / name).write_bytes(blob)
    assert ContextFeatures.present(tmp_path)
    g = ContextFeatures.load(tmp_path)
    wrench, masks = np.array([0.1, 0.2, -10.0, 0.05, -0.1, 0.0]), {"peg": _mask(13, 11)}
    assert np.array_equal(f.vector(wrench, masks), g.vector(wrench, masks))
    assert g.names() == f.names()

    (tmp_path / META_FILE).write_text("root:x:0:0:root:/root:/bin/bash\n", encoding="utf-8")
    with pytest.raises(ModelFormatError) as e:
        ContextFeatures.load(tmp_path)
    assert META_FILE in str(e.value) and "root:" not in str(e.value)
    (tmp_path / META_FILE).write_bytes(f.files()[META_FILE])
    np.savez(tmp_path / MASKS_FILE, peg=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ModelFormatError, match=MASKS_FILE):
        ContextFeatures.load(tmp_path)
    np.savez(tmp_path / MASKS_FILE, peg=np.full((4, 4), 7.0))
    with pytest.raises(ModelFormatError, match=r"values in \[0, 1\]"):
        ContextFeatures.load(tmp_path)
    (tmp_path / MASKS_FILE).unlink()
    with pytest.raises(ModelFormatError, match=MASKS_FILE):
        ContextFeatures.load(tmp_path)
