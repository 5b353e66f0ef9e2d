"""The replay's perturbation model: a person's displacements, redrawn until physically valid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cst_bayes.abstractions.fourier import Fourier
from cst_bayes.domains.red_room.replay import (
    CLEARANCE,
    PERTURBATION,
    _displace,
    _draw,
    _skill_functions,
    perturbed_executions,
    place,
)
from cst_bayes.domains.red_room.sim import RedRoom
from cst_bayes.trees.skill import Skill


def test_perturbations_are_at_least_the_issues_sizes() -> None:
    """Torso skills and the chain's start: +-20 cm in x and y, +-0.3 rad; hand skills: +-5 cm
    in x, y, z."""
    assert PERTURBATION["torso"][0] >= 20.0 and PERTURBATION["torso"][1] >= 0.3
    assert PERTURBATION["start"][0] >= 20.0 and PERTURBATION["start"][1] >= 0.3
    assert PERTURBATION["hand"][0] >= 5.0 and PERTURBATION["hand"][1] >= 5.0


def test_draws_fill_their_half_widths() -> None:
    rng = np.random.default_rng(0)
    torso = np.array([_draw(rng, "torso") for _ in range(2000)])
    hand = np.array([_draw(rng, "hand") for _ in range(2000)])
    dp, dth = PERTURBATION["torso"]
    assert np.all(np.abs(torso[:, :2]) <= dp) and np.all(np.abs(torso[:, 2]) <= dth)
    assert np.all(torso[:, 3] == 0.0)
    assert np.abs(torso[:, :2]).max() > 0.95 * dp and np.abs(torso[:, 2]).max() > 0.95 * dth
    hp, hz = PERTURBATION["hand"]
    assert np.all(np.abs(hand[:, :2]) <= hp) and np.all(np.abs(hand[:, 3]) <= hz)
    assert np.all(hand[:, 2] == 0.0) and np.abs(hand[:, 3]).max() > 0.95 * hz


def test_displacements_into_or_through_a_wall_are_invalid() -> None:
    with RedRoom(seed=0, start_pose_noise=None) as sim:
        start = sim.snapshot()
        x, y, th = sim.pose()
        assert _displace(sim, (10.0, -10.0, 0.2, 0.0))  # open floor
        assert sim.pose()[0] == pytest.approx(x + 10.0, abs=0.5)
        assert sim.pose()[2] == pytest.approx(th + 0.2, abs=1e-3)
        sim.restore(start)
        assert not _displace(sim, (355.0 - x, 0.0, 0.0, 0.0))  # into the east wall
        sim.restore(start)
        assert not _displace(sim, (340.0 - x, 170.0 - y, 0.0, 0.0))  # its body touches it
        sim.restore(start)
        assert not _displace(sim, (420.0 - x, 60.0 - y, 0.0, 0.0))  # through the closed door


def test_place_redraws_until_valid() -> None:
    """Next to the east wall (52 cm from it, facing it) many draws touch it; place returns a
    valid one, within the half-widths, and leaves the robot there."""
    with RedRoom(seed=0, start_pose_noise=None) as sim:
        sim.set_pose(355.0 - 42.5 - 10.0, 135.0, 0.0)
        snap = sim.snapshot()
        rng = np.random.default_rng(1)
        for _ in range(5):
            d = place(sim, snap, rng, "torso")
            assert abs(d[0]) <= PERTURBATION["torso"][0]
            assert not sim.bc.getClosestPoints(sim.robot.body, sim.room, CLEARANCE)


@pytest.mark.slow
def test_perturbed_executions_log_every_skill() -> None:
    """One start pose: the innate controllers from each skill's displaced start give rows of
    (almost) every skill, each row labelled with that skill's controller phase."""
    out = perturbed_executions(runs=1)
    got = [s for s, frames in out.items() if frames]
    assert len(got) >= 8
    for frames in out.values():
        for f in frames:
            assert {"act_v", "act_w", "act_hand_dx", "controller"} <= set(f.columns)


def test_numpy_skill_evaluation_matches_the_skill() -> None:
    """The replay's numpy path gives the skill's own actions and values."""
    rng = np.random.default_rng(0)
    basis = Fourier("t", ["d", "a"], motor="torso", order=5, ranges=[[-400, 400], [-7, 7]])
    inside = np.c_[rng.uniform(50, 250, 300), rng.uniform(-1, 1, 300)]
    outside = np.c_[rng.uniform(50, 250, 100), rng.uniform(-1, 1, 100)]
    acts = np.c_[np.sin(inside[:, 1]), inside[:, 0] / 100]
    skill = Skill.fit(0, basis, inside, outside, acts, ("v", "w"), policy_order=5)
    skill = dataclasses.replace(skill, weights=rng.normal(size=basis.num_features))
    act, value = _skill_functions(skill)
    assert np.allclose([act(x) for x in inside[:20]], skill.act(inside[:20]), atol=1e-8)
    assert np.allclose([value(x) for x in inside[:20]], skill.value(inside[:20]), atol=1e-8)
