"""Stereo-like sensing of the coloured markers at 8 Hz (Section 6.1 of the paper).

For each colour ``c`` in purple, orange, yellow the robot senses

* ``torso_{c}_dist``: planar distance (cm) from the torso centre to the marker;
* ``torso_{c}_angle``: its bearing (rad) relative to the heading, positive to the left;
* ``hand_{c}_dx``, ``hand_{c}_dy``, ``hand_{c}_dz``: marker minus hand (cm) in the robot frame
  (x forwards, y left, z up): the 3-D differences of the hand abstractions;
* ``{c}_visible``: 1 when the marker was measured this step.

A marker is measured when it is inside the head's narrow field of view (:data:`FOV`, half
width, fixed straight ahead: the uBot's cameras), within :data:`MAX_RANGE`, seen from in front
of its surface and not occluded (a ray from the head). Two markers are purple (door and
panel): the robot cannot tell them apart, and the purple features are those of the nearest
purple marker in view.

Noise is stereo-like: its standard deviation grows with the distance,
``SIGMA_DIST[0] + SIGMA_DIST[1] * d`` for the distance ``d`` (cm), likewise for the angle and
each hand difference (growing with the hand-to-marker distance). Measurements are filtered
(Section 6.1: "computed at 8Hz and filtered") by a fixed-gain tracking filter per colour: each
step the colour's marker, estimated in the world frame, is predicted into the robot's frame
from odometry (the marker assumed still), and a measurement corrects the prediction by
:data:`FILTER_GAIN` of the difference (no lag for a still marker; the door's, which moves as
the door swings, is corrected by its measurements). A colour out of view holds its last
estimate (features of only the markers in view, like the paper's stereo pipeline: predicting
the hidden ones by odometry would make every torso abstraction explain every drive equally);
one never seen holds a noisy map estimate from reset. When a colour comes back into view,
its filter predicts from where it was last seen, so it restarts from close to the
measurement; the filter restarts from the raw measurement when the purple colour switches
marker (door to panel).

*Perceptual data loss* (:attr:`CorridorSensor.dropouts`): during the given step intervals the
stereo matcher fails and nothing is measured: every colour is only predicted, with
``{c}_visible`` = 0. :func:`cst_bayes.domains.corridor.demos.data_loss` detects it.

This module shares the Red Room's robot (head position, frames) and angle wrapping; its own
sensor differs in the markers (colours, moving door marker, facing normals), the fixed head,
the distance-growing noise and the filter, so it is a class of its own, not a Red Room sensor.
"""

from __future__ import annotations

import numpy as np

from cst_bayes.domains.corridor.world import COLOURS, DOOR_LINK, MARKERS, door_marker
from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.robot import CAMERA, Robot
from cst_bayes.domains.red_room.room import ROOM_GROUP
from cst_bayes.domains.red_room.sensing import feature_dict, wrap

__all__ = ["FOV", "MAX_RANGE", "SIGMA_DIST", "SIGMA_ANGLE", "SIGMA_HAND", "FILTER_GAIN",
           "feature_columns", "FEATURE_COLUMNS", "CorridorSensor", "marker_pose"]

FOV = float(np.deg2rad(40.0))
"""Half-width of the horizontal field of view (rad): a narrow stereo pair."""
MAX_RANGE = 5.0
"""Maximum sensing range (m)."""
SIGMA_DIST = (0.4, 0.006)
"""Distance noise: ``a + b d`` cm at ``d`` cm (1.6 cm at 2 m)."""
SIGMA_ANGLE = (0.004, 0.00004)
"""Angle noise: ``a + b d`` rad at ``d`` cm."""
SIGMA_HAND = (0.3, 0.006)
"""Hand-difference noise per axis: ``a + b |diff|`` cm."""
FILTER_GAIN = 0.5
"""Gain of the exponential filter (1: no filtering)."""
FACING_MIN = 0.5
"""A marker is detected only from within 60 degrees of its normal (cos above this): a flat
disc seen more obliquely is too thin an ellipse for the colour-blob detector. (The open
door's marker faces across the doorway: from the doorway it is seen at more than 60
degrees.)"""
RAY_STANDOFF = 0.02
REMEMBERED = "remembered"
"""The source of a value held from memory (no marker's name: its next measurement restarts
the track)."""


