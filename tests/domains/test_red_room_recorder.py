"""Recorded demonstrations and the replay hook."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cst_bayes.domains.red_room import (
    COLUMNS,
    EXPECTED_SKILLS,
    RedRoom,
    declared_ranges,
    perturbed_start_poses,
    record_demonstrations,
    run_policy,
    run_until_skill,
    skill_sequence,
)

LABELS = [
    "navigate_button:align", "navigate_button:approach", "hand_button:extend",
    "hand_button:push", "navigate_handle:align", "navigate_handle:approach",
    "hand_handle:extend", "hand_handle:pull", "navigate_entrance:align",
    "navigate_entrance:through", "navigate_switch:approach", "hand_switch:extend",
    "hand_switch:push",
]


@pytest.fixture(scope="module")
def demo() -> pd.DataFrame:
    return record_demonstrations(n=1, seed=0)[0]


@pytest.mark.slow
def test_demonstration_length_columns_and_ranges(demo: pd.DataFrame) -> None:
    assert 1000 <= len(demo) <= 1800
    assert list(demo.columns) == COLUMNS
    assert not demo.isna().any().any()
    ranges = declared_ranges()
    numeric = [c for c in COLUMNS if c not in ("motor_mode", "controller")]
    assert sorted(ranges) == sorted(numeric)
    for col in numeric:
        assert demo[col].dtype == np.float64, col
        lo, hi = ranges[col]
        assert demo[col].between(lo, hi).all(), (col, demo[col].min(), demo[col].max())
    assert (demo["reward"] == -1.0).all()
    assert np.allclose(np.diff(demo["t"]), 0.125)
    assert demo["switch_pressed"].iloc[-1] == 0.0  # the row before the final action


@pytest.mark.slow
def test_demonstration_follows_the_10_skills(demo: pd.DataFrame) -> None:
    runs = demo["controller"][demo["controller"].ne(demo["controller"].shift())].tolist()
    assert runs == LABELS
    assert tuple(skill_sequence(demo)) == EXPECTED_SKILLS
    hand = demo["controller"].str.startswith("hand_")
    assert (demo["motor_mode"][hand] == "hand").all()
    assert (demo["motor_mode"][~hand] == "torso").all()
    acts_hand = demo[["act_hand_dx", "act_hand_dy", "act_hand_dz"]]
    assert (acts_hand[~hand] == 0.0).all().all()
    assert (demo[["act_v", "act_w"]][hand] == 0.0).all().all()
    # distinct motions: aligns close the object's distance at a constant rate (3 cm/s: 0.375 cm
    # a step, up to the sensing noise), turning to it first; approaches drive straight at it
    # more than twice as fast
    for obj in ("button", "handle", "entrance"):
        phase = "through" if obj == "entrance" else "approach"
        app = demo[demo["controller"] == f"navigate_{obj}:{phase}"]
        ali = demo[demo["controller"] == f"navigate_{obj}:align"]
        dist = ali[f"torso_{obj}_dist"].to_numpy()
        rate = (dist[0] - dist[-1]) / (len(dist) - 1)
        assert abs(rate - 0.375) < 0.03, (obj, rate)
        # at most two steps of quick turn in place to face the object, then straight at it
        assert (app["act_v"].iloc[2:] > 0).all()
        assert app[f"torso_{obj}_angle"].iloc[2:].abs().max() < 0.2
        assert app["act_w"].iloc[2:].abs().max() < 0.3
    for label in LABELS:  # every phase lasts a while (at least 1 s)
        assert (demo["controller"] == label).sum() >= 8, label


@pytest.mark.slow
def test_demonstrations_start_from_perturbed_poses() -> None:
    poses = perturbed_start_poses(10, seed=0)
    assert len({p[:2] for p in poses}) == 10
    with RedRoom(seed=3) as a, RedRoom(seed=4) as b:
        assert a.start_pose != b.start_pose
        a.reset(seed=3)
        assert a.start_pose == RedRoom(seed=3).start_pose


def test_run_policy_replays_torso_and_hand_skills() -> None:
    with RedRoom(seed=2, noise=True) as sim:
        run_until_skill(sim, "torso_button:approach")

        def drive(row: dict) -> tuple[float, float]:
            return 6.0, float(np.clip(1.5 * row["torso_button_angle"], -0.3, 0.3))

        ok, rows = run_policy(sim, "torso", drive, lambda r: r["torso_button_dist"] <= 49.0,
                              max_steps=400, gaze="button", label="replay")
        assert ok and 40 < len(rows) < 300
        assert (rows["motor_mode"] == "torso").all() and (rows["controller"] == "replay").all()
        assert np.allclose(np.diff(rows["t"]), 0.125)
        assert sim.location() == "button"

        def reach(row: dict) -> tuple[float, float, float]:
            d = np.array([row["hand_button_dx"], row["hand_button_dy"], row["hand_button_dz"]])
            return tuple(3.0 * d / max(np.linalg.norm(d), 1e-9))

        ok, rows = run_policy(sim, "hand", reach, lambda r: bool(r["button_pressed"]),
                              max_steps=400)
        assert ok and sim.task_state().button_pressed
        assert (rows[["act_v", "act_w"]] == 0.0).all().all()

        ok, rows = run_policy(sim, "torso", lambda r: (0.0, 0.0), lambda r: False, max_steps=5)
        assert not ok and len(rows) == 5


def test_declared_ranges_are_finite_and_ordered() -> None:
    for col, (lo, hi) in declared_ranges().items():
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= hi, col


def test_declared_ranges_have_width() -> None:
    assert all(hi > lo for lo, hi in declared_ranges().values())
