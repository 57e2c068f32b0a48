"""Seed 000's failure-context figures (sections 4.1-4.2) on a context campaign (issue 15).

Diana Kovač et al., "Determining exception context in assembly operations from multimodal
data": a random forest of predictive clustering trees (``pct``, 50 trees) classifies the
outcome of an insertion into the hierarchy ``none`` / ``x``, ``y`` -> ``x+`` .. ``y-`` ->
1..10 mm from the F/T contact point (eq. 1-2) and the peg's mask features (eq. 3-10). One run
measures, on one campaign (:mod:`experiments.context_campaign`):

- ``levels``: per-level accuracy with all features, vision only and F/T only, on an 80/20 split
  (the paper's section 4.2; stratified by the level-2 class, split seed ``seed``) and as mean
  and sd over ``splits`` such splits; the level-3 accuracy of the x and of the y cases apart;
- ``flat_rf``: scikit-learn's RandomForestClassifier(50) on the leaf labels, same features and
  splits (its level-k answer is its leaf's ancestor);
- ``unseen_5mm``: every 5 mm case left out of training (section 4.1): the direction at levels
  1-2 of each left-out attempt, and RMSE_x, RMSE_y of the magnitude the full path gives (only
  where the campaign has 5 mm cases: the paper measured it for the PiH task alone);
- ``clus``: CLUS on the main split where it can run (:func:`experiments.clus.run_clus`), else
  the reason;
- ``network_masks`` (when a mask network is given or ``train_masks`` asks for one): the vision
  and all-features rows again with the masks of :class:`classifiers.segmentation.MaskNet`
  trained on the training split's images, beside the simulator's masks (the ablation).

A campaign with bad parts (records labelled ``bad_part``: the copper ring's task, section 3.3,
Figure 14) is classified into :func:`classifiers.pct.ring_hierarchy`, whose level 1 has
``bad_part`` beside ``none``, ``x`` and ``y``; any other into :func:`classifiers.pct.pih_hierarchy`.
``task`` (``pih`` or ``ring``) names the figures' task: the paper's figures beside them and the
``seed000.<task>`` key of ``docs/results.json``.

Accuracy at level k is over the test attempts whose true path reaches k (level 1: all; levels
2-3: the failures), a hit when the predicted path's first k classes are the true ones; the path
descends to the most probable child at every level (:func:`experiments.clus.level_accuracy`).
The mean no-error mask (eq. 8) is the training split's, never the test's.

    python -m experiments.seed000 --campaign data/seed000/pih --splits 10 --out seed000.json
    python -m experiments.seed000 --campaign data/seed000/ring --task ring --out seed000-ring.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import train_test_split

from classifiers.context_features import peg_box
from classifiers.context_input import ContextFeatures
from classifiers.pct import Hierarchy, PCTClassifier, pih_hierarchy, ring_hierarchy
from experiments.clus import level_accuracy, run_clus, up_the_hierarchy
from experiments.context_campaign import BAD_PART, ContextCampaignError, Record, load

FEATURE_SETS = ("all", "vision", "ft")
#: the tasks whose figures the paper gives (section 4.2: Figure 13 the PiH's, Figure 14 the ring's)
TASKS = ("pih", "ring")
#: the objects of interest (section 3.6: for the PiH task the paper's are the peg only). Ours add
#: the plate: the peg stops where the policy put it and the hole is what moves, so the plate's
#: mask (the hole's opening a gap in it, beside the peg) says how far. Measured on the campaigns
#: of 2026-12-25 (10 splits, all features): PiH level 3 94.2% -> 94.6%, the unseen 5 mm RMSE_x
#: 1.58 -> 1.0 mm (x+5 read as x+7 with the peg alone); the ring's level 3 93.8% -> 95.4%
OBJECTS = ("peg", "plate")
TREES = 50
#: the fewest attempts in a leaf, for `pct` as for CLUS (``min_leaf``) and as in scikit-learn's
#: forest: a campaign has 2-3 attempts of each magnitude, so a leaf of 2 cannot tell most
#: level-3 classes apart (measured on the ring campaign of 2026-12-25, 10 splits: level 3
#: 86.7% with 2, 93.8% with 1; CLUS 90.4%)
MIN_LEAF = 1
#: the paper's figures (section 4.1-4.2, Figures 12-14), fractions and mm
PAPER: dict[str, Any] = {
    "pih": {"all": [0.98, 1.0, 0.68], "vision": [0.98, 1.0, 0.68], "ft": [0.92, 0.95, 0.61],
            "level3_x": {"all": 0.55, "vision": 0.5, "ft": 0.5}, "level3_y": {"all": 0.5, "vision": 0.55, "ft": 0.35}},
    "ring": {"all": [0.88, 0.88, 0.81], "vision": [0.85, 0.85, 0.62], "ft": [0.81, 0.77, 0.77],
             "level3_x": {"all": 0.67, "vision": 0.5, "ft": 0.58}, "level3_y": {"all": 0.9, "vision": 0.6, "ft": 0.9}},
    "unseen_5mm": {"direction_accuracy": 1.0, "rmse_x_mm": 1.0, "rmse_y_mm": 1.91},
}
#: the issue's goals (PiH)
GOALS = {"levels": [0.98, 1.0, 0.85], "unseen_direction": 1.0, "rmse_x_mm": 1.0, "rmse_y_mm": 1.91}


class Seed000Error(Exception):
    """The figures cannot be computed from this campaign; the message is one line."""


# -- the hierarchy ------------------------------------------------------------------------------


def max_offset_mm(records: Sequence[Record]) -> int:
    """The largest offset magnitude (mm) among the attempts' labels (``x/x-/6`` -> 6)."""
    mags = [int(r.label.split("/")[2]) for r in records if r.label not in ("none", BAD_PART)]
    if not mags:
        raise Seed000Error("the campaign has no attempt with an offset: no hierarchy below level 1")
    return max(mags)


