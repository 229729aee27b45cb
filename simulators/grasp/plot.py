"""A picture for the report: a few procedural mugs, a few generator cylinders and one grasp.

``grasp_figure(task)`` returns a ``matplotlib.figure.Figure`` (matplotlib is imported here, lazily,
from the ``report`` extra): the top row renders mugs and cylinders as shaded meshes, the bottom row
shows the overhead depth image of one environment (a mug by default) with the grasp the policy
chose (the two fingers and the closing line), and the same grasp's outcome. ``GraspTask.illustrate``
(the pipeline's picture hook) is this figure for a given policy and environment. This module
never imports ``task`` (it is given the task).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from . import mugs as mug_set
from . import shapes
from .camera import DepthCamera
from .envs import describe_object, sample_pose
from .scene import Grasp
from .shapes import GRIPPER_OPENING

__all__ = ["grasp_figure", "project_to_pixels"]


def project_to_pixels(camera: DepthCamera, x: float, y: float, z: float) -> tuple[float, float]:
    """(column, row) of the world point (x, y, z) in the camera's image (inverse of ``points``)."""
    depth = camera.height - z
    n, f = camera.resolution, camera.focal_px
    row = n / 2.0 - 1.0 - (x - camera.center_x) * f / depth
    col = n / 2.0 - (y - camera.center_y) * f / depth
    return col, row


def _draw_mesh(ax, geometry: shapes.ObjectGeometry, title: str) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = geometry.vertices[geometry.faces]
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    light = np.array([0.4, -0.5, 0.75])
    shade = 0.35 + 0.65 * np.clip(normals @ (light / np.linalg.norm(light)), 0.0, 1.0)
    colors = np.column_stack([0.55 * shade, 0.65 * shade, 0.85 * shade, np.ones_like(shade)])
    # rasterised in vector output: thousands of triangles would make a megabyte-sized SVG
    mesh = Poly3DCollection(tris, facecolors=colors, edgecolors="none", rasterized=True)
    ax.add_collection3d(mesh)
    half = 0.05
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(0.0, 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-60)
    ax.set_axis_off()
    ax.set_title(title, fontsize=8)


def _draw_grasp(ax, camera, image, grasp: Grasp, title: str):
    ax.imshow(image, cmap="viridis_r", vmin=float(image.min()), vmax=float(image.max()))
    z = grasp.height  # fingertip height
    close = np.array([math.cos(grasp.yaw), math.sin(grasp.yaw)])
    across = np.array([-close[1], close[0]])
    centre = np.array([grasp.x, grasp.y])
    for side in (-1.0, 1.0):
        a = centre + side * 0.5 * GRIPPER_OPENING * close - 0.01 * across
        b = centre + side * 0.5 * GRIPPER_OPENING * close + 0.01 * across
        (ca, ra), (cb, rb) = (project_to_pixels(camera, *p, z) for p in (a, b))
        ax.plot([ca, cb], [ra, rb], color="red", lw=3, solid_capstyle="butt")
    ends = [
        project_to_pixels(camera, *(centre + s * 0.5 * GRIPPER_OPENING * close), z)
        for s in (-1.0, 1.0)
    ]
    ax.plot([e[0] for e in ends], [e[1] for e in ends], color="red", lw=0.8, ls="--")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def grasp_figure(
    task,
    *,
    mugs: Sequence[int] = (0, 1, 2),
    n_cylinders: int = 2,
    params: np.ndarray | None = None,
    seed: int = 0,
    env: dict | None = None,
):
    """Figure with ``mugs`` (indices), ``n_cylinders`` generated cylinders and one grasp.

    The grasp is the policy with latent ``params`` (default z = 0, the latent prior's mean) in
    ``env`` (default: mug ``mugs[0]`` at a pose drawn from ``seed``) of ``task`` (a
    ``GraspTask``).
    """
    from matplotlib.figure import Figure

    rng = np.random.default_rng(seed)
    cylinders = [
        task.sample_generated(np.random.default_rng([seed, 100 + k])) for k in range(n_cylinders)
    ]
    n_top = len(mugs) + n_cylinders
    fig = Figure(figsize=(2.0 * max(n_top, 3), 5.2), layout="constrained")
    grid = fig.add_gridspec(2, n_top)
    for k, index in enumerate(mugs):
        g = mug_set.mug(index)
        _draw_mesh(
            fig.add_subplot(grid[0, k], projection="3d"),
            g,
            f"mug {index} ({g.info['profile']})",
        )
    for k, cylinder in enumerate(cylinders):
        o = cylinder["object"]
        g = task.geometry(o)
        _draw_mesh(
            fig.add_subplot(grid[0, len(mugs) + k], projection="3d"),
            g,
            f"cylinder r={100 * o['inner_radius']:.1f}/{100 * o['outer_radius']:.1f} cm",
        )
    if params is None:
        params = np.zeros(task.policy_dim)
    if env is None:
        env = {
            "object": {"kind": "mug", "set": mug_set.MUG_SET, "index": int(mugs[0] if mugs else 0)},
            "pose": sample_pose(rng),
        }
    record = task.run_episode(np.asarray(params, dtype=np.float64), env, keep_image=True)
    half = n_top // 2
    ax = fig.add_subplot(grid[1, :half] if half else grid[1, 0])
    verdict = "lifted (cost 0)" if record.cost == 0.0 else "failed (cost 1)"
    _draw_grasp(
        ax,
        task.camera,
        record.image,
        record.grasp,
        f"depth image of {describe_object(env['object'])} and the chosen grasp: {verdict}",
    )
    info = fig.add_subplot(grid[1, half:])
    info.set_axis_off()
    g, o = record.grasp, record.outcome
    lines = [
        "policy: learned grasp network of the depth image and z ∈ R¹⁰",
        f"grasp x = {g.x:.4f} m, y = {g.y:.4f} m",
        f"fingertips {1000 * g.height:.1f} mm above the table "
        f"(top seen at {1000 * record.observation.top:.1f} mm)",
        f"closing yaw {math.degrees(g.yaw):.1f}°, object yaw "
        f"{math.degrees(env['pose']['yaw']):.1f}°",
        f"object lowest point after the 2 s hold: {1000 * o.object_bottom:.0f} mm "
        f"({o.steps} physics steps)",
    ]
    info.text(0.0, 0.95, "\n".join(lines), va="top", fontsize=8, family="monospace")
    return fig
