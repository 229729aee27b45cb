"""The PyBullet backend: the reference that the analytic backend is checked against.

World. One PyBullet ``DIRECT`` client per process, created lazily and reused: each
environment starts with ``resetSimulation``, which frees every body and shape
(``removeBody`` + ``removeCollisionShape`` would leak ~0.1 MB per environment). Then:

- the tunnel: four static boxes (walls, floor, ceiling) for collisions, seen as their inner
  faces (one quad each);
- each obstacle: a ``GEOM_CYLINDER`` collision shape of radius r (Bullet's exact primitive)
  and a visual mesh, the regular ``n_facets``-gon prism circumscribing it (cut into 2 m
  pieces, which TinyRenderer rasterises faster), both limited to the part of the axis inside
  the region any ray or the drone can reach (``DroneWorld.visible_y_range``);
- the collision shapes in static compound bodies of ≤ 16 children (PyBullet silently drops
  further children), transparent so that they are not rendered.

``createVisualShape`` keeps a reference to every element of the ``vertices``/``indices`` lists
it is given (~0.6 MB per environment here), so meshes are made from cached unit lists scaled
by ``meshScale``.

Sensing. ``getCameraImage`` with the TinyRenderer (50×50, 130° field of view, near plane
0.05 m, far plane ``max_depth``) renders the scene; its segmentation mask says which body
each pixel sees. TinyRenderer samples pixels at their corners (see ``camera``), which the
camera model reproduces. A policy's argmax can flip on tiny input differences, so visibility
is taken from PyBullet and the depth value is made exact:

- depth: the camera model's ray of the pixel is intersected, in float64, with the body the
  mask names, at the pose PyBullet reports for it (Cyrus–Beck clipping against the prism's
  faces, or the tunnel plane). TinyRenderer's own float32 depth (``render_raw``, within
  ~8e-4 m, compared with the analytic backend in the tests) is not fed to the policy.
- visibility: trusted except on the pixels where TinyRenderer's float32 rasterisation may
  decide by rounding (``tinyrenderer.ambiguous_pixels``: samples within rounding of a
  projected edge, where silhouettes and cracks between triangles are, and samples under
  triangles it discards as degenerate), ~4 % of the pixels. Those, and any pixel whose
  named body the exact ray misses, are intersected with every body.

So both backends see the same surfaces through the same rays; they differ in how they find
them (rasterisation + Cyrus–Beck here, per-row quadratics + one face in ``backend_analytic``),
and the tests require bitwise-equal costs.

Why not ``rayTestBatch``: 2,500 rays against primitive cylinders run ~1.2 rollouts/s, its
hits lie up to ~1 mm outside the surface and ~0.05 % of grazing rays report false hits.

Collisions. ``getClosestPoints`` between the compound bodies and a capsule (radius ρ) around
each segment of the executed primitive's waypoint polyline: the swept sphere, as in the
analytic backend. A first query with one capsule around the whole primitive (radius ρ plus
the polyline's deviation from its chord, plus 1 mm) skips primitives that touch nothing.
Bullet's distances agree with the closed form to ~1e-6 m.
"""

from __future__ import annotations

import contextlib
import math
import os
from typing import Any

import numpy as np

from simulators.base import MissingDependencyError

from .camera import pixel_coordinates, ray_directions
from .envs import Obstacles
from .primitives import PrimitiveLibrary
from .tinyrenderer import SceneMesh, ambiguous_pixels
from .world import DroneWorld

__all__ = ["NEAR_PLANE", "PyBulletSimulator", "import_pybullet"]

#: TinyRenderer's near plane (m). Safe while every surface is farther than
#: NEAR_PLANE·√(1 + 2 tan²(fov/2)) from the camera, which ``DroneTask`` checks.
NEAR_PLANE = 0.05
_QUERY_SLACK = 0.05  # getClosestPoints reports pairs closer than this; we test distance < 0
_BROAD_MARGIN = 1e-3
_WALL_THICKNESS = 1.0
_PIECE_LENGTH = 2.0  # m, length of the pieces the visual prisms are cut into
_MAX_CHILDREN = 16  # PyBullet's limit on the children of one compound shape


