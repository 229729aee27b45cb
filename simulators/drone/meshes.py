"""The shapes PyBullet draws and collides in the original scene, as exact data.

**What TinyRenderer draws for a ``GEOM_CYLINDER`` visual.** PyBullet does not draw a cylinder: it
builds the convex hull of a 32-gon prism (``btConvexHullShape``, margin 0.001), samples its
support points in Bullet's 42 fixed directions (``btShapeHull``: an icosahedron and its edge
midpoints) and meshes those points with Stan Melax's hull algorithm (``HullLibrary``:
near-duplicate points merged in box-normalised coordinates, then an incremental hull that stops
adding points once none rises more than 0.1 % of the bounding-box diagonal above it — 1 cm for
the 10 m obstacles). The result is a coarse, slightly twisted polyhedron with 8–31 vertices
depending on the radius, not a cylinder: a 5 cm obstacle is drawn as a square-ish prism.
``cylinder_visual_mesh`` reproduces that construction (our own implementation of the
behaviour, in the numba-compilable subset of Python); the tests compare it with TinyRenderer's
segmentation masks at high zoom, pixel for pixel. The vertices are rounded to float32, as
PyBullet stores them.

**The drone's collision shape.** The quadrotor URDF's ``<cylinder radius=".3" length=".1"/>``
becomes a convex hull of 64 points, 32 around each cap, whose coordinates PyBullet stores
slightly quantised (up to 7.5e-5 m inside the circle); ``DRONE_HULL_XY`` holds them as
``getMeshData`` returns them (a test re-reads them from PyBullet). Collision margin 0.001.

**Obstacles and boxes collide as Bullet's implicit shapes**: ``GEOM_CYLINDER`` and ``GEOM_BOX``
made with ``createCollisionShape`` are exact cylinders and boxes whose edges are rounded by the
collision margin 0.001 (core shrunk by 0.001, then grown by a ball of 0.001).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit

__all__ = [
    "COLLISION_MARGIN",
    "DRONE_HALF_HEIGHT",
    "DRONE_HULL_XY",
    "SUPPORT_DIRECTIONS",
    "cylinder_visual_mesh",
    "drone_hull_vertices",
    "mesh_planes",
]

COLLISION_MARGIN = 0.001
VISUAL_MARGIN = 0.001
DRONE_HALF_HEIGHT = 0.05

#: Bullet's ``btShapeHull`` sample directions (NUM_UNITSPHERE_POINTS = 42; zlib licence), in
#: Bullet's order: the 12 icosahedron vertices, then the 30 normalised edge midpoints.
SUPPORT_DIRECTIONS = np.array(
    [
        [0.000000, -0.000000, -1.000000],
        [0.723608, -0.525725, -0.447219],
        [-0.276388, -0.850649, -0.447219],
        [-0.894426, -0.000000, -0.447216],
        [-0.276388, 0.850649, -0.447220],
        [0.723608, 0.525725, -0.447219],
        [0.276388, -0.850649, 0.447220],
        [-0.723608, -0.525725, 0.447219],
        [-0.723608, 0.525725, 0.447219],
        [0.276388, 0.850649, 0.447219],
        [0.894426, 0.000000, 0.447216],
        [-0.000000, 0.000000, 1.000000],
        [0.425323, -0.309011, -0.850654],
        [-0.162456, -0.499995, -0.850654],
        [0.262869, -0.809012, -0.525738],
        [0.425323, 0.309011, -0.850654],
        [0.850648, -0.000000, -0.525736],
        [-0.525730, -0.000000, -0.850652],
        [-0.688190, -0.499997, -0.525736],
        [-0.162456, 0.499995, -0.850654],
        [-0.688190, 0.499997, -0.525736],
        [0.262869, 0.809012, -0.525738],
        [0.951058, 0.309013, 0.000000],
        [0.951058, -0.309013, 0.000000],
        [0.587786, -0.809017, 0.000000],
        [0.000000, -1.000000, 0.000000],
        [-0.587786, -0.809017, 0.000000],
        [-0.951058, -0.309013, -0.000000],
        [-0.951058, 0.309013, -0.000000],
        [-0.587786, 0.809017, -0.000000],
        [-0.000000, 1.000000, -0.000000],
        [0.587786, 0.809017, -0.000000],
        [0.688190, -0.499997, 0.525736],
        [-0.262869, -0.809012, 0.525738],
        [-0.850648, 0.000000, 0.525736],
        [-0.262869, 0.809012, 0.525738],
        [0.688190, 0.499997, 0.525736],
        [0.525730, 0.000000, 0.850652],
        [0.162456, -0.499995, 0.850654],
        [-0.425323, -0.309011, 0.850654],
        [-0.425323, 0.309011, 0.850654],
        [0.162456, 0.499995, 0.850654],
    ]
)
SUPPORT_DIRECTIONS.setflags(write=False)

#: (x, y) of the drone hull's 32 rim vertices (both caps, z = ±0.05), as PyBullet 3.2 stores the
#: quadrotor URDF's collision cylinder (``getMeshData``), counter-clockwise from +y.
DRONE_HULL_XY = np.array(
    [
        [0.0, 0.3],
        [0.058496476, 0.294185591],
        [0.114761159, 0.277153485],
        [0.166620987, 0.249432263],
        [0.212079092, 0.212079092],
        [0.249432263, 0.166620987],
        [0.277153485, 0.114761159],
        [0.294185591, 0.058496476],
        [0.3, 0.0],
    ]
)


def _full_rim(quadrant: np.ndarray) -> np.ndarray:
    """The 32 rim points from the first quadrant (the hull has the square's symmetry)."""
    x, y = quadrant[:, 0], quadrant[:, 1]
    pts = [np.stack([x, y], 1)[:-1], np.stack([y, -x], 1)[:-1]]
    pts += [np.stack([-x, -y], 1)[:-1], np.stack([-y, x], 1)[:-1]]
    return np.concatenate(pts)


DRONE_HULL_XY = _full_rim(DRONE_HULL_XY)
DRONE_HULL_XY.setflags(write=False)


def drone_hull_vertices() -> np.ndarray:
    """(64, 3) the drone's collision hull in its body frame (without the 0.001 margin)."""
    top = np.c_[DRONE_HULL_XY, np.full(32, DRONE_HALF_HEIGHT)]
    bottom = np.c_[DRONE_HULL_XY, np.full(32, -DRONE_HALF_HEIGHT)]
    return np.concatenate([top, bottom])


# --------------------------------------------------------------------------- the visual mesh


@njit
def _support_points(radius: float, half_length: float, dirs: np.ndarray) -> np.ndarray:
    """Support points (with margin) of the 32-gon hull in each direction of ``dirs``."""
    n_steps = 32
    pts = np.empty((2 * n_steps, 3))
    for i in range(n_steps):
        ang = 6.283185307179586 * (i / n_steps)
        x = radius * math.sin(ang)
        y = radius * math.cos(ang)
        pts[2 * i, 0] = x
        pts[2 * i, 1] = y
        pts[2 * i, 2] = half_length
        pts[2 * i + 1, 0] = x
        pts[2 * i + 1, 1] = y
        pts[2 * i + 1, 2] = -half_length
    out = np.empty((dirs.shape[0], 3))
    for k in range(dirs.shape[0]):
        dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        best = -math.inf
        bi = -1
        for i in range(pts.shape[0]):
            d = pts[i, 0] * dx + pts[i, 1] * dy + pts[i, 2] * dz
            if d > best:
                best = d
                bi = i
        inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        out[k, 0] = pts[bi, 0] + VISUAL_MARGIN * (dx * inv)
        out[k, 1] = pts[bi, 1] + VISUAL_MARGIN * (dy * inv)
        out[k, 2] = pts[bi, 2] + VISUAL_MARGIN * (dz * inv)
    return out


@njit
def _cleanup(points: np.ndarray, normal_epsilon: float) -> tuple[np.ndarray, int]:
    """Merge points closer than ``normal_epsilon`` in every box-normalised coordinate (keeping
    the one farther from the box centre), then scale back: HullLibrary's CleanupVertices."""
    n = points.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for j in range(3):
        lo[j] = 3.4028234663852886e38
        hi[j] = -3.4028234663852886e38
    for i in range(n):
        for j in range(3):
            if points[i, j] < lo[j]:
                lo[j] = points[i, j]
            if points[i, j] > hi[j]:
                hi[j] = points[i, j]
    scale = np.empty(3)
    recip = np.empty(3)
    centre = np.empty(3)
    for j in range(3):
        scale[j] = hi[j] - lo[j]
        centre[j] = scale[j] * 0.5 + lo[j]
        recip[j] = 1.0 / scale[j]
        centre[j] = centre[j] * recip[j]
    verts = np.empty((n, 3))
    count = 0
    for i in range(n):
        px = points[i, 0] * recip[0]
        py = points[i, 1] * recip[1]
        pz = points[i, 2] * recip[2]
        j = 0
        while j < count:
            if (
                abs(verts[j, 0] - px) < normal_epsilon
                and abs(verts[j, 1] - py) < normal_epsilon
                and abs(verts[j, 2] - pz) < normal_epsilon
            ):
                ax, ay, az = px - centre[0], py - centre[1], pz - centre[2]
                bx = verts[j, 0] - centre[0]
                by = verts[j, 1] - centre[1]
                bz = verts[j, 2] - centre[2]
                if ax * ax + ay * ay + az * az > bx * bx + by * by + bz * bz:
                    verts[j, 0] = px
                    verts[j, 1] = py
                    verts[j, 2] = pz
                break
            j += 1
        if j == count:
            verts[count, 0] = px
            verts[count, 1] = py
            verts[count, 2] = pz
            count += 1
    for i in range(count):
        for j in range(3):
            verts[i, j] = verts[i, j] * scale[j]
    return verts, count


@njit
def _dot(v: np.ndarray, i: int, d0: float, d1: float, d2: float) -> float:
    return v[i, 0] * d0 + v[i, 1] * d1 + v[i, 2] * d2


@njit
def _maxdir_filtered(v, n, d0, d1, d2, allow) -> int:
    m = -1
    for i in range(n):
        if allow[i] and (m == -1 or _dot(v, i, d0, d1, d2) > _dot(v, m, d0, d1, d2)):
            m = i
    return m


@njit
def _normalized(x: float, y: float, z: float) -> tuple[float, float, float]:
    s = 1.0 / math.sqrt(x * x + y * y + z * z)
    return x * s, y * s, z * s


@njit
def _maxdir_sterid(v, n, d0, d1, d2, allow) -> int:
    """HullLibrary's maxdirsterid: the extreme point in a direction, stable under small
    perturbations of it (else that point is barred and the next one tried)."""
    rad_per_deg = 6.283185307179586 / 360.0
    while True:
        m = _maxdir_filtered(v, n, d0, d1, d2, allow)
        if allow[m] == 3:
            return m
        # u = orth(d), w = u × d
        ax, ay, az = d1 * 1.0 - d2 * 0.0, d2 * 0.0 - d0 * 1.0, d0 * 0.0 - d1 * 0.0
        bx, by, bz = d1 * 0.0 - d2 * 1.0, d2 * 0.0 - d0 * 0.0, d0 * 1.0 - d1 * 0.0
        if math.sqrt(ax * ax + ay * ay + az * az) > math.sqrt(bx * bx + by * by + bz * bz):
            ux, uy, uz = _normalized(ax, ay, az)
        else:
            ux, uy, uz = _normalized(bx, by, bz)
        wx, wy, wz = uy * d2 - uz * d1, uz * d0 - ux * d2, ux * d1 - uy * d0
        ma = -1
        x = 0.0
        while x <= 360.0:
            s = math.sin(rad_per_deg * x)
            c = math.cos(rad_per_deg * x)
            mb = _maxdir_filtered(
                v,
                n,
                d0 + (ux * s + wx * c) * 0.025,
                d1 + (uy * s + wy * c) * 0.025,
                d2 + (uz * s + wz * c) * 0.025,
                allow,
            )
            if ma == m and mb == m:
                allow[m] = 3
                return m
            if ma != -1 and ma != mb:
                mc = ma
                xx = x - 40.0
                while xx <= x:
                    s = math.sin(rad_per_deg * xx)
                    c = math.cos(rad_per_deg * xx)
                    md = _maxdir_filtered(
                        v,
                        n,
                        d0 + (ux * s + wx * c) * 0.025,
                        d1 + (uy * s + wy * c) * 0.025,
                        d2 + (uz * s + wz * c) * 0.025,
                        allow,
                    )
                    if mc == m and md == m:
                        allow[m] = 3
                        return m
                    mc = md
                    xx += 5.0
            ma = mb
            x += 45.0
        allow[m] = 0


@njit
def _tri_normal(v, a: int, b: int, c: int) -> tuple[float, float, float]:
    e0 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
    e1 = v[c, 0] - v[b, 0], v[c, 1] - v[b, 1], v[c, 2] - v[b, 2]
    cx = e0[1] * e1[2] - e0[2] * e1[1]
    cy = e0[2] * e1[0] - e0[0] * e1[2]
    cz = e0[0] * e1[1] - e0[1] * e1[0]
    m = math.sqrt(cx * cx + cy * cy + cz * cz)
    if m == 0.0:
        return 1.0, 0.0, 0.0
    s = 1.0 / m
    return cx * s, cy * s, cz * s


@njit
def _above(v, tv, t: int, px: float, py: float, pz: float, eps: float) -> bool:
    a = tv[t, 0]
    nx, ny, nz = _tri_normal(v, a, tv[t, 1], tv[t, 2])
    return nx * (px - v[a, 0]) + ny * (py - v[a, 1]) + nz * (pz - v[a, 2]) > eps


@njit
def _neib(tv, t: int, a: int, b: int) -> int:
    """Slot of t's neighbour across edge (a, b)."""
    for i in range(3):
        i1 = (i + 1) % 3
        if (tv[t, i] == a and tv[t, i1] == b) or (tv[t, i] == b and tv[t, i1] == a):
            return (i + 2) % 3
    return -1


@njit
def _has_vert(tv, t: int, v: int) -> bool:
    return tv[t, 0] == v or tv[t, 1] == v or tv[t, 2] == v


class _Tris:  # documentation only: the arrays below are passed around explicitly
    """tv (T, 3) vertex indices; tn (T, 3) neighbour triangle ids; alive (T,); vmax (T,); rise
    (T,); state[0] = number of allocated triangles."""


@njit
def _alloc(tv, tn, alive, vmax, rise, state, a, b, c) -> int:
    t = state[0]
    state[0] += 1
    tv[t, 0], tv[t, 1], tv[t, 2] = a, b, c
    tn[t, 0], tn[t, 1], tn[t, 2] = -1, -1, -1
    alive[t] = True
    vmax[t] = -1
    rise[t] = 0.0
    return t


@njit
def _b2bfix(tv, tn, s: int, t: int) -> None:
    for i in range(3):
        a = tv[s, (i + 1) % 3]
        b = tv[s, (i + 2) % 3]
        x = tn[s, _neib(tv, s, a, b)]
        tn[x, _neib(tv, x, b, a)] = tn[t, _neib(tv, t, b, a)]
        y = tn[t, _neib(tv, t, b, a)]  # re-read: the line above may have changed it
        tn[y, _neib(tv, y, a, b)] = tn[s, _neib(tv, s, a, b)]


@njit
def _extrude(tv, tn, alive, vmax, rise, state, t0: int, v: int) -> None:
    a0, a1, a2 = tv[t0, 0], tv[t0, 1], tv[t0, 2]
    n0, n1, n2 = tn[t0, 0], tn[t0, 1], tn[t0, 2]
    n = state[0]
    ta = _alloc(tv, tn, alive, vmax, rise, state, v, a1, a2)
    tn[ta, 0], tn[ta, 1], tn[ta, 2] = n0, n + 1, n + 2
    tn[n0, _neib(tv, n0, a1, a2)] = n + 0
    tb = _alloc(tv, tn, alive, vmax, rise, state, v, a2, a0)
    tn[tb, 0], tn[tb, 1], tn[tb, 2] = n1, n + 2, n + 0
    tn[n1, _neib(tv, n1, a2, a0)] = n + 1
    tc = _alloc(tv, tn, alive, vmax, rise, state, v, a0, a1)
    tn[tc, 0], tn[tc, 1], tn[tc, 2] = n2, n + 0, n + 1
    tn[n2, _neib(tv, n2, a0, a1)] = n + 2
    for t in (ta, tb, tc):
        other = tn[t, 0]
        if _has_vert(tv, other, v):
            _b2bfix(tv, tn, t, other)
            alive[t] = False
            alive[other] = False
    alive[t0] = False


@njit
def _find_simplex(v, n, allow) -> tuple[int, int, int, int]:
    p0 = _maxdir_sterid(v, n, 0.01, 0.02, 1.0, allow)
    p1 = _maxdir_sterid(v, n, -0.01, -0.02, -1.0, allow)
    b0x, b0y, b0z = v[p0, 0] - v[p1, 0], v[p0, 1] - v[p1, 1], v[p0, 2] - v[p1, 2]
    if p0 == p1 or (b0x == 0.0 and b0y == 0.0 and b0z == 0.0):
        return -1, -1, -1, -1
    # basis1 = (1, 0.02, 0) × b0, basis2 = (-0.02, 1, 0) × b0
    c1 = 0.02 * b0z - 0.0 * b0y, 0.0 * b0x - 1.0 * b0z, 1.0 * b0y - 0.02 * b0x
    c2 = 1.0 * b0z - 0.0 * b0y, 0.0 * b0x - (-0.02) * b0z, -0.02 * b0y - 1.0 * b0x
    l1 = math.sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2])
    l2 = math.sqrt(c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2])
    if l1 > l2:
        b1x, b1y, b1z = _normalized(c1[0], c1[1], c1[2])
    else:
        b1x, b1y, b1z = _normalized(c2[0], c2[1], c2[2])
    p2 = _maxdir_sterid(v, n, b1x, b1y, b1z, allow)
    if p2 in (p0, p1):
        p2 = _maxdir_sterid(v, n, -b1x, -b1y, -b1z, allow)
    if p2 in (p0, p1):
        return -1, -1, -1, -1
    e1x, e1y, e1z = v[p2, 0] - v[p0, 0], v[p2, 1] - v[p0, 1], v[p2, 2] - v[p0, 2]
    b2x, b2y, b2z = _normalized(e1y * b0z - e1z * b0y, e1z * b0x - e1x * b0z, e1x * b0y - e1y * b0x)
    p3 = _maxdir_sterid(v, n, b2x, b2y, b2z, allow)
    if p3 in (p0, p1, p2):
        p3 = _maxdir_sterid(v, n, -b2x, -b2y, -b2z, allow)
    if p3 in (p0, p1, p2):
        return -1, -1, -1, -1
    ux, uy, uz = v[p1, 0] - v[p0, 0], v[p1, 1] - v[p0, 1], v[p1, 2] - v[p0, 2]
    wx, wy, wz = v[p2, 0] - v[p0, 0], v[p2, 1] - v[p0, 1], v[p2, 2] - v[p0, 2]
    cx, cy, cz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    qx, qy, qz = v[p3, 0] - v[p0, 0], v[p3, 1] - v[p0, 1], v[p3, 2] - v[p0, 2]
    if qx * cx + qy * cy + qz * cz < 0.0:
        p2, p3 = p3, p2
    return p0, p1, p2, p3


