"""The PyBullet episode: approach, guarded descent, grasp, lift 10 cm, hold 2 s, judge.

One DIRECT client per scene holds the table (a plane at z = 0), the gripper (``robot``) and at
most one object. A rollout swaps the object and restarts the gripper; nothing is reconnected or
reloaded, and everything that carries state between rollouts is recreated (the object body with
its contact manifolds, the gripper's constraints with their warm-start impulses, joint states and
motor targets), overlapping pairs are sorted (``deterministicOverlappingPairs``), so a rollout's
outcome does not depend on what the process simulated before.

The episode (``GraspScene.execute``), every motion simulated at ``EpisodeSettings.time_step``:

1. the camera image is taken of the initial scene (the gripper is invisible to the camera);
2. the open gripper starts at rest above the grasp point, ``start_above_descent`` (3 cm) above
   where the slow descent begins (never above ``start_height``), in free space (checked: if it
   touches anything, e.g. something the camera did not see, it starts at ``start_height``);
3. **approach** straight down at ``approach_speed`` to ``approach_margin`` above the top of the
   object *as the camera saw it*, then **descend** at ``descend_speed`` to the grasp height; both
   are guarded moves: they stop where the gripper presses down on the object or the table with
   more than ``guard_force`` (a finger landing on a rim), as a real arm's contact detection does;
4. **close** the fingers (≤ 0.2 m/s, ``grip_force`` each) until they stop;
5. **lift** 10 cm (``lift_height``) in ``lift_time`` on a smooth cosine profile;
6. **hold** for ``hold_time`` (2 s);
7. success: the object's lowest point is ≥ ``success_height`` (8 cm) above the table and it does
   not touch the table. An object that slips out of the fingers during the lift or the hold, or
   hangs lower than 8 cm, fails.

Speed without cutting corners (``benchmarks/bench_grasp.py`` measures each): the physics runs at
120 Hz with 50 solver iterations, the static hold at 60 Hz (``--fidelity`` compares the
outcomes with a 480 Hz, 100-iteration reference and with the whole Panda arm); the object starts
asleep on the table and sleeps until a finger touches it, which wakes it (a resting body costs
nothing: the mug's ~35 table contacts are otherwise solved every step of the approach and the
close), and never sleeps from the lift on; the gripper is the Franka Hand on a Cartesian
controller (``robot``); the table is a plane; collision shapes are built once per object and
process.

*Decided failures* end early: once the object can no longer rise to ``success_height`` nor the
gripper reach it (an energy bound, ``GraspScene._failure_certain``), the lift or hold ends, the
outcome being a failure whatever the remaining steps would do (outcomes identical to simulating
them); a grasp that can still succeed is simulated to the end of the 2 s hold. Optional
(``kinematic_free_space``, off): while the gripper's bounding box is above the object's by more
than ``free_space_clearance`` plus a step's travel, no contact can occur, so the hand follows its
controlled path kinematically and is simulated from the last such step on (put there at the
path's speed; nothing is teleported into contact).

Friction: Bullet multiplies the two bodies' coefficients: a finger (1.0) on an object
(``ObjectGeometry.friction``, 0.8 unless the object says otherwise) gives μ = 0.8, an object on
the table (``TABLE_FRICTION``) 0.4. Friction is the cone model (``enableConeFriction``), not the
cheaper pyramid, which lets contacts hold up to √2 times more along the diagonals.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from .._pybullet import import_pybullet
from .camera import DepthCamera
from .robot import ROBOTS
from .shapes import ObjectGeometry

pb = import_pybullet()

__all__ = ["EpisodeSettings", "Grasp", "GraspOutcome", "GraspScene"]

GRAVITY = 9.81
TABLE_FRICTION = 0.5
TABLE_HALF_EXTENTS = (0.45, 0.45, 0.01)  # the visual table top; it collides as a plane
#: objects one scene builds shapes for: PyBullet has no call that frees a visual shape (its
#: client frees them when it disconnects), so a full scene is replaced by a new one
#: (``GraspScene.has_room``, sharing the old one's ``mesh_folder``) instead of growing without
#: end; a new scene costs ~20 ms
SHAPE_BUDGET = 256


def rotate_points(points: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``points`` (..., 3) rotated by ``rot`` (3 × 3), by elementwise products and sums: BLAS's
    kernels (chosen by the CPU) could round matrix products differently in the last bit."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 0] * r[0] + p[..., 1] * r[1] + p[..., 2] * r[2] for r in rot], axis=-1)


def _squared_norm(v) -> float:
    return float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@dataclass(frozen=True)
class EpisodeSettings:
    """Simulation settings and the timing of one grasp episode (SI units)."""

    time_step: float = 1.0 / 120.0
    solver_iterations: int = 50
    solver_residual: float = 1e-7  # the solver stops iterating once its residual is below this
    start_height: float = 0.22  # fingertips above the table: the highest start of the approach
    #: the approach starts at rest this far above where the slow descent begins (the pre-grasp
    #: pose; None: at ``start_height``); the fast approach above it is free space, whose
    #: simulation decides nothing
    start_above_descent: float | None = 0.03
    approach_speed: float = 0.3
    approach_margin: float = 0.02  # the slow descent starts this far above the observed top
    descend_speed: float = 0.1
    guard_force: float = 10.0  # N pressing down, averaged over guard_window, stops the descent
    guard_window: float = 0.025  # s (a force sensor's low-pass; makes the guard dt-independent)
    grip_force: float = 35.0  # N per finger (the Franka Hand: 70 N continuous in all)
    close_time: float = 0.5  # at most; the fingers travel ≤ 4 cm at 0.2 m/s
    still_speed: float = 0.005  # m/s: the close ends once the fingers are slower than this...
    still_steps: int = 3  # ...for this many steps
    lift_height: float = 0.10  # the paper lifts by 10 cm
    lift_time: float = 0.3  # peak 0.52 m/s, 5.5 m/s² (a Panda: 1.7 m/s, 13 m/s²)
    hold_time: float = 2.0
    #: the static hold runs at this coarser step (None: ``time_step``): on 100 random grasps the
    #: outcomes were identical to holding at 120 Hz (``bench_grasp.py --fidelity``)
    hold_time_step: float | None = 1.0 / 60.0
    #: solver iterations during the hold (None: ``solver_iterations``)
    hold_solver_iterations: int | None = None
    #: while no contact is possible (the gripper's bounding box above the object's and the
    #: table's by more than ``free_space_clearance`` plus a step's travel), the hand follows its
    #: controlled path kinematically instead of being simulated (see ``_guarded_move``). Off:
    #: it saves ~2 ms per rollout but changed 3 of 240 outcomes against the reference, mostly
    #: optimistic ones (``bench_grasp.py --fidelity``)
    kinematic_free_space: bool = False
    free_space_clearance: float = 0.01
    #: end the lift or the hold early once failure is certain (``GraspScene._failure_certain``:
    #: the gripper out of the object's reach and the object unable to rise to success_height),
    #: checked every ``decide_every`` steps; a grasp that can still succeed is simulated to the end
    stop_when_decided: bool = True
    #: the untouched object sleeps through the close too (a finger touching it wakes it)
    sleep_until_touched: bool = True
    decide_every: int = 6
    decide_margin: float = 0.02  # m added to every reach bound (penetration recovery's energy)
    success_height: float = 0.08  # lowest point of the object at the end, above the table

    def steps(self, seconds: float) -> int:
        return max(1, round(seconds / self.time_step))


@dataclass(frozen=True)
class Grasp:
    """A top-down grasp: fingertip position and the fingers' closing direction (yaw, rad).

    ``height`` is the fingertips' height above the table; the gripper is symmetric, so ``yaw``
    and ``yaw + π`` are the same grasp.
    """

    x: float
    y: float
    height: float
    yaw: float


@dataclass(frozen=True)
class GraspOutcome:
    """Result of one episode."""

    success: bool
    object_bottom: float  # lowest point of the object at the end, m above the table
    on_table: bool  # the object touches the table at the end
    held: bool  # the object touches the gripper at the end
    guarded_stop: bool  # the descent stopped on contact before the grasp height
    grasp_height: float  # fingertip height where the fingers closed
    opening: float  # distance between the finger pads at the end of the close, m
    steps: int  # physics steps simulated


class GraspScene:
    """A PyBullet DIRECT client with the table, a gripper and (at most) one object."""

    def __init__(
        self,
        camera: DepthCamera | None = None,
        *,
        settings: EpisodeSettings | None = None,
        robot: str = "hand",
        mesh_folder: str | None = None,
    ):
        """``mesh_folder``: where the objects' OBJ files are written (default: the scene's own
        temporary folder). PyBullet keeps what it read from a visual mesh file for the life of
        the process, keyed by the file's path, so scenes that replace one another should share
        one folder: an object placed again in a later scene then reads the same path."""
        if robot not in ROBOTS:
            raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, got {robot!r}")
        self.camera = camera or DepthCamera()
        self.settings = settings or EpisodeSettings()
        self._client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.mkdtemp(prefix="pac-certify-grasp-")
        self._mesh_folder = mesh_folder or self._tmp
        self._shapes: dict[str, tuple[int, int]] = {}
        self._object: int | None = None
        self._geometry: ObjectGeometry | None = None
        #: CPU seconds spent in each phase of ``execute`` and physics steps simulated there (for
        #: benchmarks)
        self.phase_seconds: dict[str, float] = {}
        self.phase_steps: dict[str, int] = {}
        c = self._kw
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.settings.time_step,
            numSolverIterations=self.settings.solver_iterations,
            solverResidualThreshold=self.settings.solver_residual,
            deterministicOverlappingPairs=1,
            enableConeFriction=1,
            **c,
        )
        pb.setGravity(0.0, 0.0, -GRAVITY, **c)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, **c)
        visual = pb.createVisualShape(  # what the camera sees: a 90 × 90 cm table top at z = 0
            pb.GEOM_BOX,
            halfExtents=TABLE_HALF_EXTENTS,
            visualFramePosition=[TABLE_HALF_EXTENTS[0], 0.0, -TABLE_HALF_EXTENTS[2]],
            rgbaColor=[0.6, 0.5, 0.4, 1.0],
            **c,
        )
        self.table = pb.createMultiBody(0.0, plane, visual, [0.0, 0.0, 0.0], **c)
        pb.changeDynamics(self.table, -1, lateralFriction=TABLE_FRICTION, **c)
        self.robot = ROBOTS[robot](self._client, self._tmp)

    # ------------------------------------------------------------------ plumbing

    @property
    def _kw(self) -> dict[str, int]:
        return {"physicsClientId": self._client}

    @property
    def client(self) -> int:
        return self._client

    def close(self) -> None:
        """Disconnect the client and delete the temporary files; safe to call twice."""
        if self._client is not None:
            if hasattr(self.robot, "close_twin"):
                with contextlib.suppress(pb.error):
                    self.robot.close_twin()
            with contextlib.suppress(pb.error):
                pb.disconnect(physicsClientId=self._client)
            self._client = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __del__(self) -> None:  # best effort; GraspTask.close() is the documented way
        with contextlib.suppress(Exception):
            self.close()

    # ------------------------------------------------------------------ the object

    def has_room(self, key: str) -> bool:
        """Whether the scene can place object ``key`` within ``SHAPE_BUDGET`` objects' shapes."""
        return key in self._shapes or len(self._shapes) < SHAPE_BUDGET

    @property
    def n_shapes(self) -> int:
        """Objects whose shapes this scene has built (and holds until it is closed)."""
        return len(self._shapes)

    def _write_obj(self, lines: list[str]) -> str:
        """Write an OBJ file into the mesh folder, named by its content; return its path."""
        text = "\n".join(lines) + "\n"
        path = f"{self._mesh_folder}/{hashlib.sha256(text.encode()).hexdigest()[:32]}.obj"
        if not os.path.exists(path):  # named by content: an existing file holds this text
            with open(path, "w", encoding="ascii") as fh:
                fh.write(text)
        return path

    def _shape_ids(self, key: str, geometry: ObjectGeometry) -> tuple[int, int]:
        """Collision + visual shape ids of an object, built once per scene."""
        if key in self._shapes:
            return self._shapes[key]
        c = self._kw
        lines, offset = [], 1
        for k, points in enumerate(geometry.convex_parts):
            lines.append(f"o part{k}")
            # PyBullet takes the convex hull of each OBJ object, but only of the vertices its
            # faces use: write the hull's triangles (qhull, via scipy)
            hull = ConvexHull(points)
            lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
            lines += [f"f {a + offset} {b + offset} {d + offset}" for a, b, d in hull.simplices]
            offset += len(points)
        col = pb.createCollisionShape(pb.GEOM_MESH, fileName=self._write_obj(lines), **c)
        # the visual mesh from a file too: built from a vertex list, PyBullet never frees it,
        # not even with its client (measured: ~1 MB a mug); the depth images are bitwise equal
        faces = geometry.faces + 1
        lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in geometry.vertices.tolist()]
        lines += [f"f {a} {b} {d}" for a, b, d in faces.tolist()]
        vis = pb.createVisualShape(
            pb.GEOM_MESH, fileName=self._write_obj(lines), rgbaColor=[0.85, 0.85, 0.9, 1.0], **c
        )
        if col < 0 or vis < 0:
            raise RuntimeError(f"PyBullet could not build the shapes of {geometry.name}")
        self._shapes[key] = (col, vis)
        return col, vis

    def place_object(self, key: str, geometry: ObjectGeometry, x: float, y: float, yaw: float):
        """Park the gripper, remove the previous object and stand ``geometry`` at (x, y, yaw).

        The object starts asleep: at rest on the table, it is simulated from the first contact.
        """
        c = self._kw
        self.remove_object()
        self.robot.park()
        col, vis = self._shape_ids(key, geometry)
        self._object = pb.createMultiBody(
            baseMass=geometry.mass,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=[x, y, 0.0],
            baseOrientation=pb.getQuaternionFromEuler([0.0, 0.0, yaw]),
            baseInertialFramePosition=list(geometry.center_of_mass),
            **c,
        )
        pb.changeDynamics(
            self._object,
            -1,
            lateralFriction=geometry.friction,
            spinningFriction=1.0,  # the finger's torsion radius is the product (see robot)
            localInertiaDiagonal=list(geometry.inertia_diagonal),
            activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING,
            **c,
        )
        pb.changeDynamics(self._object, -1, activationState=pb.ACTIVATION_STATE_SLEEP, **c)
        self._geometry = geometry
        self._hull_points = np.vstack(geometry.convex_parts)
        #: the farthest a point of the object is from its centre of mass
        self._reach = float(
            np.linalg.norm(self._hull_points - np.asarray(geometry.center_of_mass), axis=1).max()
        )
        return self._object

    def remove_object(self) -> None:
        if self._object is not None:
            pb.removeBody(self._object, **self._kw)
            self._object = None
            self._geometry = None

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(origin of the object's frame, 3×3 rotation) in the world."""
        c = self._kw
        com, orn = pb.getBasePositionAndOrientation(self._object, **c)
        rot = np.asarray(pb.getMatrixFromQuaternion(orn), dtype=np.float64).reshape(3, 3)
        origin = np.asarray(com) - rotate_points(np.asarray(self._geometry.center_of_mass), rot)
        return origin, rot

    def object_bottom(self) -> float:
        """Lowest point of the object's collision geometry, m above the table."""
        origin, rot = self.object_pose()
        return float((rotate_points(self._hull_points, rot)[..., 2] + origin[2]).min())

    # ------------------------------------------------------------------ sensing and acting

    def render_depth(self) -> np.ndarray:
        """Metric depth image of the table and the object (the gripper is invisible)."""
        return self.camera.render(pb, self._client)

    def _touching(self, other: int) -> bool:
        return len(pb.getContactPoints(self.robot.body, other, **self._kw)) > 0

    def _pressing_down(self) -> float:
        """Total normal force (N) with which the gripper presses down on the object or table.

        Contacts whose normal (from the other body towards the gripper) points up count: a
        finger resting on a rim or on the table; a finger's side contacts do not.
        """
        force = 0.0
        for other in (self._object, self.table):
            for cp in pb.getContactPoints(self.robot.body, other, **self._kw):
                if cp[7][2] > 0.5:
                    force += cp[9]
        return force

    def _guarded_move(self, x, y, yaw, z_from: float, z_to: float, speed: float) -> tuple:
        """Straight down from ``z_from`` to ``z_to`` at ``speed``; stop on contact.

        The stop condition is the pressing-down force averaged over ``guard_window`` seconds: a
        blocked gripper pushes with the controller's force for the whole window, while the
        impulse of a finger brushing over a rim (m·v, the same at any time step) is spread over
        it instead of being read as m·v/dt.

        While ``kinematic_free_space`` and no contact is possible yet (``_free_steps``), the hand
        follows the same path without being simulated: it is put where the path has brought it,
        moving at its speed, and simulated from there.

        Returns (fingertip height where the move ended, stopped on contact, steps simulated).
        """
        if z_to >= z_from:
            return z_from, False, 0
        s, c = self.settings, self._kw
        n = max(1, math.ceil((z_from - z_to) / (speed * s.time_step) - 1e-9))
        window = [0.0] * s.steps(s.guard_window)
        first = 0
        if s.kinematic_free_space:
            first = self._free_steps(z_from, z_to, n)
            if first:
                z = z_from + first / n * (z_to - z_from)
                self.robot.place(x, y, z, yaw, -(z_from - z_to) / (n * s.time_step))
        for i in range(first, n):
            z = z_from + (i + 1) / n * (z_to - z_from)
            self.robot.move_to(x, y, z, yaw)
            pb.stepSimulation(**c)
            window[i % len(window)] = self._pressing_down()
            if math.fsum(window) > s.guard_force * len(window):
                here = self.robot.tip_height()
                self.robot.move_to(x, y, here, yaw)  # stop where it is
                return here, True, i + 1 - first
        return z_to, False, n - first

    def _free_steps(self, z_from: float, z_to: float, n: int) -> int:
        """How many of the ``n`` steps of a move from ``z_from`` to ``z_to`` begin and end with
        the gripper's bounding box more than ``free_space_clearance`` above the object's and the
        table's (bounding boxes as Bullet's broadphase sees them, collision margins included):
        no contact can occur in them, so following the path kinematically is the same motion."""
        below_tip = self.robot.tip_height() - self._gripper_bottom()  # lowest point under tips
        top = max(pb.getAABB(self._object, -1, **self._kw)[1][2], 0.0)
        floor = top + self.settings.free_space_clearance + below_tip
        travel = (z_from - z_to) / n
        # step i (0-based) moves the tips from z_from - i·travel to z_from - (i + 1)·travel
        return max(0, min(n, math.floor((z_from - floor) / travel - 1e-9)))

    def _gripper_bottom(self) -> float:
        """Lowest point of the gripper's bounding boxes (collision margins included), m."""
        c = self._kw
        body = self.robot.body
        return min(
            pb.getAABB(body, link, **c)[0][2] for link in range(-1, pb.getNumJoints(body, **c))
        )

    def _failure_certain(self) -> bool:
        """True when, with the gripper only rising or still from now on, the episode must fail.

        By energy (gravity is the only force that can act on the object while the gripper does
        not touch it; contacts with the table only take energy away), the object's centre of mass
        can rise at most E_kin / (m g) above its height h; every point of the object stays within
        ``_reach`` r of it. So if h + E_kin / (m g) + margin < ``success_height`` the object can
        never end with its lowest point there (the centre of mass lies above the lowest point),
        and if the gripper's lowest point is above h + E_kin / (m g) + margin + r the gripper can
        never touch it again to change that. ``decide_margin`` covers the energy Bullet's
        penetration recovery may add.
        """
        c, s, g = self._kw, self.settings, self._geometry
        com, _ = pb.getBasePositionAndOrientation(self._object, **c)
        v, w = pb.getBaseVelocity(self._object, **c)
        kinetic = 0.5 * g.mass * _squared_norm(v) + 0.5 * max(g.inertia_diagonal) * _squared_norm(w)
        ceiling = com[2] + kinetic / (g.mass * GRAVITY) + s.decide_margin
        return ceiling < s.success_height and self._gripper_bottom() > ceiling + self._reach

    def execute(self, grasp: Grasp, observed_top: float) -> GraspOutcome:
        """Run the episode for ``grasp``; ``observed_top`` is the object's top as the camera saw
        it (m above the table), where the slow descent begins."""
        if self._object is None:
            raise RuntimeError("place_object() first")
        s, c, robot = self.settings, self._kw, self.robot
        clock = [time.process_time(), 0]
        timing, counts = self.phase_seconds, self.phase_steps

        def lap(phase: str, steps: int) -> None:
            now = time.process_time()
            timing[phase] = timing.get(phase, 0.0) + now - clock[0]
            counts[phase] = counts.get(phase, 0) + steps - clock[1]
            clock[0], clock[1] = now, steps

        x, y, yaw = float(grasp.x), float(grasp.y), float(grasp.yaw)
        goal = float(np.clip(grasp.height, 0.0, s.start_height))
        slow_from = float(np.clip(observed_top + s.approach_margin, goal, s.start_height))
        starts = [s.start_height]
        if s.start_above_descent is not None:
            starts.insert(0, min(s.start_height, slow_from + s.start_above_descent))
        for start in starts:  # the pre-grasp pose; if the camera missed something it touches
            robot.start(x, y, start, yaw)
            pb.performCollisionDetection(**c)
            if not (self._touching(self._object) or self._touching(self.table)):
                break
        else:
            raise RuntimeError(
                f"the gripper's start pose {start:.3f} m above the table touches the scene"
            )
        z, stopped, steps = self._guarded_move(x, y, yaw, start, slow_from, s.approach_speed)
        if not stopped:
            z, stopped, n = self._guarded_move(x, y, yaw, slow_from, goal, s.descend_speed)
            steps += n
        grasp_height = z
        lap("approach", steps)
        # the object is awake if the gripper touched it; from now on it must never sleep (a
        # sleeping body would hide a slow slip)
        if not s.sleep_until_touched:
            pb.changeDynamics(
                self._object, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING, **c
            )
        robot.squeeze(s.grip_force)
        still = 0
        for _ in range(s.steps(s.close_time)):
            pb.stepSimulation(**c)
            steps += 1
            still = still + 1 if robot.finger_speed() < s.still_speed else 0
            if still >= s.still_steps:
                break
        opening = robot.finger_opening()
        if s.sleep_until_touched:
            pb.changeDynamics(
                self._object, -1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING, **c
            )
        lap("close", steps)
        n = s.steps(s.lift_time)
        decided = False
        for i in range(n):
            rise = 0.5 - 0.5 * math.cos(math.pi * (i + 1) / n)
            robot.move_to(x, y, z + s.lift_height * rise, yaw)
            pb.stepSimulation(**c)
            steps += 1
            if s.stop_when_decided and (i + 1) % s.decide_every == 0 and self._failure_certain():
                decided = True
                break
        lap("lift", steps)
        hold_step = s.hold_time_step or s.time_step
        hold_iterations = s.hold_solver_iterations or s.solver_iterations
        pb.setPhysicsEngineParameter(
            fixedTimeStep=hold_step, numSolverIterations=hold_iterations, **c
        )
        nh = 0 if decided else max(1, round(s.hold_time / hold_step))
        for i in range(nh):
            pb.stepSimulation(**c)
            steps += 1
            if s.stop_when_decided and (i + 1) % s.decide_every == 0 and self._failure_certain():
                break
        pb.setPhysicsEngineParameter(
            fixedTimeStep=s.time_step, numSolverIterations=s.solver_iterations, **c
        )
        pb.performCollisionDetection(**c)
        bottom = self.object_bottom()
        on_table = len(pb.getContactPoints(self.table, self._object, **c)) > 0
        lap("hold", steps)
        return GraspOutcome(
            success=bool(bottom >= s.success_height and not on_table),
            object_bottom=bottom,
            on_table=on_table,
            held=self._touching(self._object),
            guarded_stop=stopped,
            grasp_height=grasp_height,
            opening=opening,
            steps=steps,
        )
