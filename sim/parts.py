"""Generated URDF models of the peg and of the part with the hole.

The hole part is built from primitive pieces so that pybullet's contact stays exact:
a floor box and, around the hole, one convex prism per side (square hole) or per sector (round
hole, a ring of 32) from the floor up the wall and along the rim chamfer; without a chamfer, wall
boxes (square) or plain sector prisms (round). Its frame has its origin at the centre of the
back (bottom) face and z out of the hole's opening; the opening is at ``z = thickness``.
The peg's frame has its origin at the nominal tip and z along the peg towards its top.

A ``ring`` (seed 000's copper sliding ring) is a round peg with two lugs, boxes on opposite
sides (at world +y and -y once grasped: :func:`_lugs`); its hole part is the round hole with, for each lug, a notch: the rim's sectors over
the lug's angle stop ``notch_depth`` below the rim, and the square frame around the ring of
sectors stands back far enough to leave the notch room for the lug. A ring goes home only if
its body enters the hole and both lugs their notches. A bent ring (the bad part) has one lug
twisted out of line about the ring's axis, so that lug lands on the rim beside its notch and
the ring stays proud. The deformation is plastic and rigid: the bent ring is one rigid body of
another shape, with no elastic give (docs/sim.md, "The ring", says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from sim.config import HoleConfig, HolePartConfig, LugConfig, PegConfig

ROUND_SEGMENTS = 32
DEFAULT_OVERSIZE = 0.001  # m over the nominal peg size: bigger than any allowed clearance
DEFAULT_BEND = 0.002  # m of lateral tip displacement of a bent peg
DEFAULT_LUG_TWIST = 0.005  # m of tangential displacement of a bent ring's lug
LUG_SLACK = 0.001  # m of room beside a lug in its notch (each side, at the hole's wall)
LUG_ROOM = 0.0025  # m between a lug's end and the frame that closes its notch
# pybullet's URDF importer gives convex-hull meshes a 1 mm collision margin (the hull is
# inflated by it); the mesh pieces are drawn that much smaller so their surfaces end up exact.
MESH_MARGIN = 0.001
_SLOPE_SHIFT = MESH_MARGIN * math.sqrt(2.0)  # horizontal shift of a 45 degree face by the margin
# The margin also rounds every edge of a mesh piece by its radius. A chamfer piece that ended at
# the chamfer's foot therefore left the wall's top exposed as a ~0.6 mm flat ring (the rounded
# foot stood 0.4 mm back from the wall), and any sharp box edge near the foot stood out of the
# rounding and held a peg's edge. So with a chamfer each side of the hole is ONE convex piece
# from inside the floor to the rim: its inner face goes straight up the wall and then along the
# chamfer, and the margin rounds only the 135 degree edge at the chamfer's foot (0.08 mm inside
# the sharp corner).


@dataclass(frozen=True)
class PegGeometry:
    """What the rest of the sim needs to know about the peg that was built."""

    urdf: Path
    size: float
    length: float
    tip: tuple[float, float, float]  # physical tip in the peg frame (differs when bent)


@dataclass(frozen=True)
class HoleGeometry:
    """What the rest of the sim needs to know about the hole part that was built."""

    urdf: Path
    half_opening: float  # half the hole size (square side or diameter) + clearance / 2
    chamfer: float
    depth: float
    thickness: float
    com: tuple[float, float, float]  # centre of mass in the part frame


def _box_inertia(m: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)


def _inertial(mass: float, com: tuple[float, float, float], inertia: tuple[float, float, float]) -> str:
    ix, iy, iz = inertia
    return (
        f'<inertial><origin xyz="{com[0]:.6f} {com[1]:.6f} {com[2]:.6f}"/><mass value="{mass:.6f}"/>'
        f'<inertia ixx="{ix:.8f}" iyy="{iy:.8f}" izz="{iz:.8f}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _box(center: tuple[float, float, float], size: tuple[float, float, float], rpy: tuple[float, float, float] = (0, 0, 0), color: str = "") -> str:
    geo = f'<geometry><box size="{size[0]:.6f} {size[1]:.6f} {size[2]:.6f}"/></geometry>'
    org = f'<origin xyz="{center[0]:.6f} {center[1]:.6f} {center[2]:.6f}" rpy="{rpy[0]:.6f} {rpy[1]:.6f} {rpy[2]:.6f}"/>'
    return f"<collision>{org}{geo}</collision><visual>{org}{geo}{color}</visual>"


def _mesh(path: Path, vertices: list[tuple[float, float, float]], color: str) -> str:
    """A convex prism given by its 8 vertices, written as an OBJ (pybullet uses its hull)."""
    faces = [(1, 2, 3, 4), (5, 8, 7, 6), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 8, 4), (4, 8, 5, 1)]
    return _obj(path, vertices, faces, color)


def _prism(path: Path, front: list[tuple[float, float, float]], back: list[tuple[float, float, float]], color: str) -> str:
    """A convex prism between two polygons with corresponding vertices (pybullet uses its hull)."""
    n = len(front)
    faces = [tuple(range(n, 0, -1)), tuple(range(n + 1, 2 * n + 1))]
    faces += [(i + 1, (i + 1) % n + 1, (i + 1) % n + n + 1, i + n + 1) for i in range(n)]
    return _obj(path, front + back, faces, color)


def _rim_profile(a: float, z_floor: float, z_foot: float, top: float) -> list[tuple[float, float]]:
    """The drawn (margin-shrunk) inner edge of a wall piece: ``(distance from the hole's axis,
    z)`` upwards, for a wall at ``a`` from one margin inside the floor (``z_floor``: the floor's
    top) to a 45 degree chamfer from ``z_foot`` up to ``top``."""
    m = MESH_MARGIN
    # the slope, drawn one margin inside: x = a + sqrt(2) m + (z - z_foot); it meets the skirt's
    # drawn face x = a + m at z_foot - (sqrt(2) - 1) m
    knee = z_foot - (_SLOPE_SHIFT - m)
    return [(a + m, z_floor), (a + m, knee), (a + _SLOPE_SHIFT + (top - m - z_foot), top - m)]


def _obj(path: Path, vertices: list[tuple[float, float, float]], faces: list[tuple[int, ...]], color: str) -> str:
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += ["f " + " ".join(str(i) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")
    # relative to the URDF: pybullet's URDF reader fails on files past about 19 kB
    geo = f'<geometry><mesh filename="{path.name}"/></geometry>'
    return f"<collision>{geo}</collision><visual>{geo}{color}</visual>"


def _rotate_side(side: str, pts: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    """Points built for the +x side of a square hole, turned to ``side``."""
    c, s1, s2, d = {"+x": (1, 0, 0, 1), "-x": (-1, 0, 0, -1), "+y": (0, -1, 1, 0), "-y": (0, 1, -1, 0)}[side]
    return [(c * x + s1 * y, s2 * x + d * y, z) for x, y, z in pts]


def _sector_rim(k: int, n: int, profile: list[tuple[float, float]], r1: float, top: float) -> tuple[list, list]:
    """One sector of a round hole's rim: the two end polygons of ``profile`` (apothem, z) and
    out to the apothem ``r1``."""
    half = math.pi / n
    t = math.tan(half)
    th = 2 * half * k
    ct, st = math.cos(th), math.sin(th)
    m = MESH_MARGIN
    sec = [*profile, (r1, top - m), (r1, profile[0][1])]

    def p(r: float, side: float, z: float) -> tuple[float, float, float]:
        x, y = r, side * r * t
        return (ct * x - st * y, st * x + ct * y, z)

    return [p(r, -1, z) for r, z in sec], [p(r, 1, z) for r, z in sec]


def _sector_piece(k: int, n: int, r0_bottom: float, r0_top: float, r1: float, z0: float, z1: float) -> list[tuple[float, float, float]]:
    """One sector of a ring of ``n`` around a round hole, inner radius sloping r0_bottom..r0_top."""
    half = math.pi / n
    t = math.tan(half)
    th = 2 * half * k
    ct, st = math.cos(th), math.sin(th)

    def p(r: float, side: float, z: float) -> tuple[float, float, float]:
        # polygon annulus: point at apothem r, tangential offset side * r * tan(half)
        x, y = r, side * r * t
        return (ct * x - st * y, st * x + ct * y, z)

    return [
        p(r0_bottom, -1, z0), p(r1, -1, z0), p(r1, 1, z0), p(r0_bottom, 1, z0),
        p(r0_top, -1, z1), p(r1, -1, z1), p(r1, 1, z1), p(r0_top, 1, z1),
    ]


def notched_sectors(n: int, a: float, lugs: LugConfig) -> set[int]:
    """The sectors of a ring of ``n`` around a round hole of radius ``a`` that a lug at +y or -y
    (with :data:`LUG_SLACK` beside it) overlaps: those are cut down to the notch floor."""
    half = math.pi / n
    psi = math.asin(min(1.0, (lugs.width / 2 + LUG_SLACK) / a))
    out = set()
    for k in range(n):
        th = 2 * half * k
        for phi in (math.pi / 2, 3 * math.pi / 2):
            gap = abs((th - phi + math.pi) % (2 * math.pi) - math.pi)
            if gap < psi + half:
                out.add(k)
    return out


def build_hole_part(
    out_dir: Path, part: HolePartConfig, hole: HoleConfig, peg_shape: str, peg_size: float, clearance: float, fixture: bool,
    lugs: LugConfig | None = None,
) -> HoleGeometry:
    """Write the hole part's URDF (with a fixed mount and a sensor joint when ``fixture``); a
    ``ring`` peg's part gets a notch for each of its ``lugs``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    hw, hl = part.size[0] / 2, part.size[1] / 2
    th, depth, ch = part.thickness, hole.depth, hole.chamfer
    a = (peg_size + clearance) / 2
    grey = '<material name="plate"><color rgba="0.55 0.57 0.6 1"/></material>'
    pieces = [_box((0, 0, (th - depth) / 2), (2 * hw, 2 * hl, th - depth), color=grey)]
    z_wall0, z_wall1 = th - depth, th - ch
    if peg_shape == "square":
        if z_wall1 > z_wall0 and ch <= 0:
            zc, hz = (z_wall0 + z_wall1) / 2, z_wall1 - z_wall0
            pieces.append(_box(((a + hw) / 2, 0, zc), (hw - a, 2 * hl, hz), color=grey))
            pieces.append(_box((-(a + hw) / 2, 0, zc), (hw - a, 2 * hl, hz), color=grey))
            pieces.append(_box((0, (a + hl) / 2, zc), (2 * a, hl - a, hz), color=grey))
            pieces.append(_box((0, -(a + hl) / 2, zc), (2 * a, hl - a, hz), color=grey))
        if ch > 0:
            prof = _rim_profile(a, z_wall0, z_wall1, th)
            m = MESH_MARGIN
            for i, (side, wx, wy) in enumerate((("+x", hw, hl), ("-x", hw, hl), ("+y", hl, hw), ("-y", hl, hw))):
                # inner profile, then out to the part's edge at the top and the bottom
                sec = [*prof, (wx - m, th - m), (wx - m, prof[0][1])]
                front = _rotate_side(side, [(x, -(wy - m), z) for x, z in sec])
                back = _rotate_side(side, [(x, wy - m, z) for x, z in sec])
                pieces.append(_prism(out_dir / f"chamfer{i}.obj", front, back, grey))
    else:
        n = ROUND_SEGMENTS
        # ring out to r1, then a square frame whose inner corners the ring covers
        r1 = 1.5 * (a + ch) + 0.003
        b = ((a + ch) + r1 / math.sqrt(2)) / 2
        notched: set[int] = set()
        if peg_shape == "ring":
            assert lugs is not None, "a ring needs its lugs"
            # the frame stands back past the lugs' ends; the ring of sectors still covers its corners
            b = peg_size / 2 + lugs.reach + LUG_ROOM
            r1 = max(r1, b * math.sqrt(2) + 0.0005)
            notched = notched_sectors(n, a, lugs)
        for k in range(n):
            if k in notched:  # the notch: the sector from the floor up to the notch's floor only
                m = MESH_MARGIN
                z_notch = th - hole.notch_depth
                pieces.append(_mesh(out_dir / f"notch{k}.obj", _sector_piece(k, n, a + m, a + m, r1, z_wall0 + m, z_notch - m), grey))
                continue
            if z_wall1 > z_wall0 and ch <= 0:
                m = MESH_MARGIN
                pieces.append(_mesh(out_dir / f"ring{k}.obj", _sector_piece(k, n, a + m, a + m, r1, z_wall0 + m, z_wall1 - m), grey))
            if ch > 0:
                front, back = _sector_rim(k, n, _rim_profile(a, z_wall0, z_wall1, th), r1, th)
                pieces.append(_prism(out_dir / f"rim{k}.obj", front, back, grey))
        zc, hz = (z_wall0 + th) / 2, depth
        pieces.append(_box(((b + hw) / 2, 0, zc), (hw - b, 2 * hl, hz), color=grey))
        pieces.append(_box((-(b + hw) / 2, 0, zc), (hw - b, 2 * hl, hz), color=grey))
        pieces.append(_box((0, (b + hl) / 2, zc), (2 * b, hl - b, hz), color=grey))
        pieces.append(_box((0, -(b + hl) / 2, zc), (2 * b, hl - b, hz), color=grey))
    com = (0.0, 0.0, th / 2)
    inertial = _inertial(part.mass, com, _box_inertia(part.mass, 2 * hw, 2 * hl, th))
    body = f'<link name="hole_part">{inertial}{"".join(pieces)}</link>'
    if fixture:
        mount = '<link name="mount"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        joint = '<joint name="fixture_ft" type="fixed"><parent link="mount"/><child link="hole_part"/><origin xyz="0 0 0"/></joint>'
        xml = f'<?xml version="1.0"?><robot name="hole_part">{mount}{body}{joint}</robot>'
    else:
        xml = f'<?xml version="1.0"?><robot name="hole_part">{body}</robot>'
    urdf = out_dir / "hole_part.urdf"
    urdf.write_text(xml, encoding="utf-8")
    return HoleGeometry(urdf=urdf, half_opening=a, chamfer=ch, depth=depth, thickness=th, com=com)