@njit
def _hull_triangles(v: np.ndarray, n: int) -> np.ndarray:
    """HullLibrary's calchullgen on the first n points of v: triangles (k, 3), outward."""
    cap = 2048
    tv = np.empty((cap, 3), np.int64)
    tn = np.empty((cap, 3), np.int64)
    alive = np.zeros(cap, np.bool_)
    vmax = np.empty(cap, np.int64)
    rise = np.empty(cap)
    state = np.zeros(1, np.int64)
    allow = np.ones(n, np.int64)
    isext = np.zeros(n, np.int64)
    lo = np.empty(3)
    hi = np.empty(3)
    for j in range(3):
        lo[j] = v[0, j]
        hi[j] = v[0, j]
    for i in range(n):
        for j in range(3):
            lo[j] = min(lo[j], v[i, j])
            hi[j] = max(hi[j], v[i, j])
    ex, ey, ez = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    eps = math.sqrt(ex * ex + ey * ey + ez * ez) * 0.001
    p0, p1, p2, p3 = _find_simplex(v, n, allow)
    cx = (v[p0, 0] + v[p1, 0] + v[p2, 0] + v[p3, 0]) / 4.0
    cy = (v[p0, 1] + v[p1, 1] + v[p2, 1] + v[p3, 1]) / 4.0
    cz = (v[p0, 2] + v[p1, 2] + v[p2, 2] + v[p3, 2]) / 4.0
    t = _alloc(tv, tn, alive, vmax, rise, state, p2, p3, p1)
    tn[t, 0], tn[t, 1], tn[t, 2] = 2, 3, 1
    t = _alloc(tv, tn, alive, vmax, rise, state, p3, p2, p0)
    tn[t, 0], tn[t, 1], tn[t, 2] = 3, 2, 0
    t = _alloc(tv, tn, alive, vmax, rise, state, p0, p1, p3)
    tn[t, 0], tn[t, 1], tn[t, 2] = 0, 1, 3
    t = _alloc(tv, tn, alive, vmax, rise, state, p1, p0, p2)
    tn[t, 0], tn[t, 1], tn[t, 2] = 1, 0, 2
    isext[p0] = isext[p1] = isext[p2] = isext[p3] = 1
    for t in range(4):
        nx, ny, nz = _tri_normal(v, tv[t, 0], tv[t, 1], tv[t, 2])
        m = _maxdir_sterid(v, n, nx, ny, nz, allow)
        vmax[t] = m
        a = tv[t, 0]
        rise[t] = nx * (v[m, 0] - v[a, 0]) + ny * (v[m, 1] - v[a, 1]) + nz * (v[m, 2] - v[a, 2])
    vlimit = 4096 - 4
    while vlimit > 0:
        # extrudable: the live triangle with the largest rise (first one on ties)
        te = -1
        for i in range(state[0]):
            if alive[i] and (te == -1 or rise[te] < rise[i]):
                te = i
        if te == -1 or not rise[te] > eps:
            break
        w = vmax[te]
        isext[w] = 1
        px, py, pz = v[w, 0], v[w, 1], v[w, 2]
        j = state[0]
        while j > 0:
            j -= 1
            if alive[j] and _above(v, tv, j, px, py, pz, 0.01 * eps):
                _extrude(tv, tn, alive, vmax, rise, state, j, w)
        j = state[0]
        while j > 0:
            j -= 1
            if not alive[j]:
                continue
            if not _has_vert(tv, j, w):
                break
            a, b, c = tv[j, 0], tv[j, 1], tv[j, 2]
            e0 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
            e1 = v[c, 0] - v[b, 0], v[c, 1] - v[b, 1], v[c, 2] - v[b, 2]
            kx = e0[1] * e1[2] - e0[2] * e1[1]
            ky = e0[2] * e1[0] - e0[0] * e1[2]
            kz = e0[0] * e1[1] - e0[1] * e1[0]
            skinny = math.sqrt(kx * kx + ky * ky + kz * kz) < eps * eps * 0.1
            if _above(v, tv, j, cx, cy, cz, 0.01 * eps) or skinny:
                _extrude(tv, tn, alive, vmax, rise, state, tn[j, 0], w)
                j = state[0]
        j = state[0]
        while j > 0:
            j -= 1
            if not alive[j]:
                continue
            if vmax[j] >= 0:
                break
            nx, ny, nz = _tri_normal(v, tv[j, 0], tv[j, 1], tv[j, 2])
            m = _maxdir_sterid(v, n, nx, ny, nz, allow)
            if isext[m]:
                vmax[j] = -1
            else:
                vmax[j] = m
                a = tv[j, 0]
                rise[j] = (
                    nx * (v[m, 0] - v[a, 0]) + ny * (v[m, 1] - v[a, 1]) + nz * (v[m, 2] - v[a, 2])
                )
        vlimit -= 1
    count = 0
    for i in range(state[0]):
        if alive[i]:
            count += 1
    out = np.empty((count, 3), np.int64)
    k = 0
    for i in range(state[0]):
        if alive[i]:
            out[k, 0], out[k, 1], out[k, 2] = tv[i, 0], tv[i, 1], tv[i, 2]
            k += 1
    return out


