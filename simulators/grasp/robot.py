"""The gripper in PyBullet: the Franka Hand on a Cartesian controller, or the whole Panda arm.

Both robots offer the same small interface to ``scene.GraspScene``: ``start`` puts the open
gripper at rest at a pose in free space (the scene checks it touches nothing), ``move_to`` sets
the controller's target for the next physics step, ``close`` / ``open`` drive the fingers, and
``tip_height`` / ``finger_speed`` read the state. Poses are (x, y, fingertip height, yaw), yaw
being the direction in which the fingers close (the gripper is symmetric: yaw and yaw + π are the
same grasp).

- ``FloatingHand`` (the default) is the Franka Hand of ``franka_panda/panda.urdf`` (the same
  meshes, masses, finger joints and contact parameters) whose base is held by a fixed constraint
  to a moving target with a bounded force: an ideal Cartesian-impedance controller of the arm's
  flange. Top-down grasps in the paper's workspace never bring the arm's links near the object,
  so the arm only adds cost: its 9-DOF contacts make a held step ~2× dearer and every waypoint
  needs inverse kinematics.
- ``PandaArm`` is the whole arm, joint-position controlled along Cartesian straight lines by
  inverse kinematics solved in a kinematic twin (a second client, so solving never moves the
  simulated arm). ``benchmarks/bench_grasp.py --fidelity`` measures how often the two agree.

The two fingers are coupled by a gear constraint (the hand's single motor drives both through a
rack), close at the URDF's 0.2 m/s and then press with ``grip_force`` newtons each, and carry a
torsional ("soft finger") friction: Bullet multiplies the two bodies' spinning-friction
coefficients, so with the object's set to 1 the torque a finger contact resists is
``FINGER_TORSION_RADIUS`` × its normal force (a rubber pad's contact patch of a few mm).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pybullet_data

from .._pybullet import import_pybullet

pb = import_pybullet()

__all__ = ["FINGER_OPEN", "ROBOTS", "FloatingHand", "PandaArm"]

FINGER_OPEN = 0.04  # m per finger: the hand opens 8 cm
FINGER_SPEED = 0.2  # m/s, the URDF's finger velocity limit (PyBullet does not apply it itself)
FINGER_FRICTION = 1.0
FINGER_TORSION_RADIUS = 0.004  # m: torque limit of a finger contact per newton of normal force
#: the fingertips are this far below the hand's frame (URDF: finger joints 58.4 mm below the
#: hand, finger mesh 53.8 mm long)
TIP_BELOW_HAND = 0.0584 + 0.053849
_PANDA_DIR = Path(pybullet_data.getDataPath()) / "franka_panda"

# The Franka Hand of pybullet_data's panda.urdf as a robot of its own: the same meshes, finger
# joints and contact parameters; the hand's inertia is a 0.81 kg box of its size (the arm's URDF
# gives 0.1 kg m², which only matters when the hand is free) and its frame is its centre of mass.
_HAND_URDF = """<?xml version="1.0"?>
<robot name="franka_hand">
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.81"/>
      <inertia ixx="0.0033" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0030"/></inertial>
    <visual><geometry><mesh filename="{dir}/meshes/visual/hand.obj"/></geometry></visual>
    <collision><geometry><mesh filename="{dir}/meshes/collision/hand.obj"/></geometry></collision>
  </link>
{fingers}
</robot>
"""
_FINGER = """  <link name="panda_{side}finger">
    <contact><friction_anchor/><stiffness value="30000.0"/><damping value="1000.0"/>
      <spinning_friction value="0.1"/><lateral_friction value="1.0"/></contact>
    <inertial><origin xyz="0 {sign}0.01 0.02"/><mass value="0.1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><origin rpy="0 0 {rot}"/>
      <geometry><mesh filename="{dir}/meshes/visual/finger.obj"/></geometry></visual>
    <collision><origin rpy="0 0 {rot}"/>
      <geometry><mesh filename="{dir}/meshes/collision/finger.obj"/></geometry></collision>
  </link>
  <joint name="panda_finger_joint{n}" type="prismatic">
    <parent link="panda_hand"/><child link="panda_{side}finger"/>
    <origin rpy="0 0 0" xyz="0 0 0.0584"/><axis xyz="0 {sign}1 0"/>
    <limit effort="20" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>"""


def hand_urdf() -> str:
    """The Franka Hand URDF text, its meshes referenced in the installed ``pybullet_data``."""
    fingers = "\n".join(
        _FINGER.format(side=side, sign=sign, rot=rot, n=n, dir=_PANDA_DIR.as_posix())
        for side, sign, rot, n in (("left", "", "0", 1), ("right", "-", "3.14159265359", 2))
    )
    return _HAND_URDF.format(dir=_PANDA_DIR.as_posix(), fingers=fingers)


def _down(yaw: float) -> tuple[float, ...]:
    """Orientation of a hand pointing down whose fingers close along ``yaw``."""
    return pb.getQuaternionFromEuler([math.pi, 0.0, yaw - math.pi / 2.0])


def _invisible(body: int, client: int) -> None:
    """Alpha 0 on every link: TinyRenderer then skips them (the camera sees the scene alone)."""
    for link in range(-1, pb.getNumJoints(body, physicsClientId=client)):
        pb.changeVisualShape(body, link, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=client)


class _Gripper:
    """What both robots share: the coupled fingers and their contact parameters."""

    body: int
    fingers: tuple[int, int]
    client: int

    def _setup_fingers(self) -> None:
        c = {"physicsClientId": self.client}
        for j in self.fingers:
            pb.changeDynamics(
                self.body,
                j,
                lateralFriction=FINGER_FRICTION,
                spinningFriction=FINGER_TORSION_RADIUS,
                **c,
            )
        self._gear: int | None = None

    def _couple_fingers(self) -> None:
        """(Re)create the gear constraint: a fresh one per episode carries no warm-start state."""
        c = {"physicsClientId": self.client}
        if self._gear is not None:
            pb.removeConstraint(self._gear, **c)
        a, b = self.fingers
        self._gear = pb.createConstraint(
            self.body, a, self.body, b, pb.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0], **c
        )
        pb.changeConstraint(self._gear, gearRatio=-1, erp=0.1, maxForce=50, **c)

    def _reset_fingers(self, opening: float = FINGER_OPEN) -> None:
        for j in self.fingers:
            pb.resetJointState(
                self.body, j, opening, targetVelocity=0.0, physicsClientId=self.client
            )
        self.drive_fingers(opening, 100.0)

    def drive_fingers(self, target: float, force: float) -> None:
        """Position-control both fingers to ``target`` (m each) with at most ``force`` N each."""
        for j in self.fingers:
            pb.setJointMotorControl2(
                self.body,
                j,
                pb.POSITION_CONTROL,
                targetPosition=target,
                force=force,
                maxVelocity=FINGER_SPEED,
                physicsClientId=self.client,
            )

    def squeeze(self, force: float) -> None:
        """Close both fingers at the URDF's 0.2 m/s pressing with ``force`` N each once blocked
        (velocity control saturated at ``force``: the Franka Hand's force-controlled grasp;
        position control would push only in proportion to the remaining distance, measured
        4-12 N at a 35 N limit)."""
        for j in self.fingers:
            pb.setJointMotorControl2(
                self.body,
                j,
                pb.VELOCITY_CONTROL,
                targetVelocity=-FINGER_SPEED,
                force=force,
                physicsClientId=self.client,
            )

    def finger_speed(self) -> float:
        """The faster finger's joint speed, m/s."""
        states = pb.getJointStates(self.body, self.fingers, physicsClientId=self.client)
        return max(abs(s[1]) for s in states)

    def finger_opening(self) -> float:
        """Distance between the finger pads, m (0: closed on nothing)."""
        states = pb.getJointStates(self.body, self.fingers, physicsClientId=self.client)
        return float(states[0][0] + states[1][0])


