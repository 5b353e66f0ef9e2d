"""The corridor world: the door swings only when pushed hard enough, the panel registers a
press only on its plate and with force, and the sensed features match the geometry."""

from __future__ import annotations

import numpy as np
import pytest

from cst_bayes.domains.corridor.sensing import SIGMA_ANGLE, SIGMA_DIST, SIGMA_HAND
from cst_bayes.domains.corridor.sim import Corridor
from cst_bayes.domains.corridor.world import (
    DOOR_LINK,
    DOOR_OPEN_AT,
    LATCH_TORQUE,
    MARKERS,
    PANEL_CENTRE,
    PANEL_LINK,
    PANEL_SPRING,
    door_marker,
)
from cst_bayes.domains.red_room.sensing import wrap


def push_link(sim: Corridor, link: int, force: np.ndarray, at: np.ndarray,
              seconds: float) -> None:
    """Apply a constant external force at a world point for ``seconds`` of physics."""
    for _ in range(int(seconds * sim.physics_hz)):
        sim.bc.applyExternalForce(sim.room, link, list(force), list(at), sim.bc.WORLD_FRAME)
        sim.bc.stepSimulation()
        if _ % sim.substeps == 0:
            sim.logic.update()


def hand_push(sim: Corridor, steps: int) -> None:
    for _ in range(steps):
        sim.step("hand", (6.0, 0.0, -0.5))


def test_door_stays_shut_unpushed_and_under_a_light_push() -> None:
    with Corridor(seed=0, noise=False, pose=(100, 55, 0.0)) as sim:
        for _ in range(40):
            sim.step("torso", (0.0, 0.0))
        assert sim.logic.door_angle() == pytest.approx(0.0, abs=1e-3)
        lever = 0.39  # the marker's distance from the hinge (m)
        light = 0.7 * LATCH_TORQUE / lever  # 70% of the force the latch yields to
        push_link(sim, DOOR_LINK, np.array([light, 0, 0]), np.asarray(MARKERS["door"].centre),
                  2.0)
        assert sim.logic.door_angle() < 0.01 and not sim.logic.unlatched
        push_link(sim, DOOR_LINK, np.array([3 * LATCH_TORQUE / lever, 0, 0]),
                  np.asarray(MARKERS["door"].centre), 1.0)
        for _ in range(24):
            sim.step("torso", (0.0, 0.0))
        assert sim.logic.unlatched and sim.task_state().door_open


def test_the_hand_pushes_the_door_open_and_it_swings_away() -> None:
    with Corridor(seed=0, noise=False, pose=(215, 55, 0.0)) as sim:
        hand_push(sim, 60)
        assert sim.task_state().door_open
        assert sim.logic.door_angle() > DOOR_OPEN_AT
        # the marker has turned with the door, away from the robot
        centre, normal = door_marker(sim.logic.door_angle())
        assert centre[0] > 2.9 and normal[1] < -0.9


def test_driving_into_the_shut_door_with_the_arm_retracted_stays_shut_a_moment() -> None:
    """Nothing but a push opens it: standing still next to it for 10 s does not."""
    with Corridor(seed=0, noise=False, pose=(215, 55, 0.0)) as sim:
        for _ in range(80):
            sim.step("torso", (0.0, 0.0))
        assert not sim.logic.unlatched


@pytest.mark.parametrize(("offset_cm", "pressed"), [(0.0, True), (6.0, True), (-6.0, True),
                                                     (25.0, False), (-25.0, False)])
def test_panel_registers_a_press_only_inside_its_area(offset_cm: float, pressed: bool) -> None:
    with Corridor(seed=0, noise=False,
                  pose=(PANEL_CENTRE[0] * 100 + offset_cm, -170, -np.pi / 2)) as sim:
        hand_push(sim, 100)
        assert sim.done is pressed
        assert sim.touching(PANEL_LINK) is pressed


def test_panel_needs_force() -> None:
    with Corridor(seed=0, noise=False, pose=(100, 55, 0.0)) as sim:
        at = PANEL_CENTRE + np.array([0, 0.01, 0])
        push_link(sim, PANEL_LINK, np.array([0, -0.5 * PANEL_SPRING, 0]), at, 2.0)
        assert not sim.done
        push_link(sim, PANEL_LINK, np.array([0, -3 * PANEL_SPRING, 0]), at, 1.0)
        assert sim.done


@pytest.mark.parametrize("pose", [(55, 55, 0.0), (120, 30, 0.3), (200, 80, -0.25)])
def test_features_match_the_geometry(pose: tuple[float, float, float]) -> None:
    with Corridor(seed=0, noise=False, pose=pose) as sim:
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        x, y, th = sim.pose()
        door = np.asarray(MARKERS["door"].centre) * 100
        assert row["purple_visible"] == 1.0
        assert row["torso_purple_dist"] == pytest.approx(np.hypot(door[0] - x, door[1] - y),
                                                         abs=1e-6)
        assert row["torso_purple_angle"] == pytest.approx(
            float(wrap(np.arctan2(door[1] - y, door[0] - x) - th)), abs=1e-9)
        local = sim.robot.to_base(door / 100) * 100 - sim.robot.to_base(
            sim.robot.hand_world()) * 100
        got = [row["hand_purple_dx"], row["hand_purple_dy"], row["hand_purple_dz"]]
        np.testing.assert_allclose(got, local, atol=1e-6)
        # the shut door hides the orange and yellow markers behind it
        assert row["orange_visible"] == 0.0 and row["yellow_visible"] == 0.0


