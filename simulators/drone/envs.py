"""Obstacle fields: sampling from D and D_gen (paper §V-A, the original code) and parsing.

An environment is a small JSON spec, one entry per cylinder:

    {"radii": [r, ...], "centres": [[x, y, 0.0], ...], "quaternions": [[qx, qy, qz, qw], ...]}

The ceiling and the two walls are always there (``world.BOXES``); N_O counts them, as the
original does, so an environment of D_gen(N_O) has N_O − 3 cylinders and the real distribution
D (N_O = 23) has 20. Sampling is the same for D and D_gen: radius ~ U[0.05, 0.30] m, centre
(x, y) ~ U[−5, 5] × U[0, 14] m at z = 0, orientation (n₁, 0, n₂, 1)/‖·‖ with n₁, n₂ ~ N(0, 1).

Rejection sampling as the original (``generate_safe_initial_env(1.25)``): no obstacle within
1.25 m of the drone's body at the start. The constraint is a product of per-obstacle
constraints, so redrawing each offending cylinder gives exactly the distribution of redrawing
whole environments, with far fewer draws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pac_certify.errors import InvalidInputError

from .collide import HULL, TOUCH, core_distance_cylinder
from .meshes import COLLISION_MARGIN, cylinder_visual_mesh, mesh_planes
from .primitives import YAW_QUATERNION, quaternion_matrix
from .world import (
    BOXES,
    CYLINDER_LENGTH,
    FIELD_X,
    FIELD_Y,
    N_FIXED_OBSTACLES,
    RADIUS_RANGE,
    START,
    START_CLEARANCE,
)

__all__ = ["SPEC_KEYS", "Scene", "build_scenes", "parse_environment", "sample_environment"]

SPEC_KEYS = ("radii", "centres", "quaternions")
_MAX_ATTEMPTS = 100_000
_START_HULL = np.asarray(START) + HULL @ quaternion_matrix(YAW_QUATERNION).T


def _cylinder_core(centre, rotation, radius) -> np.ndarray:
    """(cx, cy, cz, ax, ay, az, core radius, core half length) of Bullet's implicit cylinder."""
    axis = rotation[:, 2]
    return np.array(
        [*centre, *axis, radius - COLLISION_MARGIN, CYLINDER_LENGTH / 2.0 - COLLISION_MARGIN]
    )


def sample_environment(rng: np.random.Generator, n_obstacles: int) -> dict[str, Any]:
    """One obstacle field with ``n_obstacles`` obstacles (N_O, counting the ceiling and the two
    walls); a pure function of ``rng``'s state."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if (
        isinstance(n_obstacles, bool)
        or not isinstance(n_obstacles, (int, np.integer))
        or n_obstacles < N_FIXED_OBSTACLES
    ):
        raise InvalidInputError(
            f"n_obstacles must be an integer >= {N_FIXED_OBSTACLES} (it counts the ceiling and "
            f"the two walls), got {n_obstacles!r}"
        )
    radii: list[float] = []
    centres: list[list[float]] = []
    quaternions: list[list[float]] = []
    for _ in range(int(n_obstacles) - N_FIXED_OBSTACLES):
        for _attempt in range(_MAX_ATTEMPTS):
            x = rng.uniform(*FIELD_X)
            y = rng.uniform(*FIELD_Y)
            radius = rng.uniform(*RADIUS_RANGE)
            n1, n2 = rng.standard_normal(2)
            q = np.array([n1, 0.0, n2, 1.0])
            q = q / math.sqrt(float(q @ q))
            core = _cylinder_core((x, y, 0.0), quaternion_matrix(q), radius)
            if core_distance_cylinder(_START_HULL, core) - TOUCH >= START_CLEARANCE:
                break
        else:  # pragma: no cover - impossible with these ranges
            raise InvalidInputError("the start clearance leaves no room for an obstacle")
        radii.append(float(radius))
        centres.append([float(x), float(y), 0.0])
        quaternions.append([float(v) for v in q])
    return {"radii": radii, "centres": centres, "quaternions": quaternions}


@dataclass(frozen=True)
class Obstacles:
    """A validated environment: the cylinders' poses, collision cores and drawn meshes."""

    radius: np.ndarray  # (n,)
    centre: np.ndarray  # (n, 3)
    quaternion: np.ndarray  # (n, 4) unit (x, y, z, w)
    rotation: np.ndarray  # (n, 3, 3)
    cores: np.ndarray  # (n, 8) collision cores, see ``collide``
    vertices: tuple[np.ndarray, ...]  # per cylinder (V, 3): drawn mesh, world frame
    triangles: tuple[np.ndarray, ...]  # per cylinder (T, 3) int16

    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @cached_property
    def packed(self) -> Scene:
        """This environment alone packed for the kernels (built once per parsed environment:
        ``build_scenes`` then only concatenates, so a cached environment costs no mesh work)."""
        return _pack_one(self)


