"""Demonstrations (the learned controller sequence, logged at 8 Hz) and policy replay."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.domains.red_room.controllers import run_controller
from cst_bayes.domains.red_room.learning import OPTIMAL_POLICY
from cst_bayes.domains.red_room.robot import RETRACTED
from cst_bayes.domains.red_room.room import OBJECTS, WORLD_BOUNDS_CM
from cst_bayes.domains.red_room.sim import (
    DEFAULT_START_NOISE,
    HAND_MAX,
    V_MAX,
    W_MAX,
    RedRoom,
    perturbed_start,
    rows_to_frame,
)

__all__ = [
    "declared_ranges", "record_demonstrations", "record_demonstration", "run_policy",
    "EXPECTED_SKILLS", "skill_of", "skill_sequence", "perturbed_start_poses",
    "DemonstrationFailed", "run_unlogged", "run_until_skill",
]

EXPECTED_SKILLS: tuple[str, ...] = (
    "torso_button:align", "torso_button:approach", "hand_button",
    "torso_handle:align", "torso_handle:approach", "hand_handle",
    "torso_entrance:align", "torso_entrance:through", "torso_switch:approach", "hand_switch",
)
"""The 10 skills of Table 2 (A-J), as :func:`skill_of` names them."""


class DemonstrationFailed(RuntimeError):
    """A controller of the demonstrated sequence failed."""


def declared_ranges() -> dict[str, tuple[float, float]]:
    """A (lo, hi) range per numeric logged column, guaranteed to contain every logged value.

    Only the label columns ``motor_mode`` and ``controller`` have no range. Every range has
    a non-zero width.

    Distances are bounded by the diagonal of the world's bounding box (room plus compartment,
    up to 2 m high), angles by [-pi, pi], positions by the world's bounding box (the hand by
    that box grown by the arm's reach), actions by the speed limits of
    :meth:`RedRoom.step`. Use them to scale features to [0, 1] for a Fourier basis.
    """
    (x0, x1), (y0, y1), (z0, z1) = ((round(lo, 6), round(hi, 6)) for lo, hi in WORLD_BOUNDS_CM)
    diag = math.ceil(math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2) / 10) * 10
    out: dict[str, tuple[float, float]] = {}
    for o in OBJECTS:
        out[f"torso_{o}_dist"] = (0.0, float(diag))
        out[f"torso_{o}_angle"] = (-math.pi, math.pi)
        for axis in ("dx", "dy", "dz"):
            out[f"hand_{o}_{axis}"] = (-float(diag), float(diag))
        out[f"{o}_visible"] = (0.0, 1.0)
    out["reward"] = (-1.0, 0.0)  # always -1; a range of non-zero width, safe to scale by
    out["act_v"] = (-V_MAX, V_MAX)
    out["act_w"] = (-W_MAX, W_MAX)
    for axis in ("dx", "dy", "dz"):
        out[f"act_hand_{axis}"] = (-HAND_MAX, HAND_MAX)
    out["x"] = (x0, x1)
    out["y"] = (y0, y1)
    out["theta"] = (-math.pi, math.pi)
    reach = 65.0  # the hand is at most 60 cm from the torso centre
    out["hand_x"] = (x0 - reach, x1 + reach)
    out["hand_y"] = (y0 - reach, y1 + reach)
    out["hand_z"] = (z0, z1)
    out["t"] = (0.0, 3600.0)  # every controller has a timeout: a run lasts < 1 h
    for flag in ("button_pressed", "handle_pulled", "door_open", "switch_pressed"):
        out[flag] = (0.0, 1.0)
    return out


def skill_of(controller: str) -> str:
    """Map a ``controller`` label to its skill: the navigation phases stay apart, and the
    hand controllers at one object (extend, then push or pull) collapse into one skill.

    >>> skill_of("navigate_button:align"), skill_of("hand_button:extend")
    ('torso_button:align', 'hand_button')
    """
    head, _, phase = controller.partition(":")
    if head.startswith("navigate_"):
        return f"torso_{head[len('navigate_'):]}:{phase}"
    return head


def skill_sequence(frame: pd.DataFrame) -> list[str]:
    """The run-length-collapsed sequence of skills in a demonstration."""
    out: list[str] = []
    for c in frame["controller"]:
        s = skill_of(str(c))
        if not out or out[-1] != s:
            out.append(s)
    return out


def perturbed_start_poses(n: int = 10, seed: int = 0,
                          noise: tuple[float, float] = DEFAULT_START_NOISE
                          ) -> list[tuple[float, float, float]]:
    """``n`` seeded start poses (x cm, y cm, heading rad) around the nominal start pose."""
    rng = np.random.default_rng(seed)
    return [perturbed_start(rng, noise) for _ in range(n)]


def run_unlogged(sim: RedRoom, name: str, until_phase: str | None = None) -> None:
    """Run one innate controller without logging (to reach a skill's start state).

    Raises:
        DemonstrationFailed: the controller reported failure.
    """
    res = run_controller(sim, name, until_phase=until_phase, record=False)
    if not res.success:
        raise DemonstrationFailed(f"{name} failed ({res.reason}): {sim.state_dict()}")


def run_until_skill(sim: RedRoom, skill: str, policy: Sequence[str] = OPTIMAL_POLICY) -> None:
    """Run the innate controllers of ``policy`` (unlogged) up to the start of ``skill``.

    Use it to put the robot in the start state of a skill before replaying a learned policy
    for it with :func:`run_policy`, e.g. after ``sim.reset(seed=k)`` for k = 0..9.

    Args:
        sim: the simulator, in the state where ``policy`` starts (the start pose).
        skill: one of :data:`EXPECTED_SKILLS`.
        policy: the controller sequence.

    Raises:
        ValueError: ``skill`` does not occur in ``policy``.
        DemonstrationFailed: a controller failed on the way.
    """
    if skill not in EXPECTED_SKILLS:
        raise ValueError(f"unknown skill {skill!r}; expected one of {EXPECTED_SKILLS}")

    for name in policy:
        if name.startswith("navigate_"):
            obj = name[len("navigate_"):]
            if skill == f"torso_{obj}:align":
                return
            if skill in (f"torso_{obj}:approach", f"torso_{obj}:through"):
                run_unlogged(sim, name, until_phase="align")
                return
        elif name == "hand_extend" and skill == f"hand_{sim.location()}":
            return
        run_unlogged(sim, name)
    raise ValueError(f"skill {skill!r} does not occur in the policy {list(policy)}")


def record_demonstration(sim: RedRoom, policy: Sequence[str] = OPTIMAL_POLICY) -> pd.DataFrame:
    """Execute ``policy`` (controller names) from the simulator's current state, logging.

    Raises:
        DemonstrationFailed: a controller failed.
    """
    sim.recording = True
    sim.log = []
    try:
        for name in policy:
            res = run_controller(sim, name)
            if not res.success:
                raise DemonstrationFailed(
                    f"{name} failed ({res.reason}) in demonstration with seed {sim.seed}: "
                    f"{sim.state_dict()}")
    finally:
        sim.recording = False
    return sim.frame()


def record_demonstrations(n: int = 5, seed: int = 0, policy: Sequence[str] | None = None,
                          start_pose_noise: tuple[float, float] | None = DEFAULT_START_NOISE,
                          noise: bool = True) -> list[pd.DataFrame]:
    """Record ``n`` demonstrations of the learned controller sequence from perturbed starts.

    Args:
        n: number of demonstrations.
        seed: demonstration ``i`` uses seed ``seed + i`` (start pose and sensor noise).
        policy: the controller sequence (default :data:`OPTIMAL_POLICY`; pass
            ``learn_task().policy``).
        start_pose_noise: start-pose perturbation half-widths (cm, rad).
        noise: sensor noise on/off.

    Returns:
        One DataFrame per demonstration, columns :data:`COLUMNS`, one row per 1/8 s.
    """
    pol = tuple(OPTIMAL_POLICY if policy is None else policy)
    frames = []
    with RedRoom(seed=seed, noise=noise, start_pose_noise=start_pose_noise) as sim:
        for i in range(n):
            sim.reset(seed=seed + i, start_pose_noise=start_pose_noise)
            frames.append(record_demonstration(sim, pol))
    return frames


def run_policy(sim: RedRoom, motor_mode: str, policy: Callable[[dict[str, Any]], Sequence[float]],
               stop: Callable[[dict[str, Any]], bool], max_steps: int = 2000,
               gaze: str | None = None, label: str = "policy",
               retract_arm: bool = True) -> tuple[bool, pd.DataFrame]:
    """Replay a (learned) skill policy at 8 Hz from the simulator's current state.

    Each step, the current observation row (a dict with the feature columns of
    :data:`COLUMNS`, ground truth included) is given to ``stop``; if it returns True the
    replay ends with success; else ``policy(row)`` gives the action: (v cm/s, w rad/s) in
    torso mode, (dx, dy, dz) cm/s in hand mode (robot frame), in the units of the ``act_*``
    columns.

    Args:
        sim: the simulator.
        motor_mode: "torso" or "hand".
        policy: row -> action.
        stop: row -> whether the skill's goal (the next skill's initiation set) is reached.
        max_steps: give up (failure) after this many steps.
        gaze: object for the head to fixate (default: keep the current one).
        label: value of the ``controller`` column for these rows.
        retract_arm: in torso mode, retract the arm in the background while driving, as the
            navigation controllers do.

    Returns:
        (success, rows): whether ``stop`` fired within ``max_steps``, and the logged rows.
    """
    if gaze is not None:
        sim.gaze = gaze
    rows: list[dict[str, Any]] = []
    success = False
    for _ in range(max_steps):
        if stop(sim.observe()):
            success = True
            break
        action = tuple(float(a) for a in policy(sim.observe()))
        goal = RETRACTED if retract_arm and motor_mode == "torso" else None
        row = sim.step(motor_mode, action, label, arm_goal=goal)
        rows.append(row)
    else:
        success = bool(stop(sim.observe()))
    sim.robot.drive(0.0, 0.0)
    return success, rows_to_frame(rows)

