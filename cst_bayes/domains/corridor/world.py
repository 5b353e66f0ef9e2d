"""Geometry of the corridor task (Section 6, Figure 12 of the paper) and its pybullet world.

World frame: x along the first corridor (the robot starts facing +x), y to its left, z up; the
floor is z = 0; metres inside pybullet, centimetres and radians in everything logged.

Layout (top view)::

        y
        ^   +------------------------------+----------------------+
        |   | corridor 1 (110 cm wide)      D   junction  orange   |  back wall
        |   |  start ->                     D              yellow   |  (x = 375 cm)
        |   +------------------------------+                       |
        |                                  |   corridor 2          |
        |                                  |   (110 cm wide)       |
        |                                  +-------[panel]---------+  end wall (y = -220 cm)
        +--------------------------------------------------------------> x

* The *door* (D) fills the 78 cm doorway in the wall at x = 260-265 cm. It is hinged on a
  vertical axis at its far, left edge and swings away from the robot. A latch holds it: its
  joint motor yields only to a torque above :data:`LATCH_TORQUE` (a push of about 5 N at the
  marker, 39 cm from the hinge); once it has turned past :data:`UNLATCH_ANGLE` it is unlatched
  and swings on to fully open (:data:`OPEN_ANGLE`), like a pushed door that keeps its momentum.
* The *panel* is an 18 cm x 18 cm plate on the end wall of the second corridor on a prismatic
  joint (2 cm travel) held out by a spring (a force-limited position motor): it registers a
  press past 1.2 cm, which takes a push of more than :data:`PANEL_SPRING` N *on the plate*;
  pressing the wall beside it does nothing.
* Markers (Section 6.1): purple circles on the door (it moves with the door) and on the panel,
  orange at the beginning of the back wall (opposite the doorway), yellow in the middle of the
  back wall. Each has a facing normal: it is seen only from in front.

The robot is the Red Room's uBot (:class:`cst_bayes.domains.red_room.robot.Robot`), which
collides only with the collision group :data:`~cst_bayes.domains.red_room.room.ROOM_GROUP` the
walls, door and panel are put in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.client import pybullet as p
from cst_bayes.domains.red_room.room import ROOM_GROUP

__all__ = [
    "WALL_T", "WALL_H", "DOOR_WALL_X", "DOORWAY_Y", "HINGE", "DOOR_WIDTH", "BACK_WALL_X",
    "END_WALL_Y", "CORRIDOR1_Y", "PANEL_CENTRE", "PANEL_HALF", "MARKER_Z", "MARKERS",
    "COLOURS", "Marker", "START_POSE", "LATCH_TORQUE", "UNLATCH_ANGLE", "OPEN_ANGLE",
    "DOOR_OPEN_AT", "PANEL_SPRING", "PANEL_TRAVEL", "PANEL_PRESSED", "DOOR_LINK", "PANEL_LINK",
    "WORLD_BOUNDS_CM", "build_world", "CorridorLogic", "wall_rectangles_cm", "door_marker",
]

WALL_T = 0.05
"""Wall thickness (m)."""
WALL_H = 1.0
"""Wall height (m)."""
CORRIDOR1_Y = (0.0, 1.10)
"""Inner extent of the first corridor along y (m); it runs from x = 0 to the door wall."""
DOOR_WALL_X = (2.60, 2.65)
"""The door wall's extent along x (m)."""
DOORWAY_Y = (0.16, 0.94)
"""The doorway's extent along y (m): 78 cm wide, centred on the first corridor's axis."""
DOOR_WIDTH = DOORWAY_Y[1] - DOORWAY_Y[0]
DOOR_T = 0.03
"""Door thickness (m)."""
HINGE = np.array([DOOR_WALL_X[1], DOORWAY_Y[1]])
"""The door's hinge axis (x, y) (m): the far side of the wall, the doorway's left edge."""
BACK_WALL_X = 3.75
"""The back wall's inner face (m): the junction and second corridor span x in [2.65, 3.75]."""
END_WALL_Y = -2.20
"""The end wall's inner face (m), closing the second corridor."""
MARKER_Z = 0.62
"""Height of every marker's centre (m): the extended hand's height."""
PANEL_CENTRE = np.array([3.20, END_WALL_Y + 0.01, MARKER_Z])
"""The panel plate's centre at rest (m)."""
PANEL_HALF = (0.09, 0.01, 0.09)
"""Half extents of the panel plate (m): 18 cm x 18 cm, sticking 2 cm out of the wall."""
START_POSE = (0.55, 0.55, 0.0)
"""Nominal start pose (x m, y m, heading rad): on the first corridor's axis, facing the door."""

