"""A picture of an environment and a rollout, for the certificate report.

``plot_rollout`` draws the top view of the tunnel (walls, the part of each cylinder inside the
tunnel's flight volume, the executed primitives and the collision point) next to the first depth
image. matplotlib comes with the ``report`` extra and is imported only here, lazily.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from simulators.base import EnvSpec, MissingDependencyError

from .episode import LIBRARY
from .trace import RolloutTrace, rollout_trace
from .world import CYLINDER_LENGTH, FIELD_X, HORIZON, START, WALL_TOP

__all__ = ["obstacle_footprints", "plot_rollout"]

_ADVANCE = float(LIBRARY.end_offsets[:, 1].max())  # metres along the tunnel per primitive
_DEPTH_SHOWN = 20.0  # m: the depth image's colour scale (open sky reads ≈ 999)


def _clip(centre: np.ndarray, axis: np.ndarray, low: np.ndarray, high: np.ndarray):
    """Parameter range [s0, s1] of centre + s·axis inside the box [low, high] and the
    cylinder's own length (s0 > s1: none)."""
    s0, s1 = -CYLINDER_LENGTH / 2.0, CYLINDER_LENGTH / 2.0
    for k in range(3):
        if axis[k] == 0.0:
            if not low[k] <= centre[k] <= high[k]:
                return 1.0, 0.0
            continue
        a, b = (low[k] - centre[k]) / axis[k], (high[k] - centre[k]) / axis[k]
        s0, s1 = max(s0, min(a, b)), min(s1, max(a, b))
    return s0, s1


def obstacle_footprints(task, env: EnvSpec) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Top-view footprint of each cylinder: the (y, x) end points of its axis inside the flight
    volume (0 ≤ z ≤ 4, |x| ≤ 5, the flown y-range) and its radius."""
    obstacles = task.parse(env)
    low = np.array([FIELD_X[0], START[1] - 1.0, 0.0])
    high = np.array([FIELD_X[1], START[1] + HORIZON * _ADVANCE + 1.0, WALL_TOP])
    out = []
    for k in range(obstacles.n):
        c, a = obstacles.centre[k], obstacles.rotation[k][:, 2]
        s0, s1 = _clip(c, a, low, high)
        if s0 <= s1:
            p, q = c + s0 * a, c + s1 * a
            out.append((p[[1, 0]], q[[1, 0]], float(obstacles.radius[k])))
    return out


def _figure():
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MissingDependencyError(
            "plotting needs matplotlib, which is not installed: pip install 'pac-certify[report]'"
        ) from exc
    return Figure


def plot_rollout(
    task, params: np.ndarray, env: EnvSpec, *, trace: RolloutTrace | None = None
) -> Any:
    """A matplotlib ``Figure``: top view with obstacles and path (left), first depth image."""
    figure_cls = _figure()
    from matplotlib.patches import Circle, Polygon

    trace = trace or rollout_trace(task, params, env)
    fig = figure_cls(figsize=(11, 4.2), layout="constrained")
    top, img = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.4, 1]})
    hw = FIELD_X[1]
    y_end = START[1] + HORIZON * _ADVANCE
    for side in (-hw, hw):
        top.axhline(side, color="k", lw=2)
    for p, q, r in obstacle_footprints(task, env):
        d = q - p
        length = math.hypot(*d)
        top.add_patch(Circle(p, r, color="0.45", alpha=0.7, lw=0))
        top.add_patch(Circle(q, r, color="0.45", alpha=0.7, lw=0))
        if length > 1e-9:
            n = np.array([-d[1], d[0]]) / length * r
            top.add_patch(Polygon([p + n, q + n, q - n, p - n], color="0.45", alpha=0.7, lw=0))
    way = np.vstack([trace.positions[:1], trace.waypoints])
    top.plot(way[:, 1], way[:, 0], color="tab:blue", lw=1.5, label="path")
    ends = trace.positions[1:] if trace.collision_step is None else trace.positions[1:-1]
    top.plot(ends[:, 1], ends[:, 0], "o", color="tab:blue", ms=4, label="primitive end points")
    if trace.collision_point is not None:
        c = trace.collision_point
        top.plot(c[1], c[0], "X", color="tab:red", ms=11, label="first contact")
    top.set_xlim(START[1] - 0.5, y_end + 0.5)
    top.set_ylim(-hw - 0.3, hw + 0.3)
    top.set_aspect("equal")
    top.set_xlabel("y (m), along the tunnel")
    top.set_ylabel("x (m)")
    top.set_title(
        f"top view: {len(trace.primitives)} primitives, cost {trace.cost:.3f}", fontsize=10
    )
    top.legend(loc="upper right", fontsize=8)
    shown = img.imshow(trace.first_depth, cmap="viridis", vmin=0.0, vmax=_DEPTH_SHOWN)
    img.set_title(f"first depth image (m; ≥ {_DEPTH_SHOWN:.0f} m, sky ≈ 999, in yellow)",
                  fontsize=9)  # fmt: skip
    img.set_xticks([])
    img.set_yticks([])
    fig.colorbar(shown, ax=img, shrink=0.8)
    return fig
