"""Where PyBullet's TinyRenderer may decide visibility by rounding, not by geometry.

TinyRenderer rasterises each triangle at the integer raster points (pixel corners) inside
its screen bounding box, testing them with barycentric coordinates computed in float32, and
discards a triangle whose doubled screen area is ≤ 0.01 px² as degenerate (bullet3,
examples/TinyRenderer/our_gl.cpp). Triangles crossing the near plane are first clipped
(into one triangle or a quadrilateral split along one of its diagonals). So a pixel's
segmentation can be wrong only

- at a sample within rounding of a projected edge (silhouettes, and "cracks" along edges
  shared by two triangles, which float32 may let a sample fall through), or
- under a triangle small enough to be discarded.

``ambiguous_pixels`` returns a superset of those pixels, redoing the projection in float64:
samples whose edge function |(P − A) × (B − A)| is below a tolerance that covers float32
rounding, for every edge of every triangle (clipped as TinyRenderer would, with both
diagonals of clipped quadrilaterals), and every sample in the bounding box of a triangle
whose doubled area is ≤ 0.02 px². The PyBullet backend re-casts those pixels exactly.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SceneMesh", "ambiguous_pixels", "project"]

_AREA = 0.02  # px²: TinyRenderer drops |doubled area| <= 0.01 (float32)
_EDGE_FLOOR = 2e-3  # px²: edge-function tolerance for on-screen coordinates
_EDGE_SCALE = 2e-6  # × (largest coordinate)²: float32 rounding grows with the coordinates
_SLACK = 1e-3  # px: segments and boxes are widened by this much


def project(clip: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Raster coordinates (x right, y up, samples at integers 0..n−1) of clip-space points."""
    w = clip[..., 3]
    return (clip[..., 0] / w + 1.0) * (n / 2.0), (clip[..., 1] / w + 1.0) * (n / 2.0)


def _cut(p: np.ndarray, q: np.ndarray, near: float) -> np.ndarray:
    """Point where the clip-space segment p→q crosses w = near."""
    s = (near - p[:, 3]) / (q[:, 3] - p[:, 3])
    return p + s[:, None] * (q - p)


