"""Failure-context features: contact point from F/T, instance-mask features, PCA context.

The features of seed 000 (*Determining exception context in assembly operations from
multimodal data*, sections 3.4 and 3.6) and seed 001 (*Learning of exception strategies in
assembly tasks*, section IV), each a plain numpy function named for its equations:

- :func:`contact_point` (eq. 1), :func:`contact_point_on_box` (eq. 1 with alpha chosen on the
  part's surface), :func:`contact_features` (eq. 2 over a contact phase);
- :func:`bbox_features` (eq. 3-5), :func:`mask_orientation` (eq. 6, PCA of the mask),
  :func:`mask_area` (eq. 7), :func:`mean_mask` (eq. 8), :func:`positive_difference` (eq. 9),
  :func:`mask_features` (eq. 10);
- :class:`PCAContext` (seed 001 eq. 7-10, torques scaled x10).

Frames and signs follow docs/protocol.md section 5: a wrench is what the environment exerts
on the body the sensor carries, torque about the sensor origin, in the sensor frame. So for a
force ``F`` applied at ``r`` the sensor reads ``T = r x F``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: the value of a geometric mask feature whose mask is empty (trees split it off like any value)
MISSING = -1.0
#: names of the 9 values of :func:`mask_features`, in eq. 10 order
MASK_FEATURES: tuple[str, ...] = ("cx", "cy", "w", "h", "phi", "area", "dcx", "dcy", "darea")
#: names of the 3 values of :func:`contact_features` (eq. 2)
CONTACT_FEATURES: tuple[str, ...] = ("rx", "ry", "rz")


# -- force/torque: contact point (seed 000 section 3.4) ----------------------------------------


def _split(force: Sequence[float], torque: Sequence[float]) -> tuple[np.ndarray, np.ndarray, float]:
    F = np.asarray(force, dtype=np.float64).reshape(3)
    T = np.asarray(torque, dtype=np.float64).reshape(3)
    f2 = float(F @ F)
    if not np.isfinite(f2) or not np.isfinite(T).all():
        raise ValueError("force and torque must be finite")
    if f2 == 0.0:
        raise ValueError("no force: the contact line is undefined")
    return F, T, f2


def contact_line(force: Sequence[float], torque: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The line of action of eq. 1: ``(r0, u)`` with ``r0 = F x T / |F|^2`` (the point of the
    line nearest the sensor origin) and ``u = F / |F|``; every ``r0 + alpha u`` gives the same
    torque ``r x F = T`` (when ``T`` is perpendicular to ``F``, as a single contact force makes it)."""
    F, T, f2 = _split(force, torque)
    return np.cross(F, T) / f2, F / np.sqrt(f2)


def contact_point(force: Sequence[float], torque: Sequence[float], alpha: float = 0.0) -> np.ndarray:
    """Eq. 1: ``r(alpha) = F x T / |F|^2 + alpha F / |F|`` (m, sensor frame)."""
    r0, u = contact_line(force, torque)
    return r0 + alpha * u


def box_alpha(
    r0: np.ndarray, u: np.ndarray, box_min: Sequence[float], box_max: Sequence[float]
) -> float:
    """The ``alpha`` at which the line ``r0 + alpha u`` enters the box ``[box_min, box_max]``.

    The force is the environment's push *on* the part, so at the contact point it points into
    the part: the contact is where the line, followed along ``+u``, enters the part's volume
    (slab method). A line that misses the box (noise, a contact off the modelled shape) takes
    the ``alpha`` of its point nearest the box centre.
    """
    lo = np.asarray(box_min, dtype=np.float64)
    hi = np.asarray(box_max, dtype=np.float64)
    t_enter, t_exit = -np.inf, np.inf
    for k in range(3):
        if abs(u[k]) < 1e-12:
            if r0[k] < lo[k] or r0[k] > hi[k]:
                t_enter, t_exit = np.inf, -np.inf
                break
            continue
        a, b = (lo[k] - r0[k]) / u[k], (hi[k] - r0[k]) / u[k]
        t_enter, t_exit = max(t_enter, min(a, b)), min(t_exit, max(a, b))
    if t_enter <= t_exit:
        return float(t_enter)
    return float(u @ ((lo + hi) / 2 - r0))


def contact_point_on_box(
    force: Sequence[float], torque: Sequence[float], box_min: Sequence[float], box_max: Sequence[float]
) -> np.ndarray:
    """Eq. 1 with ``alpha`` chosen so that ``r`` lies on the part's surface: the part is the
    axis-aligned box ``[box_min, box_max]`` in the sensor frame (see :func:`peg_box`) and
    ``alpha`` is :func:`box_alpha` (where the line of action enters the part)."""
    r0, u = contact_line(force, torque)
    return r0 + box_alpha(r0, u, box_min, box_max) * u


