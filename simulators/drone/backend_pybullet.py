"""The PyBullet reference of the drone task: the original scene, seen and collided by PyBullet.

Each environment is built as the original builds it (``scene_pybullet.OriginalScene``). At each
step:

- **sensing**: TinyRenderer renders the camera (as the original's ``mount_cam``) and its
  segmentation mask says which surface each pixel sees. The depth fed to the policy is that
  surface's exact float64 depth along the pixel's ray (``render``'s functions), not
  TinyRenderer's float32 z-buffer. Where TinyRenderer's visibility may be decided by float32
  rounding (``tinyrenderer.ambiguous_pixels``: samples within rounding of a projected edge,
  under degenerate triangles) or by its z-buffer precision (two surfaces within 1e-4 relative
  of each other), the nearest surface is taken instead (``render.render_depth``). Any other
  pixel where TinyRenderer sees something else than that is counted (``disagreements``) and
  TinyRenderer's surface is used.
- **collisions**: at each waypoint the drone's URDF body is posed and PyBullet's
  ``getClosestPoints`` is asked, as the original asks it; its verdict is taken when its
  distance is more than ``TAU`` = 1e-4 m from 0 (Bullet's distances agree with the exact ones
  to ~1e-6 m), and the exact predicate (``collide.waypoint_collides``) decides the near-ties.

So the two backends differ only in who decides visibility and contact away from ties, and the
tests require bitwise-equal costs.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from simulators._pybullet import import_pybullet
from simulators.base import MissingDependencyError

from .collide import SIDE_PLANES, waypoint_collides
from .envs import BOX_CORES, Obstacles, build_scenes
from .episode import _HULL_AT, LIBRARY
from .meshes import DRONE_HULL_XY
from .policy import kernel_layout, policy_scores, score_to_primitive
from .render import FIRST_CYLINDER, RAYS, _tunnel_depth, cylinder_depth, depth_image
from .scene_pybullet import OriginalScene
from .tinyrenderer import SceneMesh, ambiguous_pixels
from .world import (
    BOXES,
    CAMERA,
    CEILING_HALF_X,
    FAR,
    FLOOR_HALF,
    HORIZON,
    IMAGE_SIZE,
    NEAR,
    SKY_DEPTH,
    START,
)

__all__ = ["TAU", "PyBulletReference"]

TAU = 1e-4
_TIE = 1e-4


def _import_pybullet() -> Any:
    try:
        pybullet = import_pybullet()
    except ImportError as exc:
        raise MissingDependencyError(
            "the pybullet backend needs pybullet: pip install 'pac-certify[sim]'"
        ) from exc
    return pybullet


def _box_mesh(centre, half) -> tuple[np.ndarray, np.ndarray]:
    """A box as 8 corners and both diagonal splits of each face (so that every edge
    TinyRenderer may draw is flagged), counter-clockwise from outside."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    verts = np.asarray(centre) + signs * np.asarray(half)
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in faces:
        tris += [(a, b, c), (a, c, d), (a, b, d), (b, c, d)]
    tris = np.array(tris)
    centre = np.asarray(centre)
    out = []
    for t in tris:  # orient outward
        p, q, r = verts[t]
        if np.cross(q - p, r - p) @ (p - centre) < 0:
            t = t[::-1]
        out.append(t)
    return verts, np.array(out)


