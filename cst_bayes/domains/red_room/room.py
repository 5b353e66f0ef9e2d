"""Geometry of the Red Room (Figure 14 of the paper) and its pybullet world.

The room is 355 cm x 245 cm. Room frame: origin at the inner south-west corner, x along the
355 cm side, y along the 245 cm side, z up; the floor is z = 0. Internally pybullet works in
metres; everything this package logs is in centimetres (distances) and radians (angles).

Layout (Figure 14 of the paper: button, handle and the door to the switch compartment on three
different walls, the start away from the walls): the *button* is on the north wall (x = 200 cm),
the *handle* on the south wall (x = 60 cm), the *door* in the east wall (y = 30-100 cm); behind
the door is a compartment (120 cm deep) whose far wall carries the *switch*. The nominal start
is near the south wall (x = 130, y = 75 cm), facing north; the demonstrations start from poses
spread +-40 cm in x and y and +-45 degrees in heading around it
(:func:`~cst_bayes.domains.red_room.sim.perturbed_start`), all at least 30 cm off the button's
normal (x = 200 cm): a start on the normal would skip the first align phase (skill A). After
each object the next one is abeam or behind the robot (the handle 145 degrees to the left of
the button's reach pose, the entrance 94 degrees to the left of the handle's): each align phase
starts with a quick turn in place and then drives toward the next object's normal (see
:mod:`.controllers`). The mechanisms are real joints of one fixed-base multibody whose
base is the (compound) set of walls:

* button: a plate on a prismatic joint pushed into the (north) wall (2 cm travel) against a
  spring (a force-limited position motor); it counts as pressed past 1.2 cm.
* handle: a bar sticking 15 cm out of the (south) wall on a vertical prismatic joint (10 cm
  travel) that springs back up; it counts as pulled past 5 cm.
* door: a panel filling the 70 cm doorway on a vertical prismatic joint, held shut by a motor.
  :class:`RoomLogic` drives it open (lifts it 95 cm) only when the handle is pulled *after* the
  button has been pressed (the button press is latched, the handle is edge-triggered).
* switch: like the button, on the compartment's far wall; pressing it ends the task. With the
  door shut the walls and the door block every path (and line of sight) to it.

The *entrance* is the doorway, marked by a point on its axis 35 cm inside the compartment (so
that the robot, having driven through, still has it ahead: its bearing never flips by pi);
with the door shut the robot sees the door in its place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.client import pybullet as p

__all__ = [
    "ROOM_X", "ROOM_Y", "WALL_T", "WALL_H", "DOOR_Y", "COMPARTMENT_X", "COMPARTMENT_Y",
    "START_POSE", "ObjectSpec", "OBJECT_SPECS", "OBJECTS", "TOUCHABLE", "WORLD_BOUNDS_CM",
    "RoomLogic", "build_room", "ROOM_GROUP",
]

ROOM_X = 3.55
"""Room length along x (m)."""
ROOM_Y = 2.45
"""Room width along y (m)."""
WALL_T = 0.05
"""Wall thickness (m)."""
WALL_H = 0.90
"""Wall height (m)."""
DOOR_Y = (0.30, 1.00)
"""The doorway's extent along y in the east wall (m): 70 cm wide."""
COMPARTMENT_X = (ROOM_X + WALL_T, 4.80)
"""The compartment's inner extent along x (m)."""
COMPARTMENT_Y = (0.05, 1.25)
"""The compartment's inner extent along y (m)."""
START_POSE = (1.30, 0.75, float(np.pi / 2))
"""Nominal start pose (x m, y m, heading rad): near the south wall, facing north (the button,
on the north wall at x = 2.00 m, ahead and to the right). With the start varied by +-40 cm in x
(:data:`~cst_bayes.domains.red_room.sim.DEFAULT_START_NOISE`) the robot never starts within
30 cm of the button's normal, where the first align phase would be skipped."""
ROOM_GROUP = 1
"""Collision group of the room and floor (rays use it as their mask)."""