def import_pybullet() -> Any:
    """The ``pybullet`` module, or a ``MissingDependencyError`` naming the extra."""
    try:
        import pybullet
    except ImportError as exc:
        raise MissingDependencyError(
            "the drone task's pybullet backend needs pybullet, which is not installed: "
            "pip install 'pac-certify[sim]'"
        ) from exc
    return pybullet


def _quaternion_z_to(direction: np.ndarray) -> list[float]:
    """Unit quaternion (x, y, z, w) rotating +z onto ``direction`` (never antiparallel here)."""
    d = direction / math.sqrt(float(direction @ direction))
    axis = np.cross([0.0, 0.0, 1.0], d)
    q = np.array([axis[0], axis[1], axis[2], 1.0 + d[2]])
    return (q / math.sqrt(float(q @ q))).tolist()


class PyBulletSimulator:
    """Owns the process' PyBullet client and builds one environment at a time."""

    def __init__(self, world: DroneWorld, library: PrimitiveLibrary) -> None:
        self.pb = import_pybullet()
        self.world = world
        self.library = library
        self._client: int | None = None
        self._pid: int | None = None
        self._unit_prisms: dict[int, tuple[np.ndarray, tuple[list, list]]] = {}
        self._walls: dict[tuple, tuple] = {}

    # ------------------------------------------------------------------ client

    def _connect(self) -> int:
        if self._client is None or self._pid != os.getpid():
            self._client = self.pb.connect(self.pb.DIRECT)
            self._pid = os.getpid()
        return self._client

    def close(self) -> None:
        if self._client is not None and self._pid == os.getpid():
            with contextlib.suppress(self.pb.error):  # already gone
                self.pb.disconnect(physicsClientId=self._client)
        self._client = None
        self._pid = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.update(pb=None, _client=None, _pid=None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.pb = import_pybullet()

    # createVisualShape leaks a reference to every element of the vertex and index lists it
    # is given (~10 KB per 64-vertex mesh): hand it the same cached lists every time.

    def unit_prism(self, n_pieces: int) -> tuple[np.ndarray, tuple[list, list]]:
        """Unit prism mesh (array, and the cached lists handed to PyBullet)."""
        if n_pieces not in self._unit_prisms:
            verts, indices = _prism_mesh(self.world.n_facets, n_pieces)
            self._unit_prisms[n_pieces] = (verts, (verts.tolist(), indices))
        return self._unit_prisms[n_pieces]

    def wall_quad(self, centre: tuple, half: tuple, inward: tuple):
        """A tunnel face as a mesh (vertices, faces, cached lists), see ``_wall_quad``."""
        key = (centre, half, inward)
        if key not in self._walls:
            verts, faces = _wall_quad(np.array(centre), np.array(half), np.array(inward))
            self._walls[key] = (verts, faces, (verts.tolist(), faces.ravel().tolist()))
        return self._walls[key]

    def scene(self, obstacles: Obstacles) -> PyBulletScene:
        """Reset the client and build ``obstacles``; the previous scene becomes invalid."""
        client = self._connect()
        self.pb.resetSimulation(physicsClientId=client)
        return PyBulletScene(self, client, obstacles)


class PyBulletScene:
    """One environment inside the simulator's client (valid until the next ``scene``)."""

    def __init__(self, sim: PyBulletSimulator, client: int, obstacles: Obstacles) -> None:
        pb, world = sim.pb, sim.world
        self.pb, self.world, self.library, self.client = pb, world, sim.library, client
        kw = {"physicsClientId": client}
        hw, height = world.tunnel_half_width, world.tunnel_height
        y_lo, y_hi = world.visible_y_range
        y_mid, half_len = (y_lo + y_hi) / 2.0, (y_hi - y_lo) / 2.0 + 1.0
        t = _WALL_THICKNESS / 2.0
        # the tunnel: (centre, half extents, inward normal, offset n·p = offset on the plane)
        boxes = [
            ([hw + t, y_mid, height / 2], [t, half_len, height / 2 + 2 * t]),
            ([-hw - t, y_mid, height / 2], [t, half_len, height / 2 + 2 * t]),
            ([0.0, y_mid, -t], [hw + 2 * t, half_len, t]),
            ([0.0, y_mid, height + t], [hw + 2 * t, half_len, t]),
        ]
        planes = [((-1.0, 0.0, 0.0), -hw), ((1.0, 0.0, 0.0), -hw), ((0, 0, 1.0), 0.0)]
        planes.append(((0.0, 0.0, -1.0), -height))
        # body id -> ("plane", normal, offset) | ("prism", index)
        self.kind: dict[int, tuple] = {}
        meshes: list[tuple[int, np.ndarray, np.ndarray]] = []
        for (centre, half), (normal, offset) in zip(boxes, planes, strict=True):
            verts, faces, lists = sim.wall_quad(tuple(centre), tuple(half), tuple(normal))
            vis = pb.createVisualShape(pb.GEOM_MESH, vertices=lists[0], indices=lists[1], **kw)
            body = pb.createMultiBody(0, -1, vis, **kw)
            self.kind[body] = ("plane", np.array(normal, float), offset)
            meshes.append((body, verts, faces))
        types, radii, lengths, halves, frame_pos, frame_orn = [], [], [], [], [], []
        a_lo, a_hi = obstacles.segment_ends()
        for k in np.flatnonzero(obstacles.present):
            r = float(obstacles.radius[k])
            big_r = world.circumscribed_radius(r)
            length = float(obstacles.s_hi[k] - obstacles.s_lo[k])
            mid = ((a_lo[k] + a_hi[k]) / 2.0).tolist()
            quat = obstacles.quaternion[k].tolist()
            unit, unit_lists = sim.unit_prism(max(1, math.ceil(length / _PIECE_LENGTH)))
            scale = [big_r, big_r, length]
            verts = unit * scale
            vis = pb.createVisualShape(
                pb.GEOM_MESH, vertices=unit_lists[0], indices=unit_lists[1], meshScale=scale, **kw
            )
            body = pb.createMultiBody(0, -1, vis, basePosition=mid, baseOrientation=quat, **kw)
            self.kind[body] = ("prism", int(k), r)
            meshes.append((body, verts, np.asarray(unit_lists[1], dtype=np.intp).reshape(-1, 3)))
            types.append(pb.GEOM_CYLINDER)
            radii.append(r)
            lengths.append(length)
            halves.append([0.0, 0.0, 0.0])
            frame_pos.append(mid)
            frame_orn.append(quat)
        for centre, half in boxes:
            types.append(pb.GEOM_BOX)
            radii.append(0.0)
            lengths.append(0.0)
            halves.append(half)
            frame_pos.append(centre)
            frame_orn.append([0.0, 0.0, 0.0, 1.0])
        # createCollisionShapeArray silently drops children beyond the 16th: chunk
        self.solids = []
        for lo in range(0, len(types), _MAX_CHILDREN):
            part = slice(lo, lo + _MAX_CHILDREN)
            shape = pb.createCollisionShapeArray(
                shapeTypes=types[part],
                radii=radii[part],
                lengths=lengths[part],
                halfExtents=halves[part],
                collisionFramePositions=frame_pos[part],
                collisionFrameOrientations=frame_orn[part],
                **kw,
            )
            solid = pb.createMultiBody(0, shape, -1, **kw)
            pb.changeVisualShape(solid, -1, rgbaColor=[0, 0, 0, 0], **kw)
            self.solids.append(solid)
        self._capsules: dict[float, int] = {}
        self._body_table(meshes)
        fov = world.fov_deg
        self.projection = pb.computeProjectionMatrixFOV(fov, 1.0, NEAR_PLANE, world.max_depth)
        # the camera model's rays (the same in both backends): exact geometry is computed on
        # them, TinyRenderer's float32 rays only decide visibility away from ambiguous pixels
        self.rays = ray_directions(world).reshape(-1, 3)

    # ------------------------------------------------------------------ body table

    def _body_table(self, meshes: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """Per body id: pose from PyBullet, for the float64 depth refinement; and every
        prism triangle in the world frame, to find TinyRenderer's dropped slivers."""
        pb, kw = self.pb, {"physicsClientId": self.client}
        n_ids = max(self.kind) + 2
        self.is_prism = np.zeros(n_ids + 1, dtype=bool)
        self.is_plane = np.zeros(n_ids + 1, dtype=bool)
        self.pos = np.zeros((n_ids + 1, 3))
        self.rot = np.tile(np.eye(3), (n_ids + 1, 1, 1))
        self.apothem = np.ones(n_ids + 1)
        self.normal = np.zeros((n_ids + 1, 3))
        self.offset = np.zeros(n_ids + 1)
        for body, info in self.kind.items():
            if info[0] == "plane":
                self.is_plane[body] = True
                self.normal[body] = info[1]
                self.offset[body] = info[2]
            else:
                pos, orn = pb.getBasePositionAndOrientation(body, **kw)
                self.is_prism[body] = True
                self.pos[body] = pos
                self.rot[body] = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
                self.apothem[body] = info[2]
        self.bodies = np.array(sorted(self.kind), dtype=np.intp)
        angles = 2.0 * math.pi * np.arange(self.world.n_facets) / self.world.n_facets
        self.face_cos, self.face_sin = np.cos(angles), np.sin(angles)
        verts, tris, start = [], [], 0
        for body, local, faces in meshes:
            if self.is_plane[body]:  # tunnel quads are built in the world frame
                verts.append(local)
            else:
                verts.append(self.pos[body] + local @ self.rot[body].T)
            tris.append(faces + start)
            start += len(local)
        self.mesh = SceneMesh(
            np.concatenate(verts) if verts else np.zeros((0, 3)),
            np.concatenate(tris) if tris else np.zeros((0, 3), np.intp),
        )

    # ------------------------------------------------------------------ sensing

    def _view(self, eye: np.ndarray) -> list[float]:
        target = eye + np.array([0.0, 1.0, 0.0])
        return self.pb.computeViewMatrix(eye.tolist(), target.tolist(), [0.0, 0.0, 1.0])

    def unprojected_rays(self, eye: np.ndarray) -> np.ndarray:
        """Rays (H·W, 3) of TinyRenderer's pixel samples unprojected from PyBullet's own view
        and projection matrices (column-major, float32 entries), scaled to unit depth. They
        agree with the camera model's rays to float32 rounding (a test checks it)."""
        eye = np.asarray(eye, dtype=np.float64)
        m_view = np.array(self._view(eye), dtype=np.float64).reshape(4, 4).T
        m_proj = np.array(self.projection, dtype=np.float64).reshape(4, 4).T
        inv = np.linalg.inv(m_proj @ m_view)
        u, v = pixel_coordinates(self.world)
        uu, vv = np.meshgrid(u, v)
        ndc = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size), np.ones(uu.size)], axis=1)
        far = ndc @ inv.T
        far = far[:, :3] / far[:, 3:4]
        forward = -m_view[2, :3]  # the camera looks along −z of its view frame
        direction = far - eye
        return direction / (direction @ forward)[:, None]

    def _render(self, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """TinyRenderer's z-buffer (H·W,), segmentation (H·W,), pixel rays (H·W, 3), view."""
        pb, n = self.pb, self.world.image_size
        view = self._view(eye)
        direction = self.rays
        _, _, _, zbuf, seg = pb.getCameraImage(
            n,
            n,
            view,
            self.projection,
            renderer=pb.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(-1)
        return zbuf, np.asarray(seg, dtype=np.intp).reshape(-1), direction, view

    def render_raw(self, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TinyRenderer's own linearised depth (H, W), clipped at ``max_depth``, and its
        segmentation mask (H, W) (body ids, −1 for background) seen from ``eye``."""
        n = self.world.image_size
        zbuf, seg, _, _ = self._render(np.asarray(eye, dtype=np.float64))
        near, far = NEAR_PLANE, self.world.max_depth
        depth = far * near / (far - (far - near) * zbuf)
        return np.minimum(depth, far).reshape(n, n), seg.reshape(n, n)

    def _ambiguous(self, view: list[float], eye: np.ndarray) -> np.ndarray:
        """Pixels whose TinyRenderer visibility may be decided by rounding (``tinyrenderer``)."""
        m_view = np.array(view, dtype=np.float64).reshape(4, 4).T
        m_proj = np.array(self.projection, dtype=np.float64).reshape(4, 4).T
        return ambiguous_pixels(
            self.mesh,
            m_proj @ m_view,
            eye,
            NEAR_PLANE,
            self.world.max_depth,
            self.world.image_size,
        )

    def _refine(
        self, eye: np.ndarray, direction: np.ndarray, seg: np.ndarray, view: list[float]
    ) -> np.ndarray:
        """Float64 depth of each pixel's ray on the body ``seg`` names (−1: background)."""
        far = self.world.max_depth
        body = np.where(seg >= 0, seg, len(self.is_prism) - 1)  # last row: "nothing"
        depth = self._depth_on(body, eye, direction)
        seen = seg >= 0
        lost = seen & ~np.isfinite(depth)
        depth = np.where(seen, depth, np.inf)
        lost[self._ambiguous(view, eye)] = True
        if lost.any():  # possibly wrong visibility: intersect the ray with every body
            rays = direction[lost]
            every = np.repeat(self.bodies[None, :], len(rays), axis=0)  # (pixels, bodies)
            cand = self._depth_on(every.ravel(), eye, np.repeat(rays, len(self.bodies), axis=0))
            depth[lost] = cand.reshape(every.shape).min(axis=1)
        return np.minimum(depth, far)

    def _depth_on(self, body: np.ndarray, eye: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Ray parameter (= depth) where each ray meets body ``body[i]``; +inf if it misses."""
        out = np.full(body.shape, np.inf)
        plane = self.is_plane[body]
        if plane.any():
            nrm, off = self.normal[body[plane]], self.offset[body[plane]]
            d_n = np.einsum("ij,ij->i", direction[plane], nrm)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (off - nrm @ eye) / d_n
            out[plane] = np.where((d_n < 0) & (t > 0), t, np.inf)
        prism = self.is_prism[body]
        if prism.any():
            b = body[prism]
            d = direction[prism]
            # the ray in the section plane of the body frame: Rᵀ(eye − p) and Rᵀd, (x, y)
            rel = eye[None, :] - self.pos
            r0, r1 = self.rot[:, :, 0], self.rot[:, :, 1]
            ox = (rel[:, 0] * r0[:, 0] + rel[:, 1] * r0[:, 1] + rel[:, 2] * r0[:, 2])[b]
            oy = (rel[:, 0] * r1[:, 0] + rel[:, 1] * r1[:, 1] + rel[:, 2] * r1[:, 2])[b]
            ax, ay = self.rot[b, :, 0], self.rot[b, :, 1]
            dx = d[:, 0] * ax[:, 0] + d[:, 1] * ax[:, 1] + d[:, 2] * ax[:, 2]
            dy = d[:, 0] * ay[:, 0] + d[:, 1] * ay[:, 1] + d[:, 2] * ay[:, 2]
            nx, ny = self.face_cos[:, None], self.face_sin[:, None]
            n_o = nx * ox + ny * oy  # (faces, k): Cyrus–Beck clipping against every face
            n_d = nx * dx + ny * dy
            apothem = self.apothem[b]
            with np.errstate(divide="ignore", invalid="ignore"):
                t_face = (apothem - n_o) / n_d
            t_in = np.where(n_d < 0, t_face, -np.inf).max(axis=0)
            t_out = np.where(n_d > 0, t_face, np.inf).min(axis=0)
            # a face parallel to the ray that the ray lies outside of can never be entered
            blocked = ((n_d == 0) & (n_o > apothem)).any(axis=0)
            hit = (t_in <= t_out) & (t_in > 0) & ~blocked
            out[prism] = np.where(hit, t_in, np.inf)
        return out

    def sense(self, env_index: np.ndarray, position: np.ndarray) -> np.ndarray:
        """Depth images (A, H, W) at ``position`` (A, 3); ``env_index`` must all be 0."""
        n = self.world.image_size
        out = np.empty((len(position), n, n))
        for i, eye in enumerate(np.asarray(position, dtype=np.float64)):
            _, seg, direction, view = self._render(eye)
            out[i] = self._refine(eye, direction, seg, view).reshape(n, n)
        return out

    # ------------------------------------------------------------------ collisions

    def _capsule(self, radius: float, height: float) -> int:
        key = (radius, height)
        if key not in self._capsules:
            self._capsules[key] = self.pb.createCollisionShape(
                self.pb.GEOM_CAPSULE, radius=radius, height=height, physicsClientId=self.client
            )
        return self._capsules[key]

    def _touches(self, p0: np.ndarray, p1: np.ndarray, radius: float) -> bool:
        """Whether the capsule of ``radius`` around [p0, p1] penetrates any obstacle or wall."""
        seg = p1 - p0
        length = math.sqrt(float(seg @ seg))
        shape = self._capsule(radius, length)
        centre = ((p0 + p1) / 2.0).tolist()
        orientation = _quaternion_z_to(seg)
        for solid in self.solids:
            points = self.pb.getClosestPoints(
                bodyA=solid,
                bodyB=-1,
                distance=_QUERY_SLACK,
                collisionShapeB=shape,
                collisionShapePositionB=centre,
                collisionShapeOrientationB=orientation,
                physicsClientId=self.client,
            )
            if any(pt[8] < 0.0 for pt in points):
                return True
        return False

    def collide(
        self, env_index: np.ndarray, position: np.ndarray, primitive: np.ndarray
    ) -> np.ndarray:
        """First colliding waypoint (A,) of each executed primitive, −1 if none."""
        lib, rho = self.library, self.world.drone_radius
        out = np.full(len(position), -1, dtype=np.int64)
        for i, (start, k) in enumerate(zip(np.asarray(position, float), primitive, strict=True)):
            broad = rho + float(lib.chord_deviation[k]) + _BROAD_MARGIN
            if not self._touches(start, start + lib.end_offsets[k], broad):
                continue
            prev = start
            for w, point in enumerate(start + lib.waypoints[k]):
                if self._touches(prev, point, rho):
                    out[i] = w
                    break
                prev = point
        return out


def _wall_quad(
    centre: np.ndarray, half: np.ndarray, inward: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The inner face of a tunnel box as two triangles (world frame), wound to face inward."""
    axis = int(np.argmax(np.abs(inward)))
    face = centre + inward * half[axis]  # the box face on the tunnel side
    u_ax, v_ax = [i for i in range(3) if i != axis]
    corners = []
    for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        p = face.copy()
        p[u_ax] += su * half[u_ax]
        p[v_ax] += sv * half[v_ax]
        corners.append(p)
    verts = np.array(corners)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    normal = np.cross(verts[1] - verts[0], verts[2] - verts[0])
    if normal @ inward < 0:  # counter-clockwise as seen from inside the tunnel
        faces = faces[:, ::-1]
    return verts, faces


def _prism_mesh(n_facets: int, n_pieces: int) -> tuple[np.ndarray, list[int]]:
    """Unit prism cut into ``n_pieces`` along its axis: rings of vertices at angles (2j+1)π/n
    on the unit circle, z from −1/2 to 1/2, and counter-clockwise (outward) triangles, so face
    j+1 has its normal at angle 2π(j+1)/n. Short pieces keep the triangles' screen bounding
    boxes small, which is what TinyRenderer's rasteriser pays for."""
    angles = (2.0 * np.arange(n_facets) + 1.0) * math.pi / n_facets
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    heights = -0.5 + np.arange(n_pieces + 1) / n_pieces
    verts = np.concatenate([np.c_[ring, np.full(n_facets, h)] for h in heights])
    indices: list[int] = []
    for piece in range(n_pieces):
        lo, hi = piece * n_facets, (piece + 1) * n_facets
        for j in range(n_facets):
            j2 = (j + 1) % n_facets
            indices += [lo + j, lo + j2, hi + j2, lo + j, hi + j2, hi + j]
    return verts, indices
