"""Depth images: what TinyRenderer draws in the original scene, computed exactly per pixel.

Each pixel's ray (``world.Camera``) is intersected in float64 with every surface the camera can
see, and the nearest hit beyond the near plane (0.01 m) is its depth along the optical axis:

- the floor (z = 0, |x|, |y| ≤ 500), the walls' inner faces (x = ±4.9, y ∈ [0, 14],
  z ∈ [0, 4]) and the ceiling's underside (z = 4.0, |x| ≤ 5.1, y ∈ [0, 14]) — every other
  face of those boxes is back-facing from inside the tunnel, and TinyRenderer culls back faces;
- each cylinder's drawn mesh (``meshes.cylinder_visual_mesh``): its front-facing triangles,
  clipped at the near plane and projected, are drawn row by row over the pixel samples they
  cover at the depth of their plane along each ray, the nearest depth winning — a z-buffer in
  float64. (HullLibrary's meshes are convex only to within its 1 cm tolerance, so this is what
  TinyRenderer does, not a ray-versus-half-spaces test.)

Pixels that see nothing read ``world.SKY_DEPTH`` (≈ 999.02, as the original's float32 depth
does). Image-space culling: a cylinder is drawn only over the rows and columns of the bounding
box of its projection (of its vertices in front of the near plane and of its edges' crossings
of it); a triangle's rows and row spans that lie wholly below the floor, which is drawn first
and is nearer there, are skipped, and a row's span is found without a division wherever that
decides it. The kernel is in the numba-compilable subset of Python (``_jit``);
compiled and interpreted, it gives the same bits.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .meshes import SUPPORT_DIRECTIONS
from .world import (
    CAMERA,
    CEILING_HALF_X,
    CEILING_Z,
    FAR,
    FLOOR_HALF,
    IMAGE_SIZE,
    NEAR,
    SKY_DEPTH,
    TUNNEL_Y,
    WALL_TOP,
    WALL_X,
)

__all__ = ["FIRST_CYLINDER", "RAYS", "cylinder_depth", "depth_image", "render_depth"]

RAYS = np.ascontiguousarray(CAMERA.rays())
RAYS.setflags(write=False)
#: the rays' components as separate (n, n) arrays (contiguous rows for the vectorised loops)
_RX, _RY, _RZ = (np.ascontiguousarray(RAYS[:, :, k]) for k in range(3))
assert (RAYS != 0.0).all()  # no division by zero in _tunnel_image (a fact of the camera)
assert (_RZ[:, :1] == _RZ).all()  # rows share d_z: the camera's right is level
_FRAME = np.ascontiguousarray(np.stack([CAMERA.forward, CAMERA.right, CAMERA.up]))
_TAN = CAMERA.tan_half_fov
#: row i's image coordinate v (the samples of row i)
_ROW_V = np.ascontiguousarray(CAMERA.v)
_Y0, _Y1 = TUNNEL_Y
#: surface ids in the winner image: -1 sky, 0 floor, 1 ceiling, 2 left wall, 3 right wall,
#: 4 + k the k-th cylinder of the environment
SURFACE_FLOOR, SURFACE_CEILING, SURFACE_LEFT, SURFACE_RIGHT, FIRST_CYLINDER = 0, 1, 2, 3, 4


@njit
def _tunnel_depth(kind, ex, ey, ez, dx, dy, dz) -> float:
    """Depth of the tunnel surface ``kind`` (0 floor, 1 ceiling, 2 left, 3 right) along the ray,
    inf if the ray misses it or sees its back."""
    if kind == 0:
        if ez > 0.0 and dz < 0.0:
            t = (0.0 - ez) / dz
            x, y = ex + t * dx, ey + t * dy
            if abs(x) <= FLOOR_HALF and abs(y) <= FLOOR_HALF and t >= NEAR:
                return t
        return math.inf
    if kind == 1:
        if ez < CEILING_Z and dz > 0.0:
            t = (CEILING_Z - ez) / dz
            x, y = ex + t * dx, ey + t * dy
            if abs(x) <= CEILING_HALF_X and _Y0 <= y <= _Y1 and t >= NEAR:
                return t
        return math.inf
    side = -WALL_X if kind == 2 else WALL_X
    if (kind == 2 and ex > side and dx < 0.0) or (kind == 3 and ex < side and dx > 0.0):
        t = (side - ex) / dx
        y, z = ey + t * dy, ez + t * dz
        if _Y0 <= y <= _Y1 and 0.0 <= z <= WALL_TOP and t >= NEAR:
            return t
    return math.inf


@njit(error_model="numpy")
def _tunnel_image(ex, ey, ez, rx, ry, rz, out, winner) -> None:
    """``_tunnel_depth`` of every pixel at once (the same operations, written as selects so
    that the loop vectorises; no ray component is 0, so nothing divides by zero): the nearest
    of the floor or ceiling and of the wall in front of each ray, inf and surface −1 if none.
    A row's rays share their z component, so the floor or ceiling is divided for once a row."""
    n = rx.shape[0]
    for i in range(n):
        dz = rz[i, 0]  # the same along the row (the camera's right has no z component)
        down = dz < 0.0
        t = ((0.0 if down else CEILING_Z) - ez) / dz
        for j in range(n):
            dx, dy = rx[i, j], ry[i, j]
            x, y = ex + t * dx, ey + t * dy
            floor = (ez > 0.0) & (abs(x) <= FLOOR_HALF) & (abs(y) <= FLOOR_HALF)
            ceiling = (ez < CEILING_Z) & (dz > 0.0) & (abs(x) <= CEILING_HALF_X)
            ceiling = ceiling & (y >= _Y0) & (y <= _Y1)
            seen = (floor if down else ceiling) & (t >= NEAR)
            best = t if seen else math.inf
            who = (0 if down else 1) if seen else -1
            left = dx < 0.0
            side = -WALL_X if left else WALL_X
            tw = (side - ex) / dx
            yw, zw = ey + tw * dy, ez + tw * dz
            facing = (ex > side) if left else ((ex < side) & (dx > 0.0))
            wall = facing & (yw >= _Y0) & (yw <= _Y1) & (zw >= 0.0) & (zw <= WALL_TOP)
            nearer = wall & (tw >= NEAR) & (tw < best)
            out[i, j] = tw if nearer else best
            winner[i, j] = (2 if left else 3) if nearer else who


