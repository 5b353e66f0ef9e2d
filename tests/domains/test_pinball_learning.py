"""Options from a Pinball skill tree, and CST agents against a flat agent (Figure 11)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.domains.pinball.figure11 import load_trees
from cst_bayes.domains.pinball.learning import AGENT, cst_options, pinball_task, scale_state
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.options import can_initiate, in_goal
from cst_bayes.options.fourier import features

TREES = Path(__file__).parent.parent / "fixtures" / "pinball_trees"


@pytest.fixture(scope="module")
def setup():
    m = load_map("hard_two_starts")
    return m, Pinball(m), load_trees(TREES, Pinball(m))


def test_skill_data_covers_each_demonstration_once(setup):
    m, sim, trees = setup
    (skills,) = trees
    assert len(skills) == 9
    for s in skills:
        assert len(s["positives"]) + len(s["negatives"]) == 148 + 136
    # every demonstrated transition belongs to exactly one skill (the excised step into the
    # hole to the root's), and exactly the two final ones end the task
    n = sum(len(s["transitions"]["a"]) for s in skills)
    assert n == 148 + 136
    assert sum(int(s["transitions"]["done"].sum()) for s in skills) == 2
    root = [s for s in skills if s["parent"] is None]
    assert len(root) == 1 and root[0]["transitions"]["done"].sum() == 2


def test_initiation_sets_hold_their_segments_and_goals_chain(setup):
    m, sim, (skills,) = setup
    task, C = pinball_task(m)
    with jax.enable_x64(True):
        opts = cst_options(skills, C, 5, AGENT, passes=10)
        f = jax.vmap(lambda s: features(scale_state(s), C))
        for i, s in enumerate(skills):
            inside = np.asarray(jax.vmap(lambda p: can_initiate(opts, p))(
                f(jnp.asarray(s["positives"]))))[:, i]
            # tolerance: a linear classifier on 256 features separates most, not all, states
            assert inside.mean() > 0.8, (s["id"], inside.mean())
            if s["parent"] is not None:
                # the segment's last state leads into the parent's initiation set
                tr = s["transitions"]
                last = tr["s2"][tr["end"]]
                goal = np.asarray(jax.vmap(lambda p: in_goal(opts, p, False))(
                    f(jnp.asarray(last))))[:, i]
                assert goal.mean() >= 0.5, (s["id"], goal)
        # replay gave the policies values: the demonstrated action's value is positive (the goal
        # bonus reached back) at most demonstrated states of each skill
        for i, s in enumerate(skills):
            tr = s["transitions"]
            q = np.asarray(jnp.einsum("af,nf->na", opts.policy_w[i], f(jnp.asarray(tr["s"]))))
            assert (q[np.arange(len(q)), tr["a"]] > 0).mean() > 0.5


@pytest.mark.slow
def test_cst_beats_flat_at_episode_10(tmp_path):
    """8 runs x 10 episodes, cap 1000 steps. A flat agent that has not reached the hole scores
    about -1000 to -5000; a CST run that reaches it scores about +8,000. The test asks that
    the CST mean at episode 10 exceed the flat mean by more than both 95% half-widths added
    (a conservative two-sample check at under 5% false alarms if they were equal)."""
    from cst_bayes.domains.pinball.figure11 import run

    summary = run(tmp_path, runs=8, episodes=10, agents=("cst", "flat"), seed=0, trees=TREES,
                  max_steps=1000)
    c, f = summary["curves"]["cst"][9], summary["curves"]["flat"][9]
    hc, hf = summary["ci95"]["cst"][9], summary["ci95"]["flat"][9]
    assert c - f > hc + hf, (c, hc, f, hf)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["runs"] == 8 and len(data["curves"]["cst"]) == 10
    rows = (tmp_path / "curves.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 8 * 10
    assert (tmp_path / "figure11.png").stat().st_size > 1000
