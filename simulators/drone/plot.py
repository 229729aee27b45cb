"""A picture of an environment and a rollout, for the certificate report.

``plot_rollout`` draws the top view of the tunnel (walls, the part of each obstacle inside
the tunnel, the executed primitives and the collision point) next to the first depth image.
matplotlib comes with the ``report`` extra and is imported only here, lazily.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from simulators.base import EnvSpec, MissingDependencyError

from .geometry import clip_line_to_box
from .trace import RolloutTrace, rollout_trace

__all__ = ["obstacle_footprints", "plot_rollout"]


def obstacle_footprints(task, env: EnvSpec) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Top-view footprint of each obstacle: the (y, x) end points of its axis inside the tunnel
    (0 ≤ z ≤ height, |x| ≤ half width, the flown y-range) and its radius."""
    world, obstacles = task.world, task.parse(env)
    y0 = world.start[1] - 1.0
    y1 = world.start[1] + world.horizon * world.advance + 1.0
    low = np.array([-world.tunnel_half_width, y0, 0.0])
    high = np.array([world.tunnel_half_width, y1, world.tunnel_height])
    out = []
    for k in range(obstacles.n):
        c, a = obstacles.centre[k], obstacles.axis[k]
        s_lo, s_hi = clip_line_to_box(c, a, low, high)
        if s_lo <= s_hi:
            p, q = c + s_lo * a, c + s_hi * a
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
    from matplotlib.patches import Circle, Polygon

    figure_cls = _figure()
    trace = trace or rollout_trace(task, params, env)
    world = task.world
    fig = figure_cls(figsize=(11, 4.2), layout="constrained")
    top, img = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.4, 1]})
    hw = world.tunnel_half_width
    y_end = world.start[1] + world.horizon * world.advance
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
        top.plot(c[1], c[0], "X", color="tab:red", ms=11, label="first collision")
    top.set_xlim(world.start[1] - 0.5, y_end + 0.5)
    top.set_ylim(-hw - 0.3, hw + 0.3)
    top.set_aspect("equal")
    top.set_xlabel("y (m), along the tunnel")
    top.set_ylabel("x (m)")
    top.set_title(
        f"top view: {len(trace.primitives)} primitives, cost {trace.cost:.3f}", fontsize=10
    )
    top.legend(loc="upper right", fontsize=8)
    shown = img.imshow(trace.first_depth, cmap="viridis", vmin=0.0, vmax=world.max_depth)
    img.set_title("first depth image (m)", fontsize=10)
    img.set_xticks([])
    img.set_yticks([])
    fig.colorbar(shown, ax=img, shrink=0.8)
    return fig