@njit
def _project_mesh(eye, verts, tris, v0, v1, f0, f1, cam, uv) -> tuple[float, float, float, float]:
    """Camera coordinates (x right, y up, z depth) of the mesh's vertices into ``cam`` and the
    image-plane points (u, v) of those in front of the near plane into ``uv``; returns the
    bounding box (umin, umax, vmin, vmax) of the projection of the mesh's part in front of the
    near plane (its vertices there and its edges' crossings of the plane; empty: inf, −inf)."""
    umin, umax, vmin, vmax = math.inf, -math.inf, math.inf, -math.inf
    behind = False
    for k in range(v1 - v0):
        rx, ry, rz = verts[v0 + k, 0] - eye[0], verts[v0 + k, 1] - eye[1], verts[v0 + k, 2] - eye[2]
        x = rx * _FRAME[1, 0] + ry * _FRAME[1, 1] + rz * _FRAME[1, 2]
        y = rx * _FRAME[2, 0] + ry * _FRAME[2, 1] + rz * _FRAME[2, 2]
        z = rx * _FRAME[0, 0] + ry * _FRAME[0, 1] + rz * _FRAME[0, 2]
        cam[k, 0], cam[k, 1], cam[k, 2] = x, y, z
        if z >= NEAR:
            u, v = x / (z * _TAN), y / (z * _TAN)
            uv[k, 0], uv[k, 1] = u, v
            umin, umax, vmin, vmax = min(umin, u), max(umax, u), min(vmin, v), max(vmax, v)
        else:
            behind = True
    if not behind:
        return umin, umax, vmin, vmax  # no edge crosses the near plane
    for f in range(f0, f1):
        for c in range(3):
            a, b = tris[f, c], tris[f, _next(c, 3)]
            if a > b:
                continue  # each edge once (it is shared by two triangles)
            za, zb = cam[a - v0, 2], cam[b - v0, 2]
            if (za - NEAR) * (zb - NEAR) < 0.0:
                ax, ay, az = verts[a, 0] - eye[0], verts[a, 1] - eye[1], verts[a, 2] - eye[2]
                bx, by, bz = verts[b, 0] - eye[0], verts[b, 1] - eye[1], verts[b, 2] - eye[2]
                s = (NEAR - za) / (zb - za)
                px, py, pz = ax + s * (bx - ax), ay + s * (by - ay), az + s * (bz - az)
                x = px * _FRAME[1, 0] + py * _FRAME[1, 1] + pz * _FRAME[1, 2]
                y = px * _FRAME[2, 0] + py * _FRAME[2, 1] + pz * _FRAME[2, 2]
                u, v = x / (NEAR * _TAN), y / (NEAR * _TAN)
                umin, umax, vmin, vmax = min(umin, u), max(umax, u), min(vmin, v), max(vmax, v)
    return umin, umax, vmin, vmax


