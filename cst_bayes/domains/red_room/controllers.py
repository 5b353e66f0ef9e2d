"""The robot's innate closed-loop controllers (Section 7 of the paper).

Navigation (``navigate_{o}`` for o in button, handle, entrance, switch) runs in two phases,
"aligning the robot with the normal of the target object, then moving toward that feature":

1. ``align``: drive (in reverse in the demonstrations: the robot backs away from the wall it
   faces) holding the object at the bearing it has when the controller starts (a deviated
   pursuit: the head fixates the object, the base keeps it at a constant angle, steering the
   angle slowly so that the robot meets the object's normal at its pre-approach distance),
   then, a step before the normal, turn quickly (:data:`W_TURN`) to face the object while still
   moving, the speed scaled so that the distance keeps changing at the same rate. Holding the
   bearing, the distance changes at a constant rate and the azimuth about the object
   monotonically (:func:`hold_bearing_plan`); the direction is the one that turns the azimuth
   toward the normal. If the current bearing cannot reach the normal (too close to the heading
   axis, or it would meet the normal too near or too far), the robot first turns in place to
   hold 45 degrees; the demonstrations never need this. Skipped when the robot already stands
   on the normal (e.g. the switch right after driving through the entrance). Crossing the east
   wall (exploration only), the robot first drives to the doorway's axis.
2. ``approach`` (``through`` for the entrance): drive straight at the object at constant speed
   (:data:`APPROACH_SPEED`), steering at it, to arm's reach (for the entrance: until the robot
   stands inside the compartment); if the align phase was skipped and the robot does not face
   the object, a quick turn in place comes first. The last step of every motion is shortened so
   that it stops on its goal: no slow-down.

So in the object's (distance, angle) coordinates each phase is one motion whose return (time
to go) is an affine function of the distance, and the phases meet where the distance stops
growing and starts falling: the shape CST's value regression fits with one segment per phase,
with a sharp changepoint between them (docs/red_room.md).

While a navigation controller runs, the head fixates its target (``sim.gaze``); while a hand
controller runs, the head fixates the object the robot is at.

Hand controllers act on the object the robot is at: ``hand_extend`` moves the hand from
wherever it is to the extended pose in front of the object; ``hand_forward``, ``hand_down``,
``hand_up``, ``hand_left`` and ``hand_right`` move it 14 cm that way, stopping early when the
touch sensor reports contact and the hand stalls (it advanced less than 4 mm in the last
3 steps, or lags its target by more than 1.5 cm). All hand motions run at the same speed
(4 cm/s), so extending and then pushing is one motion in the hand's coordinates. Pressing the
button or the switch is ``hand_extend`` then ``hand_forward``; pulling the handle is
``hand_extend`` then ``hand_down``.

Every controller is a generator of :class:`Command` that returns whether it succeeded; it
reads the robot's pose from the simulator (perfect localisation) and fails on a timeout, when
its target is not visible, or when the base is blocked (commanded forwards, not moving).
Controllers run at the 8 Hz control rate. Speeds: 7 cm/s in the align phases and through the
entrance, 5 cm/s approaching the button and the handle, 2.5 cm/s approaching the switch,
6 rad/s quick turns, 0.25 rad/s other turns in place, 4 cm/s hand motion.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np

from cst_bayes.domains.red_room.robot import EXTENDED, RETRACTED
from cst_bayes.domains.red_room.room import (
    COMPARTMENT_X,
    COMPARTMENT_Y,
    DOOR_Y,
    OBJECT_SPECS,
    OBJECTS,
    ROOM_X,
    ROOM_Y,
    WALL_T,
)
from cst_bayes.domains.red_room.sensing import wrap
from cst_bayes.domains.red_room.sim import RedRoom

__all__ = [
    "Command", "ControllerResult", "CONTROLLERS", "HAND_PRIMITIVES", "HAND_LABELS",
    "run_controller", "controller_factory", "V_NAV", "APPROACH_SPEED", "W_NAV", "EXTEND_SPEED",
    "HAND_SPEED", "hold_bearing_plan", "landing_radius", "BearingPlan",
]

V_NAV = 7.0
"""Speed of the align phases and of driving through the entrance (cm/s)."""
APPROACH_SPEED: dict[str, float] = {"button": 5.0, "handle": 5.0, "entrance": 7.0,
                                    "switch": 2.5}
"""Speed (cm/s) of each object's approach phase (``through`` for the entrance). Approaching an
object to act on it is slower than the align phases; driving through the doorway is not; the
switch, in the confined compartment, is approached slowest, so that the change of speed marks
where driving through the entrance ends (the two phases drive straight along the same line)."""
W_NAV = 0.25
"""Turn rate of the navigation controllers when turning in place (rad/s)."""
W_MAX_TRACK = 0.30
"""Largest turn rate while holding a bearing (rad/s)."""
W_TURN = 6.0
"""Turn rate of the quick turn in place that starts the approach phase (rad/s)."""
TURN_DONE = 0.15
"""Heading error (rad) at which the quick turn that ends the align phase stops (a smaller one
would make the robot overshoot and correct; the approach steers out the rest)."""
ALIGNED_MAX = 3.0
"""Farthest distance (m) along an object's normal at which the robot counts as aligned."""
EXTEND_SPEED = 4.0
"""Hand speed while extending the arm (cm/s)."""
HAND_SPEED = 4.0
"""Hand speed of the directional hand controllers (cm/s)."""
HAND_TRAVEL = 14.0
"""Travel of the directional hand controllers (cm)."""
DT = 1.0 / 8
STALL_TICKS = 3
STALL_PROGRESS = 0.4
STALL_LAG = 1.5
HAND_PRIMITIVES: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0), "down": (0.0, 0.0, -1.0), "up": (0.0, 0.0, 1.0),
    "left": (0.0, 1.0, 0.0), "right": (0.0, -1.0, 0.0),
}
"""Directional hand controllers: unit direction in the robot frame."""
HAND_LABELS = {"extend": "extend", "forward": "push", "down": "pull", "up": "raise",
               "left": "left", "right": "right"}
