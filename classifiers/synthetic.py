"""Deterministic synthetic contact wrenches, for tests and benchmarks until the simulator's
data campaign (``cell collect``) produces real datasets.

Not a contact model: a quasi-static stand-in with the structure of seed 002's problem. Error
position ``i`` puts the peg 4 mm off the hole at angle ``i * 45 deg`` in the x/y plane; the
insertion force along -z then produces moments ``m = r x f`` at the wrist sensor, and the
fixture sensor sees the reaction at its own lever arm. Gaussian noise at the paper's sensor
noise (1.2 N, 0.02 Nm) and a per-sample contact force spread make neighbouring positions
overlap, more so with one sensor than with two.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from classifiers.spec import wrench_features


def error_position_wrenches(
    n_per_class: int,
    *,
    labels: Sequence[int | str] = tuple(range(8)),
    sensors: Sequence[str] = ("wrist", "fixture"),
    offset_m: float = 0.004,
    force_n: float = 15.0,
    force_noise_n: float = 1.2,
    moment_noise_nm: float = 0.02,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``(X, y, feature_names)``: ``n_per_class`` samples per label, rows shuffled.

    Label ``k`` (k-th of ``labels``) is the error position at angle ``k * 360 / len(labels)``.
    ``sensors`` picks which wrenches are returned (one sensor: 6 columns, two: 12).
    """
    rng = np.random.default_rng(seed)
    k = len(labels)
    n = n_per_class * k
    cls = np.repeat(np.arange(k), n_per_class)
    angle = cls * (2 * np.pi / k) + rng.normal(0, 0.1, n)
    radius = offset_m * rng.uniform(0.8, 1.2, n)
    r = np.stack([radius * np.cos(angle), radius * np.sin(angle), np.full(n, 0.05)], axis=1)
    fn = rng.normal(force_n, 0.15 * force_n, n)
    lateral = rng.normal(0, 0.02 * force_n, (n, 2))
    f = np.stack([lateral[:, 0], lateral[:, 1], -fn], axis=1)
    wrist = np.concatenate([f, np.cross(r, f)], axis=1)
    r_fix = r * np.array([1.0, 1.0, 0.0]) + np.array([0.0, 0.0, -0.02])
    fixture = np.concatenate([-f, np.cross(r_fix, -f)], axis=1)
    by_name = {"wrist": wrist, "fixture": fixture}
    blocks = []
    for s in sensors:
        if s not in by_name:
            raise ValueError(f"unknown synthetic sensor {s!r} (wrist, fixture)")
        block = by_name[s].copy()
        block[:, :3] += rng.normal(0, force_noise_n, (n, 3))
        block[:, 3:] += rng.normal(0, moment_noise_nm, (n, 3))
        blocks.append(block)
    X = np.concatenate(blocks, axis=1)
    order = rng.permutation(n)
    y = np.asarray(labels)[cls]
    return X[order], y[order], wrench_features(*sensors)
