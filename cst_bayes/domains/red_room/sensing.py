"""Stereo-like sensing of the salient objects: field of view, occlusion and noise.

For each object ``o`` the robot senses, at 8 Hz:

* ``torso_{o}_dist``: planar distance (cm) from the torso centre to the object's marker;
* ``torso_{o}_angle``: bearing (rad, in [-pi, pi]) of the marker relative to the heading,
  positive to the left;
* ``hand_{o}_dx``, ``hand_{o}_dy``, ``hand_{o}_dz``: marker minus hand (cm) in the robot
  frame (x forwards, y left, z up);
* ``{o}_visible``: 1 when the marker is inside the +-60 degree horizontal field of view of the
  head, within 6 m and not occluded (a ray from the head, which ignores the robot's own body),
  else 0.

The head pans freely to fixate one object, the *gaze* object (the target of the running
navigation controller, or the object that the hand acts on); with no gaze object it looks
straight ahead. So the target of a controller stays in view whenever it is in line of sight,
and the other objects are seen only when they fall within 60 degrees of the gaze direction.

Measurements carry seeded Gaussian noise (standard deviation 0.6 cm for distances, 0.018 rad
for angles, 0.25 cm per axis for hand differences; three times that for objects seen in the
periphery of the view, i.e. every object but the gaze object, which the head keeps centred in
both images). The noise does not grow with distance, so that one motion is measured equally well
along its length. Each step's measurements are used as they are, not smoothed (a filter's lag
would blur where one motion ends and the next begins; the noise is that of a filtered
estimate). While an object is out of view its last values are held (from a noisy prior map at
reset if it has never been in view); when it comes back into view (or the head turns to it,
:meth:`Sensor.look`) it is measured afresh, so no stale value is logged once the object is in
view. With ``noise=False`` the features are exact whenever the object is visible.
"""

from __future__ import annotations

import numpy as np

from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.robot import CAMERA, Robot
from cst_bayes.domains.red_room.room import OBJECT_SPECS, OBJECTS, ROOM_GROUP

__all__ = ["FOV", "MAX_RANGE", "FEATURE_SUFFIXES", "feature_columns", "Sensor", "wrap"]

FOV = float(np.deg2rad(60.0))
"""Half-width of the horizontal field of view (rad)."""
MAX_RANGE = 6.0
"""Maximum sensing range (m)."""
FEATURE_SUFFIXES = ("dist", "angle", "dx", "dy", "dz")
SIGMA_DIST = (0.6, 0.0)
SIGMA_ANGLE = 0.018
SIGMA_HAND = (0.25, 0.0)
PERIPHERAL = 3.0
"""Noise factor of objects measured in the periphery of the view (not the gaze object)."""
RAY_STANDOFF = 0.03


def feature_dict(names, columns_of, values, visible) -> dict[str, float]:
    """Sensed features as a column -> value dict: each name's feature columns (``columns_of``)
    with its ``values``, then ``NAME_visible`` (1.0 or 0.0)."""
    out: dict[str, float] = {}
    for name in names:
        out.update(zip(columns_of(name), map(float, values[name]), strict=True))
        out[f"{name}_visible"] = 1.0 if visible[name] else 0.0
    return out