@njit
def _next(a: int, m: int) -> int:
    """(a + 1) mod m for 0 ≤ a < m, without an integer division."""
    return a + 1 if a + 1 < m else 0


@njit
def _prev(a: int, m: int) -> int:
    """(a − 1) mod m for 0 ≤ a < m, without an integer division."""
    return a - 1 if a > 0 else m - 1


#: the ``poly`` scratch: u and v (rows) of the clipped triangle's vertices (columns)
_U, _V = 0, 1
_POLY_SHAPE = (2, 4)


@njit
def _row_span(poly, m, v) -> tuple[float, float]:
    """Row v's crossing (lo, hi) of the convex polygon whose m vertices are poly[_U, :m] (u)
    and poly[_V, :m] (v): the u of every edge the row meets (both ends of an edge lying on the
    row); lo > hi if it meets none."""
    lo, hi = math.inf, -math.inf
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        va, vb = poly[_V, a], poly[_V, b]
        if (va - v) * (vb - v) <= 0.0:
            if va == vb:
                lo = min(lo, poly[_U, a], poly[_U, b])
                hi = max(hi, poly[_U, a], poly[_U, b])
            else:
                u = poly[_U, a] + (v - va) * (poly[_U, b] - poly[_U, a]) / (vb - va)
                lo, hi = min(lo, u), max(hi, u)
    return lo, hi


@njit
def _rows_over_floor(poly, m, lx, ly, lz, keep, r0, r1) -> tuple[int, int]:
    """Rows r0..r1 narrowed to those the polygon's part where g ≤ ``keep`` projects onto
    (``_rasterize_cylinder``; g = l·d is linear in the image point: the ray is
    d = forward + tan·u·right + tan·v·up); empty (r0 > r1) if it has no such part."""
    g0 = lx * _FRAME[0, 0] + ly * _FRAME[0, 1] + lz * _FRAME[0, 2]
    gu = _TAN * (lx * _FRAME[1, 0] + ly * _FRAME[1, 1] + lz * _FRAME[1, 2])
    gv = _TAN * (lx * _FRAME[2, 0] + ly * _FRAME[2, 1] + lz * _FRAME[2, 2])
    return _rows_where(poly, m, g0, gu, gv, keep, r0, r1)


@njit
def _rows_where(poly, m, g0, gu, gv, keep, r0, r1) -> tuple[int, int]:
    """Rows r0..r1 narrowed to those the polygon's part where g = g0 + gu·u + gv·v ≤ ``keep``
    projects onto, widened by far more than the rounding; empty (r0 > r1) if it has none."""
    lo, hi, scale = math.inf, -math.inf, 1.0
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        ga = g0 + gu * poly[_U, a] + gv * poly[_V, a] - keep
        gb = g0 + gu * poly[_U, b] + gv * poly[_V, b] - keep
        if ga <= 0.0:
            lo, hi = min(lo, poly[_V, a]), max(hi, poly[_V, a])
        if (ga < 0.0 < gb) or (gb < 0.0 < ga):
            w = poly[_V, a] + ga / (ga - gb) * (poly[_V, b] - poly[_V, a])
            lo, hi = min(lo, w), max(hi, w)
        scale = max(scale, abs(poly[_U, a]), abs(poly[_V, a]))
    if lo > hi:
        return r0, r0 - 1
    n = _ROW_V.shape[0]
    eps = 1e-9 * (1.0 + scale)  # far above the rounding of g and of the crossings
    r0 = max(r0, math.ceil((1.0 - hi - eps) * (n / 2.0) - 1.0))
    return r0, min(r1, math.floor((1.0 - lo + eps) * (n / 2.0) - 1.0))