def _as_matrix(value: object, key: str, width: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"env[{key!r}] must be a list of numbers: {exc}") from exc
    if arr.size == 0:
        return arr.reshape((0,) if width is None else (0, width))
    ok = arr.ndim == 1 if width is None else (arr.ndim == 2 and arr.shape[1] == width)
    if not ok:
        what = "a list of numbers" if width is None else f"a list of {width}-vectors"
        raise InvalidInputError(f"env[{key!r}] must be {what}, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InvalidInputError(f"env[{key!r}] must be finite, got {arr[bad][0]!r}")
    return arr


def parse_environment(spec: Mapping[str, Any]) -> Obstacles:
    """Validate a spec and build the cylinders' cores and meshes."""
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
    if (radius <= 2 * COLLISION_MARGIN).any():
        bad = radius[radius <= 2 * COLLISION_MARGIN][0]
        raise InvalidInputError(f"env['radii'] must be > {2 * COLLISION_MARGIN}, got {bad!r}")
    norms = np.sqrt((quat**2).sum(axis=1)) if n else np.zeros(0)
    if (norms < 1e-12).any():
        raise InvalidInputError("env['quaternions'] must not contain a zero quaternion")
    rotation = np.stack([quaternion_matrix(q) for q in quat]) if n else np.zeros((0, 3, 3))
    cores = (
        np.stack([_cylinder_core(centre[k], rotation[k], radius[k]) for k in range(n)])
        if n
        else np.zeros((0, 8))
    )
    vertices, triangles = [], []
    for k in range(n):
        local, tris = cylinder_visual_mesh(radius[k], CYLINDER_LENGTH)
        vertices.append(centre[k] + local @ rotation[k].T)
        triangles.append(tris.astype(np.int16))  # ≤ 42 vertices: compact in the caches
    return Obstacles(
        radius=radius,
        centre=centre,
        quaternion=quat / norms[:, None] if n else quat,
        rotation=rotation,
        cores=cores,
        vertices=tuple(vertices),
        triangles=tuple(triangles),
    )


#: the boxes' collision cores (half extents shrunk by the margin)
BOX_CORES = np.c_[BOXES[:, :3], BOXES[:, 3:] - COLLISION_MARGIN]
BOX_CORES.setflags(write=False)


@dataclass(frozen=True)
class Scene:
    """Several environments packed into flat arrays for the kernels.

    Cylinder k of environment e is row ``cyl_start[e] + k``; its drawn mesh has the planes
    ``planes[face_start[c]:face_start[c + 1]]`` and the vertices
    ``verts[vert_start[c]:vert_start[c + 1]]``.
    """

    n_envs: int
    cyl_start: np.ndarray  # (E + 1,)
    cores: np.ndarray  # (C, 8)
    face_start: np.ndarray  # (C + 1,)
    planes: np.ndarray  # (F, 4)
    vert_start: np.ndarray  # (C + 1,)
    verts: np.ndarray  # (V, 3)
    tris: np.ndarray  # (F, 3) indices into ``verts`` (face f is planes[f])


def _pack_one(env: Obstacles) -> Scene:
    """One environment's cylinders packed for the kernels (``Scene`` with one environment)."""
    v_counts = [len(v) for v in env.vertices]
    vert_start = np.concatenate([[0], np.cumsum(v_counts)]).astype(np.int64)
    all_verts = np.concatenate(env.vertices) if env.n else np.zeros((0, 3))
    all_tris = (
        np.concatenate([t.astype(np.int64) + vert_start[c] for c, t in enumerate(env.triangles)])
        if env.n
        else np.zeros((0, 3), np.int64)
    )
    return Scene(
        n_envs=1,
        cyl_start=np.array([0, env.n], np.int64),
        cores=np.ascontiguousarray(env.cores.reshape(-1, 8)),
        face_start=np.concatenate([[0], np.cumsum([len(t) for t in env.triangles])]).astype(
            np.int64
        ),
        planes=np.ascontiguousarray(mesh_planes(all_verts, all_tris).reshape(-1, 4)),
        vert_start=vert_start,
        verts=np.ascontiguousarray(all_verts.reshape(-1, 3)),
        tris=np.ascontiguousarray(all_tris.astype(np.int64).reshape(-1, 3)),
    )


def _offsets(counts: Sequence[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64)


def build_scenes(envs: Sequence[Obstacles]) -> Scene:
    """Pack parsed environments for the kernels: their own packings (``Obstacles.packed``,
    built once each) concatenated, the indices shifted."""
    parts = [env.packed for env in envs]
    if len(parts) == 1:
        return parts[0]
    if not parts:
        return Scene(
            n_envs=0, cyl_start=np.zeros(1, np.int64), cores=np.zeros((0, 8)),
            face_start=np.zeros(1, np.int64), planes=np.zeros((0, 4)),
            vert_start=np.zeros(1, np.int64), verts=np.zeros((0, 3)),
            tris=np.zeros((0, 3), np.int64),
        )  # fmt: skip
    cyl0 = _offsets([p.cores.shape[0] for p in parts])
    face0 = _offsets([p.planes.shape[0] for p in parts])
    vert0 = _offsets([p.verts.shape[0] for p in parts])
    return Scene(
        n_envs=len(parts),
        cyl_start=cyl0,
        cores=np.concatenate([p.cores for p in parts]),
        face_start=np.concatenate(
            [[0]] + [p.face_start[1:] + face0[e] for e, p in enumerate(parts)]
        ).astype(np.int64),
        planes=np.concatenate([p.planes for p in parts]),
        vert_start=np.concatenate(
            [[0]] + [p.vert_start[1:] + vert0[e] for e, p in enumerate(parts)]
        ).astype(np.int64),
        verts=np.concatenate([p.verts for p in parts]),
        tris=np.concatenate([p.tris + vert0[e] for e, p in enumerate(parts)]),
    )