def hierarchy_of(records: Sequence[Record], max_mm: int | None = None) -> Hierarchy:
    """The campaign's hierarchy: the ring's (``bad_part`` at level 1) when any attempt is labelled
    ``bad_part``, else the PiH's; magnitudes up to ``max_mm`` (default: the largest seen)."""
    mm = max_offset_mm(records) if max_mm is None else max_mm
    return ring_hierarchy(mm) if any(r.label == BAD_PART for r in records) else pih_hierarchy(mm)


# -- features -----------------------------------------------------------------------------------


def recipe(records: Sequence[Record], kind: str, masks: MaskSource | None = None,
           sensor: str = "wrist") -> ContextFeatures:
    """The feature recipe of ``kind`` for these attempts' peg and wrist sensor; with ``masks``,
    its mean masks (eq. 8) from the attempts among ``records`` with no error (the training
    split's, never the test's)."""
    r0 = records[0]
    peg = r0.meta["peg"]
    lo, hi = peg_box(peg["size"], peg["length"], peg["grasp_from_top"], r0.meta["sensor_origin"][sensor])
    out = ContextFeatures(kind, lo, hi, sensor, OBJECTS)
    if masks is None or not out.uses_vision:
        return out
    ok = [r for r in records if r.label == "none"]
    if not ok:
        raise Seed000Error("no attempt without error in the training split: no mean mask (eq. 8)")
    return out.with_means({o: [masks(r, o) for r in ok] for o in OBJECTS})


MaskSource = Callable[[Record, str], np.ndarray]


def truth_masks(record: Record, part: str) -> np.ndarray:
    """The simulator's instance mask of ``part`` (the ablation row's source)."""
    return record.mask(part)


def ft_features(records: Sequence[Record], sensor: str = "wrist") -> np.ndarray:
    """Eq. 2 per attempt: the contact point ``(r_x, r_y, r_z)`` (mm, wrist sensor frame)."""
    f = recipe(records, "ft", sensor=sensor)
    return np.asarray([f.ft(r.wrench(sensor)) for r in records])


def feature_names(kind: str) -> list[str]:
    return ContextFeatures(kind, np.zeros(3), np.ones(3), objects=OBJECTS).names()


def matrices(train: Sequence[Record], test: Sequence[Record], kind: str,
             masks: MaskSource = truth_masks) -> tuple[np.ndarray, np.ndarray]:
    """Feature matrices of a split for ``kind`` (``all``, ``vision``, ``ft``)."""
    f = recipe(train, kind, masks)

    def rows(records: Sequence[Record]) -> np.ndarray:
        return np.asarray([f.vector(r.wrench(f.sensor), {o: masks(r, o) for o in f.objects} if f.uses_vision else None)
                           for r in records])

    return rows(train), rows(test)


# -- models and scores --------------------------------------------------------------------------


def fit_pct(X: np.ndarray, y: Sequence[str], h: Hierarchy, seed: int) -> PCTClassifier:
    """Seed 000's forest: 50 PCTs, w0 = 0.75, floor(sqrt(features)) + 1 features per node."""
    k = math.isqrt(X.shape[1]) + 1
    return PCTClassifier(n_estimators=TREES, max_features=k, min_samples_leaf=MIN_LEAF, hierarchy=h.nodes,
                         random_state=seed).fit(X, list(y))


def flat_proba(h: Hierarchy, Xtr: np.ndarray, ytr: Sequence[str], Xte: np.ndarray, seed: int) -> np.ndarray:
    """A flat RandomForestClassifier(50) on the leaf labels, its class probabilities lifted to
    the hierarchy (each ancestor the sum of its leaves), so the same path rule reads it."""
    rf = RandomForestClassifier(n_estimators=TREES, random_state=seed, n_jobs=1).fit(Xtr, list(ytr))
    P = np.zeros((Xte.shape[0], len(h)))
    P[:, [h.index[c] for c in rf.classes_]] = rf.predict_proba(Xte)
    return up_the_hierarchy(h, P)