@njit(error_model="numpy")
def _rasterize_cylinder(
    eye, tris, planes, v0, f0, f1, i0, i1, j0, j1, cam, uv, poly, out, winner, surface, floor_cull
) -> None:
    """Draw the mesh's front triangles over rows i0..i1, columns j0..j1, as a z-buffer does.

    A front triangle (the eye strictly outside its plane; back faces are culled, as
    TinyRenderer culls them) is clipped at the near plane, projected, and drawn over the pixel
    samples inside it (row by row: the samples between the row's two crossings of the convex
    polygon, ``_row_span``, both ends included), at the depth of its plane along each pixel's
    ray; a pixel keeps the nearest depth it is given (``out``, with ``surface`` into
    ``winner``). ``cam`` and ``uv`` are the vertices' camera coordinates and image points
    (``_project_mesh``); ``poly`` (``_POLY_SHAPE``) is scratch.

    The span is found without a division: each edge's crossing is also computed with its
    slope du/dv (not the same bits) widened by a margin far above the difference, and where
    the samples the widened crossings bound are the same at both ends of the margin — at all
    but a sample within ~1e-9 of an edge — they are the span's; elsewhere ``_row_span`` says.
    Rows without a sample are skipped as soon as that is known.

    With ``floor_cull`` (the eye and the mesh well inside the floor's extent, the eye above
    it by more than the near plane can hide), pixels that see the triangle's plane below the
    floor by a clear margin are not drawn: the floor, drawn first, is nearer there, so nothing
    would be written. Along a ray the plane's point is below z = 0 exactly where
    g = ez·(n·d) + num·d_z > 0 (as den < 0); g is linear in the pixel's ray, so the rows whose
    part of the triangle has g ≤ 2·margin are found by clipping the polygon
    (``_rows_over_floor``), and a row's span is skipped when g > margin at both its ends.
    """
    n = out.shape[0]
    half = n / 2.0
    for f in range(f0, f1):
        nx, ny, nz, c = planes[f, 0], planes[f, 1], planes[f, 2], planes[f, 3]
        num = c - (nx * eye[0] + ny * eye[1] + nz * eye[2])
        if not num < 0.0:
            continue  # back-facing (or edge-on): culled, as TinyRenderer does
        # the triangle in image coordinates, clipped at z ≥ near
        m = 0
        for a in range(3):
            p = tris[f, a] - v0
            q = tris[f, _next(a, 3)] - v0
            za, zb = cam[p, 2], cam[q, 2]
            if za >= NEAR:
                poly[_U, m], poly[_V, m] = uv[p, 0], uv[p, 1]
                m += 1
            if (za - NEAR) * (zb - NEAR) < 0.0:
                s = (NEAR - za) / (zb - za)
                x = cam[p, 0] + s * (cam[q, 0] - cam[p, 0])
                y = cam[p, 1] + s * (cam[q, 1] - cam[p, 1])
                poly[_U, m] = x / (NEAR * _TAN)
                poly[_V, m] = y / (NEAR * _TAN)
                m += 1
        if m < 3:
            continue
        umin, umax, vmin, vmax = math.inf, -math.inf, math.inf, -math.inf
        top = bottom = 0
        tiny = False
        for a in range(m):
            umin, umax = min(umin, poly[_U, a]), max(umax, poly[_U, a])
            vmin, vmax = min(vmin, poly[_V, a]), max(vmax, poly[_V, a])
            top = a if poly[_V, a] > poly[_V, top] else top
            bottom = a if poly[_V, a] < poly[_V, bottom] else bottom
            tiny = tiny or 0.0 < abs(poly[_V, a]) < 1e-150
        # wholly left or right of the columns drawn (the row crossings lie within
        # [umin, umax] up to rounding, far less than the 1e-9 allowed)
        if (
            math.ceil((umin + 1.0) * half - 1e-9) > j1
            or math.floor((umax + 1.0) * half + 1e-9) < j0
        ):
            continue
        r0 = max(i0, math.ceil((1.0 - vmax) * half - 1.0))
        r1 = min(i1, math.floor((1.0 - vmin) * half - 1.0))
        # g = lx·dx + ly·dy + lz·dz (see above) and a margin far above its rounding
        lx, ly, lz = eye[2] * nx, eye[2] * ny, eye[2] * nz + num
        g_margin = 1e-9 * (abs(lx) + abs(ly) + abs(lz)) * 4.0
        if floor_cull:
            r0, r1 = _rows_over_floor(poly, m, lx, ly, lz, 2.0 * g_margin, r0, r1)
        # rows whose part of the polygon lies beyond a side of the image draw nothing (the
        # triangles near the eye reach far beyond it): keep u ≥ −1 − margin, u ≤ 1 − 2/n + margin
        u_margin = 1e-9 * (1.0 + max(abs(umin), abs(umax), abs(vmin), abs(vmax)))
        if umin < -1.0 - u_margin and r0 <= r1:
            r0, r1 = _rows_where(poly, m, -1.0 - u_margin, -1.0, 0.0, 0.0, r0, r1)
        if umax > _LAST_SAMPLE + u_margin and r0 <= r1:
            r0, r1 = _rows_where(poly, m, -_LAST_SAMPLE - u_margin, 1.0, 0.0, 0.0, r0, r1)
        if r0 > r1:
            continue
        # the polygon's two chains from its top vertex down to its bottom one, the first
        # forwards, the second backwards; where both are monotone in v, a row strictly
        # inside an edge of each meets exactly those two
        walk = not tiny and poly[_V, top] > poly[_V, bottom]
        for forward in (True, False):
            a = top
            while walk and a != bottom:
                b = _next(a, m) if forward else _prev(a, m)
                walk = poly[_V, b] <= poly[_V, a]
                a = b
        # each chain's current edge a → b: u_a, v_a, v_b, slope du/dv and margin
        a1 = a2 = top
        b1, b2 = _next(top, m), _prev(top, m)
        ua1, va1, vb1 = poly[_U, a1], poly[_V, a1], poly[_V, b1]
        ua2, va2, vb2 = poly[_U, a2], poly[_V, a2], poly[_V, b2]
        s1 = s2 = g1 = g2 = 0.0
        fresh1 = fresh2 = False
        for i in range(r0, r1 + 1):
            v = _ROW_V[i]
            inside = walk
            if walk:
                while b1 != bottom and v <= vb1:
                    a1, b1, fresh1 = b1, _next(b1, m), False
                    ua1, va1, vb1 = poly[_U, a1], poly[_V, a1], poly[_V, b1]
                while b2 != bottom and v <= vb2:
                    a2, b2, fresh2 = b2, _prev(b2, m), False
                    ua2, va2, vb2 = poly[_U, a2], poly[_V, a2], poly[_V, b2]
                inside = vb1 < v < va1 and vb2 < v < va2
            if inside:
                if not fresh1:  # the edge's slope du/dv and a margin far above the rounding
                    s1 = (poly[_U, b1] - ua1) / (vb1 - va1)
                    g1 = 1e-9 * (1.0 + abs(ua1) + abs(poly[_U, b1]))
                    fresh1 = True
                if not fresh2:
                    s2 = (poly[_U, b2] - ua2) / (vb2 - va2)
                    g2 = 1e-9 * (1.0 + abs(ua2) + abs(poly[_U, b2]))
                    fresh2 = True
                u1 = ua1 + (v - va1) * s1
                u2 = ua2 + (v - va2) * s2
                # the span's ends lie in [lo_m, lo_p] and [hi_m, hi_p]
                lo_m, lo_p = min(u1 - g1, u2 - g2), min(u1 + g1, u2 + g2)
                hi_m, hi_p = max(u1 - g1, u2 - g2), max(u1 + g1, u2 + g2)
                cl = max(j0, math.ceil((lo_m + 1.0) * half))
                ch = min(j1, math.floor((hi_p + 1.0) * half))
                if cl > ch:
                    continue  # no sample even in the widened span
                inside = math.ceil((lo_p + 1.0) * half) == math.ceil(
                    (lo_m + 1.0) * half
                ) and math.floor((hi_m + 1.0) * half) == math.floor((hi_p + 1.0) * half)
            if not inside:  # on a vertex's row, near an edge, or not walked: exactly
                lo, hi = _row_span(poly, m, v)
                if lo > hi:
                    continue
                cl = max(j0, math.ceil((lo + 1.0) * half))
                ch = min(j1, math.floor((hi + 1.0) * half))
            if floor_cull and cl <= ch:
                g_lo = lx * _RX[i, cl] + ly * _RY[i, cl] + lz * _RZ[i, cl]
                g_hi = lx * _RX[i, ch] + ly * _RY[i, ch] + lz * _RZ[i, ch]
                if g_lo > g_margin and g_hi > g_margin:
                    continue  # the whole span is below the floor, behind it
            for j in range(cl, ch + 1):
                den = nx * _RX[i, j] + ny * _RY[i, j] + nz * _RZ[i, j]
                t = num / den if den < 0.0 else math.inf
                closer = t < out[i, j]
                out[i, j] = t if closer else out[i, j]
                winner[i, j] = surface if closer else winner[i, j]