def peg_box(
    size: float, length: float, grasp_from_top: float, sensor_origin: Sequence[float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """The grasped peg's bounding box in the wrist sensor frame, from the cell's part geometry
    (``hardware.sim.peg``: side or diameter ``size``, ``length``, ``grasp_from_top``).

    The TCP frame's z points out of the gripper, so the peg spans ``z`` from
    ``-grasp_from_top`` (its top, inside the fingers) to ``length - grasp_from_top`` (its end
    face); the sensor frame has the TCP's axes with its origin at ``sensor_origin`` (TCP frame).
    """
    o = np.asarray(sensor_origin, dtype=np.float64)
    h = size / 2
    lo = np.array([-h, -h, -grasp_from_top]) - o
    hi = np.array([h, h, length - grasp_from_top]) - o
    return lo, hi


def contact_features(
    wrenches: np.ndarray,
    box_min: Sequence[float],
    box_max: Sequence[float],
    *,
    force_min: float = 1.0,
    window: int = 5,
) -> np.ndarray:
    """Eq. 2: ``f_FT = (r_x, r_y, r_z)`` of one attempt, from its wrench series ``(n, 6)``.

    Seed 000 takes one contact point per attempt, from the measurements captured when the
    insertion stopped (the force threshold tripped). The contact phase is the samples whose
    force exceeds ``force_min`` (N); the feature is the component-wise median of
    :func:`contact_point_on_box` over its last ``window`` samples (``window=1``: the stop
    sample alone, as in the paper; a few samples damp sensor noise). No contact at all gives
    ``(MISSING, MISSING, MISSING)``.
    """
    W = np.asarray(wrenches, dtype=np.float64)
    if W.ndim != 2 or W.shape[1] != 6:
        raise ValueError(f"wrenches must have shape (n, 6), got {W.shape}")
    if window < 1:
        raise ValueError("window must be at least 1")
    norms = np.linalg.norm(W[:, :3], axis=1)
    contact = np.flatnonzero(norms > force_min)
    if contact.size == 0:
        return np.full(3, MISSING)
    points = [contact_point_on_box(W[i, :3], W[i, 3:], box_min, box_max) for i in contact[-window:]]
    return np.median(np.asarray(points), axis=0)


# -- vision: instance-mask features (seed 000 section 3.6) --------------------------------------


def _mask(mask: np.ndarray) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"a mask is a 2-D array (rows, columns), got shape {m.shape}")
    return m.astype(bool, copy=False)


def bbox_features(mask: np.ndarray) -> tuple[float, float, float, float]:
    """Eq. 3-5: ``(c_x, c_y, w, h)`` of the mask's bounding box, in pixels.

    ``x`` is the column and ``y`` the row; pixel ``(x, y)`` covers ``[x, x+1) x [y, y+1)``, so
    the corners are ``x1 = min column``, ``x2 = max column + 1`` (likewise for rows), ``w = x2 -
    x1`` is the number of columns spanned and ``c = ((x1 + x2)/2, (y1 + y2)/2)``. An empty mask
    gives ``MISSING`` centre and zero size.
    """
    m = _mask(mask)
    rows = np.flatnonzero(m.any(axis=1))
    cols = np.flatnonzero(m.any(axis=0))
    if rows.size == 0:
        return MISSING, MISSING, 0.0, 0.0
    x1, x2 = float(cols[0]), float(cols[-1] + 1)
    y1, y2 = float(rows[0]), float(rows[-1] + 1)
    return (x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1


def mask_orientation(mask: np.ndarray) -> float:
    """Eq. 6: the orientation ``phi`` (rad) of the mask's first principal component.

    PCA of the pixel coordinates ``(x, y)``: ``phi = atan2(e_y, e_x)`` of the eigenvector of the
    largest eigenvalue of their covariance, in closed form ``phi = atan2(2 s_xy, s_xx - s_yy) / 2``,
    in ``(-pi/2, pi/2]`` (a principal direction has no sign). Measured from the image's +x
    (columns) toward +y (rows, i.e. downward). An isotropic mask gives 0; an empty one MISSING.
    """
    m = _mask(mask)
    ys, xs = np.nonzero(m)
    if xs.size == 0:
        return MISSING
    dx, dy = xs - xs.mean(), ys - ys.mean()
    sxx, syy, sxy = float(dx @ dx), float(dy @ dy), float(dx @ dy)
    phi = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    return float(np.pi / 2 if phi <= -np.pi / 2 else phi)


def mask_area(mask: np.ndarray) -> float:
    """Eq. 7: ``a = sum m(x, y)``, the number of mask pixels."""
    return float(np.count_nonzero(_mask(mask)))


def mean_mask(masks: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Eq. 8: the element-wise mean of the masks of the no-error examples, in ``[0, 1]``."""
    stack = np.asarray(masks)
    if stack.ndim != 3 or stack.shape[0] == 0:
        raise ValueError(f"masks must be a non-empty stack (n, rows, columns), got shape {stack.shape}")
    return stack.astype(bool).mean(axis=0)


def positive_difference(mask: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Eq. 9: the binary mask of ``M - M_mean > 0`` (what this mask covers beyond the average
    no-error mask)."""
    m = _mask(mask)
    mean = np.asarray(mean, dtype=np.float64)
    if mean.shape != m.shape:
        raise ValueError(f"mask {m.shape} and mean mask {mean.shape} differ in shape")
    return (m.astype(np.float64) - mean) > 0


def mask_features(mask: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Eq. 10: ``f_s = [c_x, c_y, w, h, phi, a, c_diff_x, c_diff_y, a_diff]`` of one object's
    mask against the mean no-error mask of that object (:data:`MASK_FEATURES`). The difference
    segment's centre and area are eq. 3 and 7 of :func:`positive_difference`."""
    cx, cy, w, h = bbox_features(mask)
    diff = positive_difference(mask, mean)
    dcx, dcy, _, _ = bbox_features(diff)
    return np.array([cx, cy, w, h, mask_orientation(mask), mask_area(mask), dcx, dcy, mask_area(diff)])


def mask_feature_names(obj: str) -> tuple[str, ...]:
    """Feature names (``sensor.channel``) of :func:`mask_features` for object ``obj``."""
    return tuple(f"{obj}.{n}" for n in MASK_FEATURES)


# -- force/torque: PCA context (seed 001 section IV) -------------------------------------------


@dataclass(frozen=True)
class PCAContext:
    """Seed 001 eq. 7-10: the PCA context of the F/T vector ``h = [F, T]`` at failure.

    ``mean`` is ``h_bar`` and ``components`` the ``6 x p`` matrix ``V_p``, both of scaled
    vectors (torques times ``torque_scale``, 10 in seed 001 "due to the different metric").
    """

    mean: np.ndarray
    components: np.ndarray
    singular_values: np.ndarray
    torque_scale: float = 10.0

    @classmethod
    def fit(
        cls, H: np.ndarray, *, p: int | None = None, energy: float = 0.95, torque_scale: float = 10.0
    ) -> PCAContext:
        """Eq. 7-8 on the failures' wrenches ``H`` (m, 6): ``Z = H - h_bar = U S V^T``.

        ``p`` (the kept directions) is given, or the smallest number whose singular values
        carry ``energy`` of ``sum sigma_j^2`` (seed 001 keeps the directions whose singular
        values stand out; one did in its experiment, the rest were near zero).
        """
        H = np.asarray(H, dtype=np.float64)
        if H.ndim != 2 or H.shape[1] != 6 or H.shape[0] < 2:
            raise ValueError(f"H must have shape (m >= 2, 6), got {H.shape}")
        if not np.isfinite(H).all():
            raise ValueError("H must be finite")
        Hs = H * np.array([1.0, 1.0, 1.0, torque_scale, torque_scale, torque_scale])
        mean = Hs.mean(axis=0)
        _, s, Vt = np.linalg.svd(Hs - mean, full_matrices=False)
        if p is None:
            total = float((s**2).sum())
            if total == 0.0:
                p = 1
            else:
                p = int(np.searchsorted(np.cumsum(s**2) / total, energy - 1e-12) + 1)
        if not 1 <= p <= len(s):
            raise ValueError(f"p must be in 1..{len(s)}, got {p}")
        return cls(mean, Vt[:p].T.copy(), s, torque_scale)

    def transform(self, h: np.ndarray) -> np.ndarray:
        """Eq. 9-10: ``c = (h - h_bar) V_p`` for one wrench ``(6,)`` or rows ``(n, 6)``."""
        h = np.asarray(h, dtype=np.float64)
        scale = np.array([1.0, 1.0, 1.0, self.torque_scale, self.torque_scale, self.torque_scale])
        return (h * scale - self.mean) @ self.components
