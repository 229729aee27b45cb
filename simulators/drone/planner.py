"""A privileged planner for the base network's labels: search over primitive sequences.

It sees the obstacles (the generated environment's true shapes), which the policy cannot: for
a state (position, step k) it finds, for each of the 25 primitives, how far the drone can get
by flying that primitive first and then the *best* sequence of primitives after it — the
progress (waypoints flown before the first contact, ``HORIZON · W`` if none) of a depth-first
search over the tree of primitive sequences, children tried nearest-to-straight first, stopping
a subtree as soon as a sequence reaches the horizon without contact. The collision test is the
episode's own (``episode.primitive_contact``); no image is rendered.

Two things keep it cheap, both deterministic:

- a memo of searched states per environment, keyed on the step and the position rounded to
  ``MEMO_GRID`` (1 cm): states that close are taken to reach equally far (positions are sums
  of the same 25 displacements in different orders, so many coincide to within rounding);
- a budget of primitive checks per labelled state (``budget``): once spent, states not yet
  searched count as reached but not beyond (a lower bound on their progress).

The search sees generated environments only (it is part of algorithm A's warm start, see
``imitation``).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .episode import LIBRARY, contact_arrays, primitive_contact
from .world import HORIZON

__all__ = ["MARGINS", "MEMO_GRID", "SEARCH_ORDER", "inflate", "plan_progress", "plan_values"]

#: the safety margins (metres) the planner ranks primitives by (``plan_values``)
MARGINS = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
#: the largest margin the floor, ceiling and walls are grown by
BOX_MARGIN_CAP = 0.5
#: the memo's position grid (metres)
MEMO_GRID = 0.01
#: primitives in the order the search tries them: nearest to straight ahead first
#: (|dx| + |dz| of the end point, then the index: primitive 5i + j ↔ (dx_i, dz_j))
SEARCH_ORDER = np.array(
    sorted(range(25), key=lambda p: (abs(p // 5 - 2) + abs(p % 5 - 2), p)), np.int64
)
_MEMO_BITS = 20  # 2**20 slots per environment's memo (open addressing)


@njit
def _memo_key(x, y, z, k, grid) -> int:
    ix = round(x / grid) + 4096
    iy = round(y / grid) + 4096
    iz = round(z / grid) + 4096
    return ((k * 8192 + ix) * 8192 + iy) * 8192 + iz


@njit
def _memo_find(keys, key) -> int:
    """Slot of ``key`` in the table, or of the empty slot (key −1) where it would go (where
    the probe starts does not change what is found)."""
    mask = keys.shape[0] - 1
    slot = ((key * 0x9E3779B97F4A7C1) >> 24) & mask
    while keys[slot] != -1 and keys[slot] != key:
        slot = (slot + 1) & mask
    return slot


@njit
def _plan(
    root_x, root_y, root_z, root_k, horizon, order, budget, grid, keys, vals, filled, ends,
    c0, c1, cores, boxes, waypoints, rotations, hull_at, rim, side_planes, ball_centre,
    ball_radius, near, world, centre, out,
):  # fmt: skip
    """Progress of each first primitive from the root state into ``out`` (25,); returns the
    primitive checks spent. Once ``budget`` is spent, every open state counts as reached but
    not beyond, and nothing more is memoised (its value is then only a lower bound)."""
    n_way = waypoints.shape[1]
    max_fill = keys.shape[0] // 2
    full = horizon * n_way
    n_prim = order.shape[0]
    sx = np.empty(horizon + 1)
    sy = np.empty(horizon + 1)
    sz = np.empty(horizon + 1)
    sk = np.empty(horizon + 1, np.int64)
    child = np.empty(horizon + 1, np.int64)
    best = np.empty(horizon + 1, np.int64)
    checks = 0
    for p in range(n_prim):
        hit = primitive_contact(
            root_x, root_y, root_z, p, c0, c1, cores, boxes, waypoints, rotations,
            hull_at, rim, side_planes, ball_centre, ball_radius, near, world, centre,
        )  # fmt: skip
        checks += 1
        if hit >= 0:
            out[p] = root_k * n_way + hit
            continue
        x, y, z, k = root_x + ends[p, 0], root_y + ends[p, 1], root_z + ends[p, 2], root_k + 1
        if k >= horizon:
            out[p] = full
            continue
        slot = _memo_find(keys, _memo_key(x, y, z, k, grid))
        if keys[slot] != -1:
            out[p] = vals[slot]
            continue
        # depth-first search from (x, y, z, k); node d of the stack is a state being expanded
        d = 0
        sx[0], sy[0], sz[0], sk[0], child[0], best[0] = x, y, z, k, 0, k * n_way
        while True:
            spent = checks >= budget
            if best[d] == full or child[d] == n_prim or spent:
                value = best[d]
                if not spent and filled[0] < max_fill:  # searched whole: remember it
                    key = _memo_key(sx[d], sy[d], sz[d], sk[d], grid)
                    slot = _memo_find(keys, key)
                    keys[slot] = key
                    vals[slot] = value
                    filled[0] += 1
                if d == 0:
                    out[p] = value
                    break
                d -= 1
                best[d] = max(best[d], value)
                continue
            q = order[child[d]]
            child[d] += 1
            hit = primitive_contact(
                sx[d], sy[d], sz[d], q, c0, c1, cores, boxes, waypoints, rotations,
                hull_at, rim, side_planes, ball_centre, ball_radius, near, world, centre,
            )  # fmt: skip
            checks += 1
            if hit >= 0:
                best[d] = max(best[d], sk[d] * n_way + hit)
                continue
            nx, ny, nz, nk = sx[d] + ends[q, 0], sy[d] + ends[q, 1], sz[d] + ends[q, 2], sk[d] + 1
            if nk >= horizon:
                best[d] = full
                continue
            slot = _memo_find(keys, _memo_key(nx, ny, nz, nk, grid))
            if keys[slot] != -1:
                best[d] = max(best[d], vals[slot])
                continue
            d += 1
            sx[d], sy[d], sz[d], sk[d], child[d], best[d] = nx, ny, nz, nk, 0, nk * n_way
    return checks


@njit
def _plan_states(
    env_idx, positions, steps, horizon, order, budget, grid, memo_bits, ends, cyl_start,
    cores, boxes, waypoints, rotations, hull_at, rim, side_planes, ball_centre,
    ball_radius, out,
):  # fmt: skip
    n_max = 0
    for e in range(cyl_start.shape[0] - 1):
        n_max = max(n_max, cyl_start[e + 1] - cyl_start[e])
    near = np.empty((n_max, 8))
    world = np.empty((hull_at.shape[2], 3))
    centre = np.empty(3)
    keys = np.full(1 << memo_bits, -1, np.int64)
    vals = np.zeros(1 << memo_bits, np.int64)
    filled = np.zeros(1, np.int64)
    current = -1
    total = 0
    for s in range(env_idx.shape[0]):
        e = env_idx[s]
        if e != current:  # a new environment: a fresh memo
            keys[:] = -1
            filled[0] = 0
            current = e
        total += _plan(
            positions[s, 0], positions[s, 1], positions[s, 2], steps[s], horizon, order,
            budget, grid, keys, vals, filled, ends, cyl_start[e], cyl_start[e + 1], cores,
            boxes, waypoints, rotations, hull_at, rim, side_planes, ball_centre, ball_radius,
            near, world, centre, out[s],
        )  # fmt: skip
    return total


def inflate(cores: np.ndarray, boxes: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder cores (radius and half length) grown by ``margin`` and box cores (half
    extents) by at most ``BOX_MARGIN_CAP`` (the tunnel is 4 m high): a drone clear of these
    keeps that berth from the true shapes."""
    cores = np.array(cores, dtype=np.float64)
    boxes = np.array(boxes, dtype=np.float64)
    cores[:, 6:8] += margin
    boxes[:, 3:6] += min(margin, BOX_MARGIN_CAP)
    return cores, boxes


