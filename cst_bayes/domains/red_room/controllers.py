"""The robot's innate closed-loop controllers (Section 7 of the paper).

Navigation (``navigate_{o}`` for o in button, handle, entrance, switch) runs in two phases,
"aligning the robot with the normal of the target object, then moving toward that feature":

1. ``align``: turn in place onto the bearing of the logarithmic spiral about the object that
   meets its normal at the pre-approach distance (:func:`spiral_bearing`), quickly
   (:data:`W_ALIGN`, 6 rad/s, the first step at most 3 rad/s: :data:`W_ALIGN_STEP`), so that
   even the turn from an object abeam or behind (after each hand skill the next object is on
   another wall) lasts three or four steps; then close (or, from nearer, open) the distance to
   the object at the constant rate :data:`R_ALIGN` (3 cm/s) along that spiral, re-planned every
   step (the head fixates the object, the base holds it at the spiral's bearing). Each step the
   speed is the one that keeps the distance on its schedule for the current bearing.
   Skipped when the robot already stands on the normal (e.g. the switch right after driving
   through the entrance). Crossing the east wall (exploration only), the robot first drives to
   the doorway's axis.
2. ``approach`` (``through`` for the entrance): drive straight at the object at constant speed
   (:data:`APPROACH_SPEED`), steering at it, to arm's reach (for the entrance: until the robot
   stands inside the compartment); if the align phase was skipped and the robot does not face
   the object, a quick turn in place comes first. The last step of every motion is shortened so
   that it stops on its goal: no slow-down.

So in the object's (distance, angle) coordinates each phase is one motion whose return (time
to go) is an affine function of the distance alone (the same function from every start pose),
after the align's opening turn, which is too short to be worth a segment of its own (a turn of
5-8 steps at 3 rad/s was), and the phases meet where the distance's rate jumps from 3 to 7 cm/s
(to 2.5 cm/s from the entrance to the switch): the shape CST's value regression fits with one
segment per phase, with a sharp changepoint between them (docs/red_room.md).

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
Controllers run at the 8 Hz control rate. Speeds: a radial 3 cm/s in the align phases (at most
7 cm/s), 7 cm/s approaching the button and the handle and through the entrance, 2.5 cm/s
approaching the switch, 6 rad/s quick turns, 0.25 rad/s other turns in place, 4 cm/s hand
motion.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np

from cst_bayes.domains.red_room.robot import EXTENDED, RETRACTED
from cst_bayes.domains.red_room.room import (
    DOOR_Y,
    OBJECT_SPECS,
    OBJECTS,
    ROOM_X,
    WALL_T,
)
from cst_bayes.domains.red_room.sensing import wrap
from cst_bayes.domains.red_room.sim import RedRoom

__all__ = [
    "Command", "ControllerResult", "CONTROLLERS", "HAND_PRIMITIVES", "HAND_LABELS",
    "run_controller", "controller_factory", "V_NAV", "APPROACH_SPEED", "W_NAV", "EXTEND_SPEED",
    "HAND_SPEED", "R_ALIGN", "spiral_bearing",
]

V_NAV = 7.0
"""Speed of the align phases and of driving through the entrance (cm/s)."""
APPROACH_SPEED: dict[str, float] = {"button": 7.0, "handle": 7.0, "entrance": 7.0,
                                    "switch": 2.5}
"""Speed (cm/s) of each object's approach phase (``through`` for the entrance). Approaching an
object closes its distance more than twice as fast as the align phase did (:data:`R_ALIGN`),
so that the change of rate marks where the align ends; the switch, in the confined compartment,
is approached slowest, so that the change of speed marks where driving through the entrance
ends (the two phases drive straight along the same line)."""
R_ALIGN = 3.0
"""Rate (cm/s) at which the align phases change the object's distance."""
V_ALIGN_MAX = 7.0
"""Largest speed of the align phases (cm/s): the rate :data:`R_ALIGN` is kept while the
object's bearing is within ``arccos(R_ALIGN / V_ALIGN_MAX)`` (64 degrees) of the heading axis."""
W_ALIGN = 6.0
"""Largest turn rate of the align phases (rad/s): the opening turn onto the spiral's bearing
runs at this rate (see :func:`_align`)."""
W_ALIGN_STEP = 3.0
"""Largest increase of the turn rate from one step to the next in the opening turn (rad/s):
starting a turn in place at 6 rad/s at once lets the base slip by about 1 cm, 3 then 6 rad/s
by 0.5 cm (measured from rest; 3 rad/s throughout: 0.2 cm)."""
CIRCLE_COS = 0.15
"""Below this cosine of the spiral's bearing (beyond about 81 degrees from the heading) the
align phase drives along the spiral at full speed instead of keeping the distance's rate (which
would take a speed above :data:`V_ALIGN_MAX`); without it a robot that starts nearly at the
pre-approach distance but far round the object would stand still until the phase timed
out."""
TURN_OPEN_DONE = 0.05
"""Bearing error (rad) at which the align's opening turn in place ends (the spiral's bearing
feedback steers out the rest while driving)."""
W_NAV = 0.25
"""Turn rate of the navigation controllers when turning in place (rad/s)."""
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