LATCH_TORQUE = 2.0
"""Torque (N m) the latched door's hinge motor resists before it yields."""
UNLATCH_ANGLE = 0.05
"""Door angle (rad) past which the latch has released."""
OPEN_ANGLE = 1.72
"""The angle (rad) an unlatched door swings to: just short of the junction's north wall,
which would stop it (about 99 degrees)."""
DOOR_OPEN_AT = 1.0
"""Door angle (rad) from which the door counts as open (the doorway is clear)."""
DOOR_SWING = 3.0
"""Speed (rad/s) at which an unlatched door swings open."""
PANEL_SPRING = 6.0
"""Force (N) of the panel's return spring: a push must exceed it to press the panel."""
PANEL_TRAVEL = 0.02
PANEL_PRESSED = 0.012
DOOR_LINK, PANEL_LINK = 0, 1

WORLD_BOUNDS_CM = ((-WALL_T * 100, (BACK_WALL_X + WALL_T) * 100),
                   ((END_WALL_Y - WALL_T) * 100, (CORRIDOR1_Y[1] + WALL_T) * 100), (0.0, 200.0))
"""Bounding box (cm) of everything in the world: x, y, z ranges."""

COLOURS: tuple[str, ...] = ("purple", "orange", "yellow")
"""The marker colours; the sensed features are per colour (two markers are purple)."""


@dataclass(frozen=True)
class Marker:
    """A salient coloured circle.

    Attributes:
        name: "door", "panel", "orange" or "yellow".
        colour: "purple", "orange" or "yellow".
        centre: centre (m) in the world frame (for the door: with the door shut).
        normal: unit (x, y) normal of the surface it is on, pointing into the free space.
        link: the world multibody's link it is on (-1: the walls).
    """

    name: str
    colour: str
    centre: tuple[float, float, float]
    normal: tuple[float, float]
    link: int


_DOOR_MID = 0.5 * (DOORWAY_Y[0] + DOORWAY_Y[1])
MARKERS: dict[str, Marker] = {
    "door": Marker("door", "purple", (DOOR_WALL_X[0] + 0.01 - 0.0005, _DOOR_MID, MARKER_Z),
                   (-1.0, 0.0), DOOR_LINK),
    "orange": Marker("orange", "orange", (BACK_WALL_X, _DOOR_MID, MARKER_Z), (-1.0, 0.0), -1),
    "yellow": Marker("yellow", "yellow", (BACK_WALL_X, -0.25, MARKER_Z), (-1.0, 0.0), -1),
    "panel": Marker("panel", "purple", (PANEL_CENTRE[0], END_WALL_Y + 0.02, MARKER_Z),
                    (0.0, 1.0), PANEL_LINK),
}
"""The four markers. The door's centre and normal are for the shut door (see
:func:`door_marker`)."""


def door_marker(angle: float) -> tuple[np.ndarray, np.ndarray]:
    """The door marker's centre (m, 3-D) and normal (x, y) with the door at ``angle`` (rad).

    The door turns counter-clockwise (seen from above) about :data:`HINGE` as it opens.
    """
    m = MARKERS["door"]
    c, s = np.cos(angle), np.sin(angle)
    off = np.asarray(m.centre[:2]) - HINGE
    xy = HINGE + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
    n = np.asarray(m.normal)
    normal = np.array([c * n[0] - s * n[1], s * n[0] + c * n[1]])
    return np.array([xy[0], xy[1], m.centre[2]]), normal


