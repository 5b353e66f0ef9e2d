"""The innate controllers reach their targets (closed loop, from seeded perturbed starts).

Tolerances: navigation ends within 2 cm of the object's reach pose (the torso position at
arm's reach on the object's normal) and within 0.05 rad of facing the object; hand extension
ends within 1 cm of the extended pose; each directional hand move in free space travels
14 +- 1 cm; pushes and pulls actuate their mechanism.
"""

from __future__ import annotations

import numpy as np
import pytest

from cst_bayes.domains.red_room import OBJECT_SPECS, RedRoom, run_controller
from cst_bayes.domains.red_room.robot import EXTENDED
from cst_bayes.domains.red_room.sensing import wrap

NAV_TOL_CM = 2.0
NAV_TOL_RAD = 0.05


def assert_at(sim: RedRoom, obj: str) -> None:
    spec = OBJECT_SPECS[obj]
    x, y, th = sim.pose()
    rx, ry = spec.reach_xy * 100
    assert sim.location() == obj
    assert np.hypot(x - rx, y - ry) < NAV_TOL_CM, (obj, x, y, rx, ry)
    assert abs(float(wrap(th - spec.facing))) < NAV_TOL_RAD, (obj, th, spec.facing)


def run_ok(sim: RedRoom, name: str, phases: list[str] | None = None) -> None:
    res = run_controller(sim, name)
    assert res.success, (name, res, sim.state_dict())
    if phases is not None:
        assert res.phases == phases


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_controller_of_the_task_reaches_its_target(seed: int) -> None:
    with RedRoom(seed=seed, noise=True) as sim:
        run_ok(sim, "navigate_button", ["navigate_button:align", "navigate_button:approach"])
        assert_at(sim, "button")
        run_ok(sim, "hand_extend", ["hand_button:extend"])
        assert np.linalg.norm(sim.robot.hand_local() - EXTENDED) < 0.01
        run_ok(sim, "hand_forward", ["hand_button:push"])
        assert sim.task_state().button_pressed
        run_ok(sim, "navigate_handle", ["navigate_handle:align", "navigate_handle:approach"])
        assert_at(sim, "handle")
        run_ok(sim, "hand_extend", ["hand_handle:extend"])
        run_ok(sim, "hand_down", ["hand_handle:pull"])
        assert sim.task_state().door_unlocked
        run_ok(sim, "navigate_entrance",
               ["navigate_entrance:align", "navigate_entrance:through"])
        assert_at(sim, "entrance")
        assert sim.task_state().door_open
        run_ok(sim, "navigate_switch", ["navigate_switch:approach"])  # already aligned
        assert_at(sim, "switch")
        run_ok(sim, "hand_extend", ["hand_switch:extend"])
        run_ok(sim, "hand_forward", ["hand_switch:push"])
        assert sim.done


@pytest.mark.parametrize("seed", [3, 4])
def test_navigation_from_perturbed_starts(seed: int) -> None:
    with RedRoom(seed=seed, noise=False, start_pose_noise=(15.0, 0.4)) as sim:
        run_ok(sim, "navigate_handle")
        assert_at(sim, "handle")
        run_ok(sim, "navigate_button")
        assert_at(sim, "button")


def test_directional_hand_moves_travel_14_cm_in_free_space() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        spec = OBJECT_SPECS["button"]
        x, y = spec.reach_xy * 100
        sim.set_pose(x, y, spec.facing)
        for name, axis, sign in (("hand_up", 2, 1), ("hand_left", 1, 1), ("hand_right", 1, -1),
                                 ("hand_down", 2, -1)):
            run_ok(sim, "hand_extend")
            before = sim.robot.hand_local() * 100
            res = run_controller(sim, name)
            assert res.success and res.reason == "ok"
            for _ in range(4):  # let the servo settle on the final target
                sim.step("hand", (0.0, 0.0, 0.0))
            moved = sim.robot.hand_local() * 100 - before
            assert abs(sign * moved[axis] - 14.0) < 1.0, (name, moved)
        assert not sim.task_state().button_pressed


def test_hand_controllers_need_an_object() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        assert sim.location() == "none"
        for name in ("hand_extend", "hand_forward"):
            res = run_controller(sim, name)
            assert not res.success and res.reason == "not applicable" and res.steps == 0


def test_until_phase_runs_only_that_phase() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        spec = OBJECT_SPECS["button"]

        def bearing() -> float:
            x, y, th = sim.pose()
            return float(wrap(np.arctan2(spec.marker[1] * 100 - y, spec.marker[0] * 100 - x) - th))

        start = bearing()
        res = run_controller(sim, "navigate_button", until_phase="align")
        assert res.success and res.phases == ["navigate_button:align"]
        # the align phase drives onto the button's normal (x = const: it is on the north
        # wall) at its pre-approach distance
        x, y, th = sim.pose()
        px, py = spec.pre_xy * 100
        assert abs(x - spec.marker[0] * 100) < NAV_TOL_CM
        assert np.hypot(x - px, y - py) < 3.0
        assert abs(bearing()) < 0.6 and abs(start) < np.pi
        res = run_controller(sim, "navigate_button")  # aligned: only the approach is left
        assert res.phases == ["navigate_button:approach"]
        assert_at(sim, "button")


def test_align_keeps_a_constant_radial_rate_and_approach_is_straight() -> None:
    """Each navigation phase is one motion: the align phase changes the object's distance at
    a constant rate (turning toward it first, and steering onto the spiral that meets its
    normal); the approach turns to face the object in at most two steps, then drives straight
    at constant speed."""
    from cst_bayes.domains.red_room import record_demonstration
    from cst_bayes.domains.red_room.controllers import R_ALIGN

    with RedRoom(seed=1, noise=False) as sim:
        frame = record_demonstration(sim)
    for obj in ("button", "handle", "entrance"):
        align = frame[frame["controller"] == f"navigate_{obj}:align"]
        radial = -np.diff(align[f"torso_{obj}_dist"].to_numpy())
        # after the turn toward the object (at most 8 steps): 0.375 cm a step within 0.05 cm,
        # and within 0.1 cm over the last steps, where the spiral's bearing is re-planned from
        # a vanishing distance to go and swings (measured: up to 0.09 cm off; the sensing
        # noise is 0.6 cm)
        assert np.allclose(radial[8:-6], R_ALIGN / 8, atol=0.05), obj
        assert np.allclose(radial[8:-1], R_ALIGN / 8, atol=0.1), obj
        phase = "through" if obj == "entrance" else "approach"
        appr = frame[frame["controller"] == f"navigate_{obj}:{phase}"]
        # the spiral meets the normal at its own bearing, so the approach may open with one or
        # two steps of quick turn in place to face the object; then it drives straight
        turning = appr["act_v"] == 0.0
        assert turning.sum() <= 2 and not turning.iloc[2:].any(), obj
        moving = appr[~turning]
        assert moving["act_w"].abs().max() < 0.3, obj
        speed = -np.diff(moving[f"torso_{obj}_dist"].to_numpy())
        # constant speed once the wheels have spun up (5 steps), up to the shortened last step
        assert np.allclose(speed[5:-1], speed[5:-1].mean(), atol=0.02), obj