@njit
def _visual_mesh(radius: float, half_length: float, dirs: np.ndarray):
    points = _support_points(radius, half_length, dirs)
    verts, count = _cleanup(points, 0.001)
    tris = _hull_triangles(verts, count)
    # keep the used vertices, numbered in order of first use (HullLibrary's BringOutYourDead)
    index = np.full(count, -1, np.int64)
    used = 0
    out_tris = np.empty_like(tris)
    for t in range(tris.shape[0]):
        for c in range(3):
            p = tris[t, c]
            if index[p] < 0:
                index[p] = used
                used += 1
            out_tris[t, c] = index[p]
    out_verts = np.empty((used, 3))
    for p in range(count):
        if index[p] >= 0:
            for c in range(3):
                out_verts[index[p], c] = verts[p, c]
    return out_verts, out_tris


def cylinder_visual_mesh(radius: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """TinyRenderer's mesh of a ``GEOM_CYLINDER`` visual of this radius and length, in the
    shape's frame (axis z): vertices (V, 3) rounded to float32 as PyBullet stores them, and
    outward triangles (T, 3)."""
    verts, tris = _visual_mesh(float(radius), float(length) / 2.0, SUPPORT_DIRECTIONS)
    return verts.astype(np.float32).astype(np.float64), tris


def mesh_planes(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 4) plane (n, c) of every triangle, n = (B − A) × (C − A) outward, c = n·A."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    return np.c_[n, (n * a).sum(axis=1)]