def plan_progress(
    scene, env_idx: np.ndarray, positions: np.ndarray, steps: np.ndarray, *,
    margin: float = 0.0, budget: int = 20_000,
) -> tuple[np.ndarray, int]:  # fmt: skip
    """Progress (n, 25) of the best primitive sequence starting with each primitive from the
    states (``env_idx``, ``positions`` (n, 3), ``steps``) of the packed ``scene`` with every
    obstacle grown by ``margin`` (``inflate``), and the number of primitive checks spent.
    States of one environment should be adjacent (the memo lives while the environment does
    not change)."""
    env_idx = np.ascontiguousarray(env_idx, dtype=np.int64)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    steps = np.ascontiguousarray(steps, dtype=np.int64)
    out = np.empty((len(env_idx), 25), np.int64)
    boxes, *arrays = contact_arrays()
    cores, boxes = inflate(scene.cores, boxes, margin)
    ends = np.ascontiguousarray(LIBRARY.end_offsets)
    checks = _plan_states(
        env_idx, positions, steps, HORIZON, SEARCH_ORDER, int(budget), MEMO_GRID, _MEMO_BITS,
        ends, scene.cyl_start, cores, boxes, *arrays, out,
    )  # fmt: skip
    return out, int(checks)


def plan_values(
    scene, env_idx: np.ndarray, positions: np.ndarray, steps: np.ndarray, *,
    margins: tuple[float, ...] = MARGINS, budget: int = 20_000,
) -> np.ndarray:  # fmt: skip
    """The planner's value (n, 25) of each first primitive: first the number of ``margins``
    (largest first) at which some sequence starting with it reaches the horizon with every
    obstacle grown by that margin, then the progress without a margin — so the best primitives
    are those that get through with the widest berth."""
    full = HORIZON * LIBRARY.n_waypoints
    progress0, _ = plan_progress(scene, env_idx, positions, steps, budget=budget)
    through = np.zeros(progress0.shape, np.int64)
    for margin in margins:
        progress, _ = plan_progress(scene, env_idx, positions, steps, margin=margin, budget=budget)
        through += progress == full
    return through * (full + 1) + progress0