def level3_by_axis(h: Hierarchy, P: np.ndarray, truth: Sequence[str]) -> dict[str, float | None]:
    """Level-3 accuracy of the x cases and of the y cases apart (the paper gives both)."""
    pred = [h.nodes[h.descend(p, 0.0)[-1]] for p in P.tolist()]
    out: dict[str, float | None] = {}
    for axis in "xy":
        hits = [p == t for p, t in zip(pred, truth, strict=True) if t.startswith(f"{axis}/")]
        out[axis] = round(float(np.mean(hits)), 4) if hits else None
    return out


def level1_by_class(h: Hierarchy, P: np.ndarray, truth: Sequence[str]) -> dict[str, float]:
    """Level-1 accuracy of each true level-1 class apart (``bad_part``: how many bad parts were
    named so)."""
    pred = [h.nodes[h.descend(p, 0.0)[0]] for p in P.tolist()]
    top = [t.split("/")[0] for t in truth]
    return {c: round(float(np.mean([p == t for p, t in zip(pred, top, strict=True) if t == c])), 4)
            for c in sorted(set(top))}


def signed_mm(path: str, axis: str) -> float:
    """The offset a label path says along ``axis`` (mm): ``x/x-/6`` -> -6 along x, 0 along y."""
    parts = path.split("/")
    if parts[0] != axis or len(parts) < 3:
        return 0.0
    return (1.0 if parts[1].endswith("+") else -1.0) * float(parts[2])


def _split(records: Sequence[Record], seed: int, test_size: float = 0.2) -> tuple[list[Record], list[Record]]:
    level2 = ["/".join(r.label.split("/")[:2]) for r in records]
    idx = np.arange(len(records))
    # at least one test attempt per level-2 class (a small campaign's 20% may be fewer)
    n_test = max(len(set(level2)), round(test_size * len(records)))
    tr, te = train_test_split(idx, test_size=n_test, random_state=seed, stratify=level2)
    return [records[i] for i in sorted(tr)], [records[i] for i in sorted(te)]


def split_seed(seed: int, i: int) -> int:
    """The seed of split ``i`` (split 0 is the campaign's main split)."""
    return seed if i == 0 else seed * 1000 + i


def _r4(v: Sequence[float]) -> list[float]:
    return [round(float(x), 4) for x in v]


def _mean_sd(rows: Sequence[Sequence[float]]) -> dict[str, list[float]]:
    a = np.asarray(rows, dtype=float)
    return {"mean": _r4(a.mean(axis=0)), "sd": _r4(a.std(axis=0, ddof=1) if len(a) > 1 else np.zeros(a.shape[1]))}