"""Label of each hand controller in the ``controller`` column (``hand_{object}:{label}``)."""
CONTROLLERS: tuple[str, ...] = (*(f"navigate_{o}" for o in OBJECTS), "hand_extend",
                                *(f"hand_{d}" for d in HAND_PRIMITIVES))
"""Every innate controller's name."""

_MID = 0.5 * (DOOR_Y[0] + DOOR_Y[1])
DOOR_ROOM_POINT = np.array([ROOM_X - 0.30, _MID])
"""Waypoint on the doorway's axis, in the room (m)."""
DOOR_COMPARTMENT_POINT = np.array([ROOM_X + WALL_T + 0.22, _MID])
"""Waypoint on the doorway's axis, in the compartment (m)."""


@dataclass(frozen=True)
class Command:
    """One control step of a controller.

    Attributes:
        mode: "torso" or "hand".
        action: (v cm/s, w rad/s) or (dx, dy, dz) cm/s.
        label: the ``controller`` column value, e.g. "navigate_button:align".
        arm_goal: torso mode: background arm goal (base frame, m), e.g. the retracted pose.
    """

    mode: str
    action: tuple[float, ...]
    label: str
    arm_goal: np.ndarray | None = None


@dataclass
class ControllerResult:
    """Outcome of one controller execution.

    Attributes:
        name: the controller.
        success: whether it reached its goal.
        reason: "ok", "contact" (a hand move that stopped on touch), "done" (the switch got
            pressed: the task is over and the controller stops at once), or, on failure,
            "not visible", "not applicable", "timeout" or "blocked".
        steps: control steps taken (1/8 s each).
        sim_seconds: simulated seconds taken.
        phases: the phase labels, in order of appearance.
    """

    name: str
    success: bool
    reason: str
    steps: int
    sim_seconds: float
    phases: list[str] = field(default_factory=list)


