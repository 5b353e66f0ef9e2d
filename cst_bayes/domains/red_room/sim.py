"""The Red Room simulator: world, robot, room logic and sensing, stepped at 8 Hz."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.domains.red_room.client import Client
from cst_bayes.domains.red_room.robot import EXTENDED, Robot
from cst_bayes.domains.red_room.room import (
    DOOR_LIFT,
    DOOR_LINK,
    DOOR_SPEED,
    OBJECT_SPECS,
    OBJECTS,
    START_POSE,
    TOUCHABLE,
    RoomLogic,
    build_room,
)
from cst_bayes.domains.red_room.sensing import Sensor, feature_columns, wrap

__all__ = [
    "RedRoom", "TaskState", "COLUMNS", "FEATURE_COLUMNS", "ACTION_COLUMNS", "CONTROL_HZ",
    "DEFAULT_START_NOISE", "perturbed_start", "V_MAX", "W_MAX", "HAND_MAX", "Snapshot",
]

CONTROL_HZ = 8
"""Control and logging rate (Hz of simulated time)."""
PHYSICS_HZ = 80
"""Default physics rate (Hz); each control step is PHYSICS_HZ / CONTROL_HZ physics steps."""
V_MAX = 7.0
"""Largest forward speed (cm/s) accepted by :meth:`RedRoom.step`."""
W_MAX = 6.0
"""Largest turn rate (rad/s) accepted by :meth:`RedRoom.step`."""
HAND_MAX = 6.0
"""Largest hand speed per axis (cm/s) accepted by :meth:`RedRoom.step`."""
ARM_GOAL_SPEED = 0.10
"""Speed (m/s) at which a background arm goal (retraction during navigation) is tracked."""
DEFAULT_START_NOISE = (40.0, float(np.pi / 4))
"""Default start-pose perturbation: uniform +-40 cm in x and in y, +-45 degrees in heading."""

FEATURE_COLUMNS: list[str] = [c for o in OBJECTS for c in (*feature_columns(o), f"{o}_visible")]
"""Sensed feature columns, per object: torso dist/angle, hand dx/dy/dz, visible."""
ACTION_COLUMNS = ["act_v", "act_w", "act_hand_dx", "act_hand_dy", "act_hand_dz"]
"""Continuous action columns: cm/s, rad/s, and hand velocity (cm/s, robot frame)."""
TRUTH_COLUMNS = ["x", "y", "theta", "hand_x", "hand_y", "hand_z", "t", "button_pressed",
                 "handle_pulled", "door_open", "switch_pressed"]
COLUMNS: list[str] = [*FEATURE_COLUMNS, "motor_mode", "reward", *ACTION_COLUMNS, "controller",
                      *TRUTH_COLUMNS]
"""Every logged column, in order."""


@dataclass(frozen=True)
class TaskState:
    """Physical state of the task.

    Attributes:
        button_pressed: the button has been pressed (latched by the room logic).
        handle_pulled: the handle is currently pulled down past its threshold.
        handle_pulls: number of times the handle has been pulled.
        door_unlocked: the room logic has started opening the door (latched).
        door_open: the door is physically open (lifted past 85 cm).
        door_lift_cm: the door's lift (cm).
        switch_pressed: the switch has been pressed: the task is done.
    """

    button_pressed: bool
    handle_pulled: bool
    handle_pulls: int
    door_unlocked: bool
    door_open: bool
    door_lift_cm: float
    switch_pressed: bool


def perturbed_start(rng: np.random.Generator,
                    noise: tuple[float, float] | None = DEFAULT_START_NOISE
                    ) -> tuple[float, float, float]:
    """A start pose (x cm, y cm, heading rad) drawn uniformly around :data:`START_POSE`.

    x and y are each moved by up to ``noise[0]`` (independently), the heading by up to
    ``noise[1]``. The first align phase changes the button's distance at a constant rate from
    wherever it starts (:mod:`~cst_bayes.domains.red_room.controllers`), so its return is the
    same function of that distance from every start, and the demonstrations' align skills
    share one value function however far apart they start.

    Args:
        rng: the random generator.
        noise: half-widths (cm, rad) of the uniform perturbation, or None for none.
    """
    x, y, th = START_POSE[0] * 100, START_POSE[1] * 100, START_POSE[2]
    if noise is None:
        return x, y, th
    dp, dth = noise
    dx, dy, dh = rng.uniform(-1.0, 1.0, size=3)
    return (float(x + dp * dx), float(y + dp * dy), float(th + dth * dh))


class RedRoom:
    """The simulated Red Room (headless pybullet, deterministic given the seed).

    Use it as a context manager (``with RedRoom(seed=0) as sim:``) or call :meth:`close`.
    Poses are in the room frame, in centimetres and radians. :meth:`step` advances 1/8 s. The
    innate controllers run on it with
    :func:`~cst_bayes.domains.red_room.controllers.run_controller`.

    Attributes:
        V_MAX, W_MAX, HAND_MAX: the speed limits :meth:`step` clips actions to (class
            attributes, the module's constants; a subclass world may set its own).
        recording: when True, :meth:`step` appends its row to :attr:`log`.
        sensing: when False the sensors are not updated (faster; the controllers do not need
            them): used while learning.

    Args:
        seed: seed of the start-pose perturbation and of the sensor noise.
        noise: sensor noise on (True) or exact features (False).
        start_pose_noise: start-pose perturbation half-widths (cm, rad); None for the nominal
            start pose.
        pose: an explicit start pose (x cm, y cm, heading rad); overrides the perturbation.
        physics_hz: physics rate; must be a multiple of 8.
    """

    V_MAX: float = V_MAX
    W_MAX: float = W_MAX
    HAND_MAX: float = HAND_MAX

    def __init__(self, seed: int = 0, noise: bool = True,
                 start_pose_noise: tuple[float, float] | None = DEFAULT_START_NOISE,
                 pose: tuple[float, float, float] | None = None,
                 physics_hz: int = PHYSICS_HZ) -> None:
        if physics_hz % CONTROL_HZ:
            raise ValueError(f"physics_hz must be a multiple of {CONTROL_HZ}, got {physics_hz}")
        self.bc = Client()
        self.physics_hz = physics_hz
        self.substeps = physics_hz // CONTROL_HZ
        self.noise = noise
        self.recording = False
        self.sensing = True
        self.log: list[dict[str, Any]] = []
        self.reset(seed, start_pose_noise, pose)

    # ------------------------------------------------------------------ lifecycle
    def reset(self, seed: int | None = None,
              start_pose_noise: tuple[float, float] | None = DEFAULT_START_NOISE,
              pose: tuple[float, float, float] | None = None) -> dict[str, Any]:
        """Rebuild the world: room reset, robot at a (perturbed) start pose, log cleared.

        Args:
            seed: new seed (None keeps the previous one's generator going).
            start_pose_noise: start-pose perturbation half-widths (cm, rad), or None.
            pose: explicit start pose (x cm, y cm, heading rad).

        Returns:
            The first observation row (see :meth:`observe`).
        """
        if seed is not None or not hasattr(self, "rng"):
            self.seed = 0 if seed is None else int(seed)
            self.rng = np.random.default_rng(self.seed)
        bc = self.bc
        bc.resetSimulation()
        bc.setGravity(0, 0, -9.81)
        bc.setTimeStep(1.0 / self.physics_hz)
        bc.setPhysicsEngineParameter(enableConeFriction=0)
        self.room, self.logic = self._build_world(bc)
        start = self._start_pose(start_pose_noise, pose)
        self.start_pose = tuple(float(v) for v in start)
        self.robot = Robot(bc, (start[0] / 100, start[1] / 100, start[2]))
        for _ in range(self.substeps):  # let the robot settle on its wheels
            bc.stepSimulation()
        self.sensor = self._make_sensor(bc)
        self.t = 0.0
        self.steps = 0
        self.log = []
        return self.observe()

    # The three hooks a world built on this robot overrides (the corridor does).
    def _build_world(self, bc: Any) -> tuple[Any, Any]:
        """The world's bodies and its task logic, built into the fresh simulation ``bc``."""
        room = build_room(bc)
        return room, RoomLogic(bc, room)

    def _start_pose(self, start_pose_noise: tuple[float, float] | None,
                    pose: tuple[float, float, float] | None) -> tuple[float, float, float]:
        """The start pose (x cm, y cm, heading rad): ``pose``, or a perturbed nominal start."""
        return pose if pose is not None else perturbed_start(self.rng, start_pose_noise)

    def _make_sensor(self, bc: Any) -> Any:
        """The sensor of the robot in this world."""
        return Sensor(bc, self.robot, self.room, self.rng, noise=self.noise)

    def close(self) -> None:
        """Disconnect the physics server."""
        self.bc.close()

    def __enter__(self) -> RedRoom:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ state
    def pose(self) -> tuple[float, float, float]:
        """Robot pose (x cm, y cm, heading rad) in the room frame."""
        x, y, th = self.robot.pose()
        return x * 100, y * 100, th

    def set_pose(self, x: float, y: float, theta: float, retract_arm: bool = True) -> None:
        """Teleport the robot, at rest, to (x cm, y cm, heading rad).

        Args:
            x, y, theta: the pose.
            retract_arm: also teleport the arm to its retracted pose (else it stays as is).
        """
        self.robot.set_pose((x / 100, y / 100, theta))
        if retract_arm:
            self.robot.reset_arm()
        self.bc.stepSimulation()
        self.sensor.reset()

    def hand_position(self) -> np.ndarray:
        """Hand position (cm) in the room frame."""
        return self.robot.hand_world() * 100

    def task_state(self) -> TaskState:
        """The physical task state (button, handle, door, switch)."""
        lg = self.logic
        return TaskState(lg.button_pressed, lg.handle_down, lg.handle_pulls, lg.door_unlocked,
                         lg.door_open(), lg.door_position() * 100, lg.switch_pressed)

    @property
    def done(self) -> bool:
        """Whether the switch has been pressed."""
        return self.logic.switch_pressed

    def location(self) -> str:
        """Which object the robot is at ("button", ..., "switch") or "none".

        The robot is at an object when its torso is within 6 cm of the object's reach pose
        (for the entrance: just inside the compartment) and it faces the object (within
        0.3 rad).
        """
        x, y, th = self.robot.pose()
        for o in OBJECTS:
            spec = OBJECT_SPECS[o]
            rx, ry = spec.reach_xy
            if abs(float(wrap(th - spec.facing))) < 0.3 and np.hypot(x - rx, y - ry) < 0.06:
                return o
        return "none"

    @property
    def gaze(self) -> str | None:
        """The object the head fixates (None: straight ahead); see :mod:`.sensing`."""
        return self.sensor.gaze

    @gaze.setter
    def gaze(self, obj: str | None) -> None:
        if obj is not None and obj not in OBJECTS:
            raise ValueError(f"gaze must be one of {OBJECTS} or None, got {obj!r}")
        changed = obj != self.sensor.gaze
        self.sensor.gaze = obj
        if changed and self.sensing:
            self.sensor.look()

    def arm_extended(self) -> bool:
        """Whether the hand is at the extended pose (within 2 cm)."""
        return bool(np.linalg.norm(self.robot.hand_local() - EXTENDED) < 0.02)

    def visible_objects(self, ignore_heading: bool = True) -> list[str]:
        """Objects that the robot can see: in line of sight (and, optionally, in view).

        Args:
            ignore_heading: True: line of sight only (the robot may look around); False:
                also inside the field of view.
        """
        vis = self.sensor.line_of_sight() if ignore_heading else self.sensor.in_view()
        return [o for o in OBJECTS if vis[o]]

    def touchable_here(self) -> str | None:
        """The object the hand controllers can act on at the current location, if any."""
        loc = self.location()
        return loc if loc in TOUCHABLE else None

    # ------------------------------------------------------------------ stepping
    def observe(self) -> dict[str, Any]:
        """The current row: sensed features and ground truth (no action columns)."""
        row: dict[str, Any] = self.sensor.features()
        x, y, th = self.robot.pose()
        hand = self.robot.hand_world() * 100
        row.update(x=x * 100, y=y * 100, theta=float(wrap(th)), hand_x=float(hand[0]),
                   hand_y=float(hand[1]), hand_z=float(hand[2]), t=self.t)
        row.update(self._task_state())
        return row

    def _task_state(self) -> dict[str, float]:
        """The task's ground-truth columns of a row (a subclass's world has its own)."""
        lg = self.logic
        return dict(button_pressed=float(lg.button_pressed), handle_pulled=float(lg.handle_down),
                    door_open=float(lg.door_open()), switch_pressed=float(lg.switch_pressed))

    def step(self, motor_mode: str, action: tuple[float, ...] | np.ndarray,
             controller: str = "", arm_goal: np.ndarray | None = None) -> dict[str, Any]:
        """Apply one action for 1/8 s and return the logged row (state before the action).

        Args:
            motor_mode: "torso" (action = (v cm/s, w rad/s)) or "hand" (action = hand velocity
                (dx, dy, dz) cm/s in the robot frame; the base brakes).
            action: the action; clipped to the speed limits.
            controller: label logged in the ``controller`` column.
            arm_goal: torso mode only: a base-frame hand position (m) that the arm moves toward
                in the background (used to retract the arm while driving); not an action.

        Returns:
            The row: observation, ``motor_mode``, ``reward`` (-1), actions, ``controller``.
        """
        dt = 1.0 / CONTROL_HZ
        row = self.observe()
        a = np.asarray(action, dtype=float)
        v = w = 0.0
        hand_v = np.zeros(3)
        if motor_mode == "torso":
            if a.shape != (2,):
                raise ValueError(f"torso action must be (v, w), got {action!r}")
            v = float(np.clip(a[0], -self.V_MAX, self.V_MAX))
            w = float(np.clip(a[1], -self.W_MAX, self.W_MAX))
            self.robot.drive(v / 100, w)
            if arm_goal is not None:
                d = np.asarray(arm_goal) - self.robot.hand_target
                n = float(np.linalg.norm(d))
                if n > 1e-6:
                    step = min(n, ARM_GOAL_SPEED * dt)
                    self.robot.set_hand_target(self.robot.hand_target + d * (step / n))
        elif motor_mode == "hand":
            if a.shape != (3,):
                raise ValueError(f"hand action must be (dx, dy, dz), got {action!r}")
            hand_v = np.clip(a, -self.HAND_MAX, self.HAND_MAX)
            self.robot.drive(0.0, 0.0)
            self.robot.set_hand_target(self.robot.hand_target + hand_v / 100 * dt)
        else:
            raise ValueError(f"motor_mode must be 'torso' or 'hand', got {motor_mode!r}")
        row.update(motor_mode=motor_mode, reward=-1.0, act_v=v, act_w=w,
                   act_hand_dx=float(hand_v[0]), act_hand_dy=float(hand_v[1]),
                   act_hand_dz=float(hand_v[2]), controller=controller)
        bc = self.bc
        for _ in range(self.substeps):
            bc.stepSimulation()
        self.logic.update()
        if self.sensing:
            self.sensor.update()
        self.steps += 1
        self.t = self.steps * dt
        if self.recording:
            self.log.append(row)
        return row

    def frame(self) -> pd.DataFrame:
        """The recorded rows as a DataFrame with :data:`COLUMNS`."""
        return rows_to_frame(self.log)

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> Snapshot:
        """Save the whole simulation state (physics, room latches, sensor, robot commands,
        clock) so that :meth:`restore` can return to it, e.g. to replay several policies from
        one skill's start."""
        lg, sen, rob = self.logic, self.sensor, self.robot
        return Snapshot(
            bullet=self.bc.saveState(),
            t=self.t, steps=self.steps,
            logic=(lg.button_pressed, lg.handle_down, lg.door_unlocked, lg.switch_pressed,
                   lg.handle_pulls),
            values={o: v.copy() for o, v in sen.values.items()}, visible=dict(sen.visible),
            gaze=sen.gaze, rng=self.rng.bit_generator.state,
            hand_target=rob.hand_target.copy(), braked=rob._brake is not None)

    def restore(self, snap: Snapshot) -> None:
        """Return to a :meth:`snapshot` of this simulator (its world must not have been reset
        since). Motor commands are not part of pybullet's saved state, so the arm target, the
        brakes and the door motor are commanded again."""
        self.bc.restoreState(stateId=snap.bullet)
        self.t, self.steps = snap.t, snap.steps
        lg = self.logic
        (lg.button_pressed, lg.handle_down, lg.door_unlocked, lg.switch_pressed,
         lg.handle_pulls) = snap.logic
        self.bc.setJointMotorControl2(self.room, DOOR_LINK, self.bc.POSITION_CONTROL,
                                      targetPosition=DOOR_LIFT if lg.door_unlocked else 0.0,
                                      force=500.0, maxVelocity=DOOR_SPEED)
        sen = self.sensor
        sen.values = {o: v.copy() for o, v in snap.values.items()}
        sen.visible = dict(snap.visible)
        sen.gaze = snap.gaze
        self.rng.bit_generator.state = snap.rng
        rob = self.robot
        rob.set_hand_target(snap.hand_target)
        rob._brake = None
        if snap.braked:
            rob.drive(0.0, 0.0)
        self.log = []

    def state_dict(self) -> dict[str, Any]:
        """Task state plus pose and location, for messages and tests."""
        x, y, th = self.pose()
        return {**asdict(self.task_state()), "x": x, "y": y, "theta": th,
                "location": self.location(), "arm_extended": self.arm_extended(), "t": self.t}


@dataclass(frozen=True)
class Snapshot:
    """A saved simulation state (see :meth:`RedRoom.snapshot`)."""

    bullet: int
    t: float
    steps: int
    logic: tuple[bool, bool, bool, bool, int]
    values: dict[str, np.ndarray]
    visible: dict[str, bool]
    gaze: str | None
    rng: dict[str, Any]
    hand_target: np.ndarray
    braked: bool


def rows_to_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Rows (dicts) to a DataFrame with :data:`COLUMNS` (float except the two label columns)."""
    frame = pd.DataFrame(rows, columns=COLUMNS)
    for col in COLUMNS:
        if col in ("motor_mode", "controller"):
            frame[col] = frame[col].astype(str)
        else:
            frame[col] = frame[col].astype(float)
    return frame
