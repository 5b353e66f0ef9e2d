"""A simulated human teleoperating the uBot through the corridor task (Section 6's demonstrations).

The paper's twelve demonstrations came from an expert operator, not from controllers. This
operator model reproduces what distinguishes a person at the joystick from a controller:

* **reaction delay**: every decision is made on what the operator saw
  :attr:`Operator.delay` control steps ago (0.25-0.5 s);
* **speed variation**: a cruising speed per run, modulated step to step by a slow random
  factor (an AR(1) process);
* **overshoot and correction**: steering is proportional to the (delayed) heading error with a
  high gain, so the heading swings past the target and is corrected; stops are judged on the
  delayed view, so the robot stops a little late and, if it overshot by more than
  :data:`OVERSHOOT_CORRECT` cm, backs up to correct;
* **a pause after opening the door** (footnote 7's "wait skill"): with probability
  :attr:`Operator.pause_probability` the operator does nothing for 2-5 s before driving on.

The task, as the operator drives it (the phase label is logged in the ``phase`` column, ground
truth only): ``drive_door`` (torso: to arm's reach of the door, aiming at its purple marker),
``push_door`` (hand: at the door marker and through, until the latch gives), a moment
standing while the door swings clear (logged as ``drive_wall``, or as ``wait`` in a run that
pauses), ``wait`` (optional), ``drive_wall`` (torso: through the doorway toward the orange marker),
``turn`` (torso: a forward arc to the right until facing down the second corridor),
``drive_panel`` (torso: to arm's reach of the panel) and ``press_panel`` (hand: at the panel's
purple marker until it registers the press). The operator sees the true world (through the
robot's cameras and by eye), delayed; the logged features are the robot's own sensing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pandas as pd

from cst_bayes.domains.corridor.sim import Corridor
from cst_bayes.domains.corridor.world import (
    DOOR_OPEN_AT,
    MARKERS,
    PANEL_CENTRE,
    START_POSE,
    UNLATCH_ANGLE,
)
from cst_bayes.domains.red_room.robot import RETRACTED
from cst_bayes.domains.red_room.sensing import wrap

__all__ = ["Operator", "OperatorFailed", "teleoperate", "draw_operator", "draw_start",
           "PHASES", "DOOR_STANDOFF", "PANEL_STANDOFF", "WALL_STANDOFF", "START_SPREAD"]

PHASES = ("drive_door", "push_door", "wait", "drive_wall", "turn", "drive_panel",
          "press_panel")
"""The operator's phases, in order (``wait`` only in some runs)."""
DOOR_STANDOFF = 0.46
"""Where the operator stops before the door: torso this far (m) from the door's face."""
PANEL_STANDOFF = 0.46
"""Where the operator stops before the panel: torso this far (m) from the panel's face."""
WALL_STANDOFF = 0.72
"""Where the operator stops driving toward the back wall (m from its face)."""
OVERSHOOT_CORRECT = 5.0
"""A stop overshot by more than this (cm) is corrected by backing up."""
START_SPREAD = (0.20, 0.18, 0.20)
"""Half-widths (x m, y m, heading rad) of the operator's start poses about the nominal one."""
DT = 1.0 / 8


class OperatorFailed(RuntimeError):
    """The operator did not finish the task in time (the run is not a demonstration)."""


@dataclass(frozen=True)
class Operator:
    """One operator run's traits.

    Attributes:
        delay: reaction delay (control steps).
        cruise: cruising speed (cm/s).
        speed_sd: step-to-step innovation (relative sd) of the slow AR(1) speed factor
            (coefficient 0.95: a stationary spread of about 3 times this).
        steer_gain: heading-error gain (rad/s per rad).
        hand_speed: hand speed (cm/s).
        turn_speed: forward speed during the turn (cm/s).
        turn_rate: turn rate of the arc (rad/s, magnitude).
        anticipation: how much of the delay's travel the operator allows for when stopping
            (1: stops on the spot; less: stops late, overshoots).
        pause: seconds of the pause after opening the door (0: none).
        seed: seeds the step-to-step variation.
    """

    delay: int
    cruise: float
    speed_sd: float
    steer_gain: float
    hand_speed: float
    turn_speed: float
    turn_rate: float
    anticipation: float
    pause: float
    seed: int

    pause_probability = 0.4