def feature_columns(colour: str) -> list[str]:
    """The feature columns of one colour, in the order of the sensed vectors."""
    return [f"torso_{colour}_dist", f"torso_{colour}_angle", f"hand_{colour}_dx",
            f"hand_{colour}_dy", f"hand_{colour}_dz"]


FEATURE_COLUMNS: list[str] = [c for col in COLOURS
                              for c in (*feature_columns(col), f"{col}_visible")]
"""Every sensed column, per colour: torso distance and angle, hand dx/dy/dz, visible."""


def marker_pose(bc: Client, world: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A marker's current centre (m) and facing normal (x, y); the door's follows the door."""
    if name == "door":
        return door_marker(float(bc.getJointState(world, DOOR_LINK)[0]))
    m = MARKERS[name]
    return np.asarray(m.centre, float), np.asarray(m.normal, float)


class CorridorSensor:
    """The robot's marker sensing.

    Args:
        bc: the pybullet client.
        robot: the robot.
        world: the world multibody's id.
        rng: random generator of the noise.
        noise: add noise and filter (True) or report exact values of what is in view (False).
        dropouts: step intervals ``[start, end)`` of perceptual data loss.
    """

    def __init__(self, bc: Client, robot: Robot, world: int, rng: np.random.Generator,
                 noise: bool = True, dropouts: tuple[tuple[int, int], ...] = ()) -> None:
        self.bc, self.robot, self.world, self.rng, self.noise = bc, robot, world, rng, noise
        self.dropouts = tuple(dropouts)
        self.step_index = 0
        self.values: dict[str, np.ndarray] = {}
        self.visible: dict[str, bool] = {}
        self.source: dict[str, str | None] = {}
        self.last_source: dict[str, str] = {}
        self.reset()

    # ------------------------------------------------------------------ geometry
    def true_marker(self, name: str) -> np.ndarray:
        """Exact (dist cm, angle rad, dx cm, dy cm, dz cm) of one marker."""
        x, y, th = self.robot.pose()
        centre, _ = marker_pose(self.bc, self.world, name)
        hand = self.robot.hand_world()
        c, s = np.cos(th), np.sin(th)
        dx, dy = centre[0] - x, centre[1] - y
        d = centre - hand
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]) * 100.0
        return np.array([np.hypot(dx, dy) * 100.0, float(wrap(np.arctan2(dy, dx) - th)),
                         *local])

    def markers_in_view(self) -> dict[str, bool]:
        """Per marker: in the field of view, in range, seen from in front, unoccluded."""
        x, y, th = self.robot.pose()
        head = self.robot.to_world(CAMERA)
        names = list(MARKERS)
        poses = [marker_pose(self.bc, self.world, n) for n in names]
        ends = [list(c + RAY_STANDOFF * np.array([*nrm, 0.0])) for c, nrm in poses]
        hits = self.bc.rayTestBatch([list(head)] * len(names), ends,
                                    collisionFilterMask=ROOM_GROUP)
        out = {}
        for name, (centre, normal), hit in zip(names, poses, hits, strict=True):
            rel = centre[:2] - head[:2]
            rng = float(np.linalg.norm(rel))
            bearing = float(wrap(np.arctan2(rel[1], rel[0]) - th))
            facing = float(-(rel @ normal) / max(rng, 1e-9))
            # the ray ends just in front of the marker: anything it hits is in the way
            clear = hit[0] < 0
            out[name] = bool(abs(bearing) <= FOV and rng <= MAX_RANGE and facing > FACING_MIN
                             and clear)
        return out

    def _pick(self, view: dict[str, bool]) -> dict[str, str | None]:
        """Per colour, the marker it is measured from this step (None: none in view)."""
        out: dict[str, str | None] = {}
        for colour in COLOURS:
            seen = [n for n, m in MARKERS.items() if m.colour == colour and view[n]]
            if len(seen) > 1:
                seen.sort(key=lambda n: self.true_marker(n)[0])
            out[colour] = seen[0] if seen else None
        return out

    # ------------------------------------------------------------------ measuring
    def _noisy(self, v: np.ndarray) -> np.ndarray:
        if not self.noise:
            return v.copy()
        z = v.copy()
        z[0] = abs(z[0] + self.rng.normal(0.0, SIGMA_DIST[0] + SIGMA_DIST[1] * v[0]))
        z[1] = float(wrap(z[1] + self.rng.normal(0.0, SIGMA_ANGLE[0] + SIGMA_ANGLE[1] * v[0])))
        mag = float(np.linalg.norm(v[2:]))
        z[2:] += self.rng.normal(0.0, SIGMA_HAND[0] + SIGMA_HAND[1] * mag, size=3)
        return z

    def dropped(self) -> bool:
        """Whether this step lies in a data-loss interval."""
        return any(a <= self.step_index < b for a, b in self.dropouts)

    def reset(self) -> None:
        """Start every colour's track from a noisy map estimate (in view or not)."""
        self.step_index = 0
        pick = self._pick(self.markers_in_view())
        self.est_xy: dict[str, np.ndarray] = {}
        self.est_xyz: dict[str, np.ndarray] = {}
        self.values = {}
        for colour in COLOURS:
            name = pick[colour] or next(n for n, m in MARKERS.items() if m.colour == colour)
            self._store(colour, self._noisy(self.true_marker(name)))
        self.source = dict(pick)
        self.last_source = {c: n for c, n in pick.items() if n is not None}
        self.visible = {c: pick[c] is not None for c in COLOURS}

    def _store(self, colour: str, z: np.ndarray) -> None:
        """Set a colour's features and its world-frame estimates (for the prediction)."""
        x, y, th = self.robot.pose()
        self.values[colour] = z
        self.est_xy[colour] = np.array([x + z[0] / 100 * np.cos(th + z[1]),
                                        y + z[0] / 100 * np.sin(th + z[1])])
        c, s = np.cos(th), np.sin(th)
        lx, ly, lz = z[2:] / 100
        self.est_xyz[colour] = self.robot.hand_world() + np.array([c * lx - s * ly,
                                                                   s * lx + c * ly, lz])

    def remember(self, colour: str, z: np.ndarray) -> None:
        """Hold ``z`` for a colour out of view, a value from the robot's memory (a replay's
        start: what the demonstration held there) whose marker is unknown.

        The next measurement of the colour restarts its track from the raw measurement, as a
        switch of marker does: filtering it against the remembered value would blend two
        different places (the open door's held purple and the panel coming into view gave the
        panel's features a bearing 30 degrees off for several steps, and the drive to the
        panel's initiation set accepted them).
        """
        self._store(colour, np.asarray(z, float))
        self.visible[colour] = False
        self.source[colour] = None
        self.last_source[colour] = REMEMBERED

    def predicted(self, colour: str) -> np.ndarray:
        """A colour's features predicted from its world estimate and the robot's odometry
        (the marker assumed still): the filter's prediction step."""
        x, y, th = self.robot.pose()
        ex, ey = self.est_xy[colour]
        d = self.est_xyz[colour] - self.robot.hand_world()
        c, s = np.cos(th), np.sin(th)
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]) * 100.0
        return np.array([np.hypot(ex - x, ey - y) * 100.0,
                         float(wrap(np.arctan2(ey - y, ex - x) - th)), *local])

    def update(self) -> None:
        """One 8 Hz step: predict every colour by odometry, then correct the ones measured."""
        self.step_index += 1
        lost = self.dropped()
        pick = dict.fromkeys(COLOURS) if lost else self._pick(self.markers_in_view())
        for colour in COLOURS:
            prior = self.predicted(colour)
            name = pick[colour]
            if name is None:  # out of view: hold the last estimate
                self.visible[colour] = False
                self.source[colour] = None
                continue
            z = self._noisy(self.true_marker(name))
            if self.noise and self.last_source.get(colour, name) == name:
                raw_angle = z[1]
                z = prior + FILTER_GAIN * (z - prior)
                z[1] = float(wrap(prior[1] + FILTER_GAIN * float(wrap(raw_angle - prior[1]))))
            self._store(colour, z)
            self.visible[colour] = True
            self.source[colour] = name
            self.last_source[colour] = name

    def features(self) -> dict[str, float]:
        """The current sensed features as a column -> value dict."""
        return feature_dict(COLOURS, feature_columns, self.values, self.visible)
