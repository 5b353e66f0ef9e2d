"""Room logic, enforced by physics: button, handle, door and switch."""

from __future__ import annotations

import numpy as np
import pytest

from cst_bayes.domains.red_room import OBJECT_SPECS, RedRoom, run_controller
from cst_bayes.domains.red_room.room import BUTTON_LINK, DOOR_LINK


def place_at(sim: RedRoom, obj: str) -> None:
    """Teleport the robot to the object's reach pose and let it settle."""
    spec = OBJECT_SPECS[obj]
    x, y = spec.reach_xy * 100
    sim.set_pose(x, y, spec.facing)
    for _ in range(4):
        sim.step("torso", (0.0, 0.0))
    assert sim.location() == obj


def actuate(sim: RedRoom, obj: str, move: str) -> None:
    place_at(sim, obj)
    assert run_controller(sim, "hand_extend").success
    assert run_controller(sim, move).success


def wait(sim: RedRoom, seconds: float) -> None:
    for _ in range(int(seconds * 8)):
        sim.step("torso", (0.0, 0.0))


@pytest.fixture
def sim():
    with RedRoom(seed=0, noise=False) as s:
        yield s


def test_door_stays_shut_if_handle_is_pulled_before_button(sim: RedRoom) -> None:
    actuate(sim, "handle", "hand_down")
    ts = sim.task_state()
    assert ts.handle_pulls == 1 and not ts.button_pressed
    assert not ts.door_unlocked
    wait(sim, 10.0)
    assert sim.task_state().door_lift_cm < 0.5
    # pressing the button afterwards does not open it either: the handle must come after
    actuate(sim, "button", "hand_forward")
    assert sim.task_state().button_pressed
    wait(sim, 5.0)
    assert not sim.task_state().door_unlocked
    assert sim.task_state().door_lift_cm < 0.5


def test_door_opens_after_button_then_handle(sim: RedRoom) -> None:
    actuate(sim, "button", "hand_forward")
    assert sim.task_state().button_pressed
    assert not sim.task_state().door_unlocked
    actuate(sim, "handle", "hand_down")
    ts = sim.task_state()
    assert ts.handle_pulls == 1 and ts.door_unlocked
    wait(sim, 6.0)  # the motor lifts the door at 25 cm/s
    ts = sim.task_state()
    assert ts.door_open and ts.door_lift_cm > 90.0
    assert not ts.switch_pressed


def test_wrong_hand_motions_do_nothing(sim: RedRoom) -> None:
    actuate(sim, "button", "hand_down")  # pulling at the button
    actuate(sim, "handle", "hand_forward")  # pushing at the handle (hits the wall above it)
    for move in ("hand_up", "hand_left", "hand_right"):
        actuate(sim, "button", move)
    ts = sim.task_state()
    assert not (ts.button_pressed or ts.handle_pulls or ts.door_unlocked)


def test_button_needs_enough_force(sim: RedRoom) -> None:
    bc = sim.bc
    spec = OBJECT_SPECS["button"]
    point = list(spec.marker)
    into = [-c for c in spec.normal]  # into the wall

    def push(newtons: float, seconds: float = 2.0) -> None:
        force = [newtons * into[0], newtons * into[1], 0.0]
        for _ in range(int(seconds * sim.physics_hz)):
            bc.applyExternalForce(sim.room, BUTTON_LINK, force, point, bc.WORLD_FRAME)
            bc.stepSimulation()
            sim.logic.update()

    push(3.0)  # below the 6 N spring
    assert not sim.task_state().button_pressed
    push(20.0)
    assert sim.task_state().button_pressed


def test_switch_is_reachable_only_through_the_open_door(sim: RedRoom) -> None:
    ent = OBJECT_SPECS["entrance"]
    x, y = ent.pre_xy * 100
    sim.set_pose(x, y, ent.facing)
    wait(sim, 0.5)
    # door shut: the switch is out of sight, and driving through is blocked by the door
    assert "switch" not in sim.visible_objects()
    res = run_controller(sim, "navigate_switch")
    assert not res.success and res.reason == "not visible"
    res = run_controller(sim, "navigate_entrance")
    assert not res.success and res.reason == "blocked"
    assert sim.location() == "none"
    assert sim.pose()[0] < 355.0 - 15.0  # stopped by the door, still in the room
    # pressed right up against the door the hand touches the door, never the switch
    sim.set_pose(355.0 - 45.0, 75.0, 0.0)
    sim.robot.set_hand_target(np.array([0.40, 0.0, 0.54]))
    wait(sim, 3.0)
    for _ in range(40):
        sim.step("hand", (3.5, 0.0, 0.0))
    assert sim.robot.touching(sim.room, DOOR_LINK)
    assert not sim.task_state().switch_pressed
    # open the door through the mechanisms: now the switch is visible and reachable
    actuate(sim, "button", "hand_forward")
    actuate(sim, "handle", "hand_down")
    for name in ("navigate_entrance", "navigate_switch", "hand_extend", "hand_forward"):
        res = run_controller(sim, name)
        assert res.success, (name, res)
    assert sim.task_state().switch_pressed and sim.done
