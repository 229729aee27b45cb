"""Vectorised geometry of the drone task: rays against cylinders, prisms and the tunnel,
segments against cylinder axes. Plain numpy, elementwise only (no BLAS reductions), so every
result is bitwise the same whatever the batch it is computed in.

All functions broadcast over leading dimensions; vectors are the last axis of length 3.
Cylinders are *infinite* (an axis line through ``centre`` with unit direction ``axis``): the
obstacles span the tunnel and are clipped only where no ray or drone can reach (see
``DroneWorld.visible_y_range``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "clip_line_to_box",
    "dot",
    "point_line_distance",
    "prism_entry",
    "quaternion_to_matrix",
    "ray_cylinder",
    "ray_prism",
    "ray_tunnel",
    "segment_line_distance",
]


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise dot product over the last axis (fixed summation order x + y + z)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in PyBullet's (x, y, z, w)."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rot = np.empty((*q.shape[:-1], 3, 3))
    rot[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    rot[..., 0, 1] = 2.0 * (x * y - z * w)
    rot[..., 0, 2] = 2.0 * (x * z + y * w)
    rot[..., 1, 0] = 2.0 * (x * y + z * w)
    rot[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    rot[..., 1, 2] = 2.0 * (y * z - x * w)
    rot[..., 2, 0] = 2.0 * (x * z - y * w)
    rot[..., 2, 1] = 2.0 * (y * z + x * w)
    rot[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return rot


def clip_line_to_box(
    centre: np.ndarray, axis: np.ndarray, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parameter range [s_lo, s_hi] of the line centre + s·axis inside the box [low, high].

    Slab method; the range is empty where ``s_lo > s_hi``. ``low``/``high`` broadcast (..., 3).
    """
    centre, axis = np.asarray(centre, float), np.asarray(axis, float)
    low, high = np.broadcast_arrays(np.asarray(low, float), np.asarray(high, float))
    s_lo = np.full(np.broadcast_shapes(centre.shape, low.shape)[:-1], -np.inf)
    s_hi = np.full_like(s_lo, np.inf)
    for i in range(3):
        a, c, lo, hi = axis[..., i], centre[..., i], low[..., i], high[..., i]
        parallel = a == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - c) / a
            t2 = (hi - c) / a
        inside = (c >= lo) & (c <= hi)
        enter = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        leave = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        s_lo = np.maximum(s_lo, enter)
        s_hi = np.minimum(s_hi, leave)
    return s_lo, s_hi


def ray_cylinder(
    origin: np.ndarray, direction: np.ndarray, centre: np.ndarray, axis: np.ndarray, radius
) -> np.ndarray:
    """Smallest t > 0 with |origin + t·direction − axis line| = radius, +inf if none.

    Solves a t² + 2 b t + c = 0 with the components orthogonal to the unit ``axis``.
    """
    w = np.asarray(origin, float) - centre
    d = np.asarray(direction, float)
    w_perp = w - dot(w, axis)[..., None] * axis
    d_perp = d - dot(d, axis)[..., None] * axis
    a = dot(d_perp, d_perp)
    b = dot(w_perp, d_perp)
    c = dot(w_perp, w_perp) - np.square(radius)
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        t1 = (-b - root) / a
        t2 = (-b + root) / a
    hit = (disc >= 0.0) & (a > 0.0)
    t = np.where(hit & (t1 > 0.0), t1, np.where(hit & (t2 > 0.0), t2, np.inf))
    return t


def _face_tables(n_facets: int) -> tuple[np.ndarray, np.ndarray]:
    angles = 2.0 * math.pi * np.arange(n_facets) / n_facets
    return np.cos(angles), np.sin(angles)


def prism_entry(
    q0x: np.ndarray,
    q0y: np.ndarray,
    ex: np.ndarray,
    ey: np.ndarray,
    t_circle: np.ndarray,
    apothem: np.ndarray,
    n_facets: int,
) -> np.ndarray:
    """Where a 2-D ray q0 + t·e first enters the regular prism, given where it enters its
    circumscribed circle (``t_circle``); +inf if it crosses only a circular cap.

    The prism's faces have outward normals at angles 2πk/n (k = 0..n−1) in the section frame
    and lie at distance ``apothem`` from the axis. The band between the prism and its
    circumscribed circle is made of n caps, one over each face, that touch only at vertices; a
    ray that enters the circle inside cap k either hits face k or leaves through the cap's arc.
    So only face k (and its neighbour on the nearer side, for rays entering within rounding
    error of a vertex) needs testing.
    """
    cos_k, sin_k = _face_tables(n_facets)
    step = 2.0 * math.pi / n_facets
    half_side = apothem * math.tan(math.pi / n_facets)
    where = np.arctan2(q0y + t_circle * ey, q0x + t_circle * ex) / step
    k0 = np.rint(where)
    t = _face_hit(q0x, q0y, ex, ey, k0, cos_k, sin_k, apothem, half_side, n_facets)
    miss = ~np.isfinite(t)
    if miss.any():  # within rounding of a vertex the entry may lie on the neighbouring face
        w, k = where[miss], k0[miss]
        k1 = np.where(w >= k, k + 1.0, k - 1.0)
        sub = (q0x[miss], q0y[miss], ex[miss], ey[miss])
        hs = half_side[miss] if np.ndim(half_side) else half_side
        ap = apothem[miss] if np.ndim(apothem) else apothem
        t[miss] = _face_hit(*sub, k1, cos_k, sin_k, ap, hs, n_facets)
    return t


