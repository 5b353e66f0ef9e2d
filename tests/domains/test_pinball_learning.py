"""Options from a Pinball skill tree, and CST agents against a flat agent (Figure 11)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.domains.pinball.figure11 import load_trees
from cst_bayes.domains.pinball.learning import (
    AGENT,
    cst_options,
    pinball_task,
    scale_state,
    skill_box,
    tree_order,
)
from cst_bayes.domains.pinball.maps import load_map
from cst_bayes.domains.pinball.sim import Pinball
from cst_bayes.options import can_initiate, in_goal
from cst_bayes.options.agent import option_features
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
    skills = tree_order(skills)  # the options' order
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
        pf = jax.vmap(lambda x: option_features(task, opts, (x, False), features(
            scale_state(x), C)))
        for i, s in enumerate(skills):
            tr = s["transitions"]
            q = np.asarray(jnp.einsum("af,nf->na", opts.policy_w[i],
                                      pf(jnp.asarray(tr["s"]))[:, i]))
            assert (q[np.arange(len(q)), tr["a"]] > 0).mean() > 0.5


def test_skills_are_ordered_deepest_first_and_roots_last(setup):
    _, _, (skills,) = setup
    ordered = tree_order(skills)
    by_id = {s["id"]: s for s in skills}

    def depth(s):
        return 0 if s["parent"] is None else 1 + depth(by_id[s["parent"]])

    d = [depth(s) for s in ordered]
    assert sorted(s["id"] for s in ordered) == sorted(by_id)
    assert d == sorted(d, reverse=True) and d[-1] == 0 and d[0] > 0


def test_policy_boxes_hold_their_segments_and_fit_the_demonstrations_better(setup):
    """Each CST policy reads the Fourier basis over its own segment's box. Every demonstrated
    state of a skill lies inside its box, and after the same 10 replay passes the greedy action
    equals the demonstrated one more often than with the whole-table basis (fixture tree,
    deterministic replay; measured 0.73-1.0 per skill against 0.61-1.0; the claim tested is the
    mean over skills)."""
    m, _, (skills,) = setup
    task, C = pinball_task(m)
    skills = tree_order(skills)
    with jax.enable_x64(True):
        match = {}
        for local in (True, False):
            opts = cst_options(skills, C, 5, AGENT, local=local)
            pf = jax.vmap(lambda x, o=opts: option_features(task, o, (x, False), features(
                scale_state(x), C)))
            rates = []
            for i, s in enumerate(skills):
                tr = s["transitions"]
                if local:
                    lo, hi = skill_box(s)
                    np.testing.assert_allclose(np.asarray(opts.box_lo[i]), lo)
                    assert np.all(tr["s"] >= lo) and np.all(tr["s"] <= hi)
                q = np.asarray(jnp.einsum("af,nf->na", opts.policy_w[i],
                                          pf(jnp.asarray(tr["s"]))[:, i]))
                rates.append(float(np.mean(q.argmax(axis=1) == tr["a"])))
            match[local] = np.mean(rates)
    assert match[True] > match[False], match


@pytest.mark.slow
def test_learn_writes_its_outputs_and_is_seeded(tmp_path):
    """2 runs x 3 episodes, cap 300 steps: the outputs' shapes, the band's formula, and the
    same seed giving the same curves (the runs are pure functions of the seed). One process
    (``jobs=1``): that two give the same outputs is the next test's claim."""
    from scipy import stats

    from cst_bayes.domains.pinball.figure11 import run

    a = run(tmp_path / "a", runs=2, episodes=3, agents=("cst", "flat"), seed=3, trees=TREES,
            max_steps=300, jobs=1)
    b = run(tmp_path / "b", runs=2, episodes=3, agents=("cst", "flat"), seed=3, trees=TREES,
            max_steps=300, jobs=1)
    assert a["curves"] == b["curves"]
    data = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert data["runs"] == 2 and len(data["curves"]["cst"]) == 3 and set(data["ci95"]) == {
        "cst", "flat"}
    rows = [r.split(",") for r in (tmp_path / "a" / "curves.csv").read_text().splitlines()]
    assert rows[0] == ["agent", "run", "episode", "return", "steps", "reached"]
    assert len(rows) == 1 + 2 * 2 * 3
    for agent in ("cst", "flat"):
        R = np.array([[float(r[3]) for r in rows[1:] if r[0] == agent and r[2] == str(e)]
                      for e in (1, 2, 3)])  # (episodes, runs)
        np.testing.assert_allclose(data["curves"][agent], R.mean(axis=1), atol=0.01)
        half = stats.t.ppf(0.975, 1) * R.std(axis=1, ddof=1) / np.sqrt(2)
        np.testing.assert_allclose(data["ci95"][agent], half, atol=0.01)
        assert all(int(r[4]) <= 300 for r in rows[1:] if r[0] == agent)
        # an episode ends before the cap only in the hole
        assert all(int(r[5]) == 1 for r in rows[1:] if r[0] == agent and int(r[4]) < 300)
        D = np.array([[int(r[5]) for r in rows[1:] if r[0] == agent and r[2] == str(e)]
                      for e in (1, 2, 3)])
        np.testing.assert_allclose(data["reached"][agent], D.mean(axis=1))
        S = np.array([[int(r[4]) for r in rows[1:] if r[0] == agent and r[2] == str(e)]
                      for e in (1, 2, 3)])
        capped = (S >= 300) & (D == 0)
        np.testing.assert_allclose(data["capped"][agent], capped.mean(axis=1))
        assert data["blocks"][agent] == {"1-3": {
            "return": round(float(R.mean()), 1), "reached": round(float(D.mean()), 3),
            "capped": round(float(capped.mean()), 3)}}
        assert data["capped_after_50"][agent] is None       # 3 episodes: none after the 50th
    assert data["cap"] == 300
    assert (tmp_path / "a" / "figure11.png").stat().st_size > 1000


