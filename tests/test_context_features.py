"""Failure-context features (seed 000 eq. 1-10, seed 001 eq. 7-10) on synthetic data with
known answers."""

from __future__ import annotations

import numpy as np
import pytest

from classifiers.context_features import (
    MISSING,
    PCAContext,
    bbox_features,
    contact_features,
    contact_point,
    contact_point_on_box,
    mask_area,
    mask_features,
    mask_orientation,
    mean_mask,
    peg_box,
    positive_difference,
)

BOX = peg_box(size=0.03, length=0.06, grasp_from_top=0.015)  # z from -0.015 to 0.045


def test_peg_box_from_the_part_geometry() -> None:
    lo, hi = BOX
    assert np.allclose(lo, [-0.015, -0.015, -0.015]) and np.allclose(hi, [0.015, 0.015, 0.045])
    lo2, hi2 = peg_box(0.03, 0.06, 0.015, sensor_origin=(0, 0, -0.1))
    assert np.allclose(lo2, [-0.015, -0.015, 0.085]) and np.allclose(hi2, [0.015, 0.015, 0.145])


@pytest.mark.parametrize(
    ("r", "F"),
    [
        ((0.010, -0.005, 0.045), (1.0, 2.0, -10.0)),  # the end face, pushed back along -z
        ((0.015, 0.004, 0.020), (-6.0, 0.5, -1.0)),  # the +x side face, pushed along -x
        ((-0.012, -0.015, 0.030), (0.3, 4.0, -2.0)),  # the -y side face
    ],
)
def test_contact_point_recovers_a_known_contact(r, F) -> None:
    r, F = np.array(r), np.array(F)
    T = np.cross(r, F)  # a force F applied at r reads T = r x F about the sensor origin
    # eq. 1: every alpha gives a point on the line of action, with the same torque
    for alpha in (-0.1, 0.0, 0.2):
        p = contact_point(F, T, alpha)
        assert np.allclose(np.cross(p, F), T)
    # alpha chosen where the line enters the part: the contact itself
    assert np.allclose(contact_point_on_box(F, T, *BOX), r, atol=1e-12)


def test_contact_line_missing_the_box_takes_the_point_nearest_its_centre() -> None:
    F = np.array([0.0, 0.0, -5.0])
    r = np.array([0.05, 0.0, 0.0])  # outside the peg's x extent
    p = contact_point_on_box(F, np.cross(r, F), *BOX)
    assert np.allclose(p, [0.05, 0.0, 0.015])  # on the line, level with the box centre


def test_contact_features_over_the_contact_phase() -> None:
    r = np.array([0.005, 0.01, 0.045])
    rng = np.random.default_rng(0)
    rows = [np.zeros(6)] * 4  # free air: no contact
    for k in range(10):
        F = np.array([0.5, -0.3, -2.0 - k]) + rng.normal(0, 0.01, 3)
        rows.append(np.concatenate([F, np.cross(r, F)]))
    W = np.asarray(rows)
    assert np.allclose(contact_features(W, *BOX, window=5), r, atol=1e-9)
    assert np.allclose(contact_features(W, *BOX, window=1), r, atol=1e-9)
    assert np.allclose(contact_features(np.zeros((5, 6)), *BOX), [MISSING] * 3)
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        contact_features(np.zeros((5, 3)), *BOX)


def test_no_force_is_refused() -> None:
    with pytest.raises(ValueError, match="no force"):
        contact_point([0, 0, 0], [0, 0, 1])


def test_mask_features_of_a_rectangle_equal_hand_computed_values() -> None:
    m = np.zeros((10, 12), dtype=bool)
    m[2:5, 3:9] = True  # rows 2..4, columns 3..8: 3 x 6 pixels
    # eq. 3-5: x1 = 3, x2 = 9, y1 = 2, y2 = 5
    assert bbox_features(m) == (6.0, 3.5, 6.0, 3.0)
    assert mask_area(m) == 18.0  # eq. 7
    assert mask_orientation(m) == 0.0  # wider than tall: along +x
    assert mask_orientation(m.T) == pytest.approx(np.pi / 2)  # taller than wide


def test_mask_orientation_of_a_diagonal() -> None:
    d = np.eye(8, dtype=bool)  # pixels (i, i): down-right in the image
    assert mask_orientation(d) == pytest.approx(np.pi / 4)
    assert mask_orientation(d[:, ::-1]) == pytest.approx(-np.pi / 4)


def test_mean_mask_difference_and_eq10_vector() -> None:
    a = np.zeros((6, 6), dtype=bool)
    a[1:3, 1:3] = True
    b = np.zeros((6, 6), dtype=bool)
    b[1:3, 2:4] = True
    mean = mean_mask([a, b])  # eq. 8: 1 on column 2, 0.5 on columns 1 and 3 (rows 1..2)
    assert mean[1, 2] == 1.0 and mean[1, 1] == 0.5 and mean[0, 0] == 0.0
    m = np.zeros((6, 6), dtype=bool)
    m[1:3, 2:5] = True  # shifted right: columns 2..4
    diff = positive_difference(m, mean)  # eq. 9: columns 3 (0.5 < 1) and 4 (0 < 1)
    assert diff.sum() == 4 and diff[1:3, 3:5].all()
    f = mask_features(m, mean)
    # [cx, cy, w, h, phi, area, dcx, dcy, darea]: bbox x 2..5, y 1..3; diff bbox x 3..5
    assert f.tolist() == [3.5, 2.0, 3.0, 2.0, 0.0, 6.0, 4.0, 2.0, 4.0]
    # an example identical to the mean's full pixels adds nothing there
    assert not positive_difference(np.zeros((6, 6), bool), mean).any()
    empty = mask_features(np.zeros((6, 6), bool), mean)
    assert empty.tolist() == [MISSING, MISSING, 0.0, 0.0, MISSING, 0.0, MISSING, MISSING, 0.0]


def test_pca_context_finds_the_one_direction_that_varies() -> None:
    """Seed 001's experiment: one context dimension (a torque about x scaled x10)."""
    rng = np.random.default_rng(3)
    angle = np.linspace(-12, 9, 8)
    H = np.zeros((8, 6))
    H[:, 2] = -10.0
    H[:, 3] = 0.05 * angle  # Nm: x10 makes it comparable with N
    H[:, 1] = 0.1 * angle
    H += rng.normal(0, 1e-4, H.shape)
    ctx = PCAContext.fit(H)
    assert ctx.components.shape == (6, 1)
    c = ctx.transform(H)[:, 0]
    assert abs(np.corrcoef(c, angle)[0, 1]) > 0.999  # monotone in the error, as in Fig. 4
    assert np.allclose(ctx.transform(H[0]), c[0])
    assert PCAContext.fit(H, p=3).components.shape == (6, 3)
    with pytest.raises(ValueError, match="p must be"):
        PCAContext.fit(H, p=7)
