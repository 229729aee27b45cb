"""Collisions with the true shapes: the drone's hull against Bullet's cylinders and boxes.

At every executed waypoint the original asks PyBullet whether the drone's body (the hull of its
URDF cylinder, posed by the waypoint's tilt) touches any obstacle or the floor
(``getClosestPoints(..., 0.0)``). Bullet's shapes carry a collision margin m = 0.001: the hull is
grown by m, the implicit cylinders and boxes are shrunk by m and grown again (their edges are
rounded). Two shapes touch iff the distance between their *cores* is below 2m, and that is
the predicate here:

- boxes, where the drone is over a face's interior: the face's plane distance of the hull's
  extreme vertex (exact: the closest box point is on that face);
- cylinders, where the whole hull lies within the axial slab of the cylinder's core: the
  distance from the axis line to the hull (0 if the line crosses it, else the nearest of its 96
  edges) minus the core radius (exact: the closest cylinder point is on its side);
- anywhere else (near a cylinder's end, a box's edge): GJK on the cores with exact support
  functions, iterated until the decision is certain or the bounds meet to 1e-10.

A bounding sphere (radius 0.30414 + 2m around the drone's centre) and the inscribed ball
(radius 0.05) settle most pairs first. Everything is in the numba-compilable subset of Python.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .meshes import COLLISION_MARGIN, DRONE_HALF_HEIGHT, DRONE_HULL_XY, drone_hull_vertices

__all__ = [
    "CULL_SLACK",
    "HULL",
    "TOUCH",
    "ball_clear_of_box",
    "ball_clear_of_cylinder",
    "core_distance_cylinder",
    "waypoint_collides",
    "waypoint_may_touch",
]

TOUCH = 2.0 * COLLISION_MARGIN  # cores closer than this touch
HULL = drone_hull_vertices()
HULL.setflags(write=False)
_BOUND = math.sqrt(0.3 * 0.3 + DRONE_HALF_HEIGHT * DRONE_HALF_HEIGHT) + 1e-9  # hull ⊂ this ball
#: added to the radius of a ball that bounds many hull centres (rounding of its distances)
CULL_SLACK = 1e-9
_INNER = DRONE_HALF_HEIGHT  # the ball of this radius around the centre lies inside the hull


def _side_planes() -> np.ndarray:
    xy = DRONE_HULL_XY
    nxt = np.roll(xy, -1, axis=0)
    edge = nxt - xy
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for a clockwise rim
    centre_side = (normal * xy).sum(axis=1)
    flip = centre_side < 0
    normal[flip] *= -1.0
    return np.c_[normal, (normal * xy).sum(axis=1)]


SIDE_PLANES = _side_planes()
SIDE_PLANES.setflags(write=False)


# --------------------------------------------------------------------------- small vector ops


@njit
def _dot3(ax, ay, az, bx, by, bz) -> float:
    return ax * bx + ay * by + az * bz


@njit
def _segment_line_distance2(p0, p1, q, a) -> float:
    """Squared distance between segment [p0, p1] and the line q + s·a (unit a), 3-vectors."""
    wx, wy, wz = p0[0] - q[0], p0[1] - q[1], p0[2] - q[2]
    ex, ey, ez = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    wa = wx * a[0] + wy * a[1] + wz * a[2]
    ea = ex * a[0] + ey * a[1] + ez * a[2]
    wpx, wpy, wpz = wx - wa * a[0], wy - wa * a[1], wz - wa * a[2]
    epx, epy, epz = ex - ea * a[0], ey - ea * a[1], ez - ea * a[2]
    ee = epx * epx + epy * epy + epz * epz
    s = 0.0
    if ee > 0.0:
        s = -(wpx * epx + wpy * epy + wpz * epz) / ee
        s = min(1.0, max(0.0, s))
    cx, cy, cz = wpx + s * epx, wpy + s * epy, wpz + s * epz
    return cx * cx + cy * cy + cz * cz


@njit
def _line_hits_hull(o, a, side_planes, half_height) -> bool:
    """Whether the line o + s·a (body frame) meets the hull prism (Cyrus–Beck on its planes)."""
    lo, hi = -math.inf, math.inf
    for k in range(side_planes.shape[0] + 2):
        if k < side_planes.shape[0]:
            nx, ny, nz, c = side_planes[k, 0], side_planes[k, 1], 0.0, side_planes[k, 2]
        elif k == side_planes.shape[0]:
            nx, ny, nz, c = 0.0, 0.0, 1.0, half_height
        else:
            nx, ny, nz, c = 0.0, 0.0, -1.0, half_height
        num = c - (nx * o[0] + ny * o[1] + nz * o[2])
        den = nx * a[0] + ny * a[1] + nz * a[2]
        if den == 0.0:
            if num < 0.0:
                return False
        elif den > 0.0:
            hi = min(hi, num / den)
        else:
            lo = max(lo, num / den)
        if lo > hi:
            return False
    return True


@njit
def _line_hull_distance(o, a, rim, side_planes, half_height) -> float:
    """Distance from the line o + s·a to the hull prism, both in the body frame."""
    if _line_hits_hull(o, a, side_planes, half_height):
        return 0.0
    best = math.inf
    n = rim.shape[0]
    p0 = np.empty(3)
    p1 = np.empty(3)
    for i in range(n):
        j = (i + 1) % n
        for z0, z1, same in (
            (half_height, half_height, 1),
            (-half_height, -half_height, 1),
            (half_height, -half_height, 0),
        ):
            p0[0], p0[1], p0[2] = rim[i, 0], rim[i, 1], z0
            if same:
                p1[0], p1[1], p1[2] = rim[j, 0], rim[j, 1], z1
            else:
                p1[0], p1[1], p1[2] = rim[i, 0], rim[i, 1], z1
            best = min(best, _segment_line_distance2(p0, p1, o, a))
    return math.sqrt(best)


# --------------------------------------------------------------------------- GJK


@njit
def _support_hull(world, dx, dy, dz, out) -> None:
    best = -math.inf
    bi = 0
    for i in range(world.shape[0]):
        d = world[i, 0] * dx + world[i, 1] * dy + world[i, 2] * dz
        if d > best:
            best = d
            bi = i
    out[0], out[1], out[2] = world[bi, 0], world[bi, 1], world[bi, 2]


@njit
def _support_shape(kind, shape, dx, dy, dz, out) -> None:
    """Support point of a core: kind 0 = cylinder (cx, cy, cz, ax, ay, az, radius, half length),
    kind 1 = axis-aligned box (cx, cy, cz, hx, hy, hz)."""
    if kind == 0:
        ax, ay, az = shape[3], shape[4], shape[5]
        s = dx * ax + dy * ay + dz * az
        px, py, pz = dx - s * ax, dy - s * ay, dz - s * az
        pl = math.sqrt(px * px + py * py + pz * pz)
        h = shape[7] if s >= 0.0 else -shape[7]
        out[0] = shape[0] + h * ax
        out[1] = shape[1] + h * ay
        out[2] = shape[2] + h * az
        if pl > 0.0:
            f = shape[6] / pl
            out[0] += f * px
            out[1] += f * py
            out[2] += f * pz
    else:
        out[0] = shape[0] + (shape[3] if dx >= 0.0 else -shape[3])
        out[1] = shape[1] + (shape[4] if dy >= 0.0 else -shape[4])
        out[2] = shape[2] + (shape[5] if dz >= 0.0 else -shape[5])


@njit
def _closest_on_simplex(s, count, v) -> int:
    """Closest point v of conv(s[:count]) to the origin; reduces s in place to the points that
    support it and returns their number (0: the origin is inside a tetrahedron)."""
    if count == 1:
        v[0], v[1], v[2] = s[0, 0], s[0, 1], s[0, 2]
        return 1
    if count == 2:
        ax, ay, az = s[0, 0], s[0, 1], s[0, 2]
        bx, by, bz = s[1, 0], s[1, 1], s[1, 2]
        ex, ey, ez = bx - ax, by - ay, bz - az
        ee = ex * ex + ey * ey + ez * ez
        t = -(ax * ex + ay * ey + az * ez) / ee if ee > 0.0 else 0.0
        if t <= 0.0:
            v[0], v[1], v[2] = ax, ay, az
            return 1
        if t >= 1.0:
            s[0, 0], s[0, 1], s[0, 2] = bx, by, bz
            v[0], v[1], v[2] = bx, by, bz
            return 1
        v[0], v[1], v[2] = ax + t * ex, ay + t * ey, az + t * ez
        return 2
    if count == 3:
        return _closest_triangle(s, v)
    # tetrahedron: the origin is inside unless it lies beyond one of the faces
    best = math.inf
    keep = np.empty((3, 3))
    out = np.empty(3)
    tri = np.empty((3, 3))
    best_n = 0
    bestpts = np.empty((3, 3))
    outside_any = False
    for f in range(4):
        # face opposite vertex f
        k = 0
        for i in range(4):
            if i != f:
                tri[k, 0], tri[k, 1], tri[k, 2] = s[i, 0], s[i, 1], s[i, 2]
                k += 1
        # is the origin on the other side of this face than vertex f?
        ux, uy, uz = tri[1, 0] - tri[0, 0], tri[1, 1] - tri[0, 1], tri[1, 2] - tri[0, 2]
        wx, wy, wz = tri[2, 0] - tri[0, 0], tri[2, 1] - tri[0, 1], tri[2, 2] - tri[0, 2]
        nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
        so = -(nx * tri[0, 0] + ny * tri[0, 1] + nz * tri[0, 2])
        sf = nx * (s[f, 0] - tri[0, 0]) + ny * (s[f, 1] - tri[0, 1]) + nz * (s[f, 2] - tri[0, 2])
        scale = abs(nx) + abs(ny) + abs(nz)
        flat = abs(sf) <= 1e-9 * scale * (
            abs(s[f, 0] - tri[0, 0]) + abs(s[f, 1] - tri[0, 1]) + abs(s[f, 2] - tri[0, 2]) + 1e-300
        )
        if so * sf < 0.0 or flat:  # beyond this face (or a flat tetrahedron: never "inside")
            outside_any = True
            for i in range(3):
                keep[i, 0], keep[i, 1], keep[i, 2] = tri[i, 0], tri[i, 1], tri[i, 2]
            m = _closest_triangle(keep, out)
            d = out[0] * out[0] + out[1] * out[1] + out[2] * out[2]
            if d < best:
                best = d
                best_n = m
                v[0], v[1], v[2] = out[0], out[1], out[2]
                for i in range(m):
                    bestpts[i, 0], bestpts[i, 1], bestpts[i, 2] = keep[i, 0], keep[i, 1], keep[i, 2]
    if not outside_any:
        v[0], v[1], v[2] = 0.0, 0.0, 0.0
        return 0
    for i in range(best_n):
        s[i, 0], s[i, 1], s[i, 2] = bestpts[i, 0], bestpts[i, 1], bestpts[i, 2]
    return best_n


@njit
def _closest_triangle(s, v) -> int:
    """Closest point of triangle s[0..2] to the origin (Ericson, Real-Time Collision Detection,
    §5.1.5); reduces s to its supporting points."""
    ax, ay, az = s[0, 0], s[0, 1], s[0, 2]
    bx, by, bz = s[1, 0], s[1, 1], s[1, 2]
    cx, cy, cz = s[2, 0], s[2, 1], s[2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = -ax, -ay, -az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        v[0], v[1], v[2] = ax, ay, az
        return 1
    bpx, bpy, bpz = -bx, -by, -bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        s[0, 0], s[0, 1], s[0, 2] = bx, by, bz
        v[0], v[1], v[2] = bx, by, bz
        return 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        v[0], v[1], v[2] = ax + t * abx, ay + t * aby, az + t * abz
        return 2  # a, b
    cpx, cpy, cpz = -cx, -cy, -cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        s[0, 0], s[0, 1], s[0, 2] = cx, cy, cz
        v[0], v[1], v[2] = cx, cy, cz
        return 1
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        s[1, 0], s[1, 1], s[1, 2] = cx, cy, cz
        v[0], v[1], v[2] = ax + t * acx, ay + t * acy, az + t * acz
        return 2  # a, c
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        s[0, 0], s[0, 1], s[0, 2] = bx, by, bz
        s[1, 0], s[1, 1], s[1, 2] = cx, cy, cz
        v[0], v[1], v[2] = bx + t * (cx - bx), by + t * (cy - by), bz + t * (cz - bz)
        return 2  # b, c
    denom = 1.0 / (va + vb + vc)
    t2 = vb * denom
    t3 = vc * denom
    v[0] = ax + abx * t2 + acx * t3
    v[1] = ay + aby * t2 + acy * t3
    v[2] = az + abz * t2 + acz * t3
    return 3


@njit
def gjk_distance(world, kind, shape, stop_below, stop_above) -> float:
    """Distance between the hull (world vertices) and a core shape, by GJK.

    Every iterate v is a point of the Minkowski difference's hull, so min |v| bounds the
    distance from above; every support point w gives the bound v·w/|v| from below. Returns an
    upper bound below ``stop_below`` or a lower bound above ``stop_above`` as soon as one
    appears, else the upper bound once the two meet within 1e-10 (0.0 if the shapes
    intersect).
    """
    simplex = np.empty((4, 3))
    count = 0
    v = np.empty(3)
    pa = np.empty(3)
    pb = np.empty(3)
    _support_hull(world, 1.0, 0.0, 0.0, pa)
    _support_shape(kind, shape, -1.0, 0.0, 0.0, pb)
    v[0], v[1], v[2] = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
    upper = math.inf
    lower = 0.0
    for _it in range(200):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if vv == 0.0:
            return 0.0
        if not vv < math.inf:  # a degenerate simplex gave no usable point: stop here
            break
        norm = math.sqrt(vv)
        upper = min(upper, norm)
        if upper < stop_below:
            return upper
        _support_hull(world, -v[0], -v[1], -v[2], pa)
        _support_shape(kind, shape, v[0], v[1], v[2], pb)
        wx, wy, wz = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
        lower = max(lower, (v[0] * wx + v[1] * wy + v[2] * wz) / norm)
        if lower > stop_above:
            return lower
        if upper - lower <= 1e-10:
            return upper
        simplex[count, 0], simplex[count, 1], simplex[count, 2] = wx, wy, wz
        count = _closest_on_simplex(simplex, count + 1, v)
        if count == 0:
            return 0.0
    return upper


# --------------------------------------------------------------------------- the predicate


@njit
def _cylinder_core_point_distance(px, py, pz, cyl) -> float:
    wx, wy, wz = px - cyl[0], py - cyl[1], pz - cyl[2]
    s = wx * cyl[3] + wy * cyl[4] + wz * cyl[5]
    rx, ry, rz = wx - s * cyl[3], wy - s * cyl[4], wz - s * cyl[5]
    dr = max(math.sqrt(rx * rx + ry * ry + rz * rz) - cyl[6], 0.0)
    dz = max(abs(s) - cyl[7], 0.0)
    return math.sqrt(dr * dr + dz * dz)


@njit
def _touches_cylinder(world, centre, rot, cyl, rim, side_planes) -> bool:
    """Whether the hull (world vertices, centre, body rotation) touches a cylinder core
    (cx, cy, cz, ax, ay, az, core radius, core half length)."""
    d_centre = _cylinder_core_point_distance(centre[0], centre[1], centre[2], cyl)
    if d_centre >= _BOUND + TOUCH:
        return False
    if d_centre < _INNER:
        return True
    lo, hi = math.inf, -math.inf
    for i in range(world.shape[0]):
        s = (
            (world[i, 0] - cyl[0]) * cyl[3]
            + (world[i, 1] - cyl[1]) * cyl[4]
            + (world[i, 2] - cyl[2]) * cyl[5]
        )
        lo = min(lo, s)
        hi = max(hi, s)
    if lo >= -cyl[7] and hi <= cyl[7]:
        o = np.empty(3)
        a = np.empty(3)
        qx, qy, qz = cyl[0] - centre[0], cyl[1] - centre[1], cyl[2] - centre[2]
        for k in range(3):  # body frame: Rᵀ(q − centre), Rᵀa
            o[k] = rot[0, k] * qx + rot[1, k] * qy + rot[2, k] * qz
            a[k] = rot[0, k] * cyl[3] + rot[1, k] * cyl[4] + rot[2, k] * cyl[5]
        return _line_hull_distance(o, a, rim, side_planes, DRONE_HALF_HEIGHT) - cyl[6] < TOUCH
    return gjk_distance(world, 0, cyl, TOUCH, TOUCH) < TOUCH


@njit
def ball_clear_of_box(centre, box) -> bool:
    """Whether the ball of radius ``_BOUND`` around ``centre`` (which holds the hull) is at
    least ``TOUCH`` from the box core along one of its axes — then so is the hull, and the two
    do not touch (the hull's own test below would say so)."""
    for k in range(3):
        if centre[k] - _BOUND - (box[k] + box[3 + k]) >= TOUCH:
            return True
        if (box[k] - box[3 + k]) - (centre[k] + _BOUND) >= TOUCH:
            return True
    return False


@njit
def ball_clear_of_cylinder(px, py, pz, cylinder, radius) -> bool:
    """Whether the ball of ``radius`` around (px, py, pz) is at least ``_BOUND + TOUCH`` from
    the cylinder core: then no hull whose centre lies in the ball touches it (its centre is
    farther than ``_touches_cylinder``'s first test needs, by more than the 1e-9 the ball's
    radius must carry for rounding)."""
    return _cylinder_core_point_distance(px, py, pz, cylinder) >= radius + _BOUND + TOUCH


@njit
def _touches_box(world, centre, box) -> bool:
    """Whether the hull touches a box core (cx, cy, cz, hx, hy, hz), the box's own half extents
    shrunk by the margin."""
    gap = -math.inf  # the largest face-plane separation (a lower bound on the distance)
    axis = -1
    for k in range(3):
        lo, hi = math.inf, -math.inf
        for i in range(world.shape[0]):
            lo = min(lo, world[i, k])
            hi = max(hi, world[i, k])
        above = lo - (box[k] + box[3 + k])
        below = (box[k] - box[3 + k]) - hi
        if above > gap:
            gap, axis = above, k
        if below > gap:
            gap, axis = below, k
    if gap >= TOUCH:
        return False
    # over a face's interior: the plane gap is the distance
    inside = True
    for k in range(3):
        if k != axis and (
            centre[k] - _BOUND < box[k] - box[3 + k] or centre[k] + _BOUND > box[k] + box[3 + k]
        ):
            inside = False
    if inside:
        return gap < TOUCH
    return gjk_distance(world, 1, box, TOUCH, TOUCH) < TOUCH


@njit
def waypoint_collides(world, centre, rot, cylinders, boxes, rim, side_planes) -> bool:
    """Whether the drone (hull vertices ``world`` at ``centre`` with body rotation ``rot``)
    touches any cylinder core (rows of ``cylinders``) or box core (rows of ``boxes``)."""
    for b in range(boxes.shape[0]):
        if not ball_clear_of_box(centre, boxes[b]) and _touches_box(world, centre, boxes[b]):
            return True
    for c in range(cylinders.shape[0]):
        if _touches_cylinder(world, centre, rot, cylinders[c], rim, side_planes):
            return True
    return False


@njit
def waypoint_may_touch(centre, cylinders, n_cylinders, boxes) -> bool:
    """False when every box and every one of the first ``n_cylinders`` cylinder cores is
    clear of the hull's bounding ball — the cheap test that lets the kernel skip the hull."""
    for b in range(boxes.shape[0]):
        if not ball_clear_of_box(centre, boxes[b]):
            return True
    for c in range(n_cylinders):
        if not ball_clear_of_cylinder(centre[0], centre[1], centre[2], cylinders[c], 0.0):
            return True
    return False


def core_distance_cylinder(world: np.ndarray, cylinder: np.ndarray) -> float:
    """Distance between the hull's world vertices and a cylinder core (exact to 1e-10)."""
    return float(gjk_distance(world, 0, np.asarray(cylinder, float), -1.0, math.inf))
