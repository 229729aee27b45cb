"""The grasp's clearance against the scene the camera saw: a collision check of the open gripper.

Before it moves, the controller checks the network's grasp against the overhead depth image, as
grasp pipelines check candidates against the observed point cloud: the open hand descends
vertically to the grasp, so a part of it meets a seen surface point (x, y, h) iff, at the grasp,
the part's horizontal footprint *below* height h covers (x, y). If any part would land on a seen
surface more than ``LANDING_TOLERANCE`` above the fingertips (a finger on a rim, the palm on a
wall, a finger on a handle), the grasp is moved sideways to the nearest pose on a 1 mm grid within
``SEARCH_RADIUS`` (same height and closing direction) whose open hand clears everything seen; if
there is none, the search is repeated a little higher (a shallower pinch, where the fingers are
thinner), and if that finds none either, the grasp is kept as it is. The check knows the gripper
(its collision hulls, as the simulation uses them) and nothing about the object: it treats every
seen point alike.

Footprints (``gripper_footprint``): per part (the hand and the two fingers), the bounding box, in
the grasp frame (u along the closing direction, v across it), of the part's collision hull cut at
height d above the fingertips, for d on a 1 mm grid; a point d between grid values uses the box
of the next value up, which contains the exact one (the cut only grows with d). Boxes are grown
by ``MARGIN`` on every side (the image samples the scene every ~1.8 mm; Bullet's contact margin).

The search is exact on its grid and cheap: the shifts that put a part over an obstacle point form
a rectangle in the (du, dv) plane, so the blocked shifts are a union of rectangles, summed on the
grid with a difference array (``blocked_shifts``).
"""

from __future__ import annotations

import functools
import math
import tempfile
from dataclasses import dataclass

import numpy as np

from .scene import Grasp, rotate_points

__all__ = [
    "GRID",
    "LANDING_TOLERANCE",
    "MARGIN",
    "MAX_RAISE",
    "MIN_DEPTH",
    "RAISE_STEP",
    "SEARCH_RADIUS",
    "GripperFootprint",
    "blocked_shifts",
    "clear_grasp",
    "gripper_footprint",
    "is_clear",
    "obstacle_points",
]

GRID = 0.001  # m: the shifts searched, and the height grid of the footprints
SEARCH_RADIUS = 20  # grid steps: shifts up to 2 cm along and across the closing direction
#: a seen surface this little above the fingertips only ends the guarded descent this early
LANDING_TOLERANCE = 0.005
MARGIN = 0.002  # m added to every side of a footprint
#: where no shift clears the scene, the search is repeated this much higher, at most MAX_RAISE
#: higher and never less than MIN_DEPTH below the highest seen point
RAISE_STEP = 0.005
MAX_RAISE = 0.03
MIN_DEPTH = 0.01
#: seen points at most this high are the table (its top is at 0; depth noise is ~0.1 mm)
TABLE_LEVEL = 0.003


@dataclass(frozen=True)
class GripperFootprint:
    """Per part, its box (u_lo, u_hi, v_lo, v_hi) in the grasp frame, m, cut at height
    ``heights[k]`` above the fingertips (NaN while the part is entirely higher)."""

    heights: np.ndarray  # (n,) 0, GRID, 2 GRID, ...
    boxes: np.ndarray  # (parts, n, 4)

    def boxes_at(self, d: np.ndarray) -> np.ndarray:
        """(parts, len(d), 4): each part's box below height ``d`` (≥ 0) above the fingertips,
        from the next grid height up (so it contains the exact box)."""
        k = np.minimum(np.ceil(np.asarray(d) / GRID).astype(np.int64), len(self.heights) - 1)
        return self.boxes[:, k]