@njit
def _draw_cylinder(
    eye, c, face_start, planes, vert_start, verts, tris, cam, uv, poly, out, winner, surface,
    floor_drawn,
) -> None:  # fmt: skip
    """Draw cylinder c of the packed scene into ``out`` / ``winner`` (nearest depth wins),
    only over the rows and columns of the bounding box of its projection (image-space
    culling); ``floor_drawn``: ``out`` already holds the floor (``_tunnel_image``), so the
    mesh's spans behind it may be skipped."""
    n = out.shape[0]
    half = n / 2.0
    f0, f1 = face_start[c], face_start[c + 1]
    v0, v1 = vert_start[c], vert_start[c + 1]
    umin, umax, vmin, vmax = _project_mesh(eye, verts, tris, v0, v1, f0, f1, cam, uv)
    if umin > umax:
        return  # nothing in front of the near plane
    i0 = max(0, math.ceil((1.0 - vmax) * half - 1.0 - 1e-9))
    i1 = min(n - 1, math.floor((1.0 - vmin) * half - 1.0 + 1e-9))
    j0 = max(0, math.ceil((umin + 1.0) * half - 1e-9))
    j1 = min(n - 1, math.floor((umax + 1.0) * half + 1e-9))
    if i0 > i1 or j0 > j1:
        return
    # the floor (|x|, |y| ≤ FLOOR_HALF) is drawn wherever a ray from the eye meets the mesh
    # below it: both are well inside its extent, and the eye is above it by more than
    # NEAR·|d_z| (|d| < 4), so the floor's hit is in front of the near plane
    far_in = FLOOR_HALF - 100.0
    floor_cull = (
        floor_drawn and eye[2] > 4.0 * NEAR and abs(eye[0]) <= far_in and abs(eye[1]) <= far_in
    )
    for k in range(v0, v1 if floor_cull else v0):
        if not (abs(verts[k, 0]) <= far_in and abs(verts[k, 1]) <= far_in):
            floor_cull = False
    _rasterize_cylinder(
        eye, tris, planes, v0, f0, f1, i0, i1, j0, j1, cam, uv, poly, out, winner, surface,
        floor_cull,
    )  # fmt: skip


