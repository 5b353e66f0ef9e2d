"""The expert reaches the hole from both starts of the paper's instance; its CSV is an exact
simulator trajectory; the distance field is a true geodesic bound."""

from __future__ import annotations

import numpy as np
import pytest

from cst_bayes.domains.pinball.expert import COLUMNS, demonstrate, distance_field
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball


@pytest.fixture(scope="module")
def sim():
    return Pinball(load_map("hard_two_starts"))


@pytest.fixture(scope="module")
def field(sim):
    return distance_field(sim.map)


def test_distance_field_is_geodesic(sim, field):
    m = sim.map
    # zero in the hole, finite at both starts, never below the straight-line distance
    n = field.shape[0]
    c = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(c, c)
    straight = np.hypot(X - m.target[0], Y - m.target[1]) - m.target_radius
    finite = np.isfinite(field)
    assert (field[finite] >= straight[finite] - 2.0 / n).all()
    for x, y in m.starts:
        assert np.isfinite(field[int(y * n), int(x * n)])
    # cells inside an obstacle are unreachable
    assert np.isinf(field[int(0.83 * n), int(0.2 * n)])


@pytest.mark.slow
@pytest.mark.parametrize("start", [0, 1])
def test_expert_reaches_the_hole(sim, field, start):
    d = demonstrate(sim, start, seed=3, field=field)
    f = d.frame
    assert list(f.columns) == list(COLUMNS)
    assert f["reward"].iloc[-1] > 9000  # the +10,000 of the hole, less one step's cost
    assert (f["reward"].iloc[:-1] < 0).all()
    np.testing.assert_allclose(f[["x", "y"]].iloc[0], sim.map.starts[start])
    # the CSV replays exactly: same actions from the start give the same states and rewards
    out = sim.rollout(np.asarray(sim.reset(start)), f["action"].to_numpy())
    states = np.asarray(out.state)
    np.testing.assert_array_equal(states[:-1], f[["x", "y", "xdot", "ydot"]].to_numpy()[1:])
    np.testing.assert_array_equal(np.asarray(out.reward), f["reward"].to_numpy())
    assert bool(np.asarray(out.done)[-1]) and not np.asarray(out.done)[:-1].any()
    # an expert, not a random walk: fewer than 400 steps (random play needs thousands)
    assert d.steps < 400