def spiral_bearing(rho: float, psi: float, pre: float, direction: int) -> float:
    """The bearing (rad, object relative to the heading, positive left) that, held constant,
    takes the robot from polar coordinates ``(rho, psi)`` about an object onto its normal at
    distance ``pre``.

    Holding the bearing ``alpha`` while driving at speed ``v`` (a deviated pursuit, a
    logarithmic spiral about the object), the distance changes at ``-v cos(alpha)`` and the
    azimuth at ``v sin(alpha) / rho``, so ``d psi / d log(rho) = -tan(alpha)``: the spiral
    through ``(rho, psi)`` and ``(pre, 0)`` has ``tan(alpha) = psi / log(pre / rho)``, driven
    forwards (``direction`` +1) when ``rho > pre`` and in reverse (-1) when ``rho < pre``. Once
    ``rho`` has reached ``pre`` (or nearly), the bearing is the one that circles the object
    (``+-(90 - 3)`` degrees) toward its normal, or 0 when it already stands on the normal
    (within 3 cm).

    Args:
        rho: distance to the object (m).
        psi: the robot's azimuth about the object, from its normal (rad, counter-clockwise).
        pre: the distance (m) at which to meet the normal.
        direction: +1 forwards, -1 in reverse.

    Returns:
        The bearing, in (-pi/2, pi/2).
    """
    log = float(np.log(pre / rho))
    if direction * log < -0.01:
        return float(np.arctan(psi / log))
    if abs(psi) * rho < 0.03:  # on the normal: the last centimetre straight at the object
        return 0.0
    return -float(np.sign(psi) or 1.0) * direction * (np.pi / 2 - 0.05)


def _rotate_to_bearing(sim: RedRoom, spec, bearing: float, label: str, dog: _Watchdog,
                       rate: float, tol: float = 0.004) -> Generator[Command, None, None]:
    """Turn in place at the constant ``rate`` until the object is at ``bearing`` (the last step
    shortened to land on it), the shorter way round."""
    while True:
        _, _, alpha = _polar(sim, spec)
        e = float(wrap(bearing - alpha))  # turning by -e (right for e > 0) brings alpha there
        if abs(e) < tol:
            return
        w = -float(np.sign(e)) * min(rate, abs(e) / DT)
        dog.check(0.0)
        yield _torso(0.0, w, label)


def _align(sim: RedRoom, spec, label: str, dog: _Watchdog) -> Generator[Command, None, None]:
    """The align phase: a quick turn in place onto the spiral's bearing, then change the
    object's distance at the constant rate :data:`R_ALIGN` (forwards toward it from beyond the
    pre-approach distance, in reverse from nearer) on the logarithmic spiral that meets its
    normal at that distance (:func:`spiral_bearing`, re-planned every step).

    The opening turn runs at :data:`W_ALIGN` (6 rad/s), so that even the turn from an object
    abeam (after the handle, the entrance is 94 degrees to the left) lasts three or four steps:
    a turn in place is a second motion in the object's (distance, angle) coordinates (the
    distance idle, the angle a much more precise clock than the distance), and CST cuts it off
    as a segment of its own once it lasts 5-8 steps (docs/red_room.md). From the turn's end
    the distance follows the schedule ``rho0 -+ R_ALIGN t``: each step the speed is the one
    that ends the step on it, ``(rho - rho_next) / (cos(alpha) dt)`` for the bearing ``alpha``
    in mid-step (at most :data:`V_ALIGN_MAX`), so the phase's return is an affine function of
    the distance, the same function from every start. The last step lands on the
    pre-approach distance.
    """
    r = R_ALIGN / 100
    vmax = V_ALIGN_MAX / 100
    rho0, psi, alpha = _polar(sim, spec)
    direction = 1 if rho0 > spec.pre else -1
    w_prev = 0.0
    for _ in range(12):  # the opening turn in place (deadbeat: the last step lands on it)
        target = spiral_bearing(rho0, psi, spec.pre, direction)
        e = float(wrap(alpha - target))
        if abs(e) < TURN_OPEN_DONE:
            break
        w = float(np.clip(e / DT, -W_ALIGN, W_ALIGN))
        if abs(w) > abs(w_prev):  # speeding up is limited (wheel slip), slowing down is not
            w = float(np.clip(w, w_prev - W_ALIGN_STEP, w_prev + W_ALIGN_STEP))
        w_prev = w
        dog.check(0.0)
        yield _torso(0.0, w, label)
        rho0, psi, alpha = _polar(sim, spec)
    for k in range(1, 4000):
        rho, psi, alpha = _polar(sim, spec)
        to_go = direction * (rho - spec.pre)
        if to_go <= 0.002 and abs(psi) * rho < 0.03:
            return
        target = spiral_bearing(rho, psi, spec.pre, direction)
        e = float(wrap(alpha - target))
        w = float(np.clip(e / DT, -W_ALIGN, W_ALIGN))  # deadbeat: lands on the target
        # the distance this step should end at, on the schedule rho0 - direction * r * t, and
        # the speed that gets it there given the bearing in mid-step
        goal = max(rho0 - direction * r * DT * k, spec.pre) if direction > 0 else min(
            rho0 + r * DT * k, spec.pre)
        c = float(np.cos(alpha - 0.5 * DT * w))
        if np.cos(target) < CIRCLE_COS:
            # the spiral is nearly a circle about the object (a long way round it at nearly
            # the pre-approach distance; never in the demonstrations): no speed keeps the
            # distance's rate, so drive along it at full speed (unless the object has swung
            # behind: then turn first)
            v = direction * vmax if c > 0.02 else 0.0
        else:
            v = 0.0 if abs(c) < 0.15 else float(np.clip((rho - goal) / (c * DT), -vmax, vmax))
        w = float(np.clip(w + v * np.sin(alpha) / rho, -W_ALIGN, W_ALIGN))
        dog.check(abs(v) * 100 if abs(v) > 0.01 else 0.0)
        yield _torso(v * 100, w, label)
    raise _Fail("timeout")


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
            yield from _align(sim, spec, align, dog)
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