#: how far beyond its collision core (``Scene.cores``: radius and half length shrunk by the
#: collision margin) a cylinder's drawn mesh may reach: its vertices lie within the visual
#: margin (0.001 m) of the prism and are rounded to float32 (~1e-6 m); a test checks it
_MESH_REACH = 0.01
#: the image's extreme samples: u from −1 to 1 − 2/n (columns), v from 1 − 2/n to −1 (rows)
_LAST_SAMPLE = 1.0 - 2.0 / IMAGE_SIZE


@njit
def _out_of_view(eye, core) -> bool:
    """True when cylinder ``core`` is certainly drawn nowhere: its drawn mesh lies within the
    capsule of radius ``core[6]`` + ``_MESH_REACH`` around its axis segment (half length
    ``core[7]`` + ``_MESH_REACH``) and that capsule is wholly behind the near plane, or wholly
    beyond one side of the image by 1e-6 in u or v (an image-plane point (u, v) of depth z is
    the camera point (x, y) = z·tan·(u, v); a linear f(x, y, z) < 0 at every point of the
    capsule holds at every vertex of the mesh and at its edges' crossings of the near plane,
    so ``_draw_cylinder`` would find an empty box of rows or columns and draw nothing).
    Checking it costs two camera transforms instead of the mesh's ~23 projections."""
    rx, ry, rz = core[0] - eye[0], core[1] - eye[1], core[2] - eye[2]
    half, reach = core[7] + _MESH_REACH, core[6] + _MESH_REACH
    ax, ay, az = half * core[3], half * core[4], half * core[5]
    # the centre's camera coordinates and the half axis's (x right, y up, z depth)
    x = rx * _FRAME[1, 0] + ry * _FRAME[1, 1] + rz * _FRAME[1, 2]
    y = rx * _FRAME[2, 0] + ry * _FRAME[2, 1] + rz * _FRAME[2, 2]
    z = rx * _FRAME[0, 0] + ry * _FRAME[0, 1] + rz * _FRAME[0, 2]
    dx = ax * _FRAME[1, 0] + ay * _FRAME[1, 1] + az * _FRAME[1, 2]
    dy = ax * _FRAME[2, 0] + ay * _FRAME[2, 1] + az * _FRAME[2, 2]
    dz = ax * _FRAME[0, 0] + ay * _FRAME[0, 1] + az * _FRAME[0, 2]
    slack = 1e-6  # metres: far above the rounding of these coordinates (~1e-14)
    if z + abs(dz) + reach < NEAR - slack:
        return True  # behind the near plane
    t_lo, t_hi = _TAN * (1.0 + 1e-6), _TAN * (_LAST_SAMPLE + 1e-6)
    for fx, fy, fz in ((1.0, 0.0, t_lo), (-1.0, 0.0, t_hi), (0.0, 1.0, t_lo), (0.0, -1.0, t_hi)):
        # f = fx·x + fy·y + fz·z < 0: u < −1 − 1e-6, u > 1 − 2/n + 1e-6, likewise v
        f = fx * x + fy * y + fz * z
        df = abs(fx * dx + fy * dy + fz * dz)
        if f + df + reach * math.sqrt(1.0 + fz * fz) < -slack:
            return True
    return False


