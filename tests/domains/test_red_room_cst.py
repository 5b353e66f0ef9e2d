"""CST on the Red Room: the configuration, simulator snapshots, and the replay of skills.

(The segmentation of a full demonstration into Table 2's ten skills and the experiment's outputs
are tested in ``test_red_room_experiment.py``.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cst_bayes.domains.red_room import (
    EXPECTED_SKILLS,
    RedRoom,
    declared_ranges,
    record_demonstrations,
)
from cst_bayes.domains.red_room.config import (
    PAPER_SEGMENTATION,
    SEGMENTATION,
    WORLD_DIAGONAL,
    red_room_config,
)
from cst_bayes.domains.red_room.replay import (
    GOALS,
    SplinePolicy,
    evaluate_replay,
    goal_reached,
    skill_motor,
    skill_object,
    skill_starts,
    true_spans,
)


def test_config_is_the_papers_with_ranges_that_contain_every_logged_value() -> None:
    config = red_room_config()
    assert config.expected_length == 150 and config.max_particles == 120
    assert config.resample_to == 60 and config.motor_column == "motor_mode"
    assert SEGMENTATION == PAPER_SEGMENTATION
    assert config.merge.order == 5
    declared = declared_ranges()
    library = config.build_library()
    assert [a.name for a in library] == [
        "torso-button", "torso-handle", "torso-entrance", "torso-switch", "hand-button",
        "hand-handle", "hand-switch"]
    for a in library:
        assert a.order == 1
        assert a.motor == ("torso" if a.name.startswith("torso") else "hand")
        for col, (lo, hi) in zip(a.columns, a.ranges, strict=True):
            dlo, dhi = declared[col]
            assert lo <= dlo and dhi <= hi, (a.name, col)
            assert lo == -hi  # symmetric about zero: values sit in the middle half
    assert math.isclose(library[0].ranges[0][1], 2 * WORLD_DIAGONAL)


def test_snapshot_and_restore_replay_identically() -> None:
    with RedRoom(seed=1) as sim:
        snaps = skill_starts(sim)
        assert list(snaps) == list(EXPECTED_SKILLS)

        def go() -> tuple:
            rows = [sim.step("torso", (-5.0, 0.1)) for _ in range(15)]
            return sim.pose(), rows[-1]["torso_entrance_dist"], sim.task_state()

        sim.restore(snaps["torso_entrance:align"])
        first = go()
        sim.restore(snaps["torso_entrance:align"])
        assert go() == first
        assert first[2].door_unlocked  # the latches came back with the snapshot


def test_goals_hold_where_the_innate_controllers_end_a_skill() -> None:
    """Ground truth of the replay scores: no goal holds at its skill's start, and each holds
    once the innate controllers have run the skill (at the next skill's start)."""
    with RedRoom(seed=2) as sim:
        snaps = skill_starts(sim)
        names = list(EXPECTED_SKILLS)
        for i, name in enumerate(names):
            sim.restore(snaps[name])
            assert not goal_reached(sim, name), name
            if i + 1 < len(names):
                sim.restore(snaps[names[i + 1]])
                assert goal_reached(sim, name), name
        assert set(GOALS) == set(EXPECTED_SKILLS)


def test_spline_follows_a_demonstration_by_progress() -> None:
    states = np.c_[np.linspace(120.0, 100.0, 41), np.zeros(41)]  # 0.5 cm per step: 4 cm/s
    policy = SplinePolicy.fit(states, ["d", "a"], "torso")
    assert policy.progress_of({"d": 110.0, "a": 0.0}) == pytest.approx(20.0, abs=0.3)
    # before the start: the spline is extrapolated along its tangent
    assert policy.target(-10.0)[0] == pytest.approx(125.0, abs=0.1)
    v, w = policy.action({"d": 110.0, "a": 0.0}, 20.0)  # on the spline: its own speed
    assert v == pytest.approx(4.0, rel=0.02) and abs(w) < 1e-9
    v_behind, _ = policy.action({"d": 111.0, "a": 0.0}, 20.0)  # 1 cm behind: pulled forward
    assert v_behind == pytest.approx(4.0 + policy.gain * 1.0, rel=0.02)


@pytest.mark.slow
def test_spline_policies_replay_every_skill_and_the_chain() -> None:
    """Splines through one demonstration's skills, replayed from 2 starts displaced as a person
    would (+-20 cm, +-0.3 rad; +-5 cm for the hand): every hand skill, the handle's approach, the
    drive through the entrance and the whole chain reach their goals (deterministic seeds).

    The approaches to the switch (twice its reach out) and, on Figure 14's layout, to the button
    (100 cm out, 209 cm before) start close to the object, so they keep about half of a lateral
    offset: they must
    reach the goal from at least one of the two starts (over 20 starts: 70% and 75%,
    ``docs/red_room.md``). The aligns' abstraction does not see the offset at all (not checked).
    """
    frame = record_demonstrations(n=1, seed=0)[0]
    skills = {}
    for start, end, name in true_spans(frame):
        obj, motor = skill_object(name), skill_motor(name)
        cols = ([f"torso_{obj}_dist", f"torso_{obj}_angle"] if motor == "torso"
                else [f"hand_{obj}_{a}" for a in ("dx", "dy", "dz")])
        states = frame[cols].to_numpy()[start:min(end + 1, len(frame))]
        skills[name] = {"spline": SplinePolicy.fit(states, cols, motor,
                                                   overrun=8 if name == "hand_switch" else 0),
                        "steps": end - start}
    result = evaluate_replay(skills, trials=2, seed=0, kinds=("spline",))
    rates = result.per_skill["spline"]
    assert set(rates) == set(EXPECTED_SKILLS)
    partial = {"torso_switch:approach", "torso_button:approach"}
    for name, rate in rates.items():
        if name in partial:
            assert rate >= 0.5, (name, rate)
        elif not name.endswith(":align"):
            assert rate == 1.0, (name, rate)
    assert result.chain["spline"] == 1.0
    assert len(result.trials) == 2 * (len(EXPECTED_SKILLS) + 1)