@pytest.mark.slow
def test_two_processes_give_the_same_outputs_as_one(tmp_path):
    """``jobs=2`` (run 0 of every agent here, run 1 in a second process) writes the same
    curves, steps and learned-skill counts as ``jobs=1``: 2 runs x 3 episodes, cap 300,
    gestation counted on the default chain settings."""
    from cst_bayes.domains.pinball.figure11 import run

    kw = {"runs": 2, "episodes": 3, "agents": ("cst", "skill_chaining", "pre_learned"),
          "seed": 1, "trees": TREES, "max_steps": 300, "pretrain": 4}
    tags = ("[runs 0-0]", "[runs 1-1]")
    seen: list[tuple[str, int, int]] = []
    one = run(tmp_path / "one", jobs=1, **kw)
    two = run(tmp_path / "two", jobs=2, progress=lambda *a: seen.append(a), **kw)
    assert one["jobs"] == 1 and two["jobs"] == 2
    for key in ("curves", "ci95", "steps", "chains", "at"):
        assert one[key] == two[key], key
    assert (tmp_path / "one" / "curves.csv").read_text() == (
        tmp_path / "two" / "curves.csv").read_text()
    # progress from both processes, one call per episode (skill chaining runs 4, for pretrain)
    assert sorted(seen) == sorted([(f"cst {t}", e, 3) for e in (1, 2, 3) for t in tags]
                                  + [(f"skill_chaining {t}", e, 4) for e in (1, 2, 3, 4)
                                     for t in tags]
                                  + [(f"pre_learned {t}", e, 3) for e in (1, 2, 3)
                                     for t in tags])
    with pytest.raises(Exception, match="--jobs"):
        run(tmp_path / "bad", jobs=3, **kw)


def test_bad_agents_are_rejected_before_anything_runs(tmp_path):
    from cst_bayes.domains.pinball.figure11 import run
    from cst_bayes.errors import ConfigError

    with pytest.raises(ConfigError, match="--agents"):
        run(tmp_path, agents=("cst", "options_from_nowhere"), trees=TREES)
    with pytest.raises(ConfigError, match="tree"):
        run(tmp_path, trees=tmp_path)
    assert not any(tmp_path.iterdir())