def _lugs(peg: PegConfig, size: float, twist: float, color: str) -> str:
    """A ring's two lugs, at its own +x and -x (``twist`` m turns the +x one about the axis).

    The peg's frame is turned 90 degrees about its axis from the TCP's (the hand's grasp
    frame), so with the cells' home pose (TCP x along world x) the lugs stand at world -y and
    +y, where the hole part has its notches."""
    lugs = peg.lugs
    assert lugs is not None
    r = size / 2
    inset = 0.001  # into the ring's body, so that lug and ring are one solid
    span = lugs.reach + inset
    zc = lugs.from_tip + lugs.height / 2
    out = ""
    for phi, turn in ((0.0, twist / (r + lugs.reach / 2)), (math.pi, 0.0)):
        ang = phi + turn
        rc = r - inset + span / 2
        out += _box((rc * math.cos(ang), rc * math.sin(ang), zc), (span, lugs.width, lugs.height), (0, 0, ang), color)
    return out


def build_peg(out_dir: Path, peg: PegConfig, bad_part: str, amount: float) -> PegGeometry:
    """Write the peg's URDF; ``bad_part`` 'oversize' widens it, 'bent' kinks its lower half
    (a ring: twists one lug out of line by ``amount``, default :data:`DEFAULT_LUG_TWIST`)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    size, length = peg.size, peg.length
    if bad_part == "oversize":
        size += amount or DEFAULT_OVERSIZE
    orange = '<material name="peg"><color rgba="0.95 0.55 0.1 1"/></material>'

    def shape(center: tuple[float, float, float], h: float, rpy: tuple[float, float, float] = (0, 0, 0)) -> str:
        if peg.shape == "square":
            return _box(center, (size, size, h), rpy, orange)
        org = f'<origin xyz="{center[0]:.6f} {center[1]:.6f} {center[2]:.6f}" rpy="{rpy[0]:.6f} {rpy[1]:.6f} {rpy[2]:.6f}"/>'
        geo = f'<geometry><cylinder radius="{size / 2:.6f}" length="{h:.6f}"/></geometry>'
        return f"<collision>{org}{geo}</collision><visual>{org}{geo}{orange}</visual>"

    tip = (0.0, 0.0, 0.0)
    if peg.shape == "ring":
        twist = (amount or DEFAULT_LUG_TWIST) if bad_part == "bent" else 0.0
        copper = '<material name="lugs"><color rgba="0.85 0.45 0.2 1"/></material>'
        pieces = shape((0, 0, length / 2), length) + _lugs(peg, size, twist, copper)
    elif bad_part == "bent":
        offset = amount or DEFAULT_BEND
        half = length / 2
        beta = math.asin(min(1.0, offset / half))
        # upper half straight, lower half rotated by beta about x at the middle
        lower_c = (0.0, (half / 2) * math.sin(beta), half - (half / 2) * math.cos(beta))
        pieces = shape((0, 0, 1.5 * half), half) + shape(lower_c, half, (beta, 0, 0))
        tip = (0.0, half * math.sin(beta), half - half * math.cos(beta))
    else:
        pieces = shape((0, 0, length / 2), length)
    inertial = _inertial(peg.mass, (0, 0, length / 2), _box_inertia(peg.mass, size, size, length))
    xml = f'<?xml version="1.0"?><robot name="peg"><link name="peg">{inertial}{pieces}</link></robot>'
    urdf = out_dir / "peg.urdf"
    urdf.write_text(xml, encoding="utf-8")
    return PegGeometry(urdf=urdf, size=size, length=length, tip=tip)