def _clipped_geometry(
    clip: np.ndarray, triangles: np.ndarray, near: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges (E, 2, 4) and candidate sub-triangles (S, 3, 4) after near-plane clipping."""
    corners = clip[triangles]  # (T, 3, 4)
    inside = corners[..., 3] > near
    count = inside[:, 0].astype(np.intp) + inside[:, 1] + inside[:, 2]
    edges, tris = [], []
    full = corners[count == 3]
    edges += [full[:, [0, 1]], full[:, [1, 2]], full[:, [2, 0]]]
    tris.append(full)
    # rotate each clipped triangle so that its odd vertex (the only one in or out) is first
    for k, odd_inside in ((1, True), (2, False)):
        sel = corners[count == k]
        flag = inside[count == k] if odd_inside else ~inside[count == k]
        first = np.argmax(flag, axis=1)
        order = (first[:, None] + np.arange(3)[None, :]) % 3
        t = np.take_along_axis(sel, order[:, :, None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        if k == 1:  # a in front: triangle a, a→b, a→c
            ab, ac = _cut(a, b, near), _cut(a, c, near)
            edges += [np.stack([a, ab], 1), np.stack([ab, ac], 1), np.stack([ac, a], 1)]
            tris.append(np.stack([a, ab, ac], 1))
        else:  # a behind: quadrilateral b, c, c→a, a→b (split along either diagonal)
            ba, ca = _cut(b, a, near), _cut(c, a, near)
            for p, q in ((b, c), (c, ca), (ca, ba), (ba, b), (b, ca), (c, ba)):
                edges.append(np.stack([p, q], 1))
            for tri in ((b, c, ca), (b, ca, ba), (b, c, ba), (c, ca, ba)):
                tris.append(np.stack(tri, 1))
    edge_arr = np.concatenate(edges) if edges else np.zeros((0, 2, 4))
    tri_arr = np.concatenate(tris) if tris else np.zeros((0, 3, 4))
    return edge_arr, tri_arr, count


def _flag_boxes(flags: np.ndarray, x0, x1, y0, y1) -> None:
    """Flag every sample (raster [y, x]) in the boxes [x0, x1] × [y0, y1] (integers)."""
    n = flags.shape[0]
    x0, y0 = np.maximum(x0, 0.0), np.maximum(y0, 0.0)
    x1, y1 = np.minimum(x1, n - 1.0), np.minimum(y1, n - 1.0)
    width = np.maximum(x1 - x0 + 1.0, 0.0).astype(np.intp)
    height = np.maximum(y1 - y0 + 1.0, 0.0).astype(np.intp)
    size = width * height
    if not size.sum():
        return
    box = np.repeat(np.arange(size.size), size)
    k = np.arange(box.size) - np.repeat(np.cumsum(size) - size, size)
    dy, dx = np.divmod(k, width[box])
    flags[(y0[box] + dy).astype(np.intp), (x0[box] + dx).astype(np.intp)] = True


def _flag_edges(flags: np.ndarray, ax, ay, bx, by) -> None:
    """Flag samples (raster [y, x]) whose edge function w.r.t. segment A→B is small."""
    n = flags.shape[0]
    big = np.maximum.reduce([np.abs(ax), np.abs(ay), np.abs(bx), np.abs(by)])
    tol = np.maximum(_EDGE_FLOOR, _EDGE_SCALE * big * big)
    for swap in (False, True):  # walk the longer axis: x for flat edges, y for steep ones
        px, py, qx, qy = (ay, ax, by, bx) if swap else (ax, ay, bx, by)
        dx, dy = qx - px, qy - py
        sel = (np.abs(dx) >= np.abs(dy)) if not swap else (np.abs(dx) > np.abs(dy))
        sel &= dx != 0.0
        px, py, dx, dy, t = px[sel], py[sel], dx[sel], dy[sel], tol[sel]
        lo = np.ceil(np.maximum(np.minimum(px, px + dx) - _SLACK, 0.0))
        hi = np.floor(np.minimum(np.maximum(px, px + dx) + _SLACK, n - 1.0))
        length = np.maximum(hi - lo + 1.0, 0.0).astype(np.intp)
        if not length.sum():
            continue
        seg = np.repeat(np.arange(length.size), length)
        start = np.repeat(np.cumsum(length) - length, length)
        x = lo[seg] + (np.arange(seg.size) - start)
        y_line = py[seg] + (x - px[seg]) * (dy[seg] / dx[seg])
        y_near = np.rint(y_line)
        near = (np.abs(y_near - y_line) * np.abs(dx[seg]) <= t[seg]) & (y_near >= 0)
        near &= y_near <= n - 1
        xi, yi = x[near].astype(np.intp), y_near[near].astype(np.intp)
        if swap:
            xi, yi = yi, xi
        flags[yi, xi] = True


class SceneMesh:
    """Every rendered triangle of a scene, with what does not change from frame to frame:
    face normals (for back-face culling) and the unique edges with their two triangles."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.intp).reshape(-1, 3)
        tri = self.triangles
        a = self.vertices[tri[:, 0]]
        normal = np.cross(self.vertices[tri[:, 1]] - a, self.vertices[tri[:, 2]] - a)
        self.normal = normal
        self.normal_dot_a = (normal * a).sum(axis=1)
        # front-facing or nearly edge-on from any camera within 100 m
        self.facing_floor = -1e-6 * 100.0 * np.sqrt((normal * normal).sum(axis=1))
        # unique undirected edges and the (one or two) triangles sharing each
        pairs = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        owner = np.tile(np.arange(len(tri)), 3)
        key = np.sort(pairs, axis=1)
        order = np.lexsort((key[:, 1], key[:, 0]))
        key, owner = key[order], owner[order]
        first = np.ones(len(key), dtype=bool)
        first[1:] = (key[1:] != key[:-1]).any(axis=1)
        group = np.cumsum(first) - 1
        self.edges = key[first]
        self.edge_tri = np.full((len(self.edges), 2), -1, dtype=np.intp)
        self.edge_tri[group[first], 0] = owner[first]
        second = ~first
        self.edge_tri[group[second], 1] = owner[second]

    def __len__(self) -> int:
        return len(self.triangles)


def _visible(mesh: SceneMesh, clip: np.ndarray, eye: np.ndarray, near: float, far: float):
    """Triangles that can matter (mask): not entirely behind the near or beyond the far plane,
    not entirely outside one side of the view, and front-facing unless nearly edge-on (a
    silhouette edge is shared with a front-facing triangle). Also: all corners in front."""
    w = clip[:, 3]
    tri = mesh.triangles
    front = w > near
    in_front = front[tri]  # (T, 3)
    keep = in_front[:, 0] | in_front[:, 1] | in_front[:, 2]
    ahead = in_front[:, 0] & in_front[:, 1] & in_front[:, 2]
    before_far = w < far * (1.0 + 1e-3)
    keep &= before_far[tri[:, 0]] | before_far[tri[:, 1]] | before_far[tri[:, 2]]
    margin = 1.0 + 1e-3
    x, y = clip[:, 0], clip[:, 1]
    for side in (x > margin * w, -x > margin * w, y > margin * w, -y > margin * w):
        out = side & front  # the vertex is in front and beyond that side of the view
        keep &= ~(out[tri[:, 0]] & out[tri[:, 1]] & out[tri[:, 2]])
    keep &= mesh.normal @ eye - mesh.normal_dot_a > mesh.facing_floor
    return keep, ahead


def ambiguous_pixels(
    mesh: SceneMesh,
    view_projection: np.ndarray,
    eye: np.ndarray,
    near: float,
    far: float,
    n: int,
) -> np.ndarray:
    """Flat indices (row-major, image rows top-down as PyBullet returns them) of the pixels
    whose TinyRenderer segmentation may depend on float32 rounding.

    ``mesh`` holds the world-frame triangles (counter-clockwise seen from outside); the 4×4
    row-major product projection · view is what PyBullet renders with; ``eye`` the camera.
    """
    flags = np.zeros((n, n), dtype=bool)  # [raster y (up), x]
    if len(mesh):
        clip = mesh.vertices @ view_projection[:, :3].T + view_projection[:, 3]
        keep, ahead = _visible(mesh, clip, np.asarray(eye, dtype=np.float64), near, far)
        # triangles entirely in front of the near plane: their edges and their areas
        whole = keep & ahead
        sx, sy = project(clip, n)
        t0, t1 = mesh.edge_tri[:, 0], mesh.edge_tri[:, 1]
        use = whole[t0] | ((t1 >= 0) & whole[np.maximum(t1, 0)])
        e = mesh.edges[use]
        _flag_edges(flags, sx[e[:, 0]], sy[e[:, 0]], sx[e[:, 1]], sy[e[:, 1]])
        tri = mesh.triangles[whole]
        tx, ty = sx[tri], sy[tri]
        _flag_small(flags, tx, ty)
        # triangles crossing the near plane: clip them as TinyRenderer does
        crossing = mesh.triangles[keep & ~ahead]
        if len(crossing):
            edges, tris, _ = _clipped_geometry(clip, crossing, near)
            ex, ey = project(edges, n)  # (E, 2)
            _flag_edges(flags, ex[:, 0], ey[:, 0], ex[:, 1], ey[:, 1])
            tx, ty = project(tris, n)
            _flag_small(flags, tx, ty)
    return np.flatnonzero(flags[::-1])  # raster row y is image row n − 1 − y


def _flag_small(flags: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> None:
    """Flag the bounding boxes of triangles (S, 3) TinyRenderer may discard as degenerate."""
    doubled = (tx[:, 2] - tx[:, 0]) * (ty[:, 1] - ty[:, 0]) - (tx[:, 1] - tx[:, 0]) * (
        ty[:, 2] - ty[:, 0]
    )
    small = np.abs(doubled) <= _AREA
    if small.any():
        sx, sy = tx[small], ty[small]
        _flag_boxes(
            flags,
            np.ceil(sx.min(axis=1) - _SLACK),
            np.floor(sx.max(axis=1) + _SLACK),
            np.ceil(sy.min(axis=1) - _SLACK),
            np.floor(sy.max(axis=1) + _SLACK),
        )
