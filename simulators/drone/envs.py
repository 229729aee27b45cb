"""Obstacle fields: sampling from D and D_gen (paper §V-A) and parsing the JSON specs.

An environment is a small JSON spec, three parallel lists (one entry per cylinder):

    {"radii": [r, ...], "centres": [[x, y, z], ...], "quaternions": [[qx, qy, qz, qw], ...]}

Sampling (the same for the real distribution D and the generative model D_gen; only the
number of obstacles N_O differs): radius ~ U[0.05, 0.30] m, centre (x, y) ~ U[−5, 5] × U[0, 14]
m at mid-height of the tunnel, orientation the normalised quaternion (n₁, 0, n₂, 1)/‖·‖ with
n₁, n₂ ~ N(0, 1) as in the original code (tilts about x and z). The cylinders are infinitely
long ("tall enough to span the tunnel").

Rejection sampling as the original code: no obstacle surface within ``start_clearance`` =
1.25 m of the start. The constraint is a product of per-obstacle constraints, so redrawing
each offending obstacle gives exactly the distribution of redrawing whole environments, with
far fewer draws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pac_certify.errors import InvalidInputError

from .geometry import clip_line_to_box, point_line_distance, quaternion_to_matrix
from .world import DroneWorld

__all__ = ["SPEC_KEYS", "Obstacles", "parse_environment", "sample_environment"]

SPEC_KEYS = ("radii", "centres", "quaternions")
_MAX_ATTEMPTS = 100_000


def _unit_quaternion(q: np.ndarray) -> np.ndarray:
    norm = np.sqrt(q[..., 0] ** 2 + q[..., 1] ** 2 + q[..., 2] ** 2 + q[..., 3] ** 2)
    return q / norm[..., None]


def sample_environment(
    rng: np.random.Generator, n_obstacles: int, world: DroneWorld
) -> dict[str, Any]:
    """One obstacle field with ``n_obstacles`` cylinders; a pure function of ``rng``'s state."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, (int, np.integer)):
        raise InvalidInputError(f"n_obstacles must be an integer >= 0, got {n_obstacles!r}")
    if n_obstacles < 0:
        raise InvalidInputError(f"n_obstacles must be an integer >= 0, got {n_obstacles!r}")
    start = np.asarray(world.start, dtype=np.float64)
    z_mid = world.tunnel_height / 2.0
    radii: list[float] = []
    centres: list[list[float]] = []
    quaternions: list[list[float]] = []
    for _ in range(int(n_obstacles)):
        for _attempt in range(_MAX_ATTEMPTS):
            radius = rng.uniform(*world.radius_range)
            x = rng.uniform(*world.field_x)
            y = rng.uniform(*world.field_y)
            n1, n2 = rng.standard_normal(2)
            q = _unit_quaternion(np.array([n1, 0.0, n2, 1.0]))
            centre = np.array([x, y, z_mid])
            axis = quaternion_to_matrix(q)[:, 2]
            if point_line_distance(start, centre, axis) - radius >= world.start_clearance:
                break
        else:  # pragma: no cover - impossible with sane worlds
            raise InvalidInputError("start_clearance leaves no room for an obstacle")
        radii.append(float(radius))
        centres.append([float(v) for v in centre])
        quaternions.append([float(v) for v in q])
    return {"radii": radii, "centres": centres, "quaternions": quaternions}


@dataclass(frozen=True)
class Obstacles:
    """A parsed environment with the derived geometry both backends use.

    Only the ``present`` cylinders (those whose axis crosses the region any ray or the drone
    can reach, see ``DroneWorld.visible_y_range``) matter; ``s_lo``/``s_hi`` is the part of
    each axis inside that region, which is what PyBullet builds.
    """

    radius: np.ndarray  # (n,) apothem of the visual prism = collision radius
    centre: np.ndarray  # (n, 3)
    quaternion: np.ndarray  # (n, 4) unit, (x, y, z, w)
    rotation: np.ndarray  # (n, 3, 3); columns: b1, b2 (section frame), axis
    s_lo: np.ndarray  # (n,) clipped axis range
    s_hi: np.ndarray
    present: np.ndarray  # (n,) bool
    y_max: np.ndarray  # (n,) largest y of the clipped obstacle (incl. radius)
    y_min: np.ndarray  # (n,) smallest y

    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @property
    def axis(self) -> np.ndarray:
        return self.rotation[:, :, 2]

    def segment_ends(self) -> tuple[np.ndarray, np.ndarray]:
        """End points (n, 3) of the clipped axes."""
        a = self.axis
        return self.centre + self.s_lo[:, None] * a, self.centre + self.s_hi[:, None] * a


