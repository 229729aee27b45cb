"""The receding-horizon episode of the original simulator, one rollout after another.

Each of the K = 12 steps (``Quad_Simulator.compute_environment_cost``): the level drone takes a
depth image, the policy picks a primitive, and the drone flies its first 20 waypoints, posed at
each by the primitive's tilt and checked for contact with every obstacle and the floor; the
first contact ends the episode. The outcome of a rollout is (k, t): the primitive during which
it collided and the waypoint within it (k = −1 if it never did). Costs (``costs``):
``"primitives"`` 1 − k/K (the paper's; K if no collision), ``"waypoints"`` the original's
per-waypoint cost 1 − (20k + t)/(20K − 1) (0 if no collision).

A *primitive step* (render + policy + collision checks of one primitive) is the unit of work
the benchmark counts.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .collide import (
    CULL_SLACK,
    HULL,
    SIDE_PLANES,
    ball_clear_of_cylinder,
    waypoint_collides,
    waypoint_may_touch,
)
from .envs import BOX_CORES, Scene
from .meshes import DRONE_HULL_XY
from .policy import kernel_layout, policy_scores, score_to_primitive
from .primitives import build_library
from .render import render_depth
from .world import CAMERA, HORIZON, IMAGE_SIZE, START

__all__ = ["COSTS", "LIBRARY", "N_WAYPOINTS", "costs_from_outcome", "run_rollouts"]

COSTS = ("primitives", "waypoints")
LIBRARY = build_library()
N_WAYPOINTS = LIBRARY.n_waypoints  # W = 20 executed per primitive
_N_WAY = N_WAYPOINTS
#: (P, W, 64, 3) the hull's vertices at each waypoint of each primitive, relative to the
#: waypoint (the tilt only depends on the primitive and the waypoint index)
_HULL_AT = np.ascontiguousarray(np.einsum("pwij,vj->pwvi", LIBRARY.rotations, HULL))
_WAYPOINTS = np.ascontiguousarray(LIBRARY.waypoints)
_ROTATIONS = np.ascontiguousarray(LIBRARY.rotations)
#: (P, 3) centre and (P,) radius of a ball around every waypoint of each primitive (relative
#: to its start): cylinders clear of it by the hull's ball are not tested during that primitive
_BALL_CENTRE = np.ascontiguousarray(
    (LIBRARY.waypoints.min(axis=1) + LIBRARY.waypoints.max(axis=1)) / 2.0
)
_BALL_RADIUS = np.ascontiguousarray(
    np.sqrt(((LIBRARY.waypoints - _BALL_CENTRE[:, None]) ** 2).sum(axis=2)).max(axis=1) + CULL_SLACK
)
_START = np.array(START)
_OFFSET = np.ascontiguousarray(CAMERA.offset)


@njit
def primitive_contact(
    px, py, pz, prim, c0, c1, cores, boxes, waypoints, rotations, hull_at, rim, side_planes,
    ball_centre, ball_radius, near, world, centre,
) -> int:  # fmt: skip
    """The waypoint of the first contact flying primitive ``prim`` from (px, py, pz) among
    cylinders c0..c1 of ``cores`` and the boxes (−1: none) — the episode's collision check;
    ``near``, ``world`` and ``centre`` are scratch."""
    n_near = 0
    bx = px + ball_centre[prim, 0]
    by = py + ball_centre[prim, 1]
    bz = pz + ball_centre[prim, 2]
    for c in range(c0, c1):
        if not ball_clear_of_cylinder(bx, by, bz, cores[c], ball_radius[prim]):
            for q in range(8):
                near[n_near, q] = cores[c, q]
            n_near += 1
    for t in range(waypoints.shape[1]):
        centre[0] = px + waypoints[prim, t, 0]
        centre[1] = py + waypoints[prim, t, 1]
        centre[2] = pz + waypoints[prim, t, 2]
        if not waypoint_may_touch(centre, near, n_near, boxes):
            continue
        for v in range(world.shape[0]):
            world[v, 0] = centre[0] + hull_at[prim, t, v, 0]
            world[v, 1] = centre[1] + hull_at[prim, t, v, 1]
            world[v, 2] = centre[2] + hull_at[prim, t, v, 2]
        if waypoint_collides(
            world, centre, rotations[prim, t], near[:n_near], boxes, rim, side_planes
        ):
            return t
    return -1


@njit
def _rollouts(
    thetas, policy_of, env_of, horizon, cyl_start, cores, face_start, planes, vert_start,
    verts, tris, boxes, waypoints, rotations, hull_at, rim, side_planes, ball_centre,
    ball_radius, starts, first_step, forced, offset, out_step, out_way, out_prims, out_positions,
    out_first_depth,
):  # fmt: skip
    n = IMAGE_SIZE
    depth = np.empty((n, n))
    winner = np.empty((n, n), np.int64)
    eye = np.empty(3)
    world = np.empty((hull_at.shape[2], 3))
    centre = np.empty(3)
    h1 = np.empty((2, 24, 24))
    h2 = np.empty(529)
    h3 = np.empty(25)
    scores = np.empty(25)
    n_max = 0
    for e in range(cyl_start.shape[0] - 1):
        n_max = max(n_max, cyl_start[e + 1] - cyl_start[e])
    near = np.empty((n_max, 8))
    n_way = waypoints.shape[1]
    steps = 0
    for r in range(policy_of.shape[0]):
        theta = thetas[policy_of[r]]
        e = env_of[r]
        c0, c1 = cyl_start[e], cyl_start[e + 1]
        px, py, pz = starts[r, 0], starts[r, 1], starts[r, 2]
        out_step[r] = -1
        out_way[r] = -1
        for k in range(horizon):
            out_prims[r, k] = -1
        for k in range(horizon + 1):
            out_positions[r, k, 0] = px
            out_positions[r, k, 1] = py
            out_positions[r, k, 2] = pz
        for k in range(first_step[r], horizon):
            eye[0], eye[1], eye[2] = px + offset[0], py + offset[1], pz + offset[2]
            render_depth(
                eye, c0, c1, cores, face_start, planes, vert_start, verts, tris, depth, winner
            )
            if k == first_step[r] and out_first_depth.shape[0] > 0:
                out_first_depth[r] = depth
            if k == first_step[r] and forced[r] >= 0:
                prim = forced[r]
            else:
                policy_scores(theta, depth, h1, h2, h3, scores)
                prim = score_to_primitive(scores)
            out_prims[r, k] = prim
            steps += 1
            hit = primitive_contact(
                px, py, pz, prim, c0, c1, cores, boxes, waypoints, rotations, hull_at, rim,
                side_planes, ball_centre, ball_radius, near, world, centre,
            )  # fmt: skip
            if hit >= 0:
                out_step[r] = k
                out_way[r] = hit
                break
            px += waypoints[prim, n_way - 1, 0]
            py += waypoints[prim, n_way - 1, 1]
            pz += waypoints[prim, n_way - 1, 2]
            for q in range(k + 1, horizon + 1):
                out_positions[r, q, 0] = px
                out_positions[r, q, 1] = py
                out_positions[r, q, 2] = pz
    return steps


def run_rollouts(
    thetas: np.ndarray,
    policy_of: np.ndarray,
    env_of: np.ndarray,
    scene: Scene,
    *,
    horizon: int = HORIZON,
    record_depth: bool = False,
    starts: np.ndarray | None = None,
    first_step: np.ndarray | None = None,
    forced: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Rollout r: policy ``thetas[policy_of[r]]`` in environment ``env_of[r]`` of ``scene``.

    By default every rollout starts at the start at step 0; ``starts`` (R, 3), ``first_step``
    (R,) and ``forced`` (R,) (a first primitive to fly instead of the policy's, −1: none)
    start it elsewhere, for planning and labelling. Returns ``step`` and ``waypoint`` (R,) of
    the first contact (−1: none), ``primitives`` (R, K) chosen (−1 where none), ``positions``
    (R, K + 1, 3) at the start of each step, ``steps`` (primitive steps run) and, with
    ``record_depth``, ``first_depth`` (R, 50, 50), the first image taken.
    """
    thetas = kernel_layout(np.atleast_2d(thetas))
    policy_of = np.ascontiguousarray(policy_of, dtype=np.int64)
    env_of = np.ascontiguousarray(env_of, dtype=np.int64)
    n = len(policy_of)
    starts = np.ascontiguousarray(
        np.broadcast_to(_START, (n, 3)) if starts is None else starts, dtype=np.float64
    )
    first_step = np.ascontiguousarray(
        np.zeros(n, np.int64) if first_step is None else first_step, dtype=np.int64
    )
    forced = np.ascontiguousarray(
        np.full(n, -1, np.int64) if forced is None else forced, dtype=np.int64
    )
    step = np.empty(n, np.int64)
    way = np.empty(n, np.int64)
    prims = np.empty((n, horizon), np.int64)
    positions = np.empty((n, horizon + 1, 3))
    first = np.empty((n if record_depth else 0, IMAGE_SIZE, IMAGE_SIZE))
    steps = _rollouts(
        thetas, policy_of, env_of, int(horizon), scene.cyl_start, scene.cores, scene.face_start,
        scene.planes, scene.vert_start, scene.verts, scene.tris, BOX_CORES, _WAYPOINTS,
        _ROTATIONS, _HULL_AT, DRONE_HULL_XY, SIDE_PLANES, _BALL_CENTRE, _BALL_RADIUS, starts,
        first_step, forced, _OFFSET,
        step, way, prims, positions, first,
    )  # fmt: skip
    out = {
        "step": step,
        "waypoint": way,
        "primitives": prims,
        "positions": positions,
        "steps": np.array(steps),
    }
    if record_depth:
        out["first_depth"] = first
    return out


def costs_from_outcome(step: np.ndarray, waypoint: np.ndarray, cost: str, horizon: int = HORIZON):
    """C(π; E) ∈ [0, 1] from the first contact (paper §V-A; the original's waypoint cost)."""
    step = np.asarray(step)
    if cost == "primitives":
        return 1.0 - np.where(step < 0, horizon, step) / horizon
    if cost == "waypoints":
        done = step * _N_WAY + np.asarray(waypoint)
        return np.where(step < 0, 0.0, 1.0 - done / (horizon * _N_WAY - 1))
    raise ValueError(f"unknown cost {cost!r}")


def contact_arrays() -> tuple[np.ndarray, ...]:
    """The fixed arrays ``primitive_contact`` takes after ``cores``: boxes, waypoints,
    rotations, hull at each waypoint, rim, side planes, ball centre and radius."""
    return (BOX_CORES, _WAYPOINTS, _ROTATIONS, _HULL_AT, DRONE_HULL_XY, SIDE_PLANES,
            _BALL_CENTRE, _BALL_RADIUS)  # fmt: skip
