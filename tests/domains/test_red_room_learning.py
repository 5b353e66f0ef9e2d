"""Exploration plus value iteration finds the optimal controller sequence."""

from __future__ import annotations

import pytest

from cst_bayes.domains.red_room import (
    OPTIMAL_POLICY,
    AbstractState,
    RedRoom,
    TransitionModel,
    abstract_state,
    applicable,
    learn_task,
)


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


def test_start_state_and_applicable_controllers() -> None:
    with RedRoom(seed=0, noise=False) as sim:
        s = abstract_state(sim)
        assert s == AbstractState("none", False, False, False, False)
        acts = applicable(sim)
        # the switch is behind the shut door; no object to use the hand on
        assert sorted(acts) == ["navigate_button", "navigate_entrance", "navigate_handle"]


@pytest.mark.slow
def test_learning_finds_the_optimal_controller_sequence() -> None:
    result = learn_task(seed=0)
    print("\n" + result.summary())
    assert result.optimal and tuple(result.policy) == OPTIMAL_POLICY
    assert 2 <= result.episodes <= 10
    assert len(result.episode_seconds) == len(result.episode_sim_seconds) == result.episodes
    assert result.episode_explored[0] > 0 and result.episode_explored[-1] == 0
    # the last episode executes the learned policy, the first explores (much longer)
    assert result.episode_controllers[-1] == list(OPTIMAL_POLICY)
    assert result.episode_sim_seconds[0] > 3 * result.episode_sim_seconds[-1]
    assert 120.0 < result.episode_sim_seconds[-1] < 240.0
