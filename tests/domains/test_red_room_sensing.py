"""Sensing and logging: 8 Hz of simulated time, features that match the geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cst_bayes.domains.red_room import COLUMNS, OBJECT_SPECS, OBJECTS, RedRoom, run_controller
from cst_bayes.domains.red_room.sensing import FOV

# Noise off: features equal the geometry of the logged (true) pose to float precision, and the
# nominal pose to within the robot settling after the teleport.
EXACT = 1e-6
SETTLE_CM, SETTLE_RAD = 0.5, 0.01


def expected(row: dict, obj: str) -> tuple[float, float, np.ndarray]:
    """Hand computation of (dist cm, bearing rad, marker minus hand in the robot frame cm)."""
    mx, my, mz = (100 * c for c in OBJECT_SPECS[obj].marker)
    x, y, th = row["x"], row["y"], row["theta"]
    dist = math.hypot(mx - x, my - y)
    angle = (math.atan2(my - y, mx - x) - th + math.pi) % (2 * math.pi) - math.pi
    d = np.array([mx - row["hand_x"], my - row["hand_y"], mz - row["hand_z"]])
    c, s = math.cos(th), math.sin(th)
    return dist, angle, np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


def test_logging_is_8_hz_of_simulated_time() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        sim.recording = True
        x0, y0, th = sim.pose()
        for _ in range(16):  # 2 s at 6 cm/s
            sim.step("torso", (6.0, 0.0), "drive")
        frame = sim.frame()
        assert len(frame) == 16
        assert np.allclose(np.diff(frame["t"]), 0.125)
        assert sim.t == pytest.approx(2.0)
        assert sim.steps * sim.substeps == 2 * sim.physics_hz
        x1, y1, _ = sim.pose()
        assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(12.0, abs=0.6)
        assert list(frame.columns) == COLUMNS


def test_features_match_the_geometry_without_noise() -> None:
    pose = (250.0, 150.0, 1.2)
    with RedRoom(seed=0, noise=False, pose=pose) as sim:
        sim.set_pose(*pose)
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        assert math.hypot(row["x"] - pose[0], row["y"] - pose[1]) < SETTLE_CM
        assert abs(row["theta"] - pose[2]) < SETTLE_RAD
        # button at (200, 243) cm: 105.6 cm away, 0.86 rad to the left of the heading
        assert row["button_visible"] == 1.0
        nominal = math.hypot(200.0 - 250.0, 243.0 - 150.0)
        assert row["torso_button_dist"] == pytest.approx(nominal, abs=SETTLE_CM)
        assert row["torso_button_angle"] == pytest.approx(
            math.atan2(93.0, -50.0) - 1.2, abs=SETTLE_RAD)
        for obj in OBJECTS:
            if not row[f"{obj}_visible"]:
                continue
            dist, angle, local = expected(row, obj)
            assert row[f"torso_{obj}_dist"] == pytest.approx(dist, abs=EXACT)
            assert row[f"torso_{obj}_angle"] == pytest.approx(angle, abs=EXACT)
            got = [row[f"hand_{obj}_{a}"] for a in ("dx", "dy", "dz")]
            assert np.allclose(got, local, atol=EXACT)


def test_objects_out_of_view_are_held_and_flagged() -> None:
    with RedRoom(seed=0, noise=False, pose=(250.0, 150.0, 1.6)) as sim:
        sim.recording = True
        for _ in range(72):  # turn right by ~2.2 rad: the button leaves the field of view
            sim.step("torso", (0.0, -0.25))
        frame = sim.frame()
        vis = frame["button_visible"].to_numpy()
        assert vis[0] == 1.0 and vis[-1] == 0.0
        last = int(np.flatnonzero(vis)[-1])
        assert not vis[last + 1:].any()
        held = frame.iloc[last + 1:]
        for col in ("torso_button_dist", "torso_button_angle", "hand_button_dx"):
            assert (held[col] == frame[col].iloc[last]).all()
        dist, angle, _ = expected(frame.iloc[last].to_dict(), "button")
        assert abs(angle) == pytest.approx(FOV, abs=0.05)
        row = sim.observe()
        true_angle = expected(row, "button")[1]
        assert abs(true_angle) > FOV + 0.5
        # the head fixates its gaze object wherever it is (if in line of sight)
        sim.gaze = "button"
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        assert row["button_visible"] == 1.0
        dist, angle, _ = expected(row, "button")
        assert abs(angle) > FOV
        assert row["torso_button_angle"] == pytest.approx(angle, abs=EXACT)


def test_switch_is_occluded_by_the_closed_door() -> None:
    with RedRoom(seed=0, noise=False, pose=(300.0, 75.0, 0.0)) as sim:
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        assert row["entrance_visible"] == 1.0  # the robot sees the door in the doorway
        assert row["switch_visible"] == 0.0


def test_noise_is_small_seeded_and_deterministic() -> None:
    def run(seed: int):
        with RedRoom(seed=seed, noise=True) as sim:
            sim.recording = True
            run_controller(sim, "navigate_button", until_phase="align")
            return sim.frame()

    a, b, c = run(7), run(7), run(8)
    assert a.equals(b)
    assert not a.equals(c)
    vis = a[a["button_visible"] == 1.0]
    assert len(vis) > 50
    truth = np.array([expected(r, "button")[0] for r in vis.to_dict("records")])
    err = vis["torso_button_dist"].to_numpy() - truth
    assert 0.05 < np.std(err) < 3.0 and abs(np.mean(err)) < 1.5