BUTTON_TRAVEL, BUTTON_PRESSED = 0.02, 0.012
HANDLE_TRAVEL, HANDLE_PULLED = 0.10, 0.05
DOOR_LIFT, DOOR_OPEN_AT = 0.95, 0.85
SPRING_FORCE = 6.0
DOOR_SPEED = 0.25


@dataclass(frozen=True)
class ObjectSpec:
    """A salient object (the marker that the robot senses) and how the robot approaches it.

    Attributes:
        name: "button", "handle", "entrance" or "switch".
        marker: the marker's centre in the room frame (m).
        normal: unit vector (x, y) out of the object's wall, into the free space.
        reach: distance along the normal from the marker to the torso centre when the robot is
            "at" the object (arm's reach; for the entrance, just inside the compartment).
        pre: distance along the normal of the pre-approach point of the align phase.
        link: index of the object's link in the room multibody (-1: none).
    """

    name: str
    marker: tuple[float, float, float]
    normal: tuple[float, float]
    reach: float
    pre: float
    link: int

    @property
    def reach_xy(self) -> np.ndarray:
        """Torso position (m) when the robot is at the object."""
        return np.asarray(self.marker[:2]) + self.reach * np.asarray(self.normal)

    @property
    def pre_xy(self) -> np.ndarray:
        """The pre-approach point (m) on the object's normal."""
        return np.asarray(self.marker[:2]) + self.pre * np.asarray(self.normal)

    @property
    def facing(self) -> float:
        """Heading (rad) that faces the object along its normal."""
        return float(np.arctan2(-self.normal[1], -self.normal[0]))

    def normal_offsets(self, xy: np.ndarray) -> tuple[float, float]:
        """Where a point (x, y) (m) lies relative to the object's normal.

        Args:
            xy: the point in the room frame (m).

        Returns:
            (along, lateral): its distance (m) from the marker along the normal, and its
            (unsigned) distance (m) from the normal's line.
        """
        rel = np.asarray(xy) - np.asarray(self.marker[:2])
        n = np.asarray(self.normal)
        return float(rel @ n), float(abs(rel[0] * n[1] - rel[1] * n[0]))


BUTTON_LINK, HANDLE_LINK, DOOR_LINK, SWITCH_LINK = 0, 1, 2, 3
BUTTON_X = 2.00
"""The button's position along the north wall (m)."""
HANDLE_X = 0.60
"""The handle's position along the south wall (m)."""
_DOOR_MID = 0.5 * (DOOR_Y[0] + DOOR_Y[1])

OBJECT_SPECS: dict[str, ObjectSpec] = {
    "button": ObjectSpec("button", (BUTTON_X, ROOM_Y - 0.02, 0.62), (0.0, -1.0), 0.48, 1.00,
                         BUTTON_LINK),
    "handle": ObjectSpec("handle", (HANDLE_X, 0.075, 0.535), (0.0, 1.0), 0.425, 1.20,
                         HANDLE_LINK),
    "entrance": ObjectSpec("entrance", (ROOM_X + WALL_T + 0.35, _DOOR_MID, 0.45), (-1.0, 0.0),
                           0.13, 2.80, DOOR_LINK),
    "switch": ObjectSpec("switch", (COMPARTMENT_X[1] - 0.02, _DOOR_MID, 0.62), (-1.0, 0.0),
                         0.48, 0.98, SWITCH_LINK),
}
"""The four salient objects, in task order."""
OBJECTS: tuple[str, ...] = tuple(OBJECT_SPECS)
"""Object names: ("button", "handle", "entrance", "switch")."""
TOUCHABLE: tuple[str, ...] = ("button", "handle", "switch")
"""Objects that the hand controllers can act on."""
WORLD_BOUNDS_CM = ((-WALL_T * 100, (COMPARTMENT_X[1] + WALL_T) * 100),
                   (-WALL_T * 100, (ROOM_Y + WALL_T) * 100), (0.0, 200.0))
"""Bounding box (cm) of everything in the world: x, y, z ranges."""


