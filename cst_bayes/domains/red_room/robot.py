"""The uBot-like mobile manipulator: differential drive and an end-point controlled arm.

Robot (base) frame: origin at the robot centre at wheel-axle height, x forwards, y to the left,
z up. The arm has shoulder yaw, shoulder pitch and a prismatic extension, so the hand position
relative to the shoulder is spherical coordinates (yaw, pitch, length): inverse kinematics is
closed form. Hand targets are given in the base frame; the joints are force-limited position
servos, so the hand stalls against anything stiffer than its motors.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.room import ROOM_GROUP

__all__ = ["Robot", "URDF", "WHEEL_RADIUS", "HALF_TRACK", "AXLE_HEIGHT", "SHOULDER",
           "RETRACTED", "EXTENDED", "CAMERA", "TORSO_HEIGHT"]

URDF = "ubot.urdf"
WHEEL_RADIUS = 0.08
"""Wheel radius (m)."""
HALF_TRACK = 0.17
"""Half the distance between the wheels (m)."""
AXLE_HEIGHT = 0.08
"""Height of the base frame above the floor (m)."""
SHOULDER = np.array([0.12, 0.0, 0.52])
"""Shoulder position in the base frame (m)."""
UPPER_ARM = 0.08
"""Distance from the shoulder to the hand at zero extension (m)."""
EXTENSION_MAX = 0.40
"""Travel of the prismatic extension (m)."""
RETRACTED = np.array([0.20, 0.0, 0.60])
"""Hand position (base frame, m) with the arm retracted: raised in front of the chest, so
that extending it moves the hand forwards and slightly down."""
EXTENDED = np.array([0.40, 0.0, 0.54])
"""Hand position (base frame, m) with the arm extended: 62 cm above the floor, 40 cm ahead."""
CAMERA = np.array([0.05, 0.0, 0.66])
"""Stereo head position in the base frame (m); 74 cm above the floor."""
TORSO_HEIGHT = 0.41
"""Height of the torso centre above the floor (m)."""
ROBOT_GROUP = 2
WHEEL_FORCE = 25.0
ARM_FORCES = (20.0, 30.0, 20.0)


def _urdf_path() -> str:
    return str(resources.files("cst_bayes.domains.red_room").joinpath("data", URDF))


def ik(hand: np.ndarray) -> np.ndarray:
    """Joint targets (yaw, pitch, extension) that put the hand at ``hand`` (base frame, m).

    Targets outside the arm's workspace are projected onto it (the extension is clipped).
    """
    d = np.asarray(hand, dtype=float) - SHOULDER
    horiz = float(np.hypot(d[0], d[1]))
    yaw = float(np.arctan2(d[1], d[0]))
    pitch = float(np.arctan2(-d[2], horiz))
    ext = float(np.clip(np.linalg.norm(d) - UPPER_ARM, 0.0, EXTENSION_MAX))
    return np.array([np.clip(yaw, -1.2, 1.2), np.clip(pitch, -1.5, 1.5), ext])


def fk(q: np.ndarray) -> np.ndarray:
    """Hand position (base frame, m) for joint positions (yaw, pitch, extension)."""
    yaw, pitch, ext = q
    r = UPPER_ARM + ext
    return SHOULDER + r * np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw),
                                    -np.sin(pitch)])


class Robot:
    """The robot's body in a pybullet world.

    Args:
        bc: the pybullet client.
        pose: initial pose (x m, y m, heading rad) in the room frame.
    """

    def __init__(self, bc: Client, pose: tuple[float, float, float]) -> None:
        self.bc = bc
        x, y, th = pose
        self.body = bc.loadURDF(_urdf_path(), [x, y, AXLE_HEIGHT + 0.001],
                                bc.getQuaternionFromEuler([0, 0, th]))
        names = {bc.getJointInfo(self.body, j)[1].decode(): j
                 for j in range(bc.getNumJoints(self.body))}
        self.left, self.right = names["left_wheel_joint"], names["right_wheel_joint"]
        self.arm = (names["shoulder_yaw"], names["shoulder_pitch"], names["arm_extension"])
        self.hand = names["arm_extension"]
        for link in range(-1, bc.getNumJoints(self.body)):
            bc.setCollisionFilterGroupMask(self.body, link, ROBOT_GROUP, ROOM_GROUP)
        for j in names.values():
            bc.setJointMotorControl2(self.body, j, bc.VELOCITY_CONTROL, force=0)
        self.hand_target = RETRACTED.copy()
        self._brake: tuple[float, float] | None = None
        self.reset_arm(RETRACTED)
        self.drive(0.0, 0.0)

    # ----------------------------------------------------------------------------- base
    def drive(self, v: float, w: float) -> None:
        """Command forward speed ``v`` (m/s) and turn rate ``w`` (rad/s, left positive).

        A zero command engages the brakes: the wheel servos hold their current angles
        (velocity servos alone let the base creep under a push).
        """
        bc = self.bc
        if v == 0.0 and w == 0.0:
            if self._brake is None:
                self._brake = (bc.getJointState(self.body, self.left)[0],
                               bc.getJointState(self.body, self.right)[0])
                for j, q in zip((self.left, self.right), self._brake, strict=True):
                    bc.setJointMotorControl2(self.body, j, bc.POSITION_CONTROL,
                                             targetPosition=q, force=WHEEL_FORCE,
                                             positionGain=0.5, velocityGain=1.0)
            return
        self._brake = None
        bc.setJointMotorControl2(self.body, self.left, bc.VELOCITY_CONTROL,
                                 targetVelocity=(v - w * HALF_TRACK) / WHEEL_RADIUS,
                                 force=WHEEL_FORCE)
        bc.setJointMotorControl2(self.body, self.right, bc.VELOCITY_CONTROL,
                                 targetVelocity=(v + w * HALF_TRACK) / WHEEL_RADIUS,
                                 force=WHEEL_FORCE)

    def pose(self) -> tuple[float, float, float]:
        """(x m, y m, heading rad) of the base in the room frame."""
        pos, orn = self.bc.getBasePositionAndOrientation(self.body)
        yaw = self.bc.getEulerFromQuaternion(orn)[2]
        return float(pos[0]), float(pos[1]), float(yaw)

    def set_pose(self, pose: tuple[float, float, float]) -> None:
        """Teleport the base to ``pose`` (x m, y m, heading rad), at rest."""
        x, y, th = pose
        self.bc.resetBasePositionAndOrientation(
            self.body, [x, y, AXLE_HEIGHT + 0.001], self.bc.getQuaternionFromEuler([0, 0, th]))
        self.bc.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        self._brake = None
        self.drive(0.0, 0.0)

    def speed(self) -> float:
        """Planar speed of the base (m/s)."""
        lin, _ = self.bc.getBaseVelocity(self.body)
        return float(np.hypot(lin[0], lin[1]))

    # ----------------------------------------------------------------------------- arm
    def reset_arm(self, hand: np.ndarray = RETRACTED) -> None:
        """Put the arm instantly (teleport, at rest) in the pose with the hand at ``hand``."""
        for j, q in zip(self.arm, ik(hand), strict=True):
            self.bc.resetJointState(self.body, j, float(q), 0.0)
        self.set_hand_target(hand)

    def command_arm(self) -> None:
        """Send the joint targets for the current ``hand_target``."""
        bc = self.bc
        for j, q, f in zip(self.arm, ik(self.hand_target), ARM_FORCES, strict=True):
            bc.setJointMotorControl2(self.body, j, bc.POSITION_CONTROL, targetPosition=float(q),
                                     force=f, positionGain=0.3, velocityGain=1.0)

    def set_hand_target(self, target: np.ndarray) -> None:
        """Set the hand target (base frame, m), projected onto the workspace."""
        self.hand_target = fk(ik(np.asarray(target, dtype=float)))
        self.command_arm()

    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (yaw, pitch, extension)."""
        return np.array([self.bc.getJointState(self.body, j)[0] for j in self.arm])

    def hand_local(self) -> np.ndarray:
        """Measured hand position in the base frame (m), from the joint encoders."""
        return fk(self.joint_positions())

    def hand_world(self) -> np.ndarray:
        """Hand position in the room frame (m)."""
        state = self.bc.getLinkState(self.body, self.hand, computeForwardKinematics=True)
        return np.asarray(state[4], dtype=float)

    def touching(self, body: int, link: int | None = None) -> bool:
        """Touch sensor: whether the hand is in contact with ``body`` (optionally one link)."""
        kwargs = {} if link is None else {"linkIndexB": link}
        pts = self.bc.getContactPoints(bodyA=self.body, bodyB=body, linkIndexA=self.hand,
                                       **kwargs)
        return len(pts) > 0

    def to_base(self, world: np.ndarray) -> np.ndarray:
        """Convert a room-frame point (m) to the base frame (m)."""
        x, y, th = self.pose()
        d = np.asarray(world, dtype=float) - np.array([x, y, AXLE_HEIGHT])
        c, s = np.cos(th), np.sin(th)
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """Convert a base-frame point (m) to the room frame (m) (planar pose)."""
        x, y, th = self.pose()
        c, s = np.cos(th), np.sin(th)
        lx, ly, lz = local
        return np.array([x + c * lx - s * ly, y + s * lx + c * ly, AXLE_HEIGHT + lz])
