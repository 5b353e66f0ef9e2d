"""The corridor simulator: the Red Room's robot and stepping in the corridor world, at 8 Hz.

:class:`Corridor` is a :class:`~cst_bayes.domains.red_room.sim.RedRoom` whose world is the
corridor's (:mod:`.world`), whose sensor is the marker sensor (:mod:`.sensing`) and whose
task is to open the door and press the panel. It shares the Red Room's robot, its
:meth:`~cst_bayes.domains.red_room.sim.RedRoom.step` (motor modes ``torso`` / ``hand``, action
clipping, background arm retraction), teleporting and lifecycle; the speed limits are its own
(a human operator drives faster than the Red Room's innate controllers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.domains.corridor.sensing import FEATURE_COLUMNS, CorridorSensor
from cst_bayes.domains.corridor.world import START_POSE, CorridorLogic, build_world
from cst_bayes.domains.red_room.sim import RedRoom

__all__ = ["Corridor", "CorridorState", "COLUMNS", "ACTION_COLUMNS", "TRUTH_COLUMNS",
           "rows_to_frame", "V_MAX", "W_MAX", "HAND_MAX"]

V_MAX = 25.0
"""Largest forward speed (cm/s)."""
W_MAX = 1.5
"""Largest turn rate (rad/s)."""
HAND_MAX = 8.0
"""Largest hand speed per axis (cm/s)."""
ACTION_COLUMNS = ["act_v", "act_w", "act_hand_dx", "act_hand_dy", "act_hand_dz"]
"""Continuous actions: cm/s, rad/s, and hand velocity (cm/s, robot frame)."""
TRUTH_COLUMNS = ["x", "y", "theta", "hand_x", "hand_y", "hand_z", "t", "door_angle",
                 "door_open", "panel_pressed", "purple_source"]
"""Ground truth (never an abstraction's input): pose, hand, time, door and panel, and which
purple marker (0 none, 1 door, 2 panel) the purple features came from."""
COLUMNS: list[str] = [*FEATURE_COLUMNS, "motor_mode", "reward", *ACTION_COLUMNS, "phase",
                      *TRUTH_COLUMNS]
"""Every logged column, in order (``phase`` is the operator's phase label, ground truth)."""
_PURPLE_CODE = {None: 0.0, "door": 1.0, "panel": 2.0}


@dataclass(frozen=True)
class CorridorState:
    """The physical task state.

    Attributes:
        door_angle: the door's angle (rad; 0 shut).
        door_unlatched: the latch has released.
        door_open: the doorway is clear (angle past 1 rad).
        panel_depth_cm: how far the panel is pushed in (cm).
        panel_pressed: the panel has registered a press: the task is done.
    """

    door_angle: float
    door_unlatched: bool
    door_open: bool
    panel_depth_cm: float
    panel_pressed: bool


class Corridor(RedRoom):
    """The simulated corridor (headless pybullet, deterministic given the seed).

    Args:
        seed: seed of the sensor noise.
        noise: sensor noise on (True) or exact features (False).
        pose: start pose (x cm, y cm, heading rad); default :data:`~.world.START_POSE`.
        dropouts: perceptual data-loss step intervals (see :mod:`.sensing`).
        physics_hz: physics rate (a multiple of 8).
    """

    V_MAX = V_MAX
    W_MAX = W_MAX
    HAND_MAX = HAND_MAX

    def __init__(self, seed: int = 0, noise: bool = True,
                 pose: tuple[float, float, float] | None = None,
                 dropouts: tuple[tuple[int, int], ...] = (), physics_hz: int = 80) -> None:
        self.dropouts = tuple(dropouts)
        super().__init__(seed=seed, noise=noise, start_pose_noise=None, pose=pose,
                         physics_hz=physics_hz)

    def reset(self, seed: int | None = None, start_pose_noise: Any = None,
              pose: tuple[float, float, float] | None = None) -> dict[str, Any]:
        """Rebuild the world: door shut, panel out, robot at ``pose``, log cleared.

        Args:
            seed: new noise seed (None keeps the generator going).
            start_pose_noise: unused (the operator's starts are drawn by :mod:`.demos`).
            pose: start pose (x cm, y cm, heading rad); default the nominal one.

        Returns:
            The first observation row.
        """
        self.phase = ""
        return super().reset(seed, None, pose)

    def _build_world(self, bc: Any) -> tuple[Any, Any]:
        room = build_world(bc)
        return room, CorridorLogic(bc, room)

    def _start_pose(self, start_pose_noise: Any,
                    pose: tuple[float, float, float] | None) -> tuple[float, float, float]:
        if pose is None:
            return (START_POSE[0] * 100, START_POSE[1] * 100, START_POSE[2])
        return pose

    def _make_sensor(self, bc: Any) -> Any:
        return CorridorSensor(bc, self.robot, self.room, self.rng, noise=self.noise,
                              dropouts=self.dropouts)

    # ------------------------------------------------------------------ state
    def task_state(self) -> CorridorState:  # type: ignore[override]
        """The door and the panel."""
        lg = self.logic
        return CorridorState(lg.door_angle(), lg.unlatched, lg.door_open(),
                             lg.panel_depth() * 100, lg.panel_pressed)

    @property
    def done(self) -> bool:
        """Whether the panel has registered a press."""
        return self.logic.panel_pressed

    def location(self) -> str:
        """Which part of the world the torso is in: "corridor1", "junction" or "corridor2"."""
        x, y, _ = self.robot.pose()
        if x < 2.62:
            return "corridor1"
        return "junction" if y > 0.16 else "corridor2"

    @property
    def gaze(self) -> None:
        """The corridor robot's head looks straight ahead (no gaze object)."""
        return None

    @gaze.setter
    def gaze(self, obj: object) -> None:
        if obj is not None:
            raise ValueError("the corridor robot's head is fixed: gaze must be None")

    def visible_objects(self, ignore_heading: bool = False) -> list[str]:
        """Markers in view now (``ignore_heading`` is not supported: the head is fixed)."""
        if ignore_heading:
            raise ValueError("the corridor sensor has no line-of-sight-only query")
        return [n for n, v in self.sensor.markers_in_view().items() if v]

    def touchable_here(self) -> str | None:
        """Not used in the corridor (the operator decides what to touch)."""
        return None

    def touching(self, link: int) -> bool:
        """Whether the hand touches the world's ``link`` (door 0, panel 1, walls -1)."""
        return self.robot.touching(self.room, link)

    # ------------------------------------------------------------------ stepping
    def _task_state(self) -> dict[str, float]:
        """The corridor's ground-truth columns (:meth:`RedRoom.observe` adds them to a row)."""
        lg = self.logic
        return dict(door_angle=lg.door_angle(), door_open=float(lg.door_open()),
                    panel_pressed=float(lg.panel_pressed),
                    purple_source=_PURPLE_CODE[self.sensor.source.get("purple")])

    def step(self, motor_mode: str, action: tuple[float, ...] | np.ndarray,
             controller: str = "", arm_goal: np.ndarray | None = None) -> dict[str, Any]:
        """One 1/8 s step (:meth:`RedRoom.step`); the row's ``phase`` is ``controller``."""
        row = super().step(motor_mode, action, controller=controller, arm_goal=arm_goal)
        row["phase"] = row.pop("controller")
        return row

    def frame(self) -> pd.DataFrame:
        """The recorded rows as a DataFrame with :data:`COLUMNS`."""
        return rows_to_frame(self.log)

    # ------------------------------------------------------------------ snapshots
    def snapshot(self) -> dict[str, Any]:  # type: ignore[override]
        """Save the simulation state (physics, latch, sensor, arm target, clock)."""
        sen, rob = self.sensor, self.robot
        return {"bullet": self.bc.saveState(), "t": self.t, "steps": self.steps,
                "unlatched": self.logic.unlatched, "pressed": self.logic.panel_pressed,
                "values": {c: v.copy() for c, v in sen.values.items()},
                "est": ({c: v.copy() for c, v in sen.est_xy.items()},
                        {c: v.copy() for c, v in sen.est_xyz.items()}),
                "last_source": dict(sen.last_source),
                "visible": dict(sen.visible), "source": dict(sen.source),
                "step_index": sen.step_index, "rng": self.rng.bit_generator.state,
                "hand_target": rob.hand_target.copy(), "braked": rob._brake is not None}

    def restore(self, snap: dict[str, Any]) -> None:  # type: ignore[override]
        """Return to a :meth:`snapshot` (motor commands are re-sent: pybullet does not save
        them)."""
        self.bc.restoreState(stateId=snap["bullet"])
        self.t, self.steps = snap["t"], snap["steps"]
        self.logic.unlatched, self.logic.panel_pressed = snap["unlatched"], snap["pressed"]
        self.logic.latch()
        sen = self.sensor
        sen.values = {c: v.copy() for c, v in snap["values"].items()}
        sen.est_xy = {c: v.copy() for c, v in snap["est"][0].items()}
        sen.est_xyz = {c: v.copy() for c, v in snap["est"][1].items()}
        sen.last_source = dict(snap["last_source"])
        sen.visible, sen.source = dict(snap["visible"]), dict(snap["source"])
        sen.step_index = snap["step_index"]
        self.rng.bit_generator.state = snap["rng"]
        rob = self.robot
        rob.set_hand_target(snap["hand_target"])
        rob._brake = None
        if snap["braked"]:
            rob.drive(0.0, 0.0)
        self.log = []

    def state_dict(self) -> dict[str, Any]:
        """Task state plus pose, for messages and tests."""
        x, y, th = self.pose()
        ts = self.task_state()
        return {"door_angle": ts.door_angle, "door_open": ts.door_open,
                "panel_pressed": ts.panel_pressed, "x": x, "y": y, "theta": th,
                "location": self.location(), "t": self.t}


def rows_to_frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """Rows to a DataFrame with :data:`COLUMNS` (float except the two label columns)."""
    frame = pd.DataFrame(rows, columns=COLUMNS)
    for col in COLUMNS:
        frame[col] = frame[col].astype(str if col in ("motor_mode", "phase") else float)
    return frame


