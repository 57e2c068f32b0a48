"""MaskNet (classifiers.segmentation): the parts' masks from rendered images of the real sim.

The images are the pybullet cell's own camera (the single-arm PiH cell under its realistic
profile: a light drawn per episode and the camera's noise), at several hole offsets, half of them after a
guarded descent onto the part; the labels are the camera's instance masks. A short real
training must find the peg on images it never saw.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from classifiers.context_features import mask_features
from classifiers.errors import ClassifierInputError, ModelFormatError
from classifiers.segmentation import ImageInputError, MaskNet, class_map, mask_iou
from controller.cellfile import load_cell
from controller.simproc import sim_config, with_profile
from sim.arm import Guard
from sim.config import from_dict
from sim.rotations import qrotate
from sim.world import CellWorld

CELL = Path(__file__).resolve().parent.parent / "cells" / "pih_single_arm.yaml"
CLASSES = ("peg", "plate", "arm")
#: hole offsets (mm): 12 for training, 4 held out (offsets the net never saw)
TRAIN = [(0, 0), (4, 0), (-4, 0), (0, 4), (0, -4), (8, 8), (-8, 8), (8, -8), (-8, -8), (10, 0), (0, -10), (-6, 2)]
HELD_OUT = [(2, -3), (-9, 5), (5, 7), (-3, -6)]


def _render(offsets: list[tuple[int, int]], seed0: int) -> list:
    cell = from_dict(sim_config(with_profile(load_cell(CELL), "realistic")))
    w = CellWorld(cell)
    shots = []
    try:
        for k, (dx, dy) in enumerate(offsets):
            w.reset(seed=seed0 + k, errors=replace(cell.sim.errors, hole_offset_m=(dx / 1000, dy / 1000)))
            if k % 2:  # press onto the part, as an attempt that stopped on its force threshold
                z = qrotate(w.nominal_hole[1], (0.0, 0.0, 1.0))
                arm = w.peg_arm
                sensor = next(s.name for s in w.cell.sensors if s.arm == arm.name)
                arm.move_velocity((-z[0] * 0.05, -z[1] * 0.05, -z[2] * 0.05, 0, 0, 0), w.time, 1, 1.0,
                                  Guard(sensor, fmax=10.0))
                while arm.motion.status == "guarded":
                    w.step()
            shots.append(w.snapshot())
    finally:
        w.close()
    return shots


@pytest.fixture(scope="module")
def data() -> dict:
    train, test = _render(TRAIN, 100), _render(HELD_OUT, 200)
    return {
        "X": [s.rgb for s in train], "Y": [class_map(s.labels, s.names, CLASSES) for s in train],
        "Xt": [s.rgb for s in test], "Yt": [class_map(s.labels, s.names, CLASSES) for s in test],
        "test_snaps": test,
    }


@pytest.fixture(scope="module")
def net(data: dict) -> MaskNet:
    # the defaults but 20 epochs: 12 images x 4 crops / 8 = 6 steps an epoch, 120 steps in all
    return MaskNet(classes=CLASSES, epochs=20, random_state=0).fit(data["X"], data["Y"])


# -- labels --------------------------------------------------------------------------------------


def test_class_map_of_a_hand_made_label_array() -> None:
    labels = np.array([[0, 1, 1, 7], [2, 2, 3, 0], [9, 3, 0, 4]], dtype=np.uint16)
    names = {1: "arm", 2: "plate", 3: "peg", 4: "hole_arm", 7: "arm"}  # 9: an id without a name
    want = np.array([[0, 3, 3, 3], [2, 2, 1, 0], [0, 1, 0, 0]])
    got = class_map(labels, names, CLASSES)
    assert got.dtype == np.int64 and np.array_equal(got, want)
    # names read back from JSON have string keys
    assert np.array_equal(class_map(labels, {str(k): v for k, v in names.items()}, CLASSES), want)
    assert np.array_equal(class_map(labels, names, ("hole_arm",)), (labels == 4).astype(np.int64))
    with pytest.raises(ClassifierInputError, match="2-D integer"):
        class_map(np.zeros((2, 2, 1), np.uint16), names)
    with pytest.raises(ValueError, match="distinct"):
        class_map(labels, names, ("peg", "peg"))


def test_the_sims_snapshot_labels_become_class_maps(data: dict) -> None:
    snap = data["test_snaps"][0]
    y = data["Yt"][0]
    for k, c in enumerate(CLASSES, start=1):
        assert np.array_equal(y == k, snap.mask(c)) and (y == k).sum() > 100


def test_mask_iou_by_hand() -> None:
    truth = np.array([[1, 1, 0], [2, 2, 0], [0, 0, 0]])
    pred = np.array([[1, 0, 0], [2, 2, 2], [0, 0, 0]])
    iou = mask_iou(pred, truth, ("peg", "plate", "arm"))
    assert iou == {"peg": 0.5, "plate": pytest.approx(2 / 3), "arm": 1.0}  # arm absent from both
    pooled = mask_iou(np.stack([pred, truth]), np.stack([truth, truth]), ("peg", "plate", "arm"))
    assert pooled["peg"] == pytest.approx(3 / 4) and pooled["plate"] == pytest.approx(4 / 5)
    with pytest.raises(ClassifierInputError, match="same"):
        mask_iou(pred, truth[:2])


# -- a real training -----------------------------------------------------------------------------


def test_a_short_training_finds_the_peg_on_held_out_renders(data: dict, net: MaskNet) -> None:
    pred = np.stack([net.predict(x) for x in data["Xt"]])
    assert pred.shape == (4, 240, 320) and pred.dtype == np.int64
    iou = mask_iou(pred, np.stack(data["Yt"]), CLASSES)
    # measured: 0.94 (peg), 0.92 (plate), 0.52 (arm); before the sim drew its light, the same
    # net after 1 or 3 epochs instead of 20 scored 0.0 on the peg and below 0.01 on the arm
    # (docs/classifiers.md). The arm is
    # white on a white background: under a bright drawn light parts of it saturate, and 12
    # training images under 12 lights teach it only roughly (150 images: docs/classifiers.md)
    assert iou["peg"] > 0.8, iou
    assert iou["plate"] > 0.7 and iou["arm"] > 0.3, iou
    assert net.history_["train_loss"][-1] < net.history_["train_loss"][0]


def test_predicted_masks_feed_the_mask_features(data: dict, net: MaskNet) -> None:
    masks = net.predict_masks(data["Xt"][0])
    assert set(masks) == set(CLASSES)
    truth = data["test_snaps"][0].mask("peg")
    assert masks["peg"].dtype == bool and masks["peg"].shape == truth.shape
    f_net = mask_features(masks["peg"], truth.astype(float))
    f_true = mask_features(truth, truth.astype(float))
    # the bounding box centre within 2 px of the one from the simulator's mask
    assert abs(f_net[0] - f_true[0]) < 2 and abs(f_net[1] - f_true[1]) < 2, (f_net, f_true)


def test_any_image_size_is_padded_and_cropped_back(net: MaskNet, data: dict) -> None:
    x = data["Xt"][1][5:234, 3:318]  # 229 x 315: not multiples of 8
    y = net.predict(x)
    assert y.shape == (229, 315)
    p = net.predict_proba(x)
    assert p.shape == (229, 315, 4) and np.allclose(p.sum(axis=2), 1.0, atol=1e-5)


def test_training_is_deterministic_for_a_random_state(data: dict) -> None:
    seen: list[tuple[int, int]] = []

    def fit(seed: int = 3, **kw: object) -> MaskNet:
        return MaskNet(classes=CLASSES, epochs=2, crops_per_image=1, batch_size=4, crop=32,
                       random_state=seed).fit(data["X"][:4], data["Y"][:4], **kw)

    def same(a: MaskNet, b: MaskNet) -> bool:
        sa, sb = a.network_.state_dict(), b.network_.state_dict()
        return all(np.array_equal(sa[k].numpy(), sb[k].numpy()) for k in sa)

    a = fit()
    # following the training (predicting after each epoch) changes nothing of it
    b = fit(on_epoch=lambda epoch, net: seen.append((epoch, net.predict(data["Xt"][0]).shape[0])))
    assert same(a, b) and seen == [(1, 240), (2, 240)]
    assert not same(a, fit(seed=4))


# -- storage -------------------------------------------------------------------------------------


def test_save_load_round_trip_gives_identical_predictions(tmp_path: Path, net: MaskNet, data: dict) -> None:
    d = net.save(tmp_path / "masks")
    assert sorted(p.name for p in d.iterdir()) == ["model.json", "weights.npz"]
    back = MaskNet.load(d)
    assert back.classes == CLASSES and back.get_params() == net.get_params()
    for x in data["Xt"][:2]:
        assert np.array_equal(back.predict_proba(x), net.predict_proba(x))
    net.save(d)  # replacing a model directory is allowed
    assert np.array_equal(MaskNet.load(d).predict(data["Xt"][0]), net.predict(data["Xt"][0]))


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text
    return text


def test_tampered_and_hostile_model_directories_are_one_line_errors(tmp_path: Path, net: MaskNet) -> None:
    d = net.save(tmp_path / "masks")
    meta = json.loads((d / "model.json").read_text())
    weights = (d / "weights.npz").read_bytes()

    def case(name: str, meta_text: str | None = None, blob: bytes | None = None) -> str:
        c = tmp_path / name
        c.mkdir()
        (c / "model.json").write_text(meta_text if meta_text is not None else json.dumps(meta))
        (c / "weights.npz").write_bytes(blob if blob is not None else weights)
        with pytest.raises(ModelFormatError) as err:
            MaskNet.load(c)
        return _one_line(err.value)

    flipped = bytearray(weights)
    flipped[len(flipped) // 2] ^= 0xFF
    assert "sha256" in case("flipped", blob=bytes(flipped))
    assert "model.json" in case("truncated", meta_text=json.dumps(meta)[:100])

    def edited(**changes: object) -> str:
        m = json.loads(json.dumps(meta))
        for key, value in changes.items():
            where = m
            *path, last = key.split(".")
            for p in path:
                where = where[p]
            where[last] = value
        return json.dumps(m)

    assert "width" in case("huge", edited(**{"params.width": 10**6}))
    assert "unknown parameter" in case("unknown", edited(**{"params.evil": 1}))
    assert "'type'" in case("type", edited(type="dnn"))
    assert "labels" in case("labels", edited(labels=["background", "peg"]))
    # a wider net's weights under this net's model.json: the shapes do not fit
    other = MaskNet(classes=CLASSES, width=4, epochs=0).fit([np.zeros((16, 16, 3), np.uint8)],
                                                           [np.zeros((16, 16), np.int64)])
    o = other.save(tmp_path / "other")
    o_blob = (o / "weights.npz").read_bytes()
    o_meta = json.loads((o / "model.json").read_text())
    msg = case("shapes", edited(**{"weights.sha256": o_meta["weights"]["sha256"],
                                   "weights.arrays": o_meta["weights"]["arrays"]}), o_blob)
    assert "shape" in msg
    # an object array (a pickle inside the .npz) is refused from its header, never unpickled
    buffer = io.BytesIO()
    np.savez(buffer, **{"head.weight": np.array([{"evil": 1}], dtype=object)})
    evil = buffer.getvalue()
    assert "not plain numbers" in case("pickle", edited(**{"weights.sha256": hashlib.sha256(evil).hexdigest()}), evil)
    with pytest.raises(ModelFormatError, match="not a model directory"):
        MaskNet.load(tmp_path / "nothing")


def test_bad_images_and_targets_are_one_line_errors_naming_the_item(net: MaskNet, data: dict) -> None:
    X, Y = data["X"][:3], data["Y"][:3]
    nan = X[0].astype(np.float64)
    nan[10, 10, 1] = np.nan
    with pytest.raises(ImageInputError, match="image: has NaN") as err:
        net.predict(nan)
    _one_line(err.value)
    with pytest.raises(ImageInputError, match=r"shape \(H, W, 3\)"):
        net.predict(X[0][:, :, :2])
    with pytest.raises(ImageInputError, match=r"shape \(H, W, 3\)"):
        net.predict(X[0][:, :, 0])
    with pytest.raises(ImageInputError, match=r"0\.\.255"):
        net.predict(X[0].astype(np.int16) - 300)
    with pytest.raises(ImageInputError, match="dtype"):
        net.predict(np.zeros((8, 8, 3), dtype=object))
    fresh = MaskNet(classes=CLASSES, epochs=1)
    with pytest.raises(ImageInputError, match="image 1: has NaN") as err:
        fresh.fit([X[0], nan, X[2]], Y)
    assert err.value.index == 1
    with pytest.raises(ImageInputError, match=r"target 2: shape \(10, 10\)") as err:
        fresh.fit(X, [Y[0], Y[1], np.zeros((10, 10), np.int64)])
    assert err.value.index == 2
    with pytest.raises(ImageInputError, match=r"target 0: classes must be in 0..3"):
        fresh.fit(X, [Y[0] * 2, Y[1], Y[2]])
    with pytest.raises(ImageInputError, match="as many targets"):
        fresh.fit(X, Y[:2])
    with pytest.raises(ClassifierInputError, match="width must be"):
        MaskNet(width=0).fit(X, Y)
    with pytest.raises(Exception, match="not fitted"):
        MaskNet().predict(X[0])
