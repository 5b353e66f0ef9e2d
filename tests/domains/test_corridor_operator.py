"""The simulated operator: it finishes the task from several starts, with the variation a person
shows; runs with perceptual data loss are detected and only those."""

from __future__ import annotations

import numpy as np
import pytest

from cst_bayes.domains.corridor.demos import (
    MAX_BLIND,
    data_loss,
    longest_blind,
    plan_runs,
    record_demonstrations,
)
from cst_bayes.domains.corridor.operator import PHASES, draw_operator, draw_start, teleoperate
from cst_bayes.domains.corridor.sim import COLUMNS, Corridor


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_operator_reaches_the_goal_from_several_starts(seed: int) -> None:
    rng = np.random.default_rng(seed)
    op, start = draw_operator(rng), draw_start(rng)
    with Corridor(seed=seed, pose=start) as sim:
        frame = teleoperate(sim, op)
        assert sim.done and sim.task_state().door_open
    assert list(frame.columns) == COLUMNS
    assert frame["panel_pressed"].iloc[-1] == 0.0  # rows hold the state before each step
    phases = list(dict.fromkeys(frame["phase"]))
    expected = [p for p in PHASES if p != "wait" or op.pause > 0]
    assert phases == expected
    # torso phases drive, hand phases move the hand, and the robot never leaves the world
    hand = frame["motor_mode"] == "hand"
    assert set(frame.loc[hand, "phase"]) == {"push_door", "press_panel"}
    assert (frame["x"].between(0, 375) & frame["y"].between(-220, 110)).all()
    # a clean run always has a marker in view (up to short gaps)
    assert (longest_blind(frame)[1] - longest_blind(frame)[0]) / 8 < 1.0
    assert data_loss(frame) == ""


def test_operator_runs_differ_like_a_persons() -> None:
    """Speed, durations and paths vary between runs: not one controller's trajectory."""
    lengths, speeds = [], []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        with Corridor(seed=seed, pose=draw_start(rng)) as sim:
            frame = teleoperate(sim, draw_operator(rng))
        lengths.append(len(frame))
        drive = frame[frame["phase"] == "drive_door"]
        speeds.append(float(drive["act_v"].median()))
    assert len(set(lengths)) == 3
    assert max(speeds) - min(speeds) > 1.0  # cm/s


def test_data_loss_is_detected_and_only_there() -> None:
    recs = record_demonstrations(4, seed=1)  # seed 1: runs with and without loss
    plans = plan_runs(4, seed=1)
    assert [bool(p.dropouts) for p in plans] != [False] * 4
    for rec, plan in zip(recs, plans, strict=True):
        assert rec.frame is not None
        longest = max((b - a for a, b in plan.dropouts), default=0)
        if longest / 8 > MAX_BLIND:
            assert not rec.usable and rec.discard_reason.startswith("perceptual data loss")
        else:
            assert rec.usable and rec.discard_reason == ""


def test_plans_do_not_depend_on_the_count() -> None:
    assert plan_runs(3, seed=4) == plan_runs(6, seed=4)[:3]