#: scratch size: vertices of a drawn cylinder mesh (at most one per support direction)
_MAX_VERTS = len(SUPPORT_DIRECTIONS)


@njit
def cylinder_depth(eye, c, face_start, planes, vert_start, verts, tris, out) -> None:
    """Depth image of cylinder c alone (inf where it is not drawn), for the PyBullet backend."""
    n = out.shape[0]
    winner = np.empty((n, n), np.int64)
    for i in range(n):
        for j in range(n):
            out[i, j] = math.inf
    cam, uv, poly = np.empty((_MAX_VERTS, 3)), np.empty((_MAX_VERTS, 2)), np.empty(_POLY_SHAPE)
    _draw_cylinder(
        eye, c, face_start, planes, vert_start, verts, tris, cam, uv, poly, out, winner, 0,
        False,
    )  # fmt: skip


@njit
def render_depth(eye, c0, c1, cores, face_start, planes, vert_start, verts, tris, out, winner):
    """Depth image (n, n) seen from ``eye`` in the environment whose cylinders are rows
    c0..c1 − 1 of the packed scene; ``winner`` receives the surface id of every pixel.
    Cylinders certainly out of view (``_out_of_view``, from their ``cores``) are not
    projected."""
    n = out.shape[0]
    # at most one of floor / ceiling and one wall can be in front of a ray
    _tunnel_image(eye[0], eye[1], eye[2], _RX, _RY, _RZ, out, winner)
    cam, uv, poly = np.empty((_MAX_VERTS, 3)), np.empty((_MAX_VERTS, 2)), np.empty(_POLY_SHAPE)
    for c in range(c0, c1):
        if _out_of_view(eye, cores[c]):
            continue
        _draw_cylinder(
            eye, c, face_start, planes, vert_start, verts, tris, cam, uv, poly, out, winner,
            4 + c - c0, True,
        )  # fmt: skip
    for i in range(n):
        for j in range(n):
            if out[i, j] > FAR:
                out[i, j] = SKY_DEPTH
                winner[i, j] = -1


def depth_image(scene, env_index: int, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth, winner) images seen from ``eye`` in environment ``env_index`` of ``scene``."""
    n = IMAGE_SIZE
    out = np.empty((n, n))
    winner = np.empty((n, n), np.int64)
    c0, c1 = scene.cyl_start[env_index], scene.cyl_start[env_index + 1]
    render_depth(
        np.asarray(eye, float), c0, c1, scene.cores, scene.face_start, scene.planes,
        scene.vert_start, scene.verts, scene.tris, out, winner,
    )  # fmt: skip
    return out, winner
