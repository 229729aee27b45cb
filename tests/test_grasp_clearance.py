"""The controller's clearance check against the seen scene, and the fingers' squeeze force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulators._pybullet import import_pybullet
from simulators.grasp import clearance, mugs, shapes
from simulators.grasp.camera import DepthCamera
from simulators.grasp.clearance import (
    GRID,
    LANDING_TOLERANCE,
    SEARCH_RADIUS,
    blocked_shifts,
    clear_grasp,
    gripper_footprint,
    is_clear,
)
from simulators.grasp.policy import observe
from simulators.grasp.scene import Grasp, GraspScene

pb = import_pybullet()


@pytest.fixture(scope="module")
def scene():
    s = GraspScene(DepthCamera())
    yield s
    s.close()


def _seen(scene, geometry, x=0.5, y=0.0, yaw=0.7, key="obj"):
    scene.place_object(key, geometry, x, y, yaw)
    camera = scene.camera
    image = camera.normalise(scene.render_depth())
    points = camera.points(camera.denormalise(image))
    return clearance.obstacle_points(points[..., 2], points[..., :2])


def _penetration_on_the_way_down(scene, grasp: Grasp, bottom: float) -> float:
    """The deepest the open hand, moved kinematically straight down from 20 cm to ``bottom``
    above the table (0.25 mm steps), would go into the object, m. A finger flush with a wall it
    slides down stays at ~0; one landing on a rim goes in as deep as it is moved below it."""
    c = {"physicsClientId": scene.client}
    deepest = 0.0
    for tip in np.arange(0.2, bottom, -0.00025):
        scene.robot.start(grasp.x, grasp.y, float(tip), grasp.yaw)
        pb.performCollisionDetection(**c)
        for point in pb.getClosestPoints(scene.robot.body, scene._object, 0.0, **c):
            deepest = max(deepest, -point[8])
    return deepest


def _brute_force_blocked(u, v, d, footprint):
    """The blocked shifts by testing every shift against every point (no rectangles)."""
    r = SEARCH_RADIUS
    out = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
    keep = d > LANDING_TOLERANCE
    u, v, d = u[keep], v[keep], d[keep]
    boxes = footprint.boxes_at(d)
    for i in range(-r, r + 1):
        for j in range(-r, r + 1):
            pu, pv = u - i * GRID, v - j * GRID
            for box in boxes:
                inside = (box[:, 0] <= pu) & (pu <= box[:, 1]) & (box[:, 2] <= pv)
                if (inside & (pv <= box[:, 3])).any():
                    out[i + r, j + r] = True
                    break
    return out


def test_the_footprint_is_the_hands_collision_hulls():
    fp = gripper_footprint()
    _hand, finger_a, finger_b = fp.boxes[:, -1]  # whole parts
    # the open fingers' pads 4 cm either side of the centre (less the margin), 2.1 cm wide
    assert finger_b[0] == pytest.approx(0.04 - clearance.MARGIN, abs=3e-4)
    assert finger_a[1] == pytest.approx(-0.04 + clearance.MARGIN, abs=3e-4)
    assert finger_b[3] - finger_b[2] == pytest.approx(0.021 + 2 * clearance.MARGIN, abs=1e-3)
    # the fingers are thicker higher up; the palm starts ~4.6 cm above the fingertips
    tip, base = fp.boxes_at(np.array([0.002, 0.05]))[2]
    assert base[1] - base[0] > tip[1] - tip[0] + 0.006
    first = np.flatnonzero(np.isfinite(fp.boxes[0, :, 0]))[0]
    assert 0.04 < fp.heights[first] < 0.05
    assert np.isnan(fp.boxes_at(np.array([0.03]))[0]).all()


def test_blocked_shifts_equal_a_brute_force_search():
    rng = np.random.default_rng(5)
    fp = gripper_footprint()
    for _ in range(3):
        n = 60
        u, v = rng.uniform(-0.09, 0.09, n), rng.uniform(-0.04, 0.04, n)
        d = rng.uniform(-0.01, 0.08, n)
        grid = blocked_shifts(u, v, d, fp)
        assert (grid == _brute_force_blocked(u, v, d, fp)).all()
        # the grasp itself: is_clear's test without the grid agrees with the grid's centre
        origin = Grasp(0.0, 0.0, 0.05, 0.0)
        points = np.column_stack([u, v, d + origin.height])
        assert is_clear(origin, points) == (not grid[SEARCH_RADIUS, SEARCH_RADIUS])


@pytest.mark.parametrize(
    ("index", "tolerance"),
    # a cylinder's collision parts follow its surface; a mug's handle is tube segments whose
    # hulls stand up to ~4 mm proud of the handle the camera sees (4.0 mm measured on mug 6)
    [(None, 0.001), (98, 0.005), (282, 0.005), (6, 0.005)],
)
def test_a_grasp_the_check_clears_descends_without_touching(scene, index, tolerance):
    """On random grasps over a narrow tube and three mugs (two narrow, one with a loop handle):
    the open hand goes down to every grasp that ``clear_grasp`` returns as clear (less the
    landing tolerance) without going into the object (by PyBullet's collision detection, to
    ``tolerance``); several of the grasps it moved would have landed on it."""
    geometry = shapes.hollow_cylinder(0.019, 0.024, 0.08) if index is None else mugs.mug(index)
    obstacles = _seen(scene, geometry, key=f"mug{index}")
    rng = np.random.default_rng(index)
    cleared = early = 0
    for _ in range(25):
        r, phi = rng.uniform(0.0, 0.06), rng.uniform(-math.pi, math.pi)
        height = geometry.top_height - rng.uniform(0.005, 0.045)
        grasp = Grasp(0.5 + r * math.cos(phi), r * math.sin(phi), height, rng.uniform(-3, 3))
        result = clear_grasp(grasp, obstacles)
        if not is_clear(result, obstacles):
            continue  # nothing clear was found: the grasp came back as it was
        cleared += 1
        bottom = result.height + LANDING_TOLERANCE
        assert _penetration_on_the_way_down(scene, result, bottom) < tolerance, (grasp, result)
        if result != grasp:
            early += _penetration_on_the_way_down(scene, grasp, bottom) > 0.003
    assert cleared >= 15
    assert early >= 3  # the check did move grasps that would have landed on the mug


def test_a_grasp_on_a_rim_moves_to_the_nearest_clear_pose(scene):
    tube = shapes.hollow_cylinder(0.02, 0.026, 0.08)
    obstacles = _seen(scene, tube, key="tube")
    # the inner finger's pad 2 mm inside the inner wall: its back lies across the far rim
    grasp = Grasp(0.5 + 0.018 + 0.04 - 0.026, 0.0, 0.05, 0.0)
    result = clear_grasp(grasp, obstacles)
    assert result.height == grasp.height
    assert result.yaw == grasp.yaw
    shift = np.array([result.x - grasp.x, result.y - grasp.y])
    assert np.linalg.norm(shift) > 0.0
    # the nearest clear shift on the grid, found by brute force
    u = obstacles[:, 0] - grasp.x
    v = obstacles[:, 1] - grasp.y
    blocked = _brute_force_blocked(u, v, obstacles[:, 2] - grasp.height, gripper_footprint())
    r = SEARCH_RADIUS
    free = [(i * i + j * j, i, j) for i in range(-r, r + 1) for j in range(-r, r + 1)]
    free = sorted(f for f in free if not blocked[f[1] + r, f[2] + r])
    assert shift == pytest.approx(np.array(free[0][1:]) * GRID, abs=1e-12)
    bottom = grasp.height + LANDING_TOLERANCE
    assert _penetration_on_the_way_down(scene, result, bottom) < 0.001
    assert _penetration_on_the_way_down(scene, grasp, bottom) > 0.01  # it lands on the rim


def test_a_clear_grasp_is_kept_exactly(scene):
    tube = shapes.hollow_cylinder(0.03, 0.035, 0.07)
    obstacles = _seen(scene, tube, key="wide")
    grasp = Grasp(0.5 + 0.05, 0.0, 0.05, 0.0)  # the inner pad 2 cm inside the inner wall
    assert clear_grasp(grasp, obstacles) is grasp
    assert clear_grasp(grasp, obstacles[:0]) is grasp


def test_the_policy_clears_its_grasps(scene):
    """The observation carries the seen points; ``command`` moves the network's grasps that
    would land on the mug to clear ones and keeps the others exactly."""
    from simulators.grasp.network import default_network
    from simulators.grasp.policy import command, propose

    network = default_network()
    camera = scene.camera
    geometry = mugs.mug(98)  # narrow (inner radius 2 cm): many of the network's grasps land on it
    scene.place_object("mug98", geometry, 0.5, 0.0, 0.7)
    obs = observe(camera.normalise(scene.render_depth()), camera, network)
    assert obs.obstacles.dtype == np.float32
    assert obs.obstacles.shape[1] == 3
    assert float(obs.obstacles[:, 2].max()) == pytest.approx(obs.top, abs=1e-6)
    r = SEARCH_RADIUS
    moved = 0
    for z in np.random.default_rng(0).standard_normal((20, 10)):
        raw = propose(obs, z, camera, network)
        grasp = command(obs, z, camera, network)
        clear = is_clear(grasp, obs.obstacles)
        if grasp != raw:
            moved += 1
            assert clear
            assert grasp.yaw == raw.yaw
            assert grasp.height >= raw.height
            assert math.hypot(grasp.x - raw.x, grasp.y - raw.y) <= math.sqrt(2) * r * GRID + 1e-6
    assert moved >= 2


def test_the_fingers_press_with_the_grip_force(scene):
    """Once the fingers stop on the wall, each presses with ``grip_force`` (a force-controlled
    grasp); a position-controlled close pressed with 4-12 N at a 35 N limit."""
    tube = shapes.hollow_cylinder(0.02, 0.03, 0.07)
    scene.place_object("press", tube, 0.5, 0.0, 0.0)
    grasp = Grasp(0.5 + 0.02 - 0.008 + 0.04, 0.0, 0.05, 0.0)
    outcome = scene.execute(grasp, tube.top_height)
    assert outcome.success
    states = pb.getJointStates(scene.robot.body, scene.robot.fingers, **scene._kw)
    forces = [abs(s[3]) for s in states]
    assert forces == pytest.approx([scene.settings.grip_force] * 2, rel=1e-6)