def _walls() -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Wall boxes as (x range, y range) in metres."""
    t = WALL_T
    y0, y1 = CORRIDOR1_Y
    wx0, wx1 = DOOR_WALL_X
    bx = BACK_WALL_X
    return [
        ((-t, wx0), (y0 - t, y0)),  # corridor 1, right (south) wall
        ((-t, bx + t), (y1, y1 + t)),  # corridor 1 and junction, left (north) wall
        ((-t, 0.0), (y0, y1)),  # the wall behind the start
        ((wx0, wx1), (DOORWAY_Y[1], y1)),  # door wall, left of the doorway
        ((wx0, wx1), (END_WALL_Y, DOORWAY_Y[0])),  # door wall, right of the doorway (and on)
        ((bx, bx + t), (END_WALL_Y - t, y1)),  # back wall
        ((wx0, bx), (END_WALL_Y - t, END_WALL_Y)),  # end wall
    ]


def wall_rectangles_cm() -> list[tuple[float, float, float, float]]:
    """Wall footprints as (x0, y0, width, height) in centimetres, for drawing."""
    return [(x[0] * 100, y[0] * 100, (x[1] - x[0]) * 100, (y[1] - y[0]) * 100)
            for x, y in _walls()]


_COLOUR_RGBA = {"purple": (0.55, 0.15, 0.75, 1), "orange": (1.0, 0.5, 0.0, 1),
                "yellow": (1.0, 0.9, 0.0, 1)}


def _markers_visuals(bc: Client) -> None:
    """Thin coloured discs on the walls (visual only; the door's and panel's are their links')."""
    for name in ("orange", "yellow"):
        m = MARKERS[name]
        vis = bc.createVisualShape(p.GEOM_CYLINDER, radius=0.06, length=0.004,
                                   rgbaColor=list(_COLOUR_RGBA[m.colour]))
        orn = bc.getQuaternionFromEuler([0, np.pi / 2, 0])
        bc.createMultiBody(0, -1, vis, [m.centre[0] - 0.003, m.centre[1], m.centre[2]], orn)


def build_world(bc: Client) -> int:
    """Create the floor, the walls, the door and the panel.

    Args:
        bc: the pybullet client.

    Returns:
        The world multibody's id: its base is the walls, link 0 the door (revolute about
        the hinge), link 1 the panel (prismatic, pressed along -y).
    """
    floor_vis = bc.createVisualShape(p.GEOM_BOX, halfExtents=[2.2, 1.9, 0.005],
                                     visualFramePosition=[1.9, -0.55, -0.005],
                                     rgbaColor=[0.82, 0.78, 0.72, 1])
    floor = bc.createMultiBody(0, bc.createCollisionShape(p.GEOM_PLANE), floor_vis)
    bc.changeDynamics(floor, -1, lateralFriction=1.0)
    bc.setCollisionFilterGroupMask(floor, -1, ROOM_GROUP, 0xFFFF)
    halves, centres = [], []
    for (x0, x1), (y0, y1) in _walls():
        halves.append([(x1 - x0) / 2, (y1 - y0) / 2, WALL_H / 2])
        centres.append([(x0 + x1) / 2, (y0 + y1) / 2, WALL_H / 2])
    grey = (0.85, 0.85, 0.82, 1.0)
    col = bc.createCollisionShapeArray([p.GEOM_BOX] * len(halves), halfExtents=halves,
                                      collisionFramePositions=centres)
    vis = bc.createVisualShapeArray([p.GEOM_BOX] * len(halves), halfExtents=halves,
                                   visualFramePositions=centres, rgbaColors=[grey] * len(halves))
    # door: its link frame is on the hinge axis; the panel extends along -y from it
    door_half = [DOOR_T / 2, DOOR_WIDTH / 2 - 0.005, 0.45]
    door_off = [-(DOOR_WALL_X[1] - DOOR_WALL_X[0]) / 2, -DOOR_WIDTH / 2, door_half[2] + 0.02]
    door_col = bc.createCollisionShape(p.GEOM_BOX, halfExtents=door_half,
                                       collisionFramePosition=door_off)
    door_vis = bc.createVisualShapeArray(
        [p.GEOM_BOX, p.GEOM_BOX], halfExtents=[door_half, [0.004, 0.06, 0.06]],
        visualFramePositions=[door_off, [door_off[0] - DOOR_T / 2 - 0.004,
                                         MARKERS["door"].centre[1] - HINGE[1],
                                         MARKER_Z - 0.0]],
        rgbaColors=[[0.45, 0.3, 0.15, 1], list(_COLOUR_RGBA["purple"])])
    panel_col = bc.createCollisionShape(p.GEOM_BOX, halfExtents=list(PANEL_HALF))
    panel_vis = bc.createVisualShape(p.GEOM_BOX, halfExtents=list(PANEL_HALF),
                                     rgbaColor=list(_COLOUR_RGBA["purple"]))
    world = bc.createMultiBody(
        baseMass=0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
        basePosition=[0, 0, 0],
        linkMasses=[4.0, 0.2],
        linkCollisionShapeIndices=[door_col, panel_col],
        linkVisualShapeIndices=[door_vis, panel_vis],
        linkPositions=[[HINGE[0], HINGE[1], 0.0], list(PANEL_CENTRE)],
        linkOrientations=[[0, 0, 0, 1]] * 2,
        linkInertialFramePositions=[door_off, [0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
        linkParentIndices=[0, 0],
        linkJointTypes=[p.JOINT_REVOLUTE, p.JOINT_PRISMATIC],
        linkJointAxis=[[0, 0, 1], [0, -1, 0]],
    )
    bc.setCollisionFilterPair(floor, world, -1, -1, 0)
    bc.setCollisionFilterPair(floor, world, -1, DOOR_LINK, 0)
    for link in (-1, DOOR_LINK, PANEL_LINK):
        bc.setCollisionFilterGroupMask(world, link, ROOM_GROUP, 0xFFFF)
    bc.changeDynamics(world, DOOR_LINK, lateralFriction=0.8)
    bc.changeDynamics(world, DOOR_LINK, jointLowerLimit=0.0, jointUpperLimit=OPEN_ANGLE + 0.05)
    bc.changeDynamics(world, PANEL_LINK, lateralFriction=1.5)
    bc.changeDynamics(world, PANEL_LINK, jointLowerLimit=0.0, jointUpperLimit=PANEL_TRAVEL)
    _markers_visuals(bc)
    return world


class CorridorLogic:
    """The door latch and the panel's press detector (called once per 1/8 s control step).

    Latched, the door's hinge motor holds it at rest against torques up to
    :data:`LATCH_TORQUE`; pushed harder it turns, and past :data:`UNLATCH_ANGLE` the latch is
    released: a motor swings the door on to :data:`OPEN_ANGLE`. The panel counts as pressed
    (latched) once pushed in past 1.2 cm.

    Args:
        bc: the pybullet client.
        world: the world multibody's id.
    """

    def __init__(self, bc: Client, world: int) -> None:
        self.bc, self.world = bc, world
        self.unlatched = False
        self.panel_pressed = False
        self.latch()
        bc.setJointMotorControl2(world, PANEL_LINK, p.POSITION_CONTROL, targetPosition=0.0,
                                 force=PANEL_SPRING, positionGain=0.5, velocityGain=1.0)

    def latch(self) -> None:
        """(Re)apply the motor state for the current latch state (also after a restore)."""
        if self.unlatched:
            self.bc.setJointMotorControl2(self.world, DOOR_LINK, p.POSITION_CONTROL,
                                          targetPosition=OPEN_ANGLE, force=40.0,
                                          maxVelocity=DOOR_SWING)
        else:
            # a velocity servo at zero speed with a force limit: static friction of the latch
            self.bc.setJointMotorControl2(self.world, DOOR_LINK, p.VELOCITY_CONTROL,
                                          targetVelocity=0.0, force=LATCH_TORQUE)

    def door_angle(self) -> float:
        """The door's angle (rad); 0 is shut."""
        return float(self.bc.getJointState(self.world, DOOR_LINK)[0])

    def door_open(self) -> bool:
        """Whether the door is open (past :data:`DOOR_OPEN_AT`)."""
        return self.door_angle() > DOOR_OPEN_AT

    def panel_depth(self) -> float:
        """How far the panel is pushed in (m)."""
        return float(self.bc.getJointState(self.world, PANEL_LINK)[0])

    def update(self) -> None:
        """Release the latch once the door has been pushed past it; latch a panel press."""
        if not self.unlatched and self.door_angle() > UNLATCH_ANGLE:
            self.unlatched = True
            self.latch()
        if self.panel_depth() > PANEL_PRESSED:
            self.panel_pressed = True
