"""The simulated operator: a human-like corrective demonstration for a known error.

Seed 001's operator resolves a failure by hand: rolls the robot back, then guides it along an
alternative policy (for the peg-in-hole: up off the plate, across by the error, down again).
In the simulator nobody guides the arm, but the ground truth is known, so
:func:`demonstrate` writes the demonstration the operator would have given for it: a
:class:`~skills.learning.dmp.CartesianDemo` sampled at ``rate_hz`` (>= 100 Hz, what
:meth:`CartesianDmp.fit` needs) that

1. lifts by ``lift_m`` along ``up``,
2. moves across by the correction (and turns by ``rotation``, a grasp-angle correction),
   starting before the lift has quite finished (people blend their movements),
3. pauses above the target (a hesitation, as people line a peg up before they lower it),
4. descends onto ``start + correction`` and rests.

Each movement is a minimum-jerk submovement (Flash & Hogan 1985: the velocity profile of human
point-to-point reaching), and the path is their sum, so it starts and ends at rest. What varies
with the seed, as it varies between one person's demonstrations: the lift height, the speeds,
the blend, the pause, a smooth path wobble of a fraction of a millimetre (zero at both ends),
and where exactly the hand stops (``end_std_m``: at most 3 of them from the target). Pure numpy; the same seed gives the same
demonstration bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills.learning import quaternion as quat
from skills.learning.dmp import MIN_RATE_HZ, CartesianDemo

__all__ = ["DemoStyle", "DemonstratorError", "demonstrate"]


class DemonstratorError(ValueError):
    """Arguments :func:`demonstrate` cannot use; the message names the argument."""


@dataclass(frozen=True)
class DemoStyle:
    """The ranges an operator's demonstrations vary in; each is drawn uniformly per demo.

    Speeds are mean speeds of a submovement (a minimum-jerk peak is 1.875 times its mean).
    """

    lift_m: tuple[float, float] = (0.008, 0.014)
    lift_speed_mps: tuple[float, float] = (0.015, 0.025)
    move_speed_mps: tuple[float, float] = (0.012, 0.025)
    descend_speed_mps: tuple[float, float] = (0.008, 0.015)
    turn_speed: tuple[float, float] = (0.15, 0.3)  #: rad/s, mean, for a rotation correction
    blend: tuple[float, float] = (0.6, 0.85)  #: the move starts at this fraction of the lift
    pause_s: tuple[float, float] = (0.1, 0.4)  #: above the target, before the descent
    rest_s: tuple[float, float] = (0.1, 0.2)  #: at rest before the first movement and after the last
    wobble_m: float = 3e-4  #: amplitude of the smooth path noise (per axis, at most)
    end_std_m: float = 2e-4  #: where the hand stops, around the target (at most 3 std away)

    def __post_init__(self) -> None:
        for name in ("lift_m", "lift_speed_mps", "move_speed_mps", "descend_speed_mps", "turn_speed",
                     "blend", "pause_s", "rest_s"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise DemonstratorError(f"style.{name}: ({lo!r}, {hi!r}) must be finite with 0 <= low <= high")
        for name in ("lift_speed_mps", "move_speed_mps", "descend_speed_mps", "turn_speed"):
            if getattr(self, name)[0] <= 0.0:
                raise DemonstratorError(f"style.{name}: speeds must be positive")
        if self.blend[1] > 1.0:
            raise DemonstratorError("style.blend: a fraction of the lift, at most 1")
        for name in ("wobble_m", "end_std_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise DemonstratorError(f"style.{name}: {v!r} must be finite and >= 0")


def _vector(name: str, value: object, n: int) -> np.ndarray:
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise DemonstratorError(f"{name}: not a vector of numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise DemonstratorError(f"{name}: expected {n} finite numbers, got {np.asarray(value).tolist()!r}")
    return v


def _min_jerk(t: np.ndarray, t0: float, duration: float) -> np.ndarray:
    """0 before ``t0``, 1 after ``t0 + duration``, the minimum-jerk blend in between."""
    s = np.clip((t - t0) / duration, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def demonstrate(
    correction: Sequence[float],
    seed: int,
    *,
    start_position: Sequence[float] = (0.0, 0.0, 0.0),
    start_orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    rotation: Sequence[float] = (0.0, 0.0, 0.0),
    up: Sequence[float] = (0.0, 0.0, 1.0),
    rate_hz: float = 100.0,
    style: DemoStyle | None = None,
) -> CartesianDemo:
    """A corrective demonstration from ``start_*`` to ``start + correction``, turned by ``rotation``.

    ``correction``: (dx, dy) or (dx, dy, dz) in metres, world frame (a hole offset, or the
    position part of a grasp offset); its component along ``up`` is made in the descent.
    ``rotation``: a rotation vector (rad, world frame) applied to the orientation during the
    move across (a grasp-angle correction). ``start_orientation`` is w-first. ``seed`` draws
    the style's variability (numpy's PCG64). Returns the demonstration, times from 0.
    """
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool):
        raise DemonstratorError(f"seed: an integer, not {type(seed).__name__}")
    c = np.array(correction, dtype=float).reshape(-1) if np.ndim(correction) else np.array([])
    if c.shape == (2,):
        c = np.append(c, 0.0)
    c = _vector("correction", c, 3)
    p0 = _vector("start_position", start_position, 3)
    q0 = _vector("start_orientation", start_orientation, 4)
    if abs(float(np.linalg.norm(q0)) - 1.0) > 1e-3:
        raise DemonstratorError(f"start_orientation: norm {np.linalg.norm(q0):.6g} is not a unit quaternion")
    q0 = q0 / np.linalg.norm(q0)
    rot = _vector("rotation", rotation, 3)
    u = _vector("up", up, 3)
    if np.linalg.norm(u) < 1e-9:
        raise DemonstratorError("up: must not be zero")
    u = u / np.linalg.norm(u)
    if not (math.isfinite(rate_hz) and rate_hz >= MIN_RATE_HZ):
        raise DemonstratorError(f"rate_hz: {rate_hz!r}, at least {MIN_RATE_HZ:g} Hz (what a DMP fit needs)")
    if style is not None and not isinstance(style, DemoStyle):
        raise DemonstratorError(f"style: a DemoStyle or None, not {type(style).__name__}")
    st = style or DemoStyle()
    rng = np.random.default_rng(int(seed))

    def draw(r: tuple[float, float]) -> float:
        return float(rng.uniform(r[0], r[1]))

    # where the hand stops: around the target, not exactly on it
    end_err = rng.normal(0.0, st.end_std_m, 3)
    if np.linalg.norm(end_err) > 3 * st.end_std_m:
        end_err *= 3 * st.end_std_m / np.linalg.norm(end_err)
    target = c + end_err
    along = float(np.dot(target, u))
    lateral = target - along * u
    lift = draw(st.lift_m)
    descent = lift - along  # from the lifted height down to the target's height along up
    angle = float(np.linalg.norm(rot))

    # the submovements: (displacement, start time, duration); the path is their sum
    rest0 = draw(st.rest_s)
    t_lift = max(lift / draw(st.lift_speed_mps), 0.2)
    t_move = max(float(np.linalg.norm(lateral)) / draw(st.move_speed_mps),
                 angle / draw(st.turn_speed), 0.3)
    t_move_start = rest0 + draw(st.blend) * t_lift
    t_move_end = max(t_move_start + t_move, rest0 + t_lift)
    t_down_start = t_move_end + draw(st.pause_s)
    t_down = max(abs(descent) / draw(st.descend_speed_mps), 0.2)
    t_end = t_down_start + t_down
    duration = t_end + draw(st.rest_s)

    n = math.ceil(duration * rate_hz) + 1
    t = np.arange(n) / rate_hz
    pos = (p0 + np.outer(_min_jerk(t, rest0, t_lift), lift * u)
           + np.outer(_min_jerk(t, t_move_start, t_move), lateral)
           + np.outer(_min_jerk(t, t_down_start, t_down), -descent * u))
    # smooth wobble: two slow sinusoids per axis, faded in and out with the motion so the
    # start and the end stay exactly where they are
    if st.wobble_m:
        moving = np.clip((t - rest0) / (t_end - rest0), 0.0, 1.0)
        window = np.sin(np.pi * moving) ** 2
        freq = rng.uniform(0.4, 1.5, (2, 3))
        phase = rng.uniform(0.0, 2 * np.pi, (2, 3))
        amp = rng.uniform(0.3, 1.0, (2, 3)) * st.wobble_m / 2
        wob = (amp[:, None, :] * np.sin(2 * np.pi * freq[:, None, :] * t[None, :, None] + phase[:, None, :])).sum(0)
        pos = pos + window[:, None] * wob
    turn = _min_jerk(t, t_move_start, t_move)
    quats = quat.mul(quat.exp_rotvec(np.outer(turn, rot)), np.broadcast_to(q0, (n, 4)))
    return CartesianDemo(times=t, positions=pos, quaternions=quats)