class FloatingHand(_Gripper):
    """The Franka Hand held by a force-limited pose constraint (an ideal Cartesian controller)."""

    name = "hand"
    #: the controller's force limit, N (and N·m for the orientation): lifts the hand (1.0 kg)
    #: and a 0.5 kg mug with margin, and presses down no harder than a compliant arm would
    MAX_FORCE = 60.0

    def __init__(self, client: int, folder: str | os.PathLike):
        self.client = client
        c = {"physicsClientId": client}
        path = Path(folder) / "franka_hand.urdf"
        path.write_text(hand_urdf(), encoding="ascii")
        self.body = pb.loadURDF(str(path), [0.0, 0.0, 1.0], _down(0.0), **c)
        names = [pb.getJointInfo(self.body, j, **c)[1].decode() for j in range(2)]
        self.fingers = (names.index("panda_finger_joint1"), names.index("panda_finger_joint2"))
        _invisible(self.body, client)
        self._setup_fingers()
        self._hold: int | None = None
        self.park()

    def park(self) -> None:
        """Out of the way (1 m above the robot base), fingers open, at rest."""
        self.start(0.0, 0.0, 1.0, 0.0)

    def start(self, x: float, y: float, tip: float, yaw: float) -> None:
        c = {"physicsClientId": self.client}
        position = [x, y, tip + TIP_BELOW_HAND]
        pb.resetBasePositionAndOrientation(self.body, position, _down(yaw), **c)
        pb.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], **c)
        self._reset_fingers()
        if self._hold is not None:
            pb.removeConstraint(self._hold, **c)
        self._hold = pb.createConstraint(
            self.body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], position,
            childFrameOrientation=_down(yaw), **c,
        )  # fmt: skip
        pb.changeConstraint(self._hold, maxForce=self.MAX_FORCE, **c)
        self._couple_fingers()

    def place(self, x: float, y: float, tip: float, yaw: float, vz: float) -> None:
        """Put the hand where its controller has brought it, moving down at ``vz`` m/s (the
        fingers open and at rest, the controller's target there): free-space motion skipped."""
        c = {"physicsClientId": self.client}
        pb.resetBasePositionAndOrientation(self.body, [x, y, tip + TIP_BELOW_HAND], _down(yaw), **c)
        pb.resetBaseVelocity(self.body, [0.0, 0.0, vz], [0.0, 0.0, 0.0], **c)
        self.move_to(x, y, tip, yaw)

    def move_to(self, x: float, y: float, tip: float, yaw: float) -> None:
        pb.changeConstraint(
            self._hold,
            jointChildPivot=[x, y, tip + TIP_BELOW_HAND],
            jointChildFrameOrientation=_down(yaw),
            maxForce=self.MAX_FORCE,
            physicsClientId=self.client,
        )

    def tip_height(self) -> float:
        z = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0][2]
        return float(z - TIP_BELOW_HAND)


