"""MaskNet's training time on the CPU: epochs and seconds to a held-out peg IoU above 0.9.

Renders ``--train`` images and ``--test`` held-out images of the single-arm PiH cell's camera
(320 x 240) with the real pybullet sim, in-process, under a profile (``realistic`` by default:
the sim's lighting and its camera noise), hole offsets drawn in -10..10 mm per axis (1 mm
steps), every second image after a guarded press onto the part, as an attempt that stopped on
its force threshold. Then trains :class:`classifiers.segmentation.MaskNet` (its defaults but
``--epochs``) and scores the held-out images after every epoch, on the clean renders and on a
darker (x0.8) copy with 4 grey levels of extra noise.

    .venv/bin/python bench/segmentation_training.py [--train 150] [--test 30] [--epochs 10]

Prints one JSON object: per epoch the CPU and wall seconds of training so far (scoring
excluded) and the pooled IoU of each class; ``epochs_to_peg_iou_0.9`` and the CPU seconds it
took.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from classifiers.segmentation import MaskNet, class_map, mask_iou  # noqa: E402
from controller.cellfile import load_cell  # noqa: E402
from controller.simproc import sim_config, with_profile  # noqa: E402
from sim.arm import Guard  # noqa: E402
from sim.config import from_dict  # noqa: E402
from sim.rotations import qrotate  # noqa: E402
from sim.world import CellWorld  # noqa: E402

CLASSES = ("peg", "plate", "arm")


def render(n: int, seed: int, profile: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` snapshots: RGB and class maps."""
    cell = from_dict(sim_config(with_profile(load_cell(ROOT / "cells" / "pih_single_arm.yaml"), profile)))
    rng = np.random.default_rng(seed)
    w = CellWorld(cell)
    xs, ys = [], []
    try:
        for k in range(n):
            off = tuple(float(v) for v in rng.integers(-10, 11, size=2) / 1000.0)
            w.reset(seed=seed * 100_000 + k, errors=replace(cell.sim.errors, hole_offset_m=off))
            if k % 2:
                z = qrotate(w.nominal_hole[1], (0.0, 0.0, 1.0))
                arm = w.peg_arm
                sensor = next(s.name for s in w.cell.sensors if s.arm == arm.name)
                arm.move_velocity((-z[0] * 0.05, -z[1] * 0.05, -z[2] * 0.05, 0, 0, 0), w.time, 1, 1.0,
                                  Guard(sensor, fmax=10.0))
                while arm.motion.status == "guarded":
                    w.step()
            snap = w.snapshot()
            xs.append(snap.rgb)
            ys.append(class_map(snap.labels, snap.names, CLASSES))
    finally:
        w.close()
    return xs, ys


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", type=int, default=150)
    ap.add_argument("--test", type=int, default=30)
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--profile", default="realistic")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    t0 = time.time()
    X, Y = render(args.train, 1, args.profile)
    Xt, Yt = render(args.test, 2, args.profile)
    render_s = time.time() - t0
    noise = np.random.default_rng(3)
    dark = [np.clip(x * 0.8 + noise.normal(0, 4, x.shape), 0, 255).astype(np.uint8) for x in Xt]
    truth = np.stack(Yt)
    epochs: list[dict] = []
    clock = {"cpu": 0.0, "wall": 0.0, "t_cpu": time.process_time(), "t_wall": time.time()}

    def score(epoch: int, net: MaskNet) -> None:
        clock["cpu"] += time.process_time() - clock["t_cpu"]
        clock["wall"] += time.time() - clock["t_wall"]
        clean = mask_iou(np.stack([net.predict(x) for x in Xt]), truth, CLASSES)
        darker = mask_iou(np.stack([net.predict(x) for x in dark]), truth, CLASSES)
        epochs.append({"epoch": epoch, "train_cpu_s": round(clock["cpu"], 1), "train_wall_s": round(clock["wall"], 1),
                       "loss": round(net.history_["train_loss"][-1], 4),
                       "iou": {k: round(v, 4) for k, v in clean.items()},
                       "iou_dark_noisy": {k: round(v, 4) for k, v in darker.items()}})
        print(json.dumps(epochs[-1]), file=sys.stderr, flush=True)
        clock["t_cpu"], clock["t_wall"] = time.process_time(), time.time()

    MaskNet(classes=CLASSES, epochs=args.epochs, n_threads=args.threads, random_state=0).fit(X, Y, on_epoch=score)
    first = next((e for e in epochs if e["iou"]["peg"] > 0.9), None)
    print(json.dumps({
        "train_images": args.train, "test_images": args.test, "profile": args.profile, "threads": args.threads,
        "image": list(X[0].shape), "render_wall_s": round(render_s, 1),
        "epochs_to_peg_iou_0.9": first["epoch"] if first else None,
        "train_cpu_s_to_peg_iou_0.9": first["train_cpu_s"] if first else None,
        "epochs": epochs,
    }, indent=1))


if __name__ == "__main__":
    main()
