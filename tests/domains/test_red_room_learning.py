"""Exploration plus value iteration finds the optimal controller sequence."""

from __future__ import annotations

import pytest

import cst_bayes.domains.red_room.learning as learning
from cst_bayes.domains.red_room import (
    OPTIMAL_POLICY,
    AbstractState,
    RedRoom,
    TransitionModel,
    abstract_state,
    applicable,
    learn_task,
)
from cst_bayes.domains.red_room.controllers import ControllerResult


def state(loc: str, goal: bool = False) -> AbstractState:
    return AbstractState(loc, False, False, False, goal)


def test_value_iteration_prefers_the_cheapest_known_route_and_untried_pairs() -> None:
    s0, s1, goal = state("none"), state("button"), state("switch", goal=True)
    m = TransitionModel()
    m.visit(s0, ["a", "c"])
    m.visit(s1, ["b"])
    m.visit(goal, [])
    m.update(s0, "a", s1, 2.0)
    m.update(s1, "b", goal, 3.0)
    m.update(s0, "c", goal, 10.0)
    v, q = m.solve()
    assert v[s0] == pytest.approx(-5.0) and v[s1] == pytest.approx(-3.0) and v[goal] == 0.0
    assert q[(s0, "c")] == pytest.approx(-10.0)
    assert m.greedy_plan(s0) == ["a", "b"]
    m.visit(s1, ["d"])  # an untried controller is valued optimistically (as the goal, free)
    v, q = m.solve()
    assert q[(s1, "d")] == 0.0 and v[s0] == pytest.approx(-2.0)


def test_value_iteration_averages_stochastic_outcomes() -> None:
    s0, s1, goal = state("none"), state("button"), state("switch", goal=True)
    m = TransitionModel()
    m.visit(s0, ["a"])
    m.visit(s1, ["b"])
    for _ in range(3):
        m.update(s0, "a", goal, 4.0)
    m.update(s0, "a", s1, 4.0)
    m.update(s1, "b", goal, 8.0)
    v, _ = m.solve()
    assert v[s0] == pytest.approx(-4.0 - 0.25 * 8.0)


def test_a_state_with_no_known_way_to_the_goal_is_a_dead_end() -> None:
    # s1's only controller was tried and led back to s1: value iteration must not let its
    # value fall by the controller's cost every sweep (5000 sweeps), but floor it at once
    s0, s1, goal = state("start"), state("none"), state("switch", goal=True)
    m = TransitionModel()
    m.visit(s0, ["a", "b"])
    m.visit(s1, ["c"])
    m.update(s0, "a", goal, 50.0)
    m.update(s0, "b", s1, 1.0)
    m.update(s1, "c", s1, 1.0)
    assert m.live_states() == {s0}
    v, q = m.solve(floor=-1e6)
    assert v[s1] == -1e6 and q[(s1, "c")] == -1e6
    assert v[s0] == pytest.approx(-50.0) and m.greedy_plan(s0) == ["a"]
    m.visit(s1, ["d"])  # an untried controller makes s1 (and the way to it) live again
    v, _ = m.solve()
    assert m.live_states() == {s0, s1} and v[s0] == pytest.approx(-1.0)


def test_the_start_pose_is_its_own_abstract_state() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        x, y, th = sim.robot.pose()
        assert abstract_state(sim, (x, y, th)).location == "start"
        assert abstract_state(sim, (x + 0.01, y, th + 0.03)).location == "start"
        # anywhere else at no object (where a failed controller left the robot) is "none"
        assert abstract_state(sim, (x + 0.3, y, th)).location == "none"
        assert abstract_state(sim, (x, y, th + 0.5)).location == "none"


def test_a_controller_that_changes_nothing_is_recorded_and_not_repeated(monkeypatch) -> None:
    # every controller fails without moving the robot: each is run once from the start, its
    # self-transition recorded with its real duration, then the robot is stuck and the
    # episode ends (before, the cheapest failure was repeated up to the 400-controller cap)
    def no_op(sim, name, record=False):
        return ControllerResult(name, False, "blocked", 16, 2.0)

    monkeypatch.setattr(learning, "run_controller", no_op)
    result = learn_task(seed=0, max_episodes=2)
    start = AbstractState("start", False, False, False, False)
    assert result.episodes == 2 and not result.optimal
    first = result.episode_controllers[0]
    assert sorted(first) == ["navigate_button", "navigate_entrance", "navigate_handle"]
    assert result.episode_explored == [3, 0]
    for a in first:
        assert result.model.outcomes[(start, a)] == {start: 2}
        assert result.model.seconds[(start, a)] == pytest.approx(4.0)
    with pytest.raises(learning.LearningError, match="seed 0 after 2 episodes"):
        result.require_optimal(0)


def test_start_state_and_applicable_controllers() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        s = abstract_state(sim)
        assert s == AbstractState("start", False, False, False, False)
        acts = applicable(sim)
        # the switch is behind the shut door; no object to use the hand on
        assert sorted(acts) == ["navigate_button", "navigate_entrance", "navigate_handle"]


@pytest.mark.slow
def test_learning_finds_the_optimal_controller_sequence() -> None:
    result = learn_task(seed=0)
    print("\n" + result.summary())
    assert result.optimal and tuple(result.policy) == OPTIMAL_POLICY
    result.require_optimal(0)
    assert 2 <= result.episodes <= 10
    assert len(result.episode_seconds) == len(result.episode_sim_seconds) == result.episodes
    assert result.episode_explored[0] > 0 and result.episode_explored[-1] == 0
    # the last episode executes the learned policy; exploring ones take much longer (the
    # first may be short: it ends where the robot is stuck, e.g. in front of the shut door)
    assert result.episode_controllers[-1] == list(OPTIMAL_POLICY)
    assert max(result.episode_sim_seconds[:-1]) > 3 * result.episode_sim_seconds[-1]
    assert 120.0 < result.episode_sim_seconds[-1] < 240.0


@pytest.mark.slow
def test_learning_finds_the_optimal_sequence_on_a_seed_that_used_to_fail() -> None:
    # seed 5: the start shared the abstract state "none" with the poses failed navigations
    # leave the robot in; navigate_button, charged with a 150 s timeout from beside the shut
    # door, was never tried from the start, and the learner settled on navigate_handle first
    result = learn_task(seed=5)
    assert result.optimal, result.summary()
    assert result.episodes <= 10