def test_learn_cli_help_and_bad_arguments(tmp_path, capsys):
    from cst_bayes import cli

    assert cli.main(["pinball", "learn", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--runs", "--episodes", "--agents", "--trees", "--max-steps", "--quiet",
                   "--paper", "--pretrain"):
        assert option in text
    out = tmp_path / "o"
    assert cli.main(["pinball", "learn", "--runs", "0", "--trees", str(TREES), "--out",
                     str(out), "--quiet"]) == 2
    assert "--runs" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_cst_beats_flat_around_episode_10(setup):
    """The fixture tree's CST agent against the flat agent, 10 runs x 10 episodes, cap 2000,
    seed 0: CST's mean return over episodes 6-10 is higher, by a one-sided Welch t-test at
    alpha = 0.05 (false-alarm rate 5% if the two agents were equally good). Measured with the
    current settings (20-episode runs, same first 10 episodes) on seeds 0-3: p = 0.0002,
    0.0001, 0.001, 0.0009 (4 of 4 pass); at episode 10 alone p = 0.009, 0.0004, 0.11, 0.002,
    so the window is episodes 6-10 (the second version's p-values on seeds 0-5 were 0.0006 to
    0.014, docs/options.md)."""
    from scipy import stats

    from cst_bayes.domains.pinball.learning import learn

    m, sim, trees = setup
    res = learn(["cst", "flat"], 10, 10, trees, m, seed=0, cfg=AGENT._replace(max_steps=2000))
    cst = res["returns"]["cst"][:, 5:10].mean(axis=1)
    flat = res["returns"]["flat"][:, 5:10].mean(axis=1)
    p = stats.ttest_ind(cst, flat, equal_var=False, alternative="greater").pvalue
    assert p < 0.05, (cst.mean(), flat.mean(), p)


@pytest.mark.slow
def test_cst_agents_learn(setup):
    """The CST agent improves: 20 runs x 20 episodes, cap 2000, seed 0; each run's mean return
    over episodes 11-20 against its own over episodes 1-5, one-sided paired t-test at alpha =
    0.05 (false-alarm rate 5% if nothing were learned). With 10 runs the test passed on 4 of 6
    seeds (p = 0.029, 0.0027, 0.043, 0.2, 0.11, 0.0034; the mean gain was positive on all 6:
    +2,016 to +6,474), hence 20 runs: p = 0.0069, 8.5e-05, 0.0061 on seeds 0-2. The second
    version of the agent did not pass this (its returns over 40 episodes did not rise)."""
    from scipy import stats

    from cst_bayes.domains.pinball.learning import learn

    m, sim, trees = setup
    c = learn(["cst"], 20, 20, trees, m, seed=0, cfg=AGENT)["returns"]["cst"]
    late, early = c[:, 10:20].mean(axis=1), c[:, 0:5].mean(axis=1)
    p = stats.ttest_rel(late, early, alternative="greater").pvalue
    assert p < 0.05, (early.mean(), late.mean(), p)


@pytest.mark.slow
def test_runs_back_to_back_in_groups_learn_what_one_batch_learns():
    """Skill chaining on pynball-rl's easy map, 3 runs x 8 episodes (cap 1000, gestation 2, so
    that episodes end at different steps and chains grow): one batched call per episode for
    all runs, against the default, each run's episodes back to back in groups of 2 (the second
    padded with a copy of run 2, which never steps): the same returns, steps, hole flags,
    learned skills and final initiation sets. The chain's between-episode update sees each
    run's recorded path either way."""
    from importlib import resources

    from cst_bayes.domains.pinball.learning import _groups, learn
    from cst_bayes.options.chaining import ChainConfig

    assert [g.tolist() for g in _groups(3, 2)] == [[0, 1], [2, 2]]
    assert [g.tolist() for g in _groups(100, 10)] == [list(range(i, i + 10))
                                                      for i in range(0, 100, 10)]
    assert [len(g) for g in _groups(50, 15)] == [13, 13, 13, 13]
    m = load_map(str(resources.files("pynball_rl") / "configs" / "easy_config.toml"))
    kw = {"agents": ("skill_chaining",), "runs": 3, "episodes": 8, "trees": [],
          "pinball_map": m, "seed": 0, "cfg": AGENT._replace(max_steps=1000),
          "chain": ChainConfig(max_options=4, gestation=2),
          "settled": ()}  # the batched driver has no per-option schedule: compare the drivers
    one = learn(group=3, back_to_back=False, **kw)
    grouped = learn(group=2, **kw)
    for key in ("returns", "steps", "reached"):
        np.testing.assert_array_equal(one[key]["skill_chaining"], grouped[key]["skill_chaining"])
    assert one["chains"] == grouped["chains"]
    for a, b in zip(one["chain_states"]["skill_chaining"],
                    grouped["chain_states"]["skill_chaining"], strict=True):
        np.testing.assert_array_equal(a.init_w, b.init_w)
        np.testing.assert_array_equal(a.gestating, b.gestating)
    steps = one["steps"]["skill_chaining"]
    assert len(set(steps.ravel().tolist())) >= 3 and one["reached"]["skill_chaining"].any()
    assert sum(one["chains"]["skill_chaining"]) > 0


def test_each_chained_option_settles_on_its_own_age():
    """Skill chaining's schedule (``_option_rates``): an option created in episode ``b`` learns
    in episode ``e`` at ``settling(e - b, tau)`` times the basis factors, and takes negative
    steps of ``settling(e - b, tau_sets, 2)``; one not yet created (born later) is new, at the
    full rate. Checked against :func:`~cst_bayes.options.option.settling` directly."""
    from cst_bayes.domains.pinball.learning import SETTLE, _option_rates
    from cst_bayes.options.option import settling

    born = np.array([[0, 3, 40], [0, 0, 0]], float)
    e = np.array([30, 5])
    scale = np.array([1.0, 0.5, 0.25])
    policy, sets = _option_rates(born, e, scale, SETTLE)
    assert policy.shape == (2, 3, 1, 3) and sets.shape == (2, 3)
    for r in range(2):
        for o in range(3):
            age = max(e[r] - born[r, o], 0)
            np.testing.assert_allclose(policy[r, o, 0], settling(age, SETTLE[0]) * scale)
            np.testing.assert_allclose(sets[r, o], settling(age, SETTLE[1], 2))
    np.testing.assert_array_equal(policy[0, 2, 0], scale)     # born after episode 30: new
    assert policy[0, 0, 0, 0] < policy[0, 1, 0, 0] < 1.0       # the older, the slower


def test_settled_skill_chaining_needs_runs_back_to_back():
    from cst_bayes.domains.pinball.learning import learn

    m = load_map("hard_two_starts")
    with pytest.raises(ValueError, match="back_to_back"):
        learn(["skill_chaining"], 1, 1, [], m, settled=("skill_chaining",), back_to_back=False)
    with pytest.raises(ValueError, match="settled"):
        learn(["flat"], 1, 1, [], m, settled=("flat",))