class _Fail(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


Gen = Generator[Command, None, str]


def _pose_m(sim: RedRoom) -> tuple[np.ndarray, float]:
    x, y, th = sim.robot.pose()
    return np.array([x, y]), th


def _torso(v: float, w: float, label: str) -> Command:
    return Command("torso", (float(v), float(w)), label, RETRACTED)


class _Watchdog:
    """Fails a phase on timeout, or when the base is commanded forwards but does not move."""

    def __init__(self, sim: RedRoom, timeout: float, window: int = 16) -> None:
        self.sim, self.deadline, self.window = sim, sim.t + timeout, window
        self.history: list[tuple[np.ndarray, float]] = []

    def check(self, v: float) -> None:
        if self.sim.t > self.deadline:
            raise _Fail("timeout")
        pos, _ = _pose_m(self.sim)
        self.history.append((pos, v))
        if len(self.history) > self.window:
            self.history.pop(0)
            moved = float(np.linalg.norm(self.history[-1][0] - self.history[0][0]))
            if all(abs(c) >= 1.0 for _, c in self.history) and moved < 0.01:
                raise _Fail("blocked")


def _go_to(sim: RedRoom, target: np.ndarray, label: str, dog: _Watchdog,
           final: bool) -> Generator[Command, None, None]:
    """Turn toward ``target`` (m), then drive to it with heading feedback."""
    turning = True
    tol = 0.015 if final else 0.04
    while True:
        pos, th = _pose_m(sim)
        d = target - pos
        dist = float(np.hypot(*d))
        e = float(wrap(np.arctan2(d[1], d[0]) - th))
        if dist < tol or (dist < 0.05 and abs(e) > np.pi / 2):
            return
        if turning and abs(e) < 0.05:
            turning = False
        elif not turning and abs(e) > 0.35:
            turning = True
        if turning:
            w = float(np.sign(e) * min(W_NAV, max(0.05, 1.5 * abs(e))))
            dog.check(0.0)
            yield _torso(0.0, w, label)
        else:
            v = V_NAV if not final else min(V_NAV, max(1.5, 80.0 * dist))
            v *= max(np.cos(e), 0.0)
            w = float(np.clip(2.0 * e, -W_NAV, W_NAV))
            dog.check(v)
            yield _torso(v, w, label)


def _side(xy: np.ndarray) -> str:
    return "compartment" if xy[0] > ROOM_X + WALL_T / 2 else "room"


def _waypoints(pos: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
    """Waypoints to ``goal``: straight, or along the doorway's axis when crossing the wall."""
    if _side(pos) == _side(goal):
        return [goal]
    near, far = ((DOOR_ROOM_POINT, DOOR_COMPARTMENT_POINT) if _side(pos) == "room"
                 else (DOOR_COMPARTMENT_POINT, DOOR_ROOM_POINT))
    pts = []
    if np.hypot(*(near - pos)) >= 0.08:
        pts.append(near)
    if np.hypot(*(far - goal)) >= 0.08:
        pts.append(far)
    return [*pts, goal]


def _polar(sim: RedRoom, spec) -> tuple[float, float, float]:
    """The robot in the object's polar frame: (distance rho m, azimuth psi rad measured
    counter-clockwise from the object's normal, bearing alpha rad of the object relative to
    the heading, positive to the left)."""
    pos, th = _pose_m(sim)
    rel = pos - np.asarray(spec.marker[:2])
    rho = float(np.hypot(*rel))
    psi = float(wrap(np.arctan2(rel[1], rel[0]) - np.arctan2(spec.normal[1], spec.normal[0])))
    alpha = float(wrap(np.arctan2(-rel[1], -rel[0]) - th))
    return rho, psi, alpha


def _aligned(sim: RedRoom, obj: str) -> bool:
    """On the object's normal (within 4 cm) and in front of its reach pose."""
    spec = OBJECT_SPECS[obj]
    pos, _ = _pose_m(sim)
    along, lateral = spec.normal_offsets(pos)
    return lateral < 0.04 and spec.reach + 0.02 < along < ALIGNED_MAX


@dataclass(frozen=True)
class BearingPlan:
    """How the align phase reaches an object's normal by holding a constant bearing.

    Attributes:
        bearing: the bearing (rad, object relative to the heading, positive left) to hold.
        direction: +1 forwards, -1 in reverse.
        rho_end: the distance (m) from the object at which the robot meets its normal.
        rotate: whether the robot must first turn in place to ``bearing`` (the current
            bearing cannot reach the normal: a fallback, never needed in the demonstrations).
    """

    bearing: float
    direction: int
    rho_end: float
    rotate: bool


def hold_bearing_plan(rho: float, psi: float, alpha: float, reach: float,
                      rho_max: float = 2.6) -> BearingPlan:
    """Plan the align phase from the robot's polar coordinates about an object.

    Driving at constant speed ``v`` (``direction * V_NAV``) with the object held at bearing
    ``alpha`` (a deviated pursuit, a logarithmic spiral about the object), the distance changes
    at the constant rate ``-v cos(alpha)`` and the azimuth at ``v sin(alpha) / rho``, so
    ``d psi / d rho = -tan(alpha) / rho``: the robot meets the normal (``psi = 0``) at
    ``rho_end = rho exp(psi / tan(alpha))``. The direction is the one whose azimuth change has
    the sign of ``-psi``; the current bearing is kept if it is at least 10 degrees from the
    heading axis and meets the normal between ``reach + 0.3 m`` and ``rho_max``. Otherwise
    (never in the demonstrations) the robot first turns in place to hold 45 degrees forwards.

    Args:
        rho: distance to the object (m).
        psi: the robot's azimuth about the object, from its normal (rad, counter-clockwise).
        alpha: the object's current bearing (rad, positive left).
        reach: the object's reach distance (m).
        rho_max: the farthest acceptable meeting distance (m): the robot must stay clear of
            the walls (:func:`_free_along_normal`).
    """
    margin = np.deg2rad(10.0)
    ok_axis = margin < abs(alpha) < np.pi / 2 - margin or np.pi / 2 + margin < abs(alpha) < (
        np.pi - margin)
    if ok_axis and abs(psi) > 1e-3:
        # psi_dot = v sin(alpha) / rho must have the sign of -psi
        direction = 1 if np.sign(np.sin(alpha)) == -np.sign(psi) else -1
        rho_end = float(rho * np.exp(psi / np.tan(alpha)))
        if reach + 0.3 <= rho_end <= rho_max:
            return BearingPlan(float(alpha), direction, rho_end, False)
    bearing = -float(np.sign(psi) or 1.0) * np.pi / 4
    return BearingPlan(bearing, 1, float(rho * np.exp(psi / np.tan(bearing))), True)


def _inside(xy: np.ndarray, margin: float) -> bool:
    room = margin <= xy[0] <= ROOM_X - margin and margin <= xy[1] <= ROOM_Y - margin
    comp = (COMPARTMENT_X[0] + margin <= xy[0] <= COMPARTMENT_X[1] - margin
            and COMPARTMENT_Y[0] + margin <= xy[1] <= COMPARTMENT_Y[1] - margin)
    door = ROOM_X - margin <= xy[0] <= COMPARTMENT_X[0] + margin and (
        DOOR_Y[0] + margin <= xy[1] <= DOOR_Y[1] - margin)
    return room or comp or door


def _free_along_normal(spec, margin: float = 0.25) -> float:
    """The farthest distance (m) along an object's normal at which the robot still stands
    ``margin`` clear of the walls."""
    n = np.asarray(spec.normal)
    best = spec.reach
    for rho in np.arange(spec.reach, 4.0, 0.01):
        if not _inside(np.asarray(spec.marker[:2]) + rho * n, margin):
            break
        best = float(rho)
    return best


def _rotate_to_bearing(sim: RedRoom, spec, bearing: float, label: str, dog: _Watchdog,
                       rate: float, tol: float = 0.004) -> Generator[Command, None, None]:
    """Turn in place at the constant ``rate`` until the object is at ``bearing`` (the last step
    shortened to land on it). The bearing moves monotonically from its current value to
    ``bearing`` without passing behind the robot (no wrap at +-pi)."""
    while True:
        _, _, alpha = _polar(sim, spec)
        e = bearing - alpha  # turning by -e (right for e > 0) brings alpha to bearing
        if abs(e) < tol:
            return
        w = -float(np.sign(e)) * min(rate, abs(e) / DT)
        dog.check(0.0)
        yield _torso(0.0, w, label)


def landing_radius(pos: np.ndarray, heading: float, spec, direction: int) -> float | None:
    """The signed radius (m) of the constant-curvature arc, driven in ``direction``, that
    turns the robot to face ``spec``'s object along its normal and ends on the normal; None if
    no such arc turns the right way.

    A unicycle moving at speed ``v`` with turn rate ``w`` follows a circle of signed radius
    ``r = v / w``; after a heading change ``D`` it has moved by
    ``r (sin(h + D) - sin h, cos h - cos(h + D))``, and the end lies on the normal when the
    cross product of that end's offset from the marker with the normal vanishes: a linear
    equation in ``r``.
    """
    marker = np.asarray(spec.marker[:2])
    n = np.asarray(spec.normal)
    turn = float(wrap(spec.facing - heading))
    if abs(turn) < 1e-3:
        return None
    c = np.array([np.sin(heading + turn) - np.sin(heading),
                  np.cos(heading) - np.cos(heading + turn)])
    cross_c = float(c[0] * n[1] - c[1] * n[0])
    if abs(cross_c) < 1e-9:
        return None
    rel = pos - marker
    r = -float(rel[0] * n[1] - rel[1] * n[0]) / cross_c
    # w = v / r must turn toward the facing heading
    if np.sign(direction / r) != np.sign(turn):
        return None
    return r


def _hold_bearing(sim: RedRoom, spec, plan: BearingPlan, label: str, dog: _Watchdog
                  ) -> Generator[Command, None, None]:
    """Drive at :data:`V_NAV` (forwards or in reverse) holding the object at the plan's
    bearing, then turn quickly (:data:`W_TURN`) to face the object while still moving, the
    speed scaled so that the distance keeps changing at the hold's rate (``v cos(alpha)``
    constant while ``|alpha| < 90`` degrees); the turn starts when its small arc would end on
    the object's normal (:func:`landing_radius`), or on the normal. The last step of each part
    is shortened to stop on its goal."""
    v = plan.direction * V_NAV / 100
    turning = False
    target = plan.bearing
    while True:
        rho, psi, alpha = _polar(sim, spec)
        pos, th = _pose_m(sim)
        if abs(np.log(spec.pre / rho)) > 0.03:  # steer the bearing to meet the normal at pre
            base = float(np.arctan(psi / np.log(spec.pre / rho)))
            target = min((base, base + np.pi, base - np.pi), key=lambda b: abs(b - plan.bearing))
        if not turning:
            r = landing_radius(pos, th, spec, plan.direction)
            rate = v * np.sin(alpha) / rho  # d psi / dt
            on_normal = abs(psi) < 0.001 or psi * rate > 0 or rho < spec.reach + 0.05
            turning = on_normal or (r is not None and abs(r) <= abs(v) / W_TURN)
            if not turning:
                scale = min(1.0, abs(psi) / (abs(rate) * DT))
                w = v * np.sin(target) / rho + 2.0 * float(wrap(alpha - target))
                dog.check(abs(v) * 100 * scale)
                yield _torso(v * 100 * scale,
                             float(np.clip(w, -W_MAX_TRACK, W_MAX_TRACK)) * scale, label)
                continue
        turn = float(wrap(spec.facing - th))
        if abs(turn) < TURN_DONE:
            return
        va = v
        if abs(target) < np.pi / 2 and abs(alpha) < np.pi / 2:
            va = v * np.cos(target) / np.cos(alpha)
        wa = float(np.sign(turn)) * W_TURN * abs(va) / abs(v)
        scale = min(1.0, abs(turn) / (abs(wa) * DT))
        dog.check(abs(va) * 100 * scale)
        yield _torso(va * 100 * scale, wa * scale, label)


def navigate(sim: RedRoom, obj: str) -> Gen:
    """Navigate to ``obj``: align with its normal, then turn and approach (or drive through)."""
    spec = OBJECT_SPECS[obj]
    if obj not in sim.visible_objects():
        raise _Fail("not visible")
    sim.gaze = obj
    align = f"navigate_{obj}:align"
    if not _aligned(sim, obj):
        dog = _Watchdog(sim, 150.0)
        pos, _ = _pose_m(sim)
        for pt in _waypoints(pos, spec.pre_xy)[:-1]:  # crossing the east wall: the doorway
            yield from _go_to(sim, pt, align, dog, final=False)
        if not _aligned(sim, obj):
            plan = hold_bearing_plan(*_polar(sim, spec), spec.reach, _free_along_normal(spec))
            if plan.rotate:
                yield from _rotate_to_bearing(sim, spec, plan.bearing, align, dog, W_NAV)
            yield from _hold_bearing(sim, spec, plan, align, dog)
    label = f"navigate_{obj}:{'through' if obj == 'entrance' else 'approach'}"
    speed = APPROACH_SPEED[obj]
    dog = _Watchdog(sim, 90.0)
    # facing the object already (the align phase ends so), unless the align was skipped
    yield from _rotate_to_bearing(sim, spec, 0.0, label, dog, W_TURN, tol=TURN_DONE)
    marker = np.asarray(spec.marker[:2])
    n = np.asarray(spec.normal)
    while True:
        pos, th = _pose_m(sim)
        remaining = float((pos - marker) @ n) - spec.reach
        if remaining <= 0.002:
            break
        d = marker - pos
        e = float(wrap(np.arctan2(d[1], d[0]) - th))
        v = min(speed, remaining * 100 / DT)  # constant speed; the last step lands on reach
        w = float(np.clip(1.5 * e, -W_NAV, W_NAV)) * v / speed
        dog.check(v)
        yield _torso(v, w, label)
    return "ok"


def _hand_label(sim: RedRoom, prim: str) -> str:
    return f"hand_{sim.location()}:{HAND_LABELS[prim]}"


def extend(sim: RedRoom) -> Gen:
    """Move the hand in a straight line to the extended pose, then let it settle."""
    if sim.touchable_here() is None:
        raise _Fail("not applicable")
    sim.gaze = sim.touchable_here()
    label = _hand_label(sim, "extend")
    deadline = sim.t + 15.0
    while True:
        d = (EXTENDED - sim.robot.hand_target) * 100
        n = float(np.linalg.norm(d))
        if n < 1e-3:
            break
        speed = min(EXTEND_SPEED, n / DT)
        if sim.t > deadline:
            raise _Fail("timeout")
        yield Command("hand", tuple(float(c) for c in d / n * speed), label)
    settle = sim.t + 2.0
    while np.linalg.norm(sim.robot.hand_local() - EXTENDED) > 0.01:
        if sim.t > settle:
            raise _Fail("blocked")
        yield Command("hand", (0.0, 0.0, 0.0), label)
    return "ok"


def move_hand(sim: RedRoom, prim: str) -> Gen:
    """Move the hand 14 cm in direction ``prim`` (robot frame), or until it touches and stalls."""
    if sim.touchable_here() is None:
        raise _Fail("not applicable")
    sim.gaze = sim.touchable_here()
    label = _hand_label(sim, prim)
    direction = np.asarray(HAND_PRIMITIVES[prim])
    travelled = 0.0
    reason = "ok"
    progress: list[float] = []
    while travelled < HAND_TRAVEL - 1e-9:
        progress.append(float(sim.robot.hand_local() @ direction) * 100)
        lag = float(np.linalg.norm(sim.robot.hand_target - sim.robot.hand_local())) * 100
        stalled = (len(progress) > STALL_TICKS
                   and progress[-1] - progress[-1 - STALL_TICKS] < STALL_PROGRESS)
        if sim.robot.touching(sim.room) and (lag > STALL_LAG or stalled):
            reason = "contact"
            break
        step = min(HAND_SPEED * DT, HAND_TRAVEL - travelled)
        travelled += step
        yield Command("hand", tuple(float(c) for c in direction * step / DT), label)
    # relax: hold the hand where it is instead of pressing on
    sim.robot.set_hand_target(sim.robot.hand_local())
    return reason


def controller_factory(name: str) -> Callable[[RedRoom], Gen]:
    """The generator function of a controller, by name."""
    if name.startswith("navigate_") and name[len("navigate_"):] in OBJECTS:
        obj = name[len("navigate_"):]
        return lambda sim: navigate(sim, obj)
    if name == "hand_extend":
        return extend
    if name.startswith("hand_") and name[len("hand_"):] in HAND_PRIMITIVES:
        prim = name[len("hand_"):]
        return lambda sim: move_hand(sim, prim)
    raise KeyError(f"unknown controller {name!r}; known: {CONTROLLERS}")


def run_controller(sim: RedRoom, name: str, until_phase: str | None = None,
                   record: bool = True) -> ControllerResult:
    """Run controller ``name`` on ``sim`` from the current state.

    Args:
        sim: the simulator.
        name: controller name (see :data:`CONTROLLERS`).
        until_phase: run only this phase (the part after ":" in the label, e.g. "align"):
            stop, with success, as soon as the controller would start any other phase (at
            once if it skips this one, e.g. the switch's align phase after the entrance).
        record: whether the steps are logged (when ``sim.recording`` is on).

    Returns:
        The :class:`ControllerResult`.
    """
    gen = controller_factory(name)(sim)
    t0, s0 = sim.t, sim.steps
    phases: list[str] = []
    was_recording = sim.recording
    sim.recording = was_recording and record
    success, reason = False, "ok"
    try:
        while True:
            try:
                cmd = next(gen)
            except StopIteration as stop:
                success, reason = True, stop.value or "ok"
                break
            if until_phase is not None and not cmd.label.endswith(f":{until_phase}"):
                gen.close()
                success = True
                break
            if not phases or phases[-1] != cmd.label:
                phases.append(cmd.label)
            sim.step(cmd.mode, cmd.action, cmd.label, cmd.arm_goal)
            if sim.done:  # the switch is pressed: the task (and the episode) is over
                gen.close()
                success, reason = True, "done"
                break
    except _Fail as fail:
        success, reason = False, fail.reason
    finally:
        sim.recording = was_recording
        if success or reason != "not visible":
            sim.robot.drive(0.0, 0.0)
    return ControllerResult(name, success, reason, sim.steps - s0, sim.t - t0, phases)