def _as_matrix(value: object, key: str, width: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"env[{key!r}] must be a list of numbers: {exc}") from exc
    shape_ok = arr.ndim == 1 if width is None else (arr.ndim == 2 and arr.shape[1] == width)
    if arr.size == 0:
        arr = arr.reshape((0,) if width is None else (0, width))
        shape_ok = True
    if not shape_ok:
        what = "a list of numbers" if width is None else f"a list of {width}-vectors"
        raise InvalidInputError(f"env[{key!r}] must be {what}, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InvalidInputError(f"env[{key!r}] must be finite, got {arr[bad][0]!r}")
    return arr


def parse_environment(spec: Mapping[str, Any], world: DroneWorld) -> Obstacles:
    """Validate a spec and derive the obstacles' frames and clipped extents."""
    if not isinstance(spec, Mapping):
        raise InvalidInputError(f"env must be a dict spec, got {type(spec).__name__}")
    keys = set(spec)
    if keys != set(SPEC_KEYS):
        missing, extra = set(SPEC_KEYS) - keys, keys - set(SPEC_KEYS)
        raise InvalidInputError(
            f"env must have exactly the keys {list(SPEC_KEYS)}"
            + (f"; missing {sorted(missing)}" if missing else "")
            + (f"; unknown {sorted(extra)}" if extra else "")
        )
    radius = _as_matrix(spec["radii"], "radii", None)
    centre = _as_matrix(spec["centres"], "centres", 3)
    quat = _as_matrix(spec["quaternions"], "quaternions", 4)
    n = radius.shape[0]
    if centre.shape[0] != n or quat.shape[0] != n:
        raise InvalidInputError(
            f"env lists must have equal lengths, got radii {n}, centres {centre.shape[0]}, "
            f"quaternions {quat.shape[0]}"
        )
    if (radius <= 0).any():
        raise InvalidInputError(f"env['radii'] must be > 0, got {radius[radius <= 0][0]!r}")
    norms = np.sqrt((quat**2).sum(axis=1)) if n else np.zeros(0)
    if (norms < 1e-12).any():
        raise InvalidInputError("env['quaternions'] must not contain a zero quaternion")
    quat = _unit_quaternion(quat) if n else quat
    rotation = quaternion_to_matrix(quat) if n else np.zeros((0, 3, 3))
    axis = rotation[:, :, 2]
    circum = radius / math.cos(math.pi / world.n_facets)
    margin = world.clip_margin
    y_lo, y_hi = world.visible_y_range
    half_width = world.tunnel_half_width
    low = np.stack([-half_width - circum - margin, np.full(n, y_lo), -circum - margin], axis=-1)
    high = np.stack(
        [
            half_width + circum + margin,
            np.full(n, y_hi),
            world.tunnel_height + circum + margin,
        ],
        axis=-1,
    )
    s_lo, s_hi = clip_line_to_box(centre, axis, low, high) if n else (np.zeros(0),) * 2
    present = s_lo < s_hi
    s_lo = np.where(present, s_lo, 0.0)
    s_hi = np.where(present, s_hi, 0.0)
    y_a = centre[:, 1] + s_lo * axis[:, 1]
    y_b = centre[:, 1] + s_hi * axis[:, 1]
    y_max = np.maximum(y_a, y_b) + circum
    y_min = np.minimum(y_a, y_b) - circum
    out = Obstacles(radius, centre, quat, rotation, s_lo, s_hi, present, y_max, y_min)
    for arr in (radius, centre, quat, rotation, s_lo, s_hi, present, y_max, y_min):
        arr.setflags(write=False)
    return out