def levels(records: Sequence[Record], h: Hierarchy, *, seed: int = 0, splits: int = 10,
           log: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
    """Section 4.2 on the simulator's masks: per feature set (and the flat forest on all
    features) the main split's level accuracies and the mean and sd over ``splits``."""
    out: dict[str, Any] = {k: {"splits": []} for k in (*FEATURE_SETS, "flat_rf")}
    for i in range(max(1, splits)):
        train, test = _split(records, split_seed(seed, i))
        ytr, yte = [r.label for r in train], np.asarray([r.label for r in test])
        for kind in FEATURE_SETS:
            Xtr, Xte = matrices(train, test, kind)
            t0 = time.perf_counter()
            model = fit_pct(Xtr, ytr, h, seed + i)
            fit_s = time.perf_counter() - t0
            P = model.predict_proba(Xte)
            acc = level_accuracy(h, P, yte)
            out[kind]["splits"].append(acc)
            if i == 0:
                out[kind].update(level_accuracy=_r4(acc), level3=level3_by_axis(h, P, list(yte)),
                                 level1_by_class=level1_by_class(h, P, list(yte)), fit_s=round(fit_s, 2),
                                 features=feature_names(kind), train=len(train), test=len(test))
            if kind == "all":
                acc_rf = level_accuracy(h, flat_proba(h, Xtr, ytr, Xte, seed + i), yte)
                out["flat_rf"]["splits"].append(acc_rf)
                if i == 0:
                    out["flat_rf"]["level_accuracy"] = _r4(acc_rf)
        log(f"split {i + 1}/{splits}: all {_r4(out['all']['splits'][-1])}, ft {_r4(out['ft']['splits'][-1])}, "
            f"vision {_r4(out['vision']['splits'][-1])}")
    for k in out:
        out[k]["per_split"] = [_r4(a) for a in out[k].pop("splits")]
        out[k]["over_splits"] = {**_mean_sd(out[k]["per_split"]), "n": max(1, splits)}
    return out


def unseen_5mm(records: Sequence[Record], h: Hierarchy, *, seed: int = 0, kind: str = "all",
               mm: int = 5) -> dict[str, Any]:
    """Section 4.1: train without any ``mm`` (paper: 5) mm case, test on them."""
    held = [r for r in records if r.label.endswith(f"/{mm}")]
    train = [r for r in records if not r.label.endswith(f"/{mm}")]
    if not held:
        raise Seed000Error(f"the campaign has no {mm} mm case (its max_mm is below {mm})")
    Xtr, Xte = matrices(train, held, kind)
    P = fit_pct(Xtr, [r.label for r in train], h, seed).predict_proba(Xte)
    pred = [h.nodes[h.descend(p, 0.0)[-1]] for p in P.tolist()]
    direction = [p.split("/")[:2] == r.label.split("/")[:2] for p, r in zip(pred, held, strict=True)]
    err: dict[str, list[float]] = {"x": [], "y": []}
    for p, r in zip(pred, held, strict=True):
        axis = r.label[0]
        err[axis].append(signed_mm(p, axis) - signed_mm(r.label, axis))

    def rmse(e: list[float]) -> float | None:
        return round(float(np.sqrt(np.mean(np.square(e)))), 3) if e else None

    return {"direction_accuracy": round(float(np.mean(direction)), 4), "rmse_x_mm": rmse(err["x"]),
            "rmse_y_mm": rmse(err["y"]), "magnitude_mm": mm, "held_out": len(held), "train": len(train), "features": kind,
            "predicted": dict(zip([f"{r.label}#{r.meta['id']}" for r in held], pred, strict=True))}


def clus_row(records: Sequence[Record], h: Hierarchy, *, seed: int = 0, splits: int = 1) -> dict[str, Any]:
    """CLUS with all features on the same splits as :func:`levels` (those it failed on left out
    and counted), or why it could not run at all."""
    accs, fit_s, predict_s, failed, ran = [], 0.0, 0.0, [], []
    first: list[float] | None = None
    for i in range(max(1, splits)):
        train, test = _split(records, split_seed(seed, i))
        Xtr, Xte = matrices(train, test, "all")
        k = math.isqrt(Xtr.shape[1]) + 1
        r = run_clus(h, Xtr, np.asarray([x.label for x in train]), Xte, trees=TREES, k=k, min_leaf=MIN_LEAF, seed=seed + i)
        if "skipped" in r:
            return {"level_accuracy": None, "reason": r["skipped"]}
        if "failed" in r:
            failed.append(f"split {i}: {r['failed']}")
            continue
        acc = level_accuracy(h, up_the_hierarchy(h, r["P"]), np.asarray([x.label for x in test]))
        first = acc if i == 0 else first
        accs.append(acc)
        ran.append(i)
        fit_s += r["fit_s"]
        predict_s += r["predict_s"]
    if not accs:
        return {"level_accuracy": None, "reason": failed[0]}
    return {"level_accuracy": _r4(first) if first is not None else None, "over_splits": {**_mean_sd(accs), "n": len(accs)},
            "splits_run": ran, "failed_splits": failed, "fit_s": round(fit_s / len(accs), 2), "predict_s": round(predict_s / len(accs), 3),
            "note": "CLUS's leaf probabilities, each ancestor the sum of its children (experiments.clus.up_the_hierarchy)"}


#: the mask network's epochs here: 10 reach a held-out peg IoU of 0.988 on 150 sim images
#: (docs/benchmarks.md, bench/segmentation_training.py), in about a third of the default 30's time
MASK_EPOCHS = 10
#: the parts the cell's camera sees (the simulator's part names)
MASK_CLASSES = ("arm", "peg", "plate")


def mask_net(seed: int = 0, epochs: int = MASK_EPOCHS) -> Any:
    """The mask network the figures and the shipped model train (:class:`classifiers.segmentation.MaskNet`)."""
    from classifiers.segmentation import MaskNet

    return MaskNet(classes=MASK_CLASSES, epochs=epochs, random_state=seed)


def _class_map(r: Record) -> np.ndarray:
    from classifiers.segmentation import class_map

    return class_map(r.labels, r.names, MASK_CLASSES)


def network_rows(records: Sequence[Record], h: Hierarchy, net_factory: Callable[[], Any], *, seed: int = 0,
                 log: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
    """The main split again, the vision features from a mask network trained on the training
    split's images (the simulator's masks as its targets), with its IoU on the test images."""
    from classifiers.segmentation import mask_iou

    train, test = _split(records, seed)
    classes = MASK_CLASSES
    net = net_factory()
    t0 = time.perf_counter()
    net.fit([r.rgb for r in train], [_class_map(r) for r in train])
    fit_s = time.perf_counter() - t0
    log(f"mask network trained in {fit_s:.0f} s")
    predicted: dict[int, dict[str, np.ndarray]] = {}
    ious: list[dict[str, float]] = []
    for r in records:
        predicted[int(r.meta["id"])] = net.predict_masks(r.rgb)
    for r in test:
        pred_map = net.predict(r.rgb)
        ious.append(mask_iou(pred_map, _class_map(r), classes))

    def from_net(record: Record, part: str) -> np.ndarray:
        return predicted[int(record.meta["id"])][part]

    ytr, yte = [r.label for r in train], np.asarray([r.label for r in test])
    out: dict[str, Any] = {"fit_s": round(fit_s, 1), "train_images": len(train),
                           "test_iou": {c: round(float(np.mean([i[c] for i in ious])), 4) for c in classes}}
    for kind in ("vision", "all"):
        Xtr, Xte = matrices(train, test, kind, masks=from_net)
        out[kind] = {"level_accuracy": _r4(level_accuracy(h, fit_pct(Xtr, ytr, h, seed).predict_proba(Xte), yte))}
    return out


def _check_split(campaign: str | Path, records: Sequence[Record]) -> None:
    """A stratified split needs two attempts of every level-2 class: one to train, one to test."""
    level2 = ["/".join(r.label.split("/")[:2]) for r in records]
    few = sorted(c for c in set(level2) if level2.count(c) < 2)
    if few:
        raise Seed000Error(f"{campaign}: {len(records)} attempts, {few[0]!r} has {level2.count(few[0])}: too few "
                           "for an 80/20 split by class (every level-2 class needs 2)")


def _protocol(campaign: str | Path) -> dict[str, Any]:
    """The campaign manifest's protocol (its cell, scale and bad parts), {} if unreadable."""
    from experiments.context_campaign import MANIFEST

    try:
        protocol = json.loads((Path(campaign) / MANIFEST).read_text(encoding="utf-8")).get("protocol")
    except (OSError, ValueError, AttributeError):
        return {}
    return protocol if isinstance(protocol, dict) else {}


def run(campaign: str | Path, *, seed: int = 0, splits: int = 10, clus: bool = True, unseen_mm: int = 5,
        net_factory: Callable[[], Any] | None = None, task: str = "pih",
        log: Callable[[str], None] = lambda _m: None) -> tuple[dict[str, Any], str]:
    """Every figure of the module doc on one campaign of ``task`` (:data:`TASKS`);
    ``(figures, markdown section)``."""
    if task not in TASKS:
        raise Seed000Error(f"task {task!r}: not one of {', '.join(TASKS)}")
    try:
        records = load(campaign)
    except ContextCampaignError as exc:
        raise Seed000Error(str(exc)) from None
    _check_split(campaign, records)
    t0 = time.monotonic()
    h = hierarchy_of(records)
    figures: dict[str, Any] = {"campaign": str(campaign), "task": task, "attempts": len(records),
                               "hierarchy": "ring" if BAD_PART in h.index else "pih",
                               "bad_parts": sum(r.label == BAD_PART for r in records),
                               "inserted": sum(bool(r.meta["inserted"]) for r in records),
                               "classes": len({r.label for r in records}), "seed": seed,
                               "protocol": _protocol(campaign)}
    # how much the wrist's torque at the stop says of the error: with none, and at 6 mm
    tq = {lab: [float(np.hypot(*r.wrench("wrist")[3:5])) for r in records
                if (r.label == "none") == (lab == "none") and (lab == "none" or r.label.endswith("/6"))]
          for lab in ("none", "6mm")}
    figures["wrist_torque_nm"] = {k: round(float(np.median(v)), 4) if v else None for k, v in tq.items()}
    figures["levels"] = levels(records, h, seed=seed, splits=splits, log=log)
    if any(r.label.endswith(f"/{unseen_mm}") for r in records):
        figures["unseen_5mm"] = unseen_5mm(records, h, seed=seed, mm=unseen_mm)
    else:  # the ring's campaign in the paper was too coarse for it; a small one of ours may be too
        figures["unseen_5mm"] = {"direction_accuracy": None, "rmse_x_mm": None, "rmse_y_mm": None,
                                 "magnitude_mm": unseen_mm, "reason": f"the campaign has no {unseen_mm} mm case"}
    figures["clus"] = clus_row(records, h, seed=seed, splits=splits) if clus else {"level_accuracy": None, "reason": "not asked for (--no-clus)"}
    if net_factory is not None:
        figures["network_masks"] = network_rows(records, h, net_factory, seed=seed, log=log)
    figures["wall_s"] = round(time.monotonic() - t0, 1)
    return figures, section(figures)


def train_model(campaign: str | Path, out: str | Path, *, kind: str = "all", seed: int = 0,
                net: Any = None, exclude_mm: int | None = None) -> Path:
    """Fit seed 000's forest on every attempt of ``campaign`` (in :func:`hierarchy_of`'s hierarchy:
    with bad parts, ``bad_part`` is one of its classes) and save it to ``out`` with its
    feature recipe (:class:`classifiers.context_input.ContextFeatures`), so that a cell's
    ``context`` guard computes the same features live from an ``observe`` skill's observation.
    ``net``: a fitted mask network, saved with the model: live masks then come from it (the
    training features too), else from the camera's own instance masks. ``exclude_mm``: leave
    every case of that magnitude out (seed 000 section 4.3's model knew no 5 mm case)."""
    from classifiers import storage

    try:
        records = load(campaign)
    except ContextCampaignError as exc:
        raise Seed000Error(str(exc)) from None
    if exclude_mm is not None:
        records = [r for r in records if not r.label.endswith(f"/{exclude_mm}")]
    masks: MaskSource = truth_masks
    if net is not None:
        predicted = {int(r.meta["id"]): net.predict_masks(r.rgb) for r in records}

        def masks(record: Record, part: str) -> np.ndarray:
            return predicted[int(record.meta["id"])][part]

    f = recipe(records, kind, masks)
    if net is not None:
        f.masks, f.net = "network", net
    X = np.asarray([f.vector(r.wrench(f.sensor), {o: masks(r, o) for o in f.objects} if f.uses_vision else None)
                    for r in records])
    # the whole hierarchy, magnitudes left out included: a guard may compare with any of them;
    # the ring's (bad_part a level-1 class) when the campaign has bad parts
    h = hierarchy_of(records, max(max_offset_mm(records), exclude_mm or 0))
    model = PCTClassifier(n_estimators=TREES, max_features=math.isqrt(X.shape[1]) + 1, min_samples_leaf=MIN_LEAF,
                          hierarchy=h.nodes, random_state=seed, features=f.names()).fit(X, [r.label for r in records])
    target = storage.save(model, out, extra_files=f.files())
    if net is not None:
        from classifiers.context_input import NET_DIR

        net.save(target / NET_DIR)
    return target


def public_results(figures: dict[str, Any]) -> dict[str, Any]:
    """The ``seed000`` entry of ``docs/results.json`` for the figures' task (the issue's keys):
    ``seed000.pih`` or ``seed000.ring``."""
    task = figures.get("task", "pih")
    lv = figures["levels"]
    # level_accuracy: the mean over the splits (one split's 36 test attempts vary by +-10 points)
    entry: dict[str, Any] = {k: {"level_accuracy": lv[k]["over_splits"]["mean"], "split0": lv[k]["level_accuracy"],
                                 "over_splits": lv[k]["over_splits"]} for k in (*FEATURE_SETS, "flat_rf")}
    u = figures["unseen_5mm"]
    entry["unseen_5mm"] = {k: u[k] for k in ("direction_accuracy", "rmse_x_mm", "rmse_y_mm", "reason") if k in u}
    c = figures["clus"]
    entry["clus"] = ({"level_accuracy": c["over_splits"]["mean"], "split0": c["level_accuracy"], "over_splits": c["over_splits"],
                      "failed_splits": len(c.get("failed_splits") or []), "splits_run": c.get("splits_run")}
                     if c.get("over_splits") is not None else {"level_accuracy": None, "reason": c.get("reason")})
    if "network_masks" in figures:
        n = figures["network_masks"]
        entry["network_masks"] = {"vision": {"level_accuracy": n["vision"]["level_accuracy"]},
                                  "all": {"level_accuracy": n["all"]["level_accuracy"]}, "test_iou": n["test_iou"]}
    entry["attempts"] = figures["attempts"]
    entry["hierarchy"] = figures.get("hierarchy", "pih")
    entry["bad_parts"] = figures.get("bad_parts", 0)
    if task == "ring":
        entry["bad_part_level1"] = (lv["all"].get("level1_by_class") or {}).get(BAD_PART)
    return {"seed000": {task: entry}}


def not_measured(reason: str) -> dict[str, Any]:
    """A task's ``docs/results.json`` entry when its figures were not measured: the same keys,
    null, and why."""
    return {"reason": reason, **{k: {"level_accuracy": None} for k in FEATURE_SETS},
            "clus": {"level_accuracy": None, "reason": reason}}


def public_results_profiles(by_profile: dict[str, dict[str, Any]], ring: dict[str, Any] | None = None,
                            ring_by_profile: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The ``seed000`` entry for figures under several profiles: ``seed000.pih`` is the nominal
    profile's (the issue's keys), ``seed000.<profile>.pih`` each other's; with ``ring`` (the
    ring task's nominal figures, or ``{"skipped": reason}``), ``seed000.ring`` beside them, and
    ``seed000.<profile>.ring`` for each of ``ring_by_profile`` that was measured."""
    out: dict[str, Any] = {}
    for profile, figures in by_profile.items():
        pih = public_results(figures)["seed000"]["pih"]
        if profile == "nominal":
            out["pih"] = pih
        else:
            out[profile] = {"pih": pih}
    if ring is not None:
        out["ring"] = not_measured(ring["skipped"]) if "skipped" in ring else public_results(ring)["seed000"]["ring"]
    for profile, figures in (ring_by_profile or {}).items():
        if "skipped" not in figures:
            out.setdefault(profile, {})["ring"] = public_results(figures)["seed000"]["ring"]
    return {"seed000": out}


def ring_section(ring: dict[str, Any]) -> str:
    """The markdown of the ring task's figures, or of why they were not measured."""
    if "skipped" in ring:
        return f"### The copper ring's task (section 3.3, Figure 14)\n\nNot measured: {ring['skipped']}."
    return section(ring)


def sections(by_profile: dict[str, dict[str, Any]]) -> str:
    """The markdown of several profiles' figures: the first profile's section, then each
    other's under its own heading."""
    return "\n\n".join(section({"profile": p, **f}, intro=i == 0) for i, (p, f) in enumerate(by_profile.items()))


def _pct(v: float | None) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}%"


def _met(ok: bool) -> str:
    return "met" if ok else "missed"


def section(figures: dict[str, Any], *, intro: bool = True) -> str:
    """The markdown of docs/results.md's seed 000 section (``intro=False``: without its heading
    and introduction, under a heading naming the figures' profile). The ring's figures
    (``task`` ``ring``) get their own heading, the paper's Figure 14 beside them."""
    task = figures.get("task", "pih")
    paper = PAPER[task]
    lv, u = figures["levels"], figures["unseen_5mm"]
    n = lv["all"]["over_splits"]["n"]

    def row(name: str, r: dict[str, Any], kind: str | None = None, by_axis: dict[str, Any] | None = None) -> str:
        m, sd = r["over_splits"]["mean"], r["over_splits"]["sd"]
        cells = [f"{_pct(mi)} +- {100 * si:.1f}" for mi, si in zip(m, sd, strict=True)]
        first = " / ".join(_pct(v) for v in r["level_accuracy"]) if r.get("level_accuracy") else "failed"
        axis = f"{_pct(by_axis['x'])} / {_pct(by_axis['y'])}" if by_axis else ""
        theirs = ""
        if kind is not None:
            theirs = (" / ".join(_pct(p) for p in paper[kind])
                      + f"; level 3 x / y {_pct(paper['level3_x'][kind])} / {_pct(paper['level3_y'][kind])}")
        return f"| {name} | {' | '.join(cells)} | {first} | {axis} | {theirs} |"

    lines = [
        "| features | level 1 | level 2 | level 3 | split 0 (l1 / l2 / l3) | split 0 level 3, x / y | paper (l1 / l2 / l3) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *[row(kind, lv[kind], kind, lv[kind]["level3"]) for kind in FEATURE_SETS],
        row("all, flat RandomForest(50)", lv["flat_rf"]),
    ]
    c = figures["clus"]
    if c.get("over_splits") is not None:
        lines.append(row("all, CLUS", c))
    if "network_masks" in figures:
        nm = figures["network_masks"]
        for kind in ("vision", "all"):
            lines.append(f"| {kind}, network masks (split 0) | | | | {' / '.join(_pct(v) for v in nm[kind]['level_accuracy'])} | | |")
    a = lv["all"]["over_splits"]["mean"]  # the goals are judged on the mean: one split's 36 attempts vary a lot
    goal = GOALS["levels"]
    if task == "ring":
        cell = (figures.get("protocol") or {}).get("cell", "?")
        prof = figures.get("profile", "nominal")
        head = [
            "### The copper ring's task (section 3.3, Figure 14)" + ("" if prof == "nominal" else f", under the `{prof}` profile"),
            "",
            f"The `{cell}` cell's context campaign with {figures.get('bad_parts', 0)} attempts with the simulator's "
            "bad part (no offset; label `bad_part`) beside the offsets and the successes, classified into the ring's "
            "hierarchy (`bad_part` a level-1 class beside `none`, `x` and `y`: `classifiers.pct.ring_hierarchy`). "
            "The paper's database is real insertions (offsets of 1-3 mm and deformed parts, at least four "
            "attempts per case in each of four slots); its figures are beside ours, never adjusted.",
            "",
        ]
    elif intro:
        head = [
            "## Seed 000: failure context from the contact point and the masks of the peg and the plate (issue 15)",
            "",
            "Kovač et al., *Determining exception context in assembly operations from multimodal data* "
            "(`python -m experiments.seed000`), the peg-in-hole task on the single-arm cell "
            "(`experiments/context_campaign.py`: the hole displaced along x or y, stopped at 10 N).",
            "",
        ]
    else:
        head = [f"### Under the `{figures.get('profile', '?')}` profile", ""]
    text = [
        *head,
        f"{figures['attempts']} attempts ({figures['classes']} classes; {figures['inserted']} ended inserted by the "
        f"simulator's ground truth), `pct` with {TREES} trees; {n} random 80/20 splits stratified by the level-2 "
        f"class (train {lv['all']['train']}, test {lv['all']['test']}): mean +- sd over them, and split 0 alone. "
        "Level k is right when "
        "the predicted path's first k classes are the true ones, over the test attempts whose path reaches k "
        "(the paper averages per-label accuracies by support, which counts true negatives: ours is the stricter).",
        "",
        *lines,
        "",
    ]
    if task == "pih":
        text.append(
            f"- **Goals (issue 15, PiH), on the mean over the {n} splits with all features.** Level 1 >= 98%: "
            f"{_met(a[0] >= goal[0])} ({_pct(a[0])}); level 2 = 100%: {_met(a[1] >= goal[1])} ({_pct(a[1])}); "
            f"level 3 >= 85%: {_met(a[2] >= goal[2])} ({_pct(a[2])}).")
    else:
        bp = (lv["all"].get("level1_by_class") or {}).get(BAD_PART)
        text.append(
            f"- **Against Figure 14, on the mean over the {n} splits with all features.** Level 1 {_pct(a[0])} "
            f"(paper {_pct(paper['all'][0])}), level 2 {_pct(a[1])} ({_pct(paper['all'][1])}), level 3 {_pct(a[2])} "
            f"({_pct(paper['all'][2])}); split 0's bad parts named `bad_part` at level 1: {_pct(bp)}.")
    if u.get("direction_accuracy") is None:
        text.append(f"- **Unseen magnitude (section 4.1).** Not measured: {u.get('reason', 'no such case')}"
                    + (" (the paper measured it for the PiH task alone)." if task == "ring" else "."))
    else:
        text.append(
            f"- **Unseen magnitude (section 4.1).** All {u['held_out']} {u['magnitude_mm']} mm attempts left out of training: direction "
            f"(levels 1-2) right for {_pct(u['direction_accuracy'])} (paper 100%; goal 100%: "
            f"{_met(u['direction_accuracy'] >= 1.0)}); RMSE_x {u['rmse_x_mm']} mm (paper 1, goal <= 1: "
            f"{_met(u['rmse_x_mm'] is not None and u['rmse_x_mm'] <= GOALS['rmse_x_mm'])}), RMSE_y {u['rmse_y_mm']} mm "
            f"(paper 1.91, goal < 1.91: {_met(u['rmse_y_mm'] is not None and u['rmse_y_mm'] < GOALS['rmse_y_mm'])}).")
    tq = figures.get("wrist_torque_nm") or {}
    if tq.get("none") is not None and tq.get("6mm") is not None:
        text.append(f"- **What the F/T sees.** At the stop the wrist's torque (|Tx, Ty|, median) is {tq['none']:.3f} N m "
                    f"with no error and {tq['6mm']:.3f} N m with a 6 mm one: the contact point (eq. 1) can tell the "
                    "error only where the first is small against the second.")
    if c.get("over_splits") is None:
        text.append(f"- **CLUS.** Not run: {c.get('reason')}.")
    else:
        # pct on the very splits CLUS ran (it may have failed on some)
        ran = c.get("splits_run") or list(range(c["over_splits"]["n"]))
        per = lv["all"].get("per_split")
        same = np.mean([per[i] for i in ran], axis=0).tolist() if per else a
        # at the figures' precision: CLUS's means are kept to 4 decimals, a tie must not read as a loss
        ok = all(round(p, 4) >= round(q, 4) for p, q in zip(same, c["over_splits"]["mean"], strict=True))
        failed = f" ({len(c['failed_splits'])} more failed inside CLUS: {c['failed_splits'][0]})" if c.get("failed_splits") else ""
        text.append(f"- **CLUS** on the same {c['over_splits']['n']} splits{failed} and features (pyclus 1.0.1; its leaf "
                    "probabilities with each ancestor the sum of its children): mean "
                    + " / ".join(_pct(v) for v in c["over_splits"]["mean"])
                    + f" (pct on the same splits: {' / '.join(_pct(v) for v in same)}), {c['fit_s']} s to train per "
                    f"split against pct's {lv['all']['fit_s']} s; pct at least as accurate at every level: {_met(ok)}.")
    if "network_masks" in figures:
        nm = figures["network_masks"]
        text.append(f"- **Masks from the network.** Trained on the {nm['train_images']} training images in "
                    f"{nm['fit_s']} s; IoU on the test images " + ", ".join(f"{k} {v:.3f}" for k, v in nm["test_iou"].items())
                    + "; the rows marked 'network masks' compute the vision features from its masks (the others "
                    "from the simulator's, the ablation).")
    return "\n".join(text)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.seed000", description=__doc__.splitlines()[0])
    p.add_argument("--campaign", required=True, type=Path)
    p.add_argument("--task", choices=TASKS, default="pih",
                   help="the campaign's task: pih (Figure 13's figures beside ours) or ring (Figure 14's)")
    p.add_argument("--splits", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-clus", action="store_true")
    p.add_argument("--masks", choices=("truth", "network"), default="truth",
                   help="network: also train the mask network and add its rows")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--save-model", type=Path, default=None, metavar="DIR",
                   help="instead: fit the forest on every attempt and save it with its feature recipe")
    p.add_argument("--kind", choices=("all", "vision", "ft"), default="all", help="--save-model's features")
    p.add_argument("--mask-epochs", type=int, default=MASK_EPOCHS, help="the mask network's training epochs")
    args = p.parse_args(argv)
    factory = None
    if args.masks == "network":
        def factory() -> Any:
            return mask_net(seed=args.seed, epochs=args.mask_epochs)

    if args.save_model is not None:
        try:
            net = None
            if factory is not None:  # trained on every attempt's image, saved with the forest
                records = load(args.campaign)
                net = factory().fit([r.rgb for r in records], [_class_map(r) for r in records])
            print(train_model(args.campaign, args.save_model, kind=args.kind, seed=args.seed, net=net))
        except (Seed000Error, ContextCampaignError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0

    try:
        figures, text = run(args.campaign, seed=args.seed, splits=args.splits, clus=not args.no_clus,
                            net_factory=factory, task=args.task, log=lambda m: print(m, file=sys.stderr, flush=True))
    except Seed000Error as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(text)
    if args.out:
        args.out.write_text(json.dumps({"figures": figures, "public": public_results(figures)}, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