def _box(bc: Client, half: tuple[float, float, float]) -> int:
    return bc.createCollisionShape(p.GEOM_BOX, halfExtents=list(half))


def _vbox(bc: Client, half: tuple[float, float, float], rgba: tuple[float, ...]) -> int:
    return bc.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba))


def _walls() -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Wall boxes as (x range, y range) in metres."""
    t = WALL_T
    cx0, cx1 = COMPARTMENT_X
    cy0, cy1 = COMPARTMENT_Y
    return [
        ((-t, ROOM_X + t), (-t, 0.0)),  # south
        ((-t, ROOM_X + t), (ROOM_Y, ROOM_Y + t)),  # north
        ((-t, 0.0), (0.0, ROOM_Y)),  # west
        ((ROOM_X, ROOM_X + t), (0.0, DOOR_Y[0])),  # east, below the door
        ((ROOM_X, ROOM_X + t), (DOOR_Y[1], ROOM_Y)),  # east, above the door
        ((cx0, cx1 + t), (cy0 - t, cy0)),  # compartment south
        ((cx0, cx1 + t), (cy1, cy1 + t)),  # compartment north
        ((cx1, cx1 + t), (cy0, cy1)),  # compartment far wall
    ]


def wall_rectangles_cm() -> list[tuple[float, float, float, float]]:
    """Wall footprints as (x0, y0, width, height) in centimetres, for drawing."""
    return [(x[0] * 100, y[0] * 100, (x[1] - x[0]) * 100, (y[1] - y[0]) * 100)
            for x, y in _walls()]


def build_room(bc: Client) -> int:
    """Create the floor and the room multibody.

    Args:
        bc: the pybullet client.

    Returns:
        The room's body id. Its links are the button (0), handle (1), door (2), switch (3).
    """
    floor_vis = bc.createVisualShape(p.GEOM_BOX, halfExtents=[3.0, 2.0, 0.005],
                                     visualFramePosition=[2.4, 1.2, -0.005],
                                     rgbaColor=[0.82, 0.78, 0.72, 1])
    floor = bc.createMultiBody(0, bc.createCollisionShape(p.GEOM_PLANE), floor_vis)
    bc.changeDynamics(floor, -1, lateralFriction=1.0)
    bc.setCollisionFilterGroupMask(floor, -1, ROOM_GROUP, 0xFFFF)
    red = (0.75, 0.12, 0.12, 1.0)
    halves, centres = [], []
    for (x0, x1), (y0, y1) in _walls():
        halves.append([(x1 - x0) / 2, (y1 - y0) / 2, WALL_H / 2])
        centres.append([(x0 + x1) / 2, (y0 + y1) / 2, WALL_H / 2])
    col = bc.createCollisionShapeArray([p.GEOM_BOX] * len(halves), halfExtents=halves,
                                      collisionFramePositions=centres)
    vis = bc.createVisualShapeArray([p.GEOM_BOX] * len(halves), halfExtents=halves,
                                   visualFramePositions=centres, rgbaColors=[red] * len(halves))
    b, h, s = OBJECT_SPECS["button"], OBJECT_SPECS["handle"], OBJECT_SPECS["switch"]
    door_half = (WALL_T / 2 - 0.005, (DOOR_Y[1] - DOOR_Y[0]) / 2 - 0.01, 0.44)
    links = [
        # (half extents, centre, joint axis, mass, colour)
        ((0.05, 0.01, 0.05), (b.marker[0], b.marker[1] + 0.01, b.marker[2]), (0, 1, 0), 0.2,
         (1.0, 0.85, 0.1, 1)),
        ((0.08, 0.075, 0.015), h.marker, (0, 0, -1), 0.2, (0.1, 0.6, 0.1, 1)),
        (door_half, (ROOM_X + WALL_T / 2, _DOOR_MID, door_half[2] + 0.02), (0, 0, 1), 2.0,
         (0.45, 0.3, 0.15, 1)),
        ((0.01, 0.05, 0.05), (s.marker[0] + 0.01, s.marker[1], s.marker[2]), (1, 0, 0), 0.2,
         (0.1, 0.4, 1.0, 1)),
    ]
    n = len(links)
    room = bc.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
        basePosition=[0, 0, 0],
        linkMasses=[lk[3] for lk in links],
        linkCollisionShapeIndices=[_box(bc, lk[0]) for lk in links],
        linkVisualShapeIndices=[_vbox(bc, lk[0], lk[4]) for lk in links],
        linkPositions=[list(lk[1]) for lk in links],
        linkOrientations=[[0, 0, 0, 1]] * n,
        linkInertialFramePositions=[[0, 0, 0]] * n,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[p.JOINT_PRISMATIC] * n,
        linkJointAxis=[list(lk[2]) for lk in links],
    )
    # the walls stand on the floor: both are static, so skip their (useless) contacts
    bc.setCollisionFilterPair(floor, room, -1, -1, 0)
    limits = [BUTTON_TRAVEL, HANDLE_TRAVEL, DOOR_LIFT, BUTTON_TRAVEL]
    for link in range(-1, n):
        bc.setCollisionFilterGroupMask(room, link, ROOM_GROUP, 0xFFFF)
    for link, upper in enumerate(limits):
        bc.changeDynamics(room, link, lateralFriction=1.5)
        # joint limits must be set on their own: combined with damping they are ignored
        bc.changeDynamics(room, link, jointLowerLimit=0.0, jointUpperLimit=upper)
        bc.setJointMotorControl2(room, link, p.VELOCITY_CONTROL, force=0)
    for link in (BUTTON_LINK, HANDLE_LINK, SWITCH_LINK):
        bc.setJointMotorControl2(room, link, p.POSITION_CONTROL, targetPosition=0.0,
                                force=SPRING_FORCE, positionGain=0.5, velocityGain=1.0)
    bc.setJointMotorControl2(room, DOOR_LINK, p.POSITION_CONTROL, targetPosition=0.0,
                            force=500.0, maxVelocity=DOOR_SPEED)
    return room


@dataclass
class RoomLogic:
    """The room's controller (the Handy Board of the paper): latches and the door motor.

    The button press is latched; the door is driven open when the handle is pulled (its
    displacement crosses the threshold from below) while the button latch is set. Pulling the
    handle first does nothing; the handle springs back and can be pulled again later.

    Attributes:
        bc: the pybullet client.
        room: the room's body id.
        button_pressed: the button has been pressed (latched).
        handle_down: the handle is currently past its threshold.
        door_unlocked: the door has been commanded open (latched).
        switch_pressed: the switch has been pressed (latched): the task is done.
        handle_pulls: how many times the handle has been pulled.
    """

    bc: Client
    room: int
    button_pressed: bool = False
    handle_down: bool = False
    door_unlocked: bool = False
    switch_pressed: bool = False
    handle_pulls: int = 0

    def update(self) -> None:
        """Read the joints and update the latches (the simulator calls it every 1/8 s)."""
        qb = self.bc.getJointState(self.room, BUTTON_LINK)[0]
        qh = self.bc.getJointState(self.room, HANDLE_LINK)[0]
        qs = self.bc.getJointState(self.room, SWITCH_LINK)[0]
        if qb > BUTTON_PRESSED:
            self.button_pressed = True
        down = qh > HANDLE_PULLED
        if down and not self.handle_down:
            self.handle_pulls += 1
            if self.button_pressed and not self.door_unlocked:
                self.door_unlocked = True
                self.bc.setJointMotorControl2(self.room, DOOR_LINK, p.POSITION_CONTROL,
                                        targetPosition=DOOR_LIFT, force=500.0,
                                        maxVelocity=DOOR_SPEED)
        self.handle_down = down
        if qs > BUTTON_PRESSED:
            self.switch_pressed = True

    def door_position(self) -> float:
        """The door's lift (m); 0 is shut."""
        return float(self.bc.getJointState(self.room, DOOR_LINK)[0])

    def door_open(self) -> bool:
        """Whether the door is physically open (lifted past 85 cm)."""
        return self.door_position() > DOOR_OPEN_AT