def _hull_boxes(points: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Bounding boxes (n, 4) of the convex hull of ``points`` (u, v, d) cut at each height: the
    box of the vertices below the cut and of the cut's crossings of every segment between a
    vertex below and one above (the hull's cut is inside their hull and contains its corners)."""
    out = np.full((len(heights), 4), np.nan)
    for k, h in enumerate(heights):
        below, above = points[points[:, 2] <= h], points[points[:, 2] > h]
        if len(below) == 0:
            continue
        p, q = below[:, None, :], above[None, :, :]
        s = (h - p[..., 2]) / (q[..., 2] - p[..., 2])
        cross = (p + s[..., None] * (q - p)).reshape(-1, 3)
        uv = np.vstack([below[:, :2], cross[:, :2]])
        out[k] = (uv[:, 0].min(), uv[:, 0].max(), uv[:, 1].min(), uv[:, 1].max())
    return out


@functools.lru_cache(maxsize=1)
def gripper_footprint() -> GripperFootprint:
    """The open Franka Hand's footprints, read from its collision hulls in PyBullet."""
    from .._pybullet import import_pybullet
    from .robot import FloatingHand

    pb = import_pybullet()
    client = pb.connect(pb.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as folder:
            hand = FloatingHand(client, folder)
            tip = 1.0
            hand.start(0.0, 0.0, tip, 0.0)  # yaw 0: the fingers close along world x
            parts = []
            for link in (-1, *hand.fingers):
                _, vertices = pb.getMeshData(hand.body, link, physicsClientId=client)
                if link == -1:
                    pos, orn = pb.getBasePositionAndOrientation(hand.body, physicsClientId=client)
                else:  # a link's shapes are placed in its inertial frame
                    pos, orn = pb.getLinkState(hand.body, link, physicsClientId=client)[:2]
                rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
                world = rotate_points(np.asarray(vertices), rot) + np.asarray(pos)
                parts.append(world - np.array([0.0, 0.0, tip]))
    finally:
        pb.disconnect(client)
    top = max(float(p[:, 2].max()) for p in parts)
    heights = np.arange(0, math.ceil(top / GRID) + 1) * GRID
    boxes = np.stack([_hull_boxes(p, heights) for p in parts])
    boxes += np.array([-MARGIN, MARGIN, -MARGIN, MARGIN])
    return GripperFootprint(heights, boxes)


def obstacle_points(heights: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """The seen points above the table as (k, 3) float32 (x, y, height), m.

    ``heights`` (n, n) are the pixels' heights above the table and ``points_xy`` (n, n, 2) the
    world (x, y) each pixel sees.
    """
    mask = heights > TABLE_LEVEL
    return np.column_stack([points_xy[mask], heights[mask]]).astype(np.float32)


def blocked_shifts(
    u: np.ndarray, v: np.ndarray, d: np.ndarray, footprint: GripperFootprint
) -> np.ndarray:
    """Which shifts (i, j) · GRID along (u, v), |i|, |j| ≤ ``SEARCH_RADIUS``, put a part of the
    open gripper over a seen point at (u, v) in the grasp frame, ``d`` above the fingertips.

    Returns a bool array (2R + 1, 2R + 1), index (i + R, j + R). A point blocks the shift (a, b)
    iff a part's box below ``d`` holds (u − a, v − b): a rectangle of shifts per point and part.
    """
    r = SEARCH_RADIUS
    size = 2 * r + 1
    diff = np.zeros((size + 1, size + 1), dtype=np.int64)
    keep = d > LANDING_TOLERANCE
    u, v, d = u[keep], v[keep], d[keep]
    for box in footprint.boxes_at(d):
        with np.errstate(invalid="ignore"):
            i0 = np.ceil((u - box[:, 1]) / GRID)
            i1 = np.floor((u - box[:, 0]) / GRID)
            j0 = np.ceil((v - box[:, 3]) / GRID)
            j1 = np.floor((v - box[:, 2]) / GRID)
        ok = np.isfinite(i0) & (i0 <= r) & (i1 >= -r) & (j0 <= r) & (j1 >= -r)
        ok &= (i0 <= i1) & (j0 <= j1)
        i0, i1, j0, j1 = ((np.clip(a[ok], -r, r) + r).astype(np.int64) for a in (i0, i1, j0, j1))
        np.add.at(diff, (i0, j0), 1)
        np.add.at(diff, (i1 + 1, j0), -1)
        np.add.at(diff, (i0, j1 + 1), -1)
        np.add.at(diff, (i1 + 1, j1 + 1), 1)
    return diff.cumsum(axis=0).cumsum(axis=1)[:size, :size] > 0


def _blocked_in_place(
    u: np.ndarray, v: np.ndarray, d: np.ndarray, footprint: GripperFootprint
) -> bool:
    """``blocked_shifts(...)[R, R]`` without the grid: does a seen point lie in a part's box
    at the grasp itself (the common case on a rollout's hot path: most grasps are clear)?"""
    keep = d > LANDING_TOLERANCE
    u, v = u[keep], v[keep]
    for box in footprint.boxes_at(d[keep]):  # NaN boxes compare False
        inside = (box[:, 0] <= u) & (u <= box[:, 1]) & (box[:, 2] <= v) & (v <= box[:, 3])
        if inside.any():
            return True
    return False


def _grasp_frame(grasp: Grasp, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seen points as (u, v, height) in ``grasp``'s frame (u along the closing direction)."""
    c, s = math.cos(grasp.yaw), math.sin(grasp.yaw)
    dx = obstacles[:, 0].astype(np.float64) - grasp.x
    dy = obstacles[:, 1].astype(np.float64) - grasp.y
    return c * dx + s * dy, -s * dx + c * dy, obstacles[:, 2].astype(np.float64)


def is_clear(grasp: Grasp, obstacles: np.ndarray) -> bool:
    """Does the open gripper reach ``grasp`` without landing on any of ``obstacles``?"""
    u, v, h = _grasp_frame(grasp, obstacles)
    return not _blocked_in_place(u, v, h - grasp.height, gripper_footprint())


@functools.lru_cache(maxsize=1)
def _search_order() -> np.ndarray:
    """Grid shifts (i, j) nearest first (ties by i, then j): the order the search takes."""
    g = np.arange(-SEARCH_RADIUS, SEARCH_RADIUS + 1)
    i, j = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    order = np.lexsort((j, i, i * i + j * j))
    return np.stack([i[order], j[order]], axis=1)


def clear_grasp(grasp: Grasp, obstacles: np.ndarray) -> Grasp:
    """``grasp``, or the nearest grid shift of it whose open gripper clears ``obstacles``
    (``obstacle_points``); if no shift at its height does, the same search ``RAISE_STEP`` higher
    (a shallower pinch: the fingers are thinner near their tips), up to ``MAX_RAISE`` and
    ``MIN_DEPTH`` below the highest seen point; ``grasp`` itself if it clears them or nothing
    found does."""
    if len(obstacles) == 0:
        return grasp
    footprint = gripper_footprint()
    u, v, h = _grasp_frame(grasp, obstacles)
    if not _blocked_in_place(u, v, h - grasp.height, footprint):
        return grasp
    c, s = math.cos(grasp.yaw), math.sin(grasp.yaw)
    r = SEARCH_RADIUS
    order = _search_order()
    highest = float(h.max()) - MIN_DEPTH
    for k in range(round(MAX_RAISE / RAISE_STEP) + 1):
        height = grasp.height + k * RAISE_STEP
        if k > 0 and height > highest:
            break
        blocked = blocked_shifts(u, v, h - height, footprint)
        free = np.flatnonzero(~blocked[order[:, 0] + r, order[:, 1] + r])
        if free.size:
            a, b = order[free[0]] * GRID
            x, y = grasp.x + c * a - s * b, grasp.y + s * a + c * b
            return Grasp(float(x), float(y), height, grasp.yaw)
    return grasp
