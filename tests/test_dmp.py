"""Cartesian DMPs (skills.learning.dmp): encoding a demonstration and reproducing it round-trips.

Stated tolerance (docs/learning.md): a 1.5 s corrective approach with a 15 degree turn, sampled
at 100 Hz and fitted with 30 weights per dimension, is reproduced at the same sample times within
0.25 mm in position and 0.1 degree in orientation (measured: 0.07 mm, 0.02 degree).
"""

from __future__ import annotations

import numpy as np
import pytest

from skills.learning import quaternion as quat
from skills.learning.dmp import CartesianDemo, CartesianDmp, DmpError
from tests.corrective_motion import angle_between, corrective_motion

POSITION_TOLERANCE = 0.25e-3  # m
ORIENTATION_TOLERANCE = np.deg2rad(0.1)


@pytest.mark.parametrize("hz", [100.0, 250.0])
def test_a_demonstration_round_trips_within_the_tolerance(hz: float) -> None:
    demo = corrective_motion(hz=hz)
    dmp = CartesianDmp.fit(demo, n_weights=30)
    out = dmp.reproduce(dt=1.0 / hz)
    assert len(out.times) == len(demo.times)
    np.testing.assert_allclose(out.times, demo.times, atol=1e-9)
    assert np.abs(out.positions - demo.positions).max() < POSITION_TOLERANCE
    assert angle_between(out.quaternions, demo.quaternions).max() < ORIENTATION_TOLERANCE
    assert dmp.tau0 == pytest.approx(1.5)
    np.testing.assert_allclose(dmp.goal_position, demo.positions[-1])


def _best_shift(a: np.ndarray, b: np.ndarray, err) -> int:
    # the sample shift of a against b with the smallest largest error
    scores = {}
    for k in range(-3, 4):
        lo, hi = max(0, k), len(a) + min(0, k)
        scores[k] = err(a[lo:hi], b[lo - k:hi - k]).max()
    return min(scores, key=scores.get)


def test_position_and_orientation_stay_in_step() -> None:
    # movement_primitives 0.9.1's default position integrator runs one step (10 ms at 100 Hz)
    # ahead of its orientation integrator; the reproduction must not lead or lag either way
    demo = corrective_motion(hz=100.0)
    out = CartesianDmp.fit(demo).reproduce(dt=0.01)
    assert _best_shift(out.positions, demo.positions, lambda a, b: np.linalg.norm(a - b, axis=1)) == 0
    assert _best_shift(out.quaternions, demo.quaternions, angle_between) == 0


def test_a_new_goal_moves_the_end_and_keeps_the_start() -> None:
    demo = corrective_motion()
    dmp = CartesianDmp.fit(demo)
    goal_p = dmp.goal_position + np.array([0.01, -0.006, 0.0])
    goal_o = quat.mul(quat.exp_rotvec(np.deg2rad(5.0) * np.array([0.0, 0.0, 1.0])), dmp.goal_orientation)
    out = dmp.reproduce(goal_position=goal_p, goal_orientation=goal_o)
    assert np.linalg.norm(out.positions[-1] - goal_p) < 0.1e-3
    assert angle_between(out.quaternions[-1], goal_o) < np.deg2rad(0.05)
    np.testing.assert_allclose(out.positions[0], demo.positions[0])
    # the old end is left behind by about the goal's displacement
    assert np.linalg.norm(out.positions[-1] - demo.positions[-1]) == pytest.approx(np.linalg.norm([0.01, 0.006]), rel=0.02)


def test_a_longer_tau_is_the_same_path_slower() -> None:
    demo = corrective_motion()
    dmp = CartesianDmp.fit(demo)
    slow = dmp.reproduce(dt=0.01, tau=3.0)
    assert slow.times[-1] == pytest.approx(3.0)
    assert np.abs(slow.positions[::2] - demo.positions).max() < POSITION_TOLERANCE


def test_to_and_from_arrays_round_trip_through_npz(tmp_path) -> None:
    dmp = CartesianDmp.fit(corrective_motion(), n_weights=25)
    arrays = dmp.to_arrays()
    assert all(isinstance(v, np.ndarray) and v.dtype.kind in "fi" for v in arrays.values())
    np.savez(tmp_path / "s.npz", **arrays)
    with np.load(tmp_path / "s.npz", allow_pickle=False) as f:
        back = CartesianDmp.from_arrays(dict(f))
    for key, value in arrays.items():
        np.testing.assert_array_equal(back.to_arrays()[key], value)
    assert back.n_weights == 25
    np.testing.assert_array_equal(back.reproduce().positions, dmp.reproduce().positions)
    # without its demo too (a generalised strategy has none)
    bare = {k: v for k, v in arrays.items() if not k.startswith("demo_")}
    assert CartesianDmp.from_arrays(bare).demo is None


def test_a_flipped_quaternion_sample_is_made_continuous() -> None:
    demo = corrective_motion()
    q = np.array(demo.quaternions)
    q[40:] *= -1.0
    again = CartesianDemo(demo.times, demo.positions, q)
    np.testing.assert_allclose(again.quaternions, demo.quaternions)


def _bad(**change):
    demo = corrective_motion()
    fields = {"times": np.array(demo.times), "positions": np.array(demo.positions),
              "quaternions": np.array(demo.quaternions)}
    for key, fn in change.items():
        fields[key] = fn(fields[key])
    return fields


def _set(index, value):
    def fn(a):
        a[index] = value
        return a
    return fn


@pytest.mark.parametrize(("fields", "message"), [
    (_bad(positions=_set((10, 1), np.nan)), "positions: NaN"),
    (_bad(quaternions=_set((5, 0), 0.5)), "quaternions: row 5 norm"),
    (_bad(times=_set(30, 0.1)), "times: not strictly increasing at sample 30"),
    (_bad(times=lambda a: a[:10], positions=lambda a: a[:10], quaternions=lambda a: a[:10]), "at least 20"),
    (_bad(positions=lambda a: a[:, :2]), "positions: shape"),
    (_bad(times=lambda a: a.astype(str).astype(object) + "s"), "times: not an array of numbers"),
])
def test_bad_demonstrations_are_refused(fields, message) -> None:
    with pytest.raises(DmpError, match=message) as info:
        CartesianDemo(**fields)
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


def test_a_demonstration_below_100_hz_is_not_fitted() -> None:
    with pytest.raises(DmpError, match=r"times: sampled at 50.0 Hz, at least 100 Hz"):
        CartesianDmp.fit(corrective_motion(hz=50.0))


@pytest.mark.parametrize(("change", "message"), [
    (lambda a: a.pop("tau0"), "tau0: missing"),
    (lambda a: a.update(tau0=np.array(-1.0)), "tau0: -1.0 must be positive"),
    (lambda a: a.update(goal_orientation=np.array([1.0, 1.0, 0.0, 0.0])), "goal_orientation: norm"),
    (lambda a: a.update(weights_orientation=np.zeros((3, 7))), r"weights_orientation: shape \(3, 7\)"),
    (lambda a: a.update(format_version=np.array(9)), "format_version: 9"),
    (lambda a: a.pop("demo_times"), "demo_times: missing"),
])
def test_bad_arrays_are_refused(change, message) -> None:
    arrays = CartesianDmp.fit(corrective_motion()).to_arrays()
    change(arrays)
    with pytest.raises(DmpError, match=message):
        CartesianDmp.from_arrays(arrays)