def draw_operator(rng: np.random.Generator) -> Operator:
    """Draw one run's operator traits."""
    pause = float(rng.uniform(2.0, 5.0)) if rng.random() < Operator.pause_probability else 0.0
    return Operator(delay=int(rng.integers(2, 5)), cruise=float(rng.uniform(14.0, 20.0)),
                    speed_sd=float(rng.uniform(0.01, 0.03)),
                    steer_gain=float(rng.uniform(1.6, 2.6)),
                    hand_speed=float(rng.uniform(4.5, 6.5)),
                    turn_speed=float(rng.uniform(6.0, 10.0)),
                    turn_rate=float(rng.uniform(0.45, 0.65)),
                    anticipation=float(rng.uniform(0.5, 1.0)), pause=pause,
                    seed=int(rng.integers(2**31)))


def draw_start(rng: np.random.Generator) -> tuple[float, float, float]:
    """A start pose (x cm, y cm, heading rad): where a person put the robot down."""
    sx, sy, sth = START_SPREAD
    return ((START_POSE[0] + rng.uniform(-sx, sx)) * 100,
            (START_POSE[1] + rng.uniform(-sy, sy)) * 100,
            float(START_POSE[2] + rng.uniform(-sth, sth)))


class _Driver:
    """The operator at the controls: delayed view, speed factor, logging of each step."""

    def __init__(self, sim: Corridor, op: Operator) -> None:
        self.sim, self.op = sim, op
        self.rng = np.random.default_rng(op.seed)
        self.factor = 1.0
        self.last_v = 0.0
        self.seen: deque[tuple[float, float, float, np.ndarray, float]] = deque(
            maxlen=op.delay + 1)
        self._look()

    def _look(self) -> None:
        x, y, th = self.sim.robot.pose()
        self.seen.append((x, y, th, self.sim.robot.hand_world(), self.sim.logic.door_angle()))

    def view(self) -> tuple[float, float, float, np.ndarray, float]:
        """What the operator sees now: the state ``delay`` steps ago."""
        return self.seen[0]

    def speed(self) -> float:
        self.factor = 1.0 + 0.95 * (self.factor - 1.0) + self.rng.normal(0, self.op.speed_sd)
        return self.op.cruise * float(np.clip(self.factor, 0.7, 1.3))

    def step(self, mode: str, action: tuple[float, ...], phase: str) -> None:
        goal = RETRACTED if mode == "torso" else None
        self.sim.step(mode, action, controller=phase, arm_goal=goal)
        self._look()
        if self.sim.t > 150.0:
            raise OperatorFailed(f"not done after 150 s (phase {phase})")

    # ------------------------------------------------------------------ phases
    def drive_to(self, target: np.ndarray, aim: np.ndarray, stop: float, phase: str) -> None:
        """Drive toward ``target`` (m), steering at ``aim``; stop when the delayed view says
        the torso is within ``stop`` (m) of ``target`` along the way; correct an overshoot."""
        while True:
            x, y, th, _, _ = self.view()
            rel = target - np.array([x, y])
            to_go = float(rel @ np.array([np.cos(th), np.sin(th)]))
            # what the operator allows for the travel during the reaction delay
            to_go -= self.op.anticipation * self.op.delay * DT * self.last_v / 100
            if to_go <= stop:
                break
            err = float(wrap(np.arctan2(aim[1] - y, aim[0] - x) - th))
            v = min(self.speed(), 100 * 2.0 * max(to_go - stop, 0.0) + 4.0)
            self.step("torso", (v, self.op.steer_gain * err), phase)
            self.last_v = v
        self.settle(phase)
        x, y, th = self.sim.robot.pose()
        over = -100 * float((target - np.array([x, y])) @ np.array([np.cos(th), np.sin(th)]))
        over -= -100 * stop
        while over > OVERSHOOT_CORRECT:  # backed up slowly, watching the (delayed) view
            self.step("torso", (-5.0, 0.0), phase)
            x, y, th, _, _ = self.view()
            over = 100 * float(-((target - np.array([x, y])) @ np.array([np.cos(th), np.sin(th)]))
                               + stop)
        self.settle(phase)
        self.last_v = 0.0

    def settle(self, phase: str, steps: int = 1) -> None:
        for _ in range(steps):
            self.step("torso", (0.0, 0.0), phase)

    def turn_to(self, heading: float, phase: str) -> None:
        """A forward arc to the right until the delayed heading is within 0.1 rad."""
        while True:
            _, _, th, _, _ = self.view()
            err = float(wrap(heading - th))
            if abs(err) < 0.10:
                break
            w = float(np.sign(err)) * min(self.op.turn_rate, 2.0 * abs(err) + 0.1)
            self.step("torso", (self.op.turn_speed, w), phase)

    def hand_to(self, marker: np.ndarray, through: float, done, phase: str,
                limit: int = 160) -> None:
        """Move the hand at the marker and ``through`` (m) beyond it until ``done()`` holds
        in the delayed view (or the arm is fully extended and stalled)."""
        for _ in range(limit):
            if done():
                break
            _, _, _, hand, _ = self.view()
            local = self.sim.robot.to_base(marker) - self.sim.robot.to_base(hand)
            local = local + np.array([through, 0.0, 0.0])
            n = float(np.linalg.norm(local))
            vel = local / max(n, 1e-6) * min(self.op.hand_speed, 100 * 3.0 * n + 1.0)
            self.step("hand", tuple(float(v) for v in vel * (1.0 if n > 1e-3 else 0.0)),
                      phase)
        else:
            raise OperatorFailed(f"{phase}: not done after {limit} steps")