def _face_hit(q0x, q0y, ex, ey, k, cos_k, sin_k, apothem, half_side, n_facets) -> np.ndarray:
    """t where the ray enters face k of the prism (front-facing and within the face), else inf."""
    idx = np.mod(k, n_facets).astype(np.intp)
    nx, ny = cos_k[idx], sin_k[idx]
    n_dot_e = nx * ex + ny * ey
    with np.errstate(divide="ignore", invalid="ignore"):
        t_face = (apothem - (nx * q0x + ny * q0y)) / n_dot_e
    tangential = nx * (q0y + t_face * ey) - ny * (q0x + t_face * ex)
    ok = (n_dot_e < 0.0) & (np.abs(tangential) <= half_side)
    return np.where(ok, t_face, np.inf)


def ray_prism(
    origin: np.ndarray,
    direction: np.ndarray,
    centre: np.ndarray,
    rotation: np.ndarray,
    apothem,
    n_facets: int,
) -> np.ndarray:
    """First t > 0 where a ray enters the infinite regular prism of an obstacle, +inf if none.

    The prism's axis is the third column of ``rotation`` (..., 3, 3); its face normals are at
    angles 2πk/n from the first column, in the plane of the first two columns. Assumes the
    ray starts outside the prism (the camera always does: see ``DroneWorld``).
    """
    b1, b2 = rotation[..., :, 0], rotation[..., :, 1]
    w = np.asarray(origin, float) - centre
    d = np.asarray(direction, float)
    q0x, q0y = dot(w, b1), dot(w, b2)
    ex, ey = dot(d, b1), dot(d, b2)
    circum = np.asarray(apothem, float) / math.cos(math.pi / n_facets)
    a = ex * ex + ey * ey
    b = q0x * ex + q0y * ey
    c = q0x * q0x + q0y * q0y - circum * circum
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_circle = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    hit = (disc >= 0.0) & (b < 0.0) & (c > 0.0)
    t = prism_entry(q0x, q0y, ex, ey, t_circle, np.asarray(apothem, float), n_facets)
    return np.where(hit & (t > 0.0), t, np.inf)


def ray_tunnel(
    origin: np.ndarray, direction: np.ndarray, half_width: float, height: float
) -> np.ndarray:
    """First t > 0 where a ray from inside the tunnel meets a wall (x = ±half_width), the
    floor (z = 0) or the ceiling (z = height); +inf if it runs parallel to all of them."""
    o = np.asarray(origin, float)
    d = np.asarray(direction, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(
            d[..., 0] > 0.0,
            (half_width - o[..., 0]) / d[..., 0],
            np.where(d[..., 0] < 0.0, (-half_width - o[..., 0]) / d[..., 0], np.inf),
        )
        tz = np.where(
            d[..., 2] > 0.0,
            (height - o[..., 2]) / d[..., 2],
            np.where(d[..., 2] < 0.0, (0.0 - o[..., 2]) / d[..., 2], np.inf),
        )
    return np.minimum(tx, tz)


def segment_line_distance(
    p0: np.ndarray, p1: np.ndarray, centre: np.ndarray, axis: np.ndarray
) -> np.ndarray:
    """Distance between the segment [p0, p1] and the line centre + s·axis (unit ``axis``).

    In the plane orthogonal to the axis the distance is |w + s·e| for s ∈ [0, 1], minimised at
    the clipped stationary point.
    """
    w = np.asarray(p0, float) - centre
    e = np.asarray(p1, float) - np.asarray(p0, float)
    w_perp = w - dot(w, axis)[..., None] * axis
    e_perp = e - dot(e, axis)[..., None] * axis
    ee = dot(e_perp, e_perp)
    we = dot(w_perp, e_perp)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(ee > 0.0, np.clip(-we / ee, 0.0, 1.0), 0.0)
    closest = w_perp + s[..., None] * e_perp
    return np.sqrt(dot(closest, closest))


def point_line_distance(p: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to the line centre + s·axis (unit ``axis``)."""
    w = np.asarray(p, float) - centre
    w_perp = w - dot(w, axis)[..., None] * axis
    return np.sqrt(dot(w_perp, w_perp))
