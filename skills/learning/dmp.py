"""Cartesian dynamic movement primitives (Ude et al. 2014, as seed 001 uses them).

A demonstration is a :class:`CartesianDemo`: times (T,), positions (T, 3) in metres and unit
quaternions (T, 4), **w-first** ``(w, x, y, z)``. :meth:`CartesianDmp.fit` encodes it as a
Cartesian DMP; :meth:`CartesianDmp.reproduce` integrates the DMP back into a demo, optionally
towards another goal or with another duration; :meth:`CartesianDmp.to_arrays` /
:meth:`CartesianDmp.from_arrays` turn it into plain float arrays (for ``np.savez``, never pickle).

The transformation systems (docs/learning.md, eqs. D1-D4), with phase ``s``::

    tau * s'   = -alpha_x s                                    s(0) = 1, s(tau0) = 0.01
    tau^2 p''  = alpha_z (beta_z (g_p - p) - tau p') + f_p(s)
    tau^2 w'   = alpha_z (beta_z 2 log(g_o * conj(q)) - tau w) + f_o(s),   q' = 1/2 w * q
    f(s)       = W x(s),  x_j(s) = s psi_j(s) / sum_k psi_k(s),  psi_j = exp(-h_j (s - c_j)^2)

so the forcing-term targets of one demonstration are the rows of seed 001's eq. 13 (with the
demonstration's own tau0, g_p, g_o). The numerics are movement_primitives' ``CartesianDMP``
(0.9.1, pinned); this module is the only one that imports it, so the store and the skills see
plain arrays. 0.9.1 integrates the position with RK4 evaluated one step ahead of the
orientation's Euler integration (its position/orientation time desynchronisation, fixed after
that release); :meth:`CartesianDmp.reproduce` asks for its Euler position integrator, which
runs on the same clock as the orientation's (tests/test_dmp.py checks that they stay in step).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from movement_primitives.dmp import CartesianDMP
from movement_primitives.dmp._cartesian_dmp import CARTESIAN_DMP_STEP_FUNCTIONS
from movement_primitives.dmp._dmp import DMP_STEP_FUNCTIONS

from skills.learning import quaternion as quat

__all__ = [
    "ALPHA_Z",
    "BETA_Z",
    "FORMAT_VERSION",
    "MIN_RATE_HZ",
    "MIN_SAMPLES",
    "CartesianDemo",
    "CartesianDmp",
    "DmpError",
    "RegressionTerms",
    "design_matrix",
]

ALPHA_Z = 25.0
BETA_Z = ALPHA_Z / 4.0  # critically damped
FINAL_PHASE = 0.01  # movement_primitives' canonical system: s(tau0) = 0.01
ALPHA_X = -math.log(FINAL_PHASE)
OVERLAP = 0.8  # neighbouring kernels cross at 0.8 (movement_primitives' choice)
INT_DT = 0.001  # Euler step of the integration, s
MIN_SAMPLES = 20
MIN_RATE_HZ = 100.0
UNIT_TOLERANCE = 1e-3  # | |q| - 1 | above this is refused, not silently normalised
FORMAT_VERSION = 1

# 0.9.1's default position integrator (RK4) runs one step ahead of the quaternion's Euler
# integrator; its Euler integrator shares the orientation's clock (see the module docstring).
_POSITION_STEP = "euler-cython" if "euler-cython" in DMP_STEP_FUNCTIONS else "euler"
_ORIENTATION_STEP = "cython" if "cython" in CARTESIAN_DMP_STEP_FUNCTIONS else "python"


class DmpError(ValueError):
    """A demonstration or DMP parameters that cannot be used; the message names the field."""


def _array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DmpError(f"{name}: not an array of numbers ({exc})") from None
    if arr.ndim != len(shape) or any(w is not None and s != w for s, w in zip(arr.shape, shape, strict=True)):
        want = "x".join("N" if w is None else str(w) for w in shape) or "scalar"
        raise DmpError(f"{name}: shape {arr.shape}, expected {want}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DmpError(f"{name}: NaN or infinite value at index {tuple(int(i) for i in bad)}")
    return arr


def _unit(name: str, q: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(q, axis=-1)
    off = np.abs(norms - 1.0) > UNIT_TOLERANCE
    if np.any(off):
        i = int(np.argmax(off)) if q.ndim > 1 else None
        where = f" row {i}" if i is not None else ""
        val = float(norms[i]) if i is not None else float(norms)
        raise DmpError(f"{name}:{where} norm {val:.6g} is not a unit quaternion (tolerance {UNIT_TOLERANCE:g})")
    return q / norms[..., None]


@dataclass(frozen=True, eq=False)
class CartesianDemo:
    """A sampled Cartesian trajectory: times (T,) s, positions (T, 3) m, unit quaternions (T, 4).

    Quaternions are w-first. On construction the arrays are copied as float64, quaternions are
    renormalised (after the unit check) and made sign-continuous (q and -q are one orientation;
    a recording that flips hemisphere would otherwise show a spurious 360 degree turn).
    Refused with :class:`DmpError`: wrong shapes, NaN/inf, fewer than ``MIN_SAMPLES`` samples,
    times not strictly increasing, non-unit quaternions.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray

    def __post_init__(self) -> None:
        t = _array("times", self.times, (None,))
        n = len(t)
        p = _array("positions", self.positions, (n, 3))
        q = _unit("quaternions", _array("quaternions", self.quaternions, (n, 4)))
        if n < MIN_SAMPLES:
            raise DmpError(f"times: {n} samples, at least {MIN_SAMPLES} are needed")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0))
            raise DmpError(f"times: not strictly increasing at sample {i + 1} ({t[i]!r} then {t[i + 1]!r})")
        # sign continuity: flip each sample into the hemisphere of its predecessor
        flips = np.cumsum(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0.0) % 2
        q[1:][flips == 1] *= -1.0
        for name, arr in (("times", t), ("positions", p), ("quaternions", q)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def duration(self) -> float:
        """Time from the first sample to the last, s."""
        return float(self.times[-1] - self.times[0])

    @property
    def rate_hz(self) -> float:
        """Mean sampling rate, Hz."""
        return (len(self.times) - 1) / self.duration


def _basis(n_weights: int) -> tuple[np.ndarray, np.ndarray]:
    # centres equally spaced in time, widths so that neighbours cross at OVERLAP
    centres = np.exp(-ALPHA_X * np.arange(n_weights) / (n_weights - 1))
    widths = np.empty(n_weights)
    widths[:-1] = -math.log(OVERLAP) / np.diff(centres) ** 2
    widths[-1] = widths[-2]
    return centres, widths


def design_matrix(times: np.ndarray, tau0: float, n_weights: int) -> np.ndarray:
    """Rows ``x(s_k)`` (T, n_weights) of the forcing term at times ``times`` (from 0) for ``tau0``."""
    centres, widths = _basis(n_weights)
    s = np.exp(-ALPHA_X * np.asarray(times, dtype=float) / tau0)
    psi = np.exp(-widths * (s[:, None] - centres) ** 2)
    return s[:, None] * psi / psi.sum(axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class RegressionTerms:
    """What eq. 13 needs of one demonstration: targets are ``fp - az bz g_p`` and
    ``fo - az bz 2 log(g_o * conj(q))`` row by row, regressed on ``x``.

    ``x`` (T, N) the kernel rows, ``fp`` (T, 3) = tau0^2 p'' + az tau0 p' + az bz p,
    ``fo`` (T, 3) = tau0^2 w' + az tau0 w, ``q`` (T, 4) the demonstration's quaternions.
    """

    x: np.ndarray
    fp: np.ndarray
    fo: np.ndarray
    q: np.ndarray


def _derivatives(demo: CartesianDemo) -> tuple[np.ndarray, ...]:
    # numerically as movement_primitives' imitate does (np.gradient, zero final velocity and
    # acceleration), so a one-demonstration regression reproduces its fit exactly
    t = demo.times - demo.times[0]
    dt = np.gradient(t)[:, None]
    pd = np.gradient(demo.positions, axis=0) / dt
    pd[-1] = 0.0
    pdd = np.gradient(pd, axis=0) / dt
    pdd[-1] = 0.0
    q = demo.quaternions
    w = np.empty((len(t), 3))
    w[0] = quat.rotvec(quat.mul(q[1], quat.conj(q[0])))
    w[1:-1] = quat.rotvec(quat.mul(q[2:], quat.conj(q[:-2]))) / 2.0
    w[-1] = quat.rotvec(quat.mul(q[-1], quat.conj(q[-2])))
    w /= dt
    w[-1] = 0.0
    wd = np.gradient(w, axis=0) / dt
    wd[-1] = 0.0
    return t, pd, pdd, w, wd


@dataclass(frozen=True, eq=False)
class CartesianDmp:
    """A Cartesian DMP: forcing-term weights for position and orientation (3, N) each, the
    duration ``tau0`` (s), start and goal poses (positions m, quaternions w-first), the gains,
    and (when fitted) the demonstration it encodes, which the generalisation regresses on.
    """

    weights_position: np.ndarray
    weights_orientation: np.ndarray
    tau0: float
    start_position: np.ndarray
    start_orientation: np.ndarray
    goal_position: np.ndarray
    goal_orientation: np.ndarray
    alpha_z: float = ALPHA_Z
    beta_z: float = BETA_Z
    demo: CartesianDemo | None = None

    def __post_init__(self) -> None:
        wp = _array("weights_position", self.weights_position, (3, None))
        n = wp.shape[1]
        if n < 2:
            raise DmpError(f"weights_position: {n} weights per dimension, at least 2 are needed")
        fields = {
            "weights_position": wp,
            "weights_orientation": _array("weights_orientation", self.weights_orientation, (3, n)),
            "start_position": _array("start_position", self.start_position, (3,)),
            "start_orientation": _unit("start_orientation", _array("start_orientation", self.start_orientation, (4,))),
            "goal_position": _array("goal_position", self.goal_position, (3,)),
            "goal_orientation": _unit("goal_orientation", _array("goal_orientation", self.goal_orientation, (4,))),
        }
        for name in ("tau0", "alpha_z", "beta_z"):
            value = float(_array(name, getattr(self, name), ()))
            if value <= 0.0:
                raise DmpError(f"{name}: {value!r} must be positive")
            object.__setattr__(self, name, value)
        if self.demo is not None and not isinstance(self.demo, CartesianDemo):
            raise DmpError(f"demo: a CartesianDemo or None, not {type(self.demo).__name__}")
        for name, arr in fields.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_weights(self) -> int:
        """Kernels per dimension (N)."""
        return int(self.weights_position.shape[1])

    # -- encoding -----------------------------------------------------------------------------

    @classmethod
    def fit(
        cls,
        demo: CartesianDemo,
        n_weights: int = 30,
        regularization: float = 0.0,
        min_rate_hz: float = MIN_RATE_HZ,
    ) -> CartesianDmp:
        """Encode ``demo``: ``tau0`` is its duration, the goals its last pose (seed 001 section
        III), the weights the least-squares fit of eq. 13's rows for this one demonstration.

        The demo must be sampled at ``min_rate_hz`` or faster (mean rate) and have at least
        ``n_weights`` samples.
        """
        if not isinstance(demo, CartesianDemo):
            raise DmpError(f"demo: a CartesianDemo, not {type(demo).__name__}")
        if not isinstance(n_weights, int) or isinstance(n_weights, bool) or n_weights < 2:
            raise DmpError(f"n_weights: {n_weights!r} must be an integer >= 2")
        if len(demo.times) < n_weights:
            raise DmpError(f"times: {len(demo.times)} samples for {n_weights} weights per dimension")
        if not (regularization >= 0.0 and math.isfinite(regularization)):
            raise DmpError(f"regularization: {regularization!r} must be finite and >= 0")
        if demo.rate_hz < min_rate_hz * 0.99:  # 1% for timestamp jitter
            raise DmpError(f"times: sampled at {demo.rate_hz:.1f} Hz, at least {min_rate_hz:g} Hz is needed")
        t = demo.times - demo.times[0]
        mp = CartesianDMP(
            execution_time=float(t[-1]), dt=float(np.median(np.diff(t))),
            n_weights_per_dim=n_weights, int_dt=INT_DT, alpha_y=ALPHA_Z, beta_y=BETA_Z,
        )
        mp.imitate(t, np.hstack((demo.positions, demo.quaternions)), regularization_coefficient=regularization)
        w = mp.get_weights().reshape(2, 3, n_weights)
        return cls(
            weights_position=w[0], weights_orientation=w[1], tau0=float(t[-1]),
            start_position=demo.positions[0], start_orientation=demo.quaternions[0],
            goal_position=demo.positions[-1], goal_orientation=demo.quaternions[-1], demo=demo,
        )

    def regression_terms(self) -> RegressionTerms:
        """The demonstration's rows of eq. 13 (needs the demo: fitted DMPs carry it)."""
        if self.demo is None:
            raise DmpError("demo: this DMP carries no demonstration to regress on")
        t, pd, pdd, w, wd = _derivatives(self.demo)
        a, b, tau = self.alpha_z, self.beta_z, self.tau0
        return RegressionTerms(
            x=design_matrix(t, tau, self.n_weights),
            fp=tau**2 * pdd + a * tau * pd + a * b * self.demo.positions,
            fo=tau**2 * wd + a * tau * w,
            q=self.demo.quaternions,
        )

    # -- decoding -----------------------------------------------------------------------------

    def reproduce(
        self,
        dt: float = 0.01,
        goal_position: np.ndarray | None = None,
        goal_orientation: np.ndarray | None = None,
        tau: float | None = None,
        start_position: np.ndarray | None = None,
        start_orientation: np.ndarray | None = None,
    ) -> CartesianDemo:
        """Integrate the DMP from rest at the start pose; samples every ``dt`` s from 0 to ``tau``.

        ``goal_*`` and ``start_*`` default to the DMP's own, ``tau`` to ``tau0`` (a longer
        ``tau`` is the same path, slower). Euler integration at 1 ms (or ``dt`` if smaller).
        """
        tau = self.tau0 if tau is None else float(_array("tau", tau, ()))
        dt = float(_array("dt", dt, ()))
        if tau <= 0.0:
            raise DmpError(f"tau: {tau!r} must be positive")
        if not 0.0 < dt <= tau / (MIN_SAMPLES - 1):
            raise DmpError(f"dt: {dt!r} must be positive and give at least {MIN_SAMPLES} samples over tau={tau:g}")
        gp = self.goal_position if goal_position is None else _array("goal_position", goal_position, (3,))
        go = self.goal_orientation if goal_orientation is None else _unit(
            "goal_orientation", _array("goal_orientation", goal_orientation, (4,)))
        sp = self.start_position if start_position is None else _array("start_position", start_position, (3,))
        so = self.start_orientation if start_orientation is None else _unit(
            "start_orientation", _array("start_orientation", start_orientation, (4,)))
        mp = CartesianDMP(
            execution_time=tau, dt=dt, n_weights_per_dim=self.n_weights,
            int_dt=min(INT_DT, dt), alpha_y=self.alpha_z, beta_y=self.beta_z,
        )
        mp.set_weights(np.concatenate((self.weights_position.ravel(), self.weights_orientation.ravel())))
        mp.configure(start_y=np.concatenate((sp, so)), goal_y=np.concatenate((gp, go)))
        times, y = mp.open_loop(step_function=_POSITION_STEP, quaternion_step_function=_ORIENTATION_STEP)
        keep = times <= tau + 1e-9 * max(1.0, tau)  # arange(0, tau + dt, dt) may overshoot by one
        return CartesianDemo(times=times[keep], positions=y[keep, :3], quaternions=y[keep, 3:])

    # -- plain arrays -------------------------------------------------------------------------

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain float arrays (and the demo's, if any) for ``np.savez``; see :meth:`from_arrays`."""
        out = {
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "weights_position": np.array(self.weights_position),
            "weights_orientation": np.array(self.weights_orientation),
            "tau0": np.array(self.tau0),
            "start_position": np.array(self.start_position),
            "start_orientation": np.array(self.start_orientation),
            "goal_position": np.array(self.goal_position),
            "goal_orientation": np.array(self.goal_orientation),
            "alpha_z": np.array(self.alpha_z),
            "beta_z": np.array(self.beta_z),
        }
        if self.demo is not None:
            out["demo_times"] = np.array(self.demo.times)
            out["demo_positions"] = np.array(self.demo.positions)
            out["demo_quaternions"] = np.array(self.demo.quaternions)
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> CartesianDmp:
        """The DMP :meth:`to_arrays` gave (keys it does not know are ignored, so a caller may keep
        its own arrays beside these); a missing key, bad shape or value is a :class:`DmpError`."""
        if not isinstance(arrays, Mapping):
            raise DmpError(f"arrays: a mapping of name to array, not {type(arrays).__name__}")
        required = ("format_version", "weights_position", "weights_orientation", "tau0", "start_position",
                    "start_orientation", "goal_position", "goal_orientation", "alpha_z", "beta_z")
        missing = [k for k in required if k not in arrays]
        if missing:
            raise DmpError(f"{missing[0]}: missing (a DMP's arrays need {', '.join(required)})")
        version = _array("format_version", arrays["format_version"], ())
        if version != FORMAT_VERSION:
            raise DmpError(f"format_version: {version:g}, this version reads {FORMAT_VERSION}")
        demo_keys = ("demo_times", "demo_positions", "demo_quaternions")
        present = [k in arrays for k in demo_keys]
        demo = None
        if any(present):
            if not all(present):
                raise DmpError(f"{demo_keys[present.index(False)]}: missing (the demo needs all of {', '.join(demo_keys)})")
            demo = CartesianDemo(times=arrays["demo_times"], positions=arrays["demo_positions"],
                                 quaternions=arrays["demo_quaternions"])
        return cls(**{k: arrays[k] for k in required[1:]}, demo=demo)