def wrap(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def feature_columns(obj: str) -> list[str]:
    """Feature column names for one object, in the order of :meth:`Sensor.true_features`."""
    return [f"torso_{obj}_dist", f"torso_{obj}_angle", f"hand_{obj}_dx", f"hand_{obj}_dy",
            f"hand_{obj}_dz"]


class Sensor:
    """Senses the objects from the robot's head.

    Args:
        bc: the pybullet client.
        robot: the robot.
        room: the room's body id.
        rng: random generator for the measurement noise.
        noise: add noise (True) or report exact values (False).
    """

    def __init__(self, bc: Client, robot: Robot, room: int, rng: np.random.Generator,
                 noise: bool = True) -> None:
        self.bc, self.robot, self.room, self.rng, self.noise = bc, robot, room, rng, noise
        self.values: dict[str, np.ndarray] = {}
        self.visible: dict[str, bool] = {}
        self.gaze: str | None = None
        self.reset()

    def reset(self) -> None:
        """Take one (noisy) measurement of every object, in view or not.

        This stands for a prior map of the room: an object that has never been in view holds
        this initial estimate until it is first seen.
        """
        truth = self.true_features()
        self.values = {o: self._measure(v) for o, v in truth.items()}
        self.visible = self.in_view()

    def true_features(self) -> dict[str, np.ndarray]:
        """Exact (dist cm, angle rad, dx cm, dy cm, dz cm) per object."""
        x, y, th = self.robot.pose()
        hand = self.robot.hand_world()
        c, s = np.cos(th), np.sin(th)
        out = {}
        for o in OBJECTS:
            m = np.asarray(OBJECT_SPECS[o].marker)
            dx, dy = m[0] - x, m[1] - y
            dist = np.hypot(dx, dy) * 100.0
            angle = float(wrap(np.arctan2(dy, dx) - th))
            d = m - hand
            local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]) * 100.0
            out[o] = np.array([dist, angle, *local])
        return out

    def head_world(self) -> np.ndarray:
        """Position of the stereo head in the room frame (m)."""
        return self.robot.to_world(CAMERA)

    def line_of_sight(self, objs: tuple[str, ...] = OBJECTS) -> dict[str, bool]:
        """Whether each object's marker is unoccluded from the head (ignores the heading)."""
        head = self.head_world()
        ends = []
        for o in objs:
            spec = OBJECT_SPECS[o]
            n = np.array([*spec.normal, 0.0])
            ends.append(list(np.asarray(spec.marker) + RAY_STANDOFF * n))
        hits = self.bc.rayTestBatch([list(head)] * len(objs), ends, collisionFilterMask=ROOM_GROUP)
        out = {}
        for o, hit in zip(objs, hits, strict=True):
            body, link = hit[0], hit[1]
            out[o] = body < 0 or (body == self.room and link == OBJECT_SPECS[o].link)
        return out

    def head_pan(self) -> float:
        """Head direction relative to the heading (rad): toward the gaze object, else 0."""
        if self.gaze is None:
            return 0.0
        x, y, th = self.robot.pose()
        m = OBJECT_SPECS[self.gaze].marker
        return float(wrap(np.arctan2(m[1] - y, m[0] - x) - th))

    def in_view(self) -> dict[str, bool]:
        """Visibility: inside the field of view around the head direction, in range, unoccluded."""
        x, y, th = self.robot.pose()
        los = self.line_of_sight()
        pan = self.head_pan()
        out = {}
        for o in OBJECTS:
            m = OBJECT_SPECS[o].marker
            rel = float(wrap(np.arctan2(m[1] - y, m[0] - x) - th - pan))
            rng = np.hypot(m[0] - x, m[1] - y)
            out[o] = bool(los[o] and abs(rel) <= FOV and rng <= MAX_RANGE)
        return out

    def _measure(self, v: np.ndarray, obj: str | None = None) -> np.ndarray:
        if not self.noise:
            return v.copy()
        k = 1.0 if obj is None or obj == self.gaze else PERIPHERAL
        z = v.copy()
        z[0] = abs(z[0] + self.rng.normal(0.0, k * (SIGMA_DIST[0] + SIGMA_DIST[1] * abs(v[0]))))
        z[1] = float(wrap(z[1] + self.rng.normal(0.0, k * SIGMA_ANGLE)))
        mag = float(np.linalg.norm(v[2:]))
        z[2:] += self.rng.normal(0.0, k * (SIGMA_HAND[0] + SIGMA_HAND[1] * mag), size=3)
        return z

    def update(self) -> None:
        """Take one measurement of every visible object (call once per control step)."""
        truth = self.true_features()
        self.visible = self.in_view()
        for o in OBJECTS:
            if self.visible[o]:
                self.values[o] = self._measure(truth[o], o)

    def look(self) -> None:
        """The head has just turned to a new gaze object: measure it and every object that
        came into view afresh, so that the next logged row already holds them at the precision
        of their new place in the view."""
        truth = self.true_features()
        was = self.visible
        self.visible = self.in_view()
        for o in OBJECTS:
            if self.visible[o] and (o == self.gaze or not was.get(o, False)):
                self.values[o] = self._measure(truth[o], o)

    def features(self) -> dict[str, float]:
        """The current sensed features as a column -> value dict."""
        return feature_dict(OBJECTS, feature_columns, self.values, self.visible)