class PandaArm(_Gripper):
    """The whole Panda, joint-position controlled; inverse kinematics in a kinematic twin."""

    name = "arm"
    ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
    FINGER_JOINTS = (9, 10)
    HAND_LINK = 8  # panda_hand: the same frame as FloatingHand's base
    ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    #: the arm is reset to this pose before every episode (and it seeds the IK): the hand is then
    #: ~40 cm above the table, outside the camera's view of the workspace
    PARK_POSE = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)

    def __init__(self, client: int, folder: str | os.PathLike):
        del folder
        self.client = client
        urdf = str(_PANDA_DIR / "panda.urdf")
        self.body = pb.loadURDF(urdf, [0, 0, 0], useFixedBase=True, physicsClientId=client)
        self.fingers = self.FINGER_JOINTS
        _invisible(self.body, client)
        self._setup_fingers()
        self._twin_client = pb.connect(pb.DIRECT)
        self._twin = pb.loadURDF(
            urdf, [0, 0, 0], useFixedBase=True, physicsClientId=self._twin_client
        )
        info = [pb.getJointInfo(self.body, j, physicsClientId=client) for j in self.ARM_JOINTS]
        self._lower = [i[8] for i in info]
        self._upper = [i[9] for i in info]
        self._seed = np.asarray(self.PARK_POSE, dtype=np.float64)
        self.park()

    def close_twin(self) -> None:
        pb.disconnect(physicsClientId=self._twin_client)

    def _ik(self, x: float, y: float, tip: float, yaw: float) -> np.ndarray:
        """Joint angles putting the fingertips at (x, y, tip), pointing down, closing along yaw.

        Of the two hand yaws giving that closing line, the one in [-π/2, π/2) (away from joint
        7's limits). Solved in the twin from the previous solution (deterministic: the twin is
        reset to the seed first) and refined until the hand is within 0.05 mm of its target.
        """
        c = {"physicsClientId": self._twin_client}
        target = [x, y, tip + TIP_BELOW_HAND]
        orientation = _down((yaw + math.pi / 2.0) % math.pi - math.pi / 2.0)
        seed = self._seed
        for _ in range(4):
            for j, q in zip(self.ARM_JOINTS, seed, strict=True):
                pb.resetJointState(self._twin, j, float(q), **c)
            q = pb.calculateInverseKinematics(
                self._twin, self.HAND_LINK, target, orientation,
                lowerLimits=self._lower, upperLimits=self._upper,
                jointRanges=[u - lo for lo, u in zip(self._lower, self._upper, strict=True)],
                restPoses=list(self.PARK_POSE), maxNumIterations=200, residualThreshold=1e-8, **c,
            )  # fmt: skip
            seed = np.asarray(q[:7], dtype=np.float64)
            for j, qj in zip(self.ARM_JOINTS, seed, strict=True):
                pb.resetJointState(self._twin, j, float(qj), **c)
            reached = pb.getLinkState(self._twin, self.HAND_LINK, computeForwardKinematics=1, **c)[
                4
            ]
            if math.dist(reached, target) < 5e-5:
                break
        return seed

    def _set_joints(self, q: np.ndarray) -> None:
        c = {"physicsClientId": self.client}
        for j, qj in zip(self.ARM_JOINTS, q, strict=True):
            pb.resetJointState(self.body, j, float(qj), targetVelocity=0.0, **c)
        self._command(q)

    def _command(self, q: np.ndarray) -> None:
        pb.setJointMotorControlArray(
            self.body, list(self.ARM_JOINTS), pb.POSITION_CONTROL,
            targetPositions=q.tolist(), targetVelocities=[0.0] * 7, forces=self.ARM_FORCES,
            physicsClientId=self.client,
        )  # fmt: skip

    def park(self) -> None:
        self._seed = np.asarray(self.PARK_POSE, dtype=np.float64)
        self._set_joints(self._seed)
        self._reset_fingers()
        self._couple_fingers()

    def start(self, x: float, y: float, tip: float, yaw: float) -> None:
        self._seed = np.asarray(self.PARK_POSE, dtype=np.float64)
        q = self._ik(x, y, tip, yaw)
        self._seed = q
        self._set_joints(q)
        self._reset_fingers()
        self._couple_fingers()

    def place(self, x: float, y: float, tip: float, yaw: float, vz: float) -> None:
        """The arm at rest at that pose (its joint velocities are not set: ``vz`` is ignored)."""
        del vz
        q = self._ik(x, y, tip, yaw)
        self._seed = q
        self._set_joints(q)

    def move_to(self, x: float, y: float, tip: float, yaw: float) -> None:
        q = self._ik(x, y, tip, yaw)
        self._seed = q
        self._command(q)

    def tip_height(self) -> float:
        state = pb.getLinkState(
            self.body, self.HAND_LINK, computeForwardKinematics=1, physicsClientId=self.client
        )
        return float(state[4][2] - TIP_BELOW_HAND)


ROBOTS = {"hand": FloatingHand, "arm": PandaArm}