def teleoperate(sim: Corridor, op: Operator) -> pd.DataFrame:
    """Drive the task once by teleoperation and return the logged 8 Hz demonstration.

    Args:
        sim: a freshly reset corridor (the robot at its start pose, recording off).
        op: the operator's traits.

    Returns:
        The demonstration frame (:data:`~cst_bayes.domains.corridor.sim.COLUMNS`), ending on
        the step that pressed the panel.

    Raises:
        OperatorFailed: the task was not done within 150 simulated seconds.
    """
    d = _Driver(sim, op)
    sim.recording = True
    door = np.asarray(MARKERS["door"].centre)
    d.drive_to(door[:2] - np.array([DOOR_STANDOFF, 0.0]), door[:2], 0.0, "drive_door")
    # the operator stops pushing when the door gives (its latch releases), then waits for it
    # to swing clear of the doorway before driving on
    d.hand_to(door, 0.10, lambda: d.view()[4] > UNLATCH_ANGLE, "push_door")
    while d.view()[4] < DOOR_OPEN_AT + 0.1:
        d.step("torso", (0.0, 0.0), "wait" if op.pause > 0 else "drive_wall")
    if op.pause > 0:
        for _ in range(int(round(op.pause * 8))):
            d.step("torso", (0.0, 0.0), "wait")
    orange = np.asarray(MARKERS["orange"].centre)
    d.drive_to(orange[:2] - np.array([WALL_STANDOFF, 0.0]), orange[:2], 0.0, "drive_wall")
    d.turn_to(-np.pi / 2, "turn")
    panel = np.asarray(MARKERS["panel"].centre)
    d.drive_to(panel[:2] + np.array([0.0, PANEL_STANDOFF]), panel[:2], 0.0, "drive_panel")
    d.hand_to(PANEL_CENTRE + np.array([0, 0.01, 0]), 0.06, lambda: sim.done, "press_panel")
    sim.recording = False
    return sim.frame()
