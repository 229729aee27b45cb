"""The analytic backend: depth images and collisions by closed-form geometry, vectorised over
every rollout of a lockstep batch (all policies × all environments at once).

Sensing. A pixel's depth is the first hit of its ray (camera model in ``camera``) with the
tunnel's four planes or with an obstacle's visual shape, the regular ``n_facets``-gon prism
circumscribing its collision cylinder (the shape PyBullet renders, so that silhouettes agree
to rounding error), clipped at ``max_depth``. Rays through the fixed pixel grid are affine in
the pixel coordinates: d = (t·u_j, 1, t·v_i). So for one obstacle and one image row the
"hits the circumscribed cylinder in front" test is a quadratic inequality in u_j, and the
pixels hit form one interval (the rays from a point outside a convex body that meet it form
a convex cone). We solve it per row (50 rows instead of 2,500 pixels) and evaluate the
circle entry and the prism face only on the columns of that interval.

Collisions. The drone is a sphere of radius ρ sweeping the polyline through its waypoints:
segment w collides if it comes closer than ρ to a wall, the floor or the ceiling (a test on
its end point, the start having been checked before) or closer than r + ρ to an obstacle's
axis line. A primitive's polyline stays within ``chord_deviation`` of its chord, so the
segments are tested only against obstacles that the chord passes within r + ρ + deviation.

Culling (exact). An obstacle matters only through its part inside the region of
``DroneWorld.visible_y_range``; obstacles entirely behind the camera plane are skipped.
Every quantity of a rollout is computed from that rollout's own state with elementwise
operations, so a rollout's images and costs are bitwise the same in any batch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .camera import pixel_coordinates
from .envs import Obstacles
from .geometry import dot, prism_entry, segment_line_distance
from .primitives import PrimitiveLibrary
from .world import DroneWorld

__all__ = ["AnalyticScenes"]

_ROLLOUT_CHUNK = 96  # rollouts sensed together (bounds memory to a few tens of MB)
_BROAD_EPS = 1e-9
_U_SLACK = 1e-9  # widen each row's hit interval by this much against rounding


class AnalyticScenes:
    """Precomputed geometry of a list of environments, queried for batches of rollouts."""

    def __init__(
        self, world: DroneWorld, library: PrimitiveLibrary, envs: Sequence[Obstacles]
    ) -> None:
        self.world = world
        self.library = library
        self.n_envs = len(envs)
        counts = np.array([int(env.present.sum()) for env in envs], dtype=np.intp)
        self.env_count = counts
        self.env_start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp)

        def gather(attr: str) -> np.ndarray:
            parts = [getattr(env, attr)[env.present] for env in envs]
            return np.concatenate(parts) if parts else np.zeros(0)

        rotation = (
            np.concatenate([env.rotation[env.present] for env in envs])
            if envs
            else np.zeros((0, 3, 3))
        )
        self.centre = gather("centre").reshape(-1, 3)
        self.b1 = np.ascontiguousarray(rotation[:, :, 0])
        self.b2 = np.ascontiguousarray(rotation[:, :, 1])
        self.axis = np.ascontiguousarray(rotation[:, :, 2])
        self.apothem = gather("radius")
        self.circum = self.apothem / math.cos(math.pi / world.n_facets)
        self.y_max = gather("y_max")
        self.y_min = gather("y_min")
        # ray d = (t·u, 1, t·v): e1 = d·b1 = α1·u + (β1·v + γ1), likewise e2 with b2
        t = world.tan_half_fov
        self.u, self.v = pixel_coordinates(world)
        self.alpha1, self.alpha2 = t * self.b1[:, 0], t * self.b2[:, 0]
        self.g1 = (t * self.b1[:, 2])[:, None] * self.v[None, :] + self.b1[:, 1][:, None]
        self.g2 = (t * self.b2[:, 2])[:, None] * self.v[None, :] + self.b2[:, 1][:, None]
        self.dx = t * self.u  # ray x-component per column
        self.dz = t * self.v  # ray z-component per row

    # ------------------------------------------------------------------ helpers

    def _pairs(self, env_index: np.ndarray, keep_fn) -> tuple[np.ndarray, np.ndarray]:
        """(rollout, cylinder) index pairs of each rollout with its environment's obstacles."""
        counts = self.env_count[env_index]
        rollout = np.repeat(np.arange(env_index.size), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        cyl = self.env_start[env_index][rollout] + (np.arange(rollout.size) - first)
        keep = keep_fn(rollout, cyl)
        return rollout[keep], cyl[keep]

    # ------------------------------------------------------------------ sensing

    def sense(self, env_index: np.ndarray, position: np.ndarray) -> np.ndarray:
        """Depth images (A, H, W) seen from ``position`` (A, 3) in environments ``env_index``."""
        env_index = np.asarray(env_index, dtype=np.intp)
        position = np.asarray(position, dtype=np.float64)
        n = self.world.image_size
        out = np.empty((env_index.size, n, n))
        for start in range(0, env_index.size, _ROLLOUT_CHUNK):
            stop = start + _ROLLOUT_CHUNK
            out[start:stop] = self._sense_chunk(env_index[start:stop], position[start:stop])
        return out

    def _sense_chunk(self, env_index: np.ndarray, position: np.ndarray) -> np.ndarray:
        world = self.world
        # the tunnel: planes x = ±hw (per column) and z = 0, H (per row)
        hw, height = world.tunnel_half_width, world.tunnel_height
        x, z = position[:, 0:1], position[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(
                self.dx > 0.0,
                (hw - x) / self.dx,
                np.where(self.dx < 0.0, (-hw - x) / self.dx, np.inf),
            )
            tz = np.where(
                self.dz > 0.0,
                (height - z) / self.dz,
                np.where(self.dz < 0.0, (0.0 - z) / self.dz, np.inf),
            )
        depth = np.minimum(tz[:, :, None], tx[:, None, :])

        rollout, cyl = self._pairs(env_index, lambda r, c: self.y_max[c] > position[r, 1])
        if rollout.size:
            t_hit, pixel = self._prism_hits(rollout, cyl, position)
            np.minimum.at(depth.reshape(-1), pixel, t_hit)
        return np.minimum(depth, world.max_depth)

    def _prism_hits(
        self, rollout: np.ndarray, cyl: np.ndarray, position: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depths and flat pixel indices of every (pair, pixel) where a ray enters a prism."""
        n = self.world.image_size
        w = position[rollout] - self.centre[cyl]
        q0x, q0y = dot(w, self.b1[cyl]), dot(w, self.b2[cyl])
        cq = q0x * q0x + q0y * q0y - self.circum[cyl] * self.circum[cyl]
        a1, a2 = self.alpha1[cyl], self.alpha2[cyl]
        p_coef = q0x * a1 + q0y * a2
        # per (pair, row): B'(u) = P·u + G and disc(u) = A u² + 2 B u + C
        g1, g2 = self.g1[cyl], self.g2[cyl]  # (pairs, H)
        big_g = q0x[:, None] * g1 + q0y[:, None] * g2
        cq_ = cq[:, None]
        qa = (p_coef * p_coef - cq * (a1 * a1 + a2 * a2))[:, None]
        qb = p_coef[:, None] * big_g - cq_ * (a1[:, None] * g1 + a2[:, None] * g2)
        qc = big_g * big_g - cq_ * (g1 * g1 + g2 * g2)
        lo, hi = _hit_interval(qa, qb, qc, p_coef[:, None], big_g)
        # interval of u → the columns whose u_j = −1 + 2j/n lie in it (rounding slack 1e-9)
        with np.errstate(invalid="ignore", over="ignore"):
            j_lo = np.ceil((np.maximum(lo, -2.0) - _U_SLACK + 1.0) * (n / 2.0))
            j_hi = np.floor((np.minimum(hi, 2.0) + _U_SLACK + 1.0) * (n / 2.0))
        j_lo = np.clip(j_lo, 0, n).astype(np.intp)
        j_hi = np.clip(j_hi, -1, n - 1).astype(np.intp)
        length = np.where(lo <= hi, np.maximum(j_hi - j_lo + 1, 0), 0).ravel()
        row_pair = np.repeat(np.arange(length.size), length)
        offset = np.repeat(np.cumsum(length) - length, length)
        col = j_lo.ravel()[row_pair] + (np.arange(row_pair.size) - offset)
        pair, row = np.divmod(row_pair, n)
        c = cyl[pair]
        u = self.u[col]
        e1 = self.alpha1[c] * u + self.g1[c, row]
        e2 = self.alpha2[c] * u + self.g2[c, row]
        qx, qy = q0x[pair], q0y[pair]
        b = qx * e1 + qy * e2
        a = e1 * e1 + e2 * e2
        # inside the interval the ray meets the circumscribed cylinder in front (disc ≥ 0 up
        # to rounding at the two ends of the interval, hence the clamp)
        t_circle = (-b - np.sqrt(np.maximum(b * b - a * cq[pair], 0.0))) / a
        t = prism_entry(qx, qy, e1, e2, t_circle, self.apothem[c], self.world.n_facets)
        ok = np.isfinite(t) & (t > 0.0)
        pixel = (rollout[pair] * n + row) * n + col
        return t[ok], pixel[ok]

    # ------------------------------------------------------------------ collisions

    def collide(
        self, env_index: np.ndarray, position: np.ndarray, primitive: np.ndarray
    ) -> np.ndarray:
        """Index (A,) of the first colliding waypoint of each executed primitive, −1 if none."""
        world, lib = self.world, self.library
        env_index = np.asarray(env_index, dtype=np.intp)
        position = np.asarray(position, dtype=np.float64)
        primitive = np.asarray(primitive, dtype=np.intp)
        n_way = world.n_waypoints
        rho = world.drone_radius
        way = position[:, None, :] + lib.waypoints[primitive]  # (A, W, 3)
        hw, height = world.tunnel_half_width, world.tunnel_height
        wall = (
            (way[..., 0] > hw - rho)
            | (way[..., 0] < -hw + rho)
            | (way[..., 2] < rho)
            | (way[..., 2] > height - rho)
        )
        first = np.where(wall.any(axis=1), np.argmax(wall, axis=1), n_way)
        y0 = position[:, 1]
        y1 = y0 + world.advance
        rollout, cyl = self._pairs(
            env_index,
            lambda r, c: (self.y_max[c] > y0[r] - rho) & (self.y_min[c] < y1[r] + rho),
        )
        if rollout.size:
            end = position[rollout] + lib.end_offsets[primitive[rollout]]
            reach = self.apothem[cyl] + rho + lib.chord_deviation[primitive[rollout]] + _BROAD_EPS
            near = (
                segment_line_distance(position[rollout], end, self.centre[cyl], self.axis[cyl])
                < reach
            )
            rollout, cyl = rollout[near], cyl[near]
        if rollout.size:
            pts = way[rollout]  # (pairs, W, 3)
            prev = np.concatenate([position[rollout][:, None, :], pts[:, :-1]], axis=1)
            dist = segment_line_distance(
                prev, pts, self.centre[cyl][:, None, :], self.axis[cyl][:, None, :]
            )
            touch = dist < (self.apothem[cyl] + rho)[:, None]
            hit_at = np.where(touch.any(axis=1), np.argmax(touch, axis=1), n_way)
            np.minimum.at(first, rollout, hit_at)
        return np.where(first < n_way, first, -1)


def _hit_interval(qa, qb, qc, p_coef, big_g) -> tuple[np.ndarray, np.ndarray]:
    """A superset [lo, hi] of {u : A u² + 2B u + C ≥ 0 and P u + G < 0} (lo > hi: empty).

    The exact set is an interval (convexity); where rounding makes the algebra ambiguous we
    return a wider range, never a narrower one than the exact set up to rounding.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # half-line P u + G < 0
        root_b = -big_g / p_coef
        lo_b = np.where(p_coef < 0.0, root_b, -np.inf)
        hi_b = np.where(p_coef > 0.0, root_b, np.inf)
        none_b = (p_coef == 0.0) & (big_g >= 0.0)
        delta = qb * qb - qa * qc
        sq = np.sqrt(np.maximum(delta, 0.0))
        r_a = (-qb - sq) / qa
        r_b = (-qb + sq) / qa
        r_small, r_large = np.minimum(r_a, r_b), np.maximum(r_a, r_b)
        concave = qa < 0.0
        convex = qa > 0.0
        # concave: [r_small, r_large] (empty if delta < 0)
        lo = np.where(concave, r_small, -np.inf)
        hi = np.where(concave, r_large, np.inf)
        empty = (concave & (delta < 0.0)) | none_b
        # convex with real roots: the piece on the side of the half-line
        split = convex & (delta >= 0.0)
        hi = np.where(split & (p_coef > 0.0), np.minimum(r_small, hi_b), hi)
        lo = np.where(split & (p_coef < 0.0), np.maximum(r_large, lo_b), lo)
        lo = np.maximum(lo, lo_b)
        hi = np.minimum(hi, hi_b)
        bad = ~(np.isfinite(qa) & np.isfinite(qb) & np.isfinite(qc)) | np.isnan(lo) | np.isnan(hi)
        lo = np.where(bad, -np.inf, lo)
        hi = np.where(bad, np.inf, hi)
        lo = np.where(empty & ~bad, np.inf, lo)
        hi = np.where(empty & ~bad, -np.inf, hi)
    return lo, hi
