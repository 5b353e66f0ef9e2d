"""Pictures of the Red Room: a rendered camera image and a top-down map for plots."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cst_bayes.domains.red_room.room import (
    DOOR_Y,
    OBJECT_SPECS,
    ROOM_X,
    START_POSE,
    WALL_T,
    wall_rectangles_cm,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from cst_bayes.domains.red_room.sim import RedRoom

__all__ = ["render_image", "render_array", "draw_room", "OBJECT_COLOURS"]

OBJECT_COLOURS = {"button": "#e6b800", "handle": "#1a991a", "entrance": "#8c5a2b",
                  "switch": "#1a66ff"}
"""Colours used for the objects in pictures."""


def render_array(sim: RedRoom, width: int = 320, height: int = 240,
                 eye: tuple[float, float, float] = (-0.6, -1.6, 3.6),
                 target: tuple[float, float, float] = (2.5, 1.3, 0.0)) -> np.ndarray:
    """Render the scene with pybullet's TinyRenderer (CPU, headless).

    Args:
        sim: the simulator.
        width, height: image size in pixels.
        eye: camera position (m, room frame); the default is an oblique view from above the
            south-west corner.
        target: point the camera looks at (m).

    Returns:
        An RGB image, uint8 array of shape (height, width, 3).
    """
    bc = sim.bc
    view = bc.computeViewMatrix(cameraEyePosition=list(eye), cameraTargetPosition=list(target),
                                cameraUpVector=[0, 0, 1])
    proj = bc.computeProjectionMatrixFOV(fov=60.0, aspect=width / height, nearVal=0.05,
                                         farVal=20.0)
    _, _, rgba, _, _ = bc.getCameraImage(width, height, viewMatrix=view, projectionMatrix=proj,
                                         renderer=bc.ER_TINY_RENDERER)
    img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return img[:, :, :3].copy()


def render_image(sim: RedRoom, path: str | Path, width: int = 320, height: int = 240,
                 **camera: Any) -> Path:
    """Render the scene (see :func:`render_array`) and save it as a PNG.

    Returns:
        The path written.
    """
    import matplotlib.image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(path, render_array(sim, width, height, **camera))
    return path


def draw_room(ax: Axes, door_open: bool = False, labels: bool = True,
              start: bool = True) -> Axes:
    """Draw the room top-down (centimetres): walls, objects, door, start pose.

    Trajectories in the logged ``x``, ``y`` columns (or ``hand_x``, ``hand_y``) can be
    plotted on the same axes.

    Args:
        ax: matplotlib axes.
        door_open: draw the doorway open (dashed) or shut (solid door).
        labels: write the object names.
        start: draw the nominal start pose.

    Returns:
        ``ax``.
    """
    from matplotlib.patches import FancyArrow, Rectangle

    for x, y, w, h in wall_rectangles_cm():
        ax.add_patch(Rectangle((x, y), w, h, facecolor="#b22222", edgecolor="none"))
    door = Rectangle((ROOM_X * 100, DOOR_Y[0] * 100), WALL_T * 100, (DOOR_Y[1] - DOOR_Y[0]) * 100,
                     facecolor="none" if door_open else OBJECT_COLOURS["entrance"],
                     edgecolor=OBJECT_COLOURS["entrance"], linestyle="--" if door_open else "-")
    ax.add_patch(door)
    for name, spec in OBJECT_SPECS.items():
        mx, my = spec.marker[0] * 100, spec.marker[1] * 100
        colour = OBJECT_COLOURS[name]
        marker = "x" if name == "entrance" else "s"
        ax.plot([mx], [my], marker=marker, color=colour, markersize=8, zorder=3)
        if labels:
            nx, ny = spec.normal
            ax.annotate(name, (mx, my), xytext=(mx + 20 * nx, my + 20 * ny + 14 * abs(nx)),
                        fontsize=8, color=colour, zorder=4, ha="center", va="center")
    if start:
        sx, sy, th = START_POSE[0] * 100, START_POSE[1] * 100, START_POSE[2]
        ax.add_patch(FancyArrow(sx, sy, 20 * np.cos(th), 20 * np.sin(th), width=3,
                                color="black", zorder=3))
        if labels:
            ax.annotate("start", (sx, sy), xytext=(sx + 8, sy - 14), fontsize=8)
    (x0, x1) = (-WALL_T * 100 - 5, OBJECT_SPECS["switch"].marker[0] * 100 + WALL_T * 100 + 10)
    ax.set_xlim(x0, x1)
    ax.set_ylim(-WALL_T * 100 - 5, 250 + 5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    return ax