def test_visibility_field_of_view_and_which_purple() -> None:
    with Corridor(seed=0, noise=False, pose=(100, 55, 0.0)) as sim:
        sim.set_pose(100, 55, np.deg2rad(60))  # the door 60 degrees to the right: out of view
        sim.step("torso", (0.0, 0.0))
        assert sim.observe()["purple_visible"] == 0.0
        # in the second corridor facing the end wall: purple is the panel
        sim.set_pose(320, -60, -np.pi / 2)
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        panel = np.asarray(MARKERS["panel"].centre) * 100
        assert row["purple_visible"] == 1.0 and row["purple_source"] == 2.0
        assert row["torso_purple_dist"] == pytest.approx(np.hypot(panel[0] - 320, panel[1] + 60),
                                                         abs=0.5)
        # in the junction facing the back wall: orange ahead, yellow 45 degrees right
        sim.set_pose(300, 55, 0.0)
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        assert row["orange_visible"] == 1.0 and row["torso_orange_angle"] == pytest.approx(
            0.0, abs=0.01)
        assert row["yellow_visible"] == 0.0  # 48 degrees right: outside the 40-degree view


def test_noise_grows_with_distance() -> None:
    """Sample standard deviations at 100 cm and 300 cm against a + b d (n = 4000: the sample
    sd's relative error is about 1.1%; the tolerance is 5%)."""
    with Corridor(seed=3, noise=True) as sim:
        for d in (100.0, 300.0):
            v = np.array([d, 0.2, 30.0, 0.0, 0.0])
            z = np.stack([sim.sensor._noisy(v) for _ in range(4000)])
            assert z[:, 0].std() == pytest.approx(SIGMA_DIST[0] + SIGMA_DIST[1] * d, rel=0.05)
            assert z[:, 1].std() == pytest.approx(SIGMA_ANGLE[0] + SIGMA_ANGLE[1] * d, rel=0.05)
            assert z[:, 2].std() == pytest.approx(SIGMA_HAND[0] + SIGMA_HAND[1] * 30, rel=0.05)


def test_filter_reduces_noise_and_dropout_holds_values() -> None:
    with Corridor(seed=1, noise=True, pose=(100, 55, 0.0), dropouts=((10, 20),)) as sim:
        dists, vis = [], []
        for _ in range(30):
            row = sim.step("torso", (0.0, 0.0))
            dists.append(row["torso_purple_dist"])
            vis.append(row["purple_visible"])
        truth = np.hypot(MARKERS["door"].centre[0] * 100 - sim.pose()[0],
                         MARKERS["door"].centre[1] * 100 - sim.pose()[1])
        # rows hold the state before each step: row k shows the sensing after k updates
        assert vis[:10] == [1.0] * 10 and vis[10:20] == [0.0] * 10 and vis[20] == 1.0
        assert len(set(dists[9:20])) == 1  # standing still: the prediction holds it
        raw_sd = SIGMA_DIST[0] + SIGMA_DIST[1] * truth
        # a gain-0.5 filter's stationary sd is raw / sqrt(3); 5 samples bound it loosely
        assert np.abs(np.asarray(dists[22:]) - truth).max() < 3 * raw_sd


@pytest.mark.parametrize("remembered", [True, False])
def test_a_remembered_value_restarts_the_track_at_the_next_measurement(remembered: bool) -> None:
    """A replay's start holds what the demonstration remembered of a marker out of view
    (``remember``): its next measurement restarts the track from the raw measurement. Stored
    as an ordinary estimate instead, the gain-0.5 filter blends it with the measurement (the
    held door value made the panel's bearing 30 degrees off): this contrast shows the test can
    fail."""
    with Corridor(seed=2, noise=True, pose=(320, -60, np.pi / 2)) as sim:  # panel behind
        sim.step("torso", (0.0, 0.0))
        assert sim.observe()["purple_visible"] == 0.0
        held = np.array([70.0, 0.15, 40.0, 5.0, 0.0])  # a door reading from long ago
        if remembered:
            sim.sensor.remember("purple", held)
        else:
            sim.sensor._store("purple", held)
        # turned to face the panel, 160 cm away (the robot moved, the sensor's memory kept)
        sim.robot.set_pose((3.2, -0.6, -np.pi / 2))
        sim.step("torso", (0.0, 0.0))
        row = sim.observe()
        panel = np.asarray(MARKERS["panel"].centre) * 100
        truth = np.hypot(panel[0] - 320, panel[1] + 60)
        assert row["purple_visible"] == 1.0
        error = abs(row["torso_purple_dist"] - truth)
        # raw noise sd 1.4 cm at 160 cm: 5 sd; the blend is off by 44 cm (measured)
        assert (error < 7.0) == remembered
