"""Small quaternion helpers on plain tuples (x, y, z, w), pybullet's convention.

Plain floats, not numpy: these run once per physics step, where numpy's call overhead
on 4-vectors costs more than the arithmetic.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec = tuple[float, float, float]


def qmul(a: Quat, b: Quat) -> Quat:
    """The product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def qconj(q: Quat) -> Quat:
    """The inverse of a unit quaternion."""
    return (-q[0], -q[1], -q[2], q[3])


def qrotate(q: Quat, v: Vec) -> Vec:
    """Rotate vector ``v`` by unit quaternion ``q``."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 q_vec x v; v' = v + w t + q_vec x t
    tx = 2 * (y * vz - z * vy)
    ty = 2 * (z * vx - x * vz)
    tz = 2 * (x * vy - y * vx)
    return (
        vx + w * tx + y * tz - z * ty,
        vy + w * ty + z * tx - x * tz,
        vz + w * tz + x * ty - y * tx,
    )


def rotation_error(q_target: Quat, q: Quat) -> Vec:
    """World-frame rotation vector taking ``q`` to ``q_target`` (small-angle exact to 2nd order)."""
    e = qmul(q_target, qconj(q))
    s = 2.0 if e[3] >= 0 else -2.0
    return (s * e[0], s * e[1], s * e[2])


def qangle(a: Quat, b: Quat) -> float:
    """The angle (rad) between two orientations."""
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2.0 * math.acos(min(1.0, d))


def slerp(a: Quat, b: Quat, s: float) -> Quat:
    """Spherical interpolation from ``a`` (s=0) to ``b`` (s=1) along the short arc."""
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    if d < 0:
        b, d = (-b[0], -b[1], -b[2], -b[3]), -d
    if d > 0.9995:
        out = tuple(x + s * (y - x) for x, y in zip(a, b, strict=True))
    else:
        th = math.acos(d)
        sa, sb = math.sin((1 - s) * th), math.sin(s * th)
        k = 1.0 / math.sin(th)
        out = tuple((sa * x + sb * y) * k for x, y in zip(a, b, strict=True))
    n = math.sqrt(sum(c * c for c in out))
    return (out[0] / n, out[1] / n, out[2] / n, out[3] / n)


def qnormalize(q: tuple[float, ...]) -> Quat:
    """``q`` scaled to unit length; raises ValueError for a zero quaternion."""
    n = math.sqrt(sum(c * c for c in q))
    if n < 1e-9:
        raise ValueError("zero quaternion")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_from_axes(z_axis: Vec, x_axis: Vec) -> Quat:
    """The orientation whose z and x axes point along the given (orthonormal) world vectors."""
    zx, zy, zz = z_axis
    xx, xy, xz = x_axis
    yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    m = ((xx, yx, zx), (xy, yy, zy), (xz, yz, zz))
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)
    return qnormalize(q)


def integrate(q: Quat, w: Vec, dt: float) -> Quat:
    """Orientation ``q`` after turning at world angular velocity ``w`` for ``dt``."""
    ang = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2) * dt
    if ang < 1e-12:
        return q
    k = math.sin(ang / 2) / (ang / dt)
    dq = (w[0] * k, w[1] * k, w[2] * k, math.cos(ang / 2))
    return qnormalize(qmul(dq, q))