def _tunnel_meshes() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The floor, ceiling and walls as TinyRenderer draws them (the same in every scene)."""
    h = FLOOR_HALF
    verts = [np.array([[h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]])]
    tris = [np.array([[0, 1, 2], [0, 2, 3]])]
    for k, box in enumerate(BOXES[:3]):
        half = box[3:].copy()
        if k == 0:
            half[0] = CEILING_HALF_X
        v, t = _box_mesh(box[:3], half)
        verts.append(v)
        tris.append(t)
    return verts, tris


_TUNNEL_VERTS, _TUNNEL_TRIS = _tunnel_meshes()


def scene_mesh(obstacles: Obstacles) -> SceneMesh:
    """Every triangle TinyRenderer draws in the scene (world frame)."""
    verts, tris = list(_TUNNEL_VERTS), list(_TUNNEL_TRIS)
    for v, t in zip(obstacles.vertices, obstacles.triangles, strict=True):
        verts.append(v)
        tris.append(t.astype(np.int64))
    offsets = np.cumsum([0] + [len(v) for v in verts[:-1]])
    return SceneMesh(
        np.concatenate(verts), np.concatenate([t + o for t, o in zip(tris, offsets, strict=True)])
    )


class PyBulletReference:
    """Owns the process' PyBullet client; runs rollouts one environment at a time."""

    def __init__(self) -> None:
        self.pb = _import_pybullet()
        self._client: int | None = None
        self._pid: int | None = None
        self.disagreements = 0
        self.ties = 0

    def _connect(self) -> int:
        if self._client is None or self._pid != os.getpid():
            self._client = self.pb.connect(self.pb.DIRECT)
            self._pid = os.getpid()
        return self._client

    def close(self) -> None:
        if self._client is not None and self._pid == os.getpid():
            with contextlib.suppress(self.pb.error):
                self.pb.disconnect(physicsClientId=self._client)
        self._client = None
        self._pid = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.update(pb=None, _client=None, _pid=None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.pb = _import_pybullet()

    # ------------------------------------------------------------------ sensing

    def depth(self, scene: OriginalScene, packed, mesh: SceneMesh, body: np.ndarray) -> np.ndarray:
        """The depth image the policy is given with the drone at ``body`` (level)."""
        n = IMAGE_SIZE
        eye = body + CAMERA.offset
        _, surface = scene.camera_image(body, n)
        exact, nearest = depth_image(packed, 0, eye)
        out = exact.copy()
        m_view = np.array(scene.view(body), dtype=np.float64).reshape(4, 4).T
        m_proj = np.array(scene.projection, dtype=np.float64).reshape(4, 4).T
        flagged = np.zeros(n * n, dtype=bool)
        flagged[ambiguous_pixels(mesh, m_proj @ m_view, eye, NEAR, FAR, n)] = True
        flagged = flagged.reshape(n, n)
        differ = (surface != nearest) & ~flagged
        cyl_cache: dict[int, np.ndarray] = {}
        for i, j in zip(*np.nonzero(differ), strict=True):
            s = int(surface[i, j])
            d = RAYS[i, j]
            if s < 0:
                value = SKY_DEPTH
            elif s < FIRST_CYLINDER:
                value = _tunnel_depth(s, eye[0], eye[1], eye[2], d[0], d[1], d[2])
            else:
                c = s - FIRST_CYLINDER
                if c not in cyl_cache:
                    img = np.empty((n, n))
                    cylinder_depth(eye, c, packed.face_start, packed.planes, packed.vert_start,
                                   packed.verts, packed.tris, img)  # fmt: skip
                    cyl_cache[c] = img
                value = cyl_cache[c][i, j]
            if not math.isfinite(value) or abs(value - exact[i, j]) <= _TIE * exact[i, j]:
                self.ties += 1  # the z-buffer cannot tell them apart: the nearest is taken
                continue
            self.disagreements += 1
            out[i, j] = value
        return out

    # ------------------------------------------------------------------ rollouts

    def run(
        self,
        thetas: np.ndarray,
        policy_of: np.ndarray,
        env_of: np.ndarray,
        envs: Sequence[Obstacles],
        horizon: int = HORIZON,
    ) -> dict[str, np.ndarray]:
        """Rollouts (policy_of[r], env_of[r]) as ``episode.run_rollouts`` returns them."""
        pb, client = self.pb, self._connect()
        n = len(policy_of)
        step = np.full(n, -1, np.int64)
        way = np.full(n, -1, np.int64)
        prims = np.full((n, horizon), -1, np.int64)
        h1, h2, h3, scores = np.empty((2, 24, 24)), np.empty(529), np.empty(25), np.empty(25)
        lib = LIBRARY
        for e in np.unique(env_of):
            obstacles = envs[int(e)]
            scene = OriginalScene(pb, client, obstacles)
            packed = build_scenes([obstacles])
            mesh = scene_mesh(obstacles)
            seen: dict[bytes, np.ndarray] = {}  # depth by position: rollouts share states
            for r in np.flatnonzero(env_of == e):
                theta = kernel_layout(thetas[policy_of[r]])
                pos = np.array(START, dtype=np.float64)
                for k in range(horizon):
                    key = pos.tobytes()
                    if key not in seen:
                        seen[key] = self.depth(scene, packed, mesh, pos)
                    depth = seen[key]
                    policy_scores(theta, depth, h1, h2, h3, scores)
                    prim = int(score_to_primitive(scores))
                    prims[r, k] = prim
                    hit = -1
                    for t in range(lib.n_waypoints):
                        centre = pos + lib.waypoints[prim, t]
                        scene.pose_drone(centre, lib.quaternions[prim, t])
                        d = scene.drone_distance(TAU)
                        if d < -TAU:
                            touching = True
                        elif d == math.inf:
                            touching = False
                        else:
                            world = centre + _HULL_AT[prim, t]
                            touching = bool(waypoint_collides(
                                world, centre, lib.rotations[prim, t], obstacles.cores,
                                BOX_CORES, DRONE_HULL_XY, SIDE_PLANES,
                            ))  # fmt: skip
                        if touching:
                            hit = t
                            break
                    if hit >= 0:
                        step[r], way[r] = k, hit
                        break
                    pos = pos + lib.end_offsets[prim]
        return {"step": step, "waypoint": way, "primitives": prims}
