"""Skill trees (Section 4, Figure 7, Section 8, footnote 7): merging chains, forests, the
boundary test, Eq. 15 against explicit block bases, branch hypotheses, alignment, wait skills.

Merge noise prior for the point robot: the return of a state differs between demonstrations by
up to one step (the robot stops anywhere inside its last 6 cm step of the 15 cm stop radius),
while a single segment's fit residual is set by the 0.5 cm sensor noise (~0.1 step). With a flat
noise prior each short segment estimates its own tiny noise and the one-step offsets look
significant, so nothing merges. ``sigma2_v = 4`` with ``beta_v = 100`` (100 pseudo-observations)
says the noise is known to be about that size, as the paper's strong merge priors do.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cst_bayes import CSTConfig, Demonstration, MergeConfig, Segment, SkillChain
from cst_bayes.domains import synthetic
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError, PluginError
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.plotting import plot_forest
from cst_bayes.returns import truncated_returns
from cst_bayes.segmentation import segment
from cst_bayes.trees import SkillForest, build_tree, merge_chain
from cst_bayes.trees.alignment import alignment_log_bias
from cst_bayes.trees.evidence import block_diagonal_stats, log_evidence_blocks
from cst_bayes.trees.overlap import bounding_box, overlap_test

ROBOT_MERGE = {"delta": 1e-4, "sigma2_v": 4.0, "beta_v": 100.0}


def robot_config(**merge) -> CSTConfig:
    return synthetic.point_robot_config().replace(
        merge=MergeConfig(model_options=dict(ROBOT_MERGE), **merge))


def chain_from_truth(demo: Demonstration, truth, library, model) -> SkillChain:
    """A chain with the true segments and their merge statistics (one scan)."""
    segs = [(s, e, library.index(name)) for s, e, name in truth]
    stats = segment_stats(model, library.features(demo), demo.rewards, segs)
    return SkillChain(tuple(Segment(s, e, library.names[q], float("nan"), None, st, demo.name)
                            for (s, e, q), st in zip(segs, stats, strict=True)),
                      float("nan"), "truth", demo=demo.name)


def robot_demo(config, seed, name=None, **kw):
    frame, truth = synthetic.point_robot(seed, **kw)
    return config.demonstration(frame, name or f"demo{seed}"), truth


# -- a 1-D signal (gamma = 0: the target is the reward itself) -------------------------------
SIGNAL_PRIOR = {"delta": 1e-4, "sigma2_v": 0.01, "beta_v": 1.0}


def signal_config(**merge) -> CSTConfig:
    return CSTConfig(
        model_options={**SIGNAL_PRIOR, "gamma": 0.0},
        abstractions=({"name": "pos", "columns": ["x"], "basis": "fourier", "order": 1,
                       "ranges": [[0.0, 1.0]]},),
        merge=MergeConfig(model_options=dict(SIGNAL_PRIOR), **merge))


def signal_demo(name, pieces, rng, n=40, noise=0.1) -> Demonstration:
    """Consecutive segments, each ``(lo, hi, f)``: x uniform in [lo, hi], reward f(x) + noise."""
    xs, rs = [], []
    for lo, hi, f in pieces:
        x = np.sort(rng.uniform(lo, hi, n))
        xs.append(x)
        rs.append(f(x) + rng.normal(0, noise, n))
    frame = pd.DataFrame({"x": np.concatenate(xs), "reward": np.concatenate(rs)})
    return Demonstration(frame, name=name)


def signal_chain(demo, num_pieces, library, model, n=40) -> SkillChain:
    truth = [(k * n, (k + 1) * n, "pos") for k in range(num_pieces)]
    return chain_from_truth(demo, truth, library, model)


def explicit_block_log_evidence(model, groups) -> float:
    """Eq. 12 on an explicit block basis: ``groups`` is a list of skills, each a list of
    ``(phi (n, m), targets (n,))`` segments; each skill gets its own columns."""
    m = groups[0][0][0].shape[1]
    rows = sum(len(t) for g in groups for _, t in g)
    design = np.zeros((rows, m * len(groups)))
    targets, r = [], 0
    for j, group in enumerate(groups):
        for phi, t in group:
            design[r:r + len(t), j * m:(j + 1) * m] = phi
            targets.append(t)
            r += len(t)
    return float(model.direct_log_evidence(design, np.concatenate(targets)))


# -- 1. two chains merge all the way back -----------------------------------------------------
@pytest.mark.slow
def test_two_chains_sharing_final_skill_merge_all_the_way_back():
    config = robot_config()
    demos = [robot_demo(config, s)[0] for s in (0, 1)]
    forest = build_tree(demos, config, method="exact")
    assert len(forest.trees) == 1
    tree = forest.trees[0]
    assert [n.abstraction for n in tree.skills] == ["lock", "key", "door"]
    assert all(len(n.segments) == 2 and n.demos == ["demo0", "demo1"] for n in tree.skills)
    assert [d.chosen is not None for d in forest.decisions] == [True, True, True]
    # every merge beat "no merge" by a wide margin (measured: 27 to 39 nats)
    odds = forest.decisions_dataframe().query("case == 'merge'")["log_odds_vs_no_merge"]
    assert (odds > 10).all()
    # skills were fitted for every node; the tree table has one row per skill
    assert set(forest.skills) == set(forest.nodes)
    table = forest.to_dataframe()
    assert list(table["abstraction"]) == ["lock", "key", "door"]
    assert list(tree.to_dataframe()["id"]) == list(table["id"])
    assert table["parent"].isna().tolist() == [True, False, False]
    assert (table["n"] == [sum(s.n for s in n.segments) for n in tree.skills]).all()
    # each demonstration's segments in time order: door, key, lock, tiling the demonstration
    for demo in demos:
        segs = forest.segments_of(demo.name)
        assert [a for *_, a, _ in segs] == ["door", "key", "lock"]
        assert segs[0][0] == 0 and all(a[1] == b[0] for a, b in zip(segs, segs[1:], strict=False))
        assert {i for *_, i in segs} == {n.id for n in tree.skills}
    assert forest.segments_of("no such demo") == []
    # round trip through JSON, statistics included: merging can go on after loading
    model = config.build_merge_model()
    back = SkillForest.from_json(forest.to_json(), model=model, demos=demos,
                                 library=forest.library)
    assert back.roots == forest.roots
    assert {i: (n.segments, n.parent, n.children) for i, n in back.nodes.items()} == \
           {i: (n.segments, n.parent, n.children) for i, n in forest.nodes.items()}
    assert [d.chosen for d in back.decisions] == [d.chosen for d in forest.decisions]
    np.testing.assert_allclose(back.nodes[0].merge_stats.A, forest.nodes[0].merge_stats.A)
    demo2, truth2 = robot_demo(config, 5)
    more = merge_chain(back, chain_from_truth(demo2, truth2, forest.library, model), demo2,
                       forest.library, model, config.merge)
    assert len(more.trees) == 1 and len(more.nodes[0].segments) == 3


# -- 2. different final abstractions: a forest ------------------------------------------------
def test_chains_with_different_final_abstractions_form_a_forest():
    config = robot_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    forest = SkillForest()
    for seed, seq in [(0, ("door", "key")), (1, ("door", "lock"))]:
        demo, truth = robot_demo(config, seed, sequence=seq)
        forest = merge_chain(forest, chain_from_truth(demo, truth, library, model), demo,
                             library, model, config.merge)
    assert len(forest.trees) == 2
    assert [forest.nodes[r].abstraction for r in forest.roots] == ["key", "lock"]
    assert [len(t) for t in forest.trees] == [2, 2]
    (decision,) = forest.decisions  # the second chain's final segment against the first root
    assert decision.chosen is None
    assert [h.reason for h in decision.hypotheses] == ["no merge", "abstraction differs"]
    assert forest.to_dataframe()["tree"].tolist() == [0, 0, 1, 1]


# -- 3. the boundary test refuses disjoint segments Eq. 12 would merge ------------------------
def test_overlap_test_refuses_spatially_disjoint_segments_eq12_would_merge(rng):
    # One line, reward = 2 + 3x, seen on x in [0, 0.3] and on x in [0.7, 1]: one weight vector
    # fits both with no loss, so Eq. 12 prefers the merge (fewer basis functions).
    config = signal_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    line = lambda x: 2.0 + 3.0 * x  # noqa: E731
    demos = [signal_demo("a", [(0.0, 0.3, line)], rng), signal_demo("b", [(0.7, 1.0, line)], rng)]
    chains = [signal_chain(d, 1, library, model) for d in demos]

    def run(overlap):
        forest = SkillForest()
        for d, c in zip(demos, chains, strict=True):
            forest = merge_chain(forest, c, d, library, model, config.merge, overlap=overlap)
        return forest

    guarded = run("bounding_box")
    (decision,) = guarded.decisions
    none, merge = decision.hypotheses
    assert merge.overlap is False and not merge.eligible and merge.reason == "no overlap"
    assert merge.log_prob - none.log_prob > 2.0  # Eq. 12 alone: merge (measured 5.1 nats)
    assert decision.chosen is None and len(guarded.trees) == 2
    unguarded = run("none")
    assert len(unguarded.trees) == 1 and unguarded.decisions[0].chosen == 0
    assert unguarded.decisions[0].hypotheses[1].log_prob == pytest.approx(merge.log_prob, abs=1e-12)


def test_overlap_plugins():
    a = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert bounding_box(a, np.array([[1.0, 1.0], [2.0, 2.0]]))  # touching boxes intersect
    assert not bounding_box(a, np.array([[0.5, 1.5], [0.6, 2.0]]))  # disjoint in one column
    assert not bounding_box(a, np.zeros((0, 2)))
    assert overlap_test("bounding_box") is bounding_box  # entry points, like a third party's
    assert overlap_test("none")(a, a + 10.0)
    def always(x, y):
        return True
    assert overlap_test(always) is always  # the Python API also takes a callable
    with pytest.raises(PluginError, match="unknown overlap test plugin 'boxes'.*bounding_box"):
        overlap_test("boxes")
    with pytest.raises(ConfigError, match=r"\[merge\] overlap .*'bounding_box'.*'boxes'"):
        MergeConfig(overlap="boxes")
    with pytest.raises(ConfigError, match="overlap must be the name"):
        overlap_test(3)


# -- 4. Eq. 15 and the merged evidence against explicit bases ---------------------------------
def test_eq15_equals_eq12_on_explicit_block_basis_and_merge_on_concatenated_data():
    config = robot_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    gamma = model.gamma
    forest, data, rewards = SkillForest(), {}, {}
    for seed in (0, 1):
        demo, truth = robot_demo(config, seed)
        phi = np.asarray(library.features(demo))
        for s, e, name in truth:  # the data of each segment, re-read for the oracle only
            data[(demo.name, s)] = (phi[s:e, library.index(name)],
                                    truncated_returns(demo.rewards[s:e], gamma))
            rewards[(demo.name, s)] = demo.rewards[s:e]
        forest = merge_chain(forest, chain_from_truth(demo, truth, library, model), demo,
                             library, model, config.merge)
    assert len(forest.decisions) == 3
    for decision in forest.decisions:
        new = data[("demo1", decision.start)]
        none, merge = decision.hypotheses
        old_ref = forest.nodes[merge.candidate].segments[0]
        old = data[(old_ref.demo, old_ref.start)]
        # separate (Eq. 15) = Eq. 12 on [Phi_new 0; 0 Phi_old]; merged = Eq. 12 on the stack
        assert none.log_prob == pytest.approx(
            explicit_block_log_evidence(model, [[new], [old]]), abs=1e-9)
        assert merge.log_prob == pytest.approx(
            explicit_block_log_evidence(model, [[new, old]]), abs=1e-9)
    # three blocks (used at branches) through block_diagonal_stats, from stored statistics
    keys = sorted(data)[:3]
    stats = [model.stats_of(data[k][0], rewards[k]) for k in keys]
    ns = [len(data[k][1]) for k in keys]
    expect = explicit_block_log_evidence(model, [[data[k]] for k in keys])
    assert log_evidence_blocks(model, stats, ns) == pytest.approx(expect, abs=1e-9)
    # the model's own K-group sum of residuals equals the engine's generic block basis
    assert float(model.log_evidence_blocks(stats, ns)) == pytest.approx(
        float(model.log_evidence(block_diagonal_stats(stats), sum(ns))), abs=1e-9)
    pair = log_evidence_blocks(model, stats[:2], ns[:2])  # model.log_evidence_separate
    assert float(model.log_evidence(block_diagonal_stats(stats[:2]), sum(ns[:2]))) == \
        pytest.approx(pair, abs=1e-9)


# -- 5. a branch with three candidates --------------------------------------------------------
def test_branch_with_three_candidates_picks_most_likely_over_the_same_data(rng):
    config = signal_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    final = lambda x: 1.0 + 2.0 * x  # noqa: E731  (the shared final skill)
    earlier = [lambda x: 4.0 * x, lambda x: 4.0 - 4.0 * x,  # noqa: E731
               lambda x: 2.0 + 4.0 * (x - 0.5) ** 2]
    forest, raw = SkillForest(), {}

    def add(forest, name, f):
        demo = signal_demo(name, [(0.0, 1.0, f), (0.0, 1.0, final)], rng)
        phi = np.asarray(library.features(demo))[:, 0]
        raw[name] = (phi[:40], demo.rewards[:40])  # gamma = 0: the targets are the rewards
        return merge_chain(forest, signal_chain(demo, 2, library, model), demo, library, model,
                           config.merge)

    for j, f in enumerate(earlier):
        forest = add(forest, f"c{j}", f)
    (root,) = forest.roots
    assert len(forest.nodes[root].segments) == 3  # the final skills merged
    children = forest.nodes[root].children
    assert len(children) == 3  # the earlier skills differ: three branches
    forest = add(forest, "new", earlier[1])
    decision = forest.decisions[-1]
    assert decision.at == root and decision.level == 1
    assert [h.candidate for h in decision.hypotheses] == [None, *children]
    lps = np.array([h.log_prob for h in decision.hypotheses])
    assert decision.chosen == children[1] == [None, *children][int(np.argmax(lps))]
    assert forest.nodes[children[1]].demos == ["c1", "new"]
    # every case is the probability of the same four segments' data: oracle on explicit bases
    segs = {c: [raw[s.demo] for s in forest.nodes[c].segments if s.demo != "new"]
            for c in children}
    new = raw["new"]
    oracle = [explicit_block_log_evidence(model, [[new], *[segs[c] for c in children]])]
    for c in children:
        others = [segs[o] for o in children if o != c]
        oracle.append(explicit_block_log_evidence(model, [[new, *segs[c]], *others]))
    np.testing.assert_allclose(lps, oracle, rtol=0, atol=1e-9)
    assert lps[2] - np.max(np.delete(lps, 2)) > 10  # a clear winner (measured 29 nats)


# -- 6. alignment ----------------------------------------------------------------------------
@pytest.mark.slow
def test_misaligned_demonstrations_merge_only_with_the_alignment_bias():
    # A straight run to one goal; the 1st-order basis cannot fit the whole approach, so the
    # changepoints are function-approximation boundaries whose places depend on the start.
    objects = {"goal": (560.0, 200.0)}
    config = synthetic.point_robot_config(objects=("goal",), order=1).replace(
        merge=MergeConfig(model_options=dict(ROBOT_MERGE), alignment_variance=1e-4))
    library, model = config.build_library(), config.build_model()
    mlib, mmodel = config.build_merge_library(), config.build_merge_model()

    def demo(i, start):
        frame, _ = synthetic.point_robot(i, sequence=("goal",), objects=objects, start=start)
        return config.demonstration(frame, f"run{i}")

    def chain(d, log_bias=None):
        return segment(d, config, method="exact", with_merge=True, log_bias=log_bias,
                       library=library, model=model)

    first = demo(0, (40.0, 200.0))
    forest0 = merge_chain(SkillForest(), chain(first), first, mlib, mmodel, config.merge)
    for i, start in [(1, (40.0, 150.0)), (2, (60.0, 260.0))]:
        second = demo(i, start)
        plain = merge_chain(forest0, chain(second), second, mlib, mmodel, config.merge)
        bias = alignment_log_bias(forest0, second, library, config.merge.alignment_variance)
        aligned_chain = chain(second, bias)
        aligned = merge_chain(forest0, aligned_chain, second, mlib, mmodel, config.merge)
        # without the bias only the final skills merge; the chains then branch
        assert [d.chosen is not None for d in plain.decisions] == [True, False]
        # with it the changepoints line up and the chains merge all the way back
        assert len(aligned_chain) == len(forest0.nodes) == 3
        assert all(d.chosen is not None for d in aligned.decisions)
        assert len(aligned.nodes) == 3 and len(aligned.trees) == 1


def test_alignment_bias_is_the_mixture_over_changepoint_states():
    from scipy.stats import multivariate_normal

    config = robot_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    demo, truth = robot_demo(config, 0)
    forest = merge_chain(SkillForest(), chain_from_truth(demo, truth, library, model), demo,
                         library, model, config.merge)
    new, _ = robot_demo(config, 1)
    var = 0.01
    bias = alignment_log_bias(forest, new, library, var)

    def scaled(d, name):
        a = library[name]
        lo, hi = np.array(a.ranges).T
        return (d.states(a.columns) - lo) / (hi - lo)

    # centres: demo0's changepoints (42, 100), each in the space of the skill that ends there
    centres = [("door", scaled(demo, "door")[42]), ("key", scaled(demo, "key")[100])]
    dens = sum(0.5 * multivariate_normal(c, var).pdf(scaled(new, name)) for name, c in centres)
    np.testing.assert_allclose(bias, np.log(dens), rtol=1e-9)


# -- 7. wait skills ---------------------------------------------------------------------------
@pytest.mark.slow
def test_wait_segment_is_excised_and_reported():
    config = robot_config(wait_tolerance=5.0)  # 5 cm: above the sensor noise's spread
    library, model = config.build_library(), config.build_model()
    mlib, mmodel = config.build_merge_library(), config.build_merge_model()
    base, truth = robot_demo(config, 0)
    waiting, wtruth = robot_demo(config, 2, wait_steps=40)
    (wait_start, wait_end, _), = [t for t in wtruth if t[2] == "wait"]
    chain = segment(waiting, config, method="exact", with_merge=True, library=library,
                    model=model)
    forest0 = merge_chain(SkillForest(), chain_from_truth(base, truth, mlib, mmodel), base,
                          mlib, mmodel, config.merge)
    forest = merge_chain(forest0, chain, waiting, mlib, mmodel, config.merge)
    # the segmentation explains the 40 still steps by extra segment(s); all of them go
    assert forest.excised
    assert all(w.movement <= 5.0 and w.demo == "demo2" for w in forest.excised)
    covered = set().union(*(range(w.start, w.end) for w in forest.excised))
    assert len(covered & set(range(wait_start, wait_end))) >= 0.9 * (wait_end - wait_start)
    assert covered <= set(range(wait_start - 2, wait_end + 2))
    table = forest.excised_dataframe()
    assert list(table.columns) == ["demo", "start", "end", "abstraction", "movement",
                                   "tolerance"]
    assert '"excised_waits"' in forest.to_json() and len(table) == len(forest.excised)
    # excised, the chain merges all the way back; left in, the wait blocks the merge
    assert len(forest.trees) == 1 and all(d.chosen is not None for d in forest.decisions)
    kept = merge_chain(forest0, chain, waiting, mlib, mmodel,
                       MergeConfig(model_options=dict(ROBOT_MERGE), excise_waits=False))
    assert not kept.excised and any(d.chosen is None for d in kept.decisions)


# -- errors and views -------------------------------------------------------------------------
def test_merge_errors_name_the_problem(rng):
    config = signal_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    demo = signal_demo("a", [(0.0, 1.0, np.sin)], rng)
    chain = signal_chain(demo, 1, library, model)
    forest = merge_chain(SkillForest(), chain, demo, library, model, config.merge)
    with pytest.raises(DemonstrationError, match="'a' is already in the forest"):
        merge_chain(forest, chain, demo, library, model, config.merge)
    bad = SkillChain.from_labels([0], ["door"], demo.num_steps, demo="b")
    with pytest.raises(ConfigError, match=r"\['door'\] are not in the merge library"):
        merge_chain(forest, bad, Demonstration(demo.frame, name="b"), library, model)
    untyped = SkillForest.from_json(forest.to_json())  # no model: statistics stay plain dicts
    with pytest.raises(CSTError, match=r"from_json\(text, model=merge_model\)"):
        merge_chain(untyped, chain, Demonstration(demo.frame, name="d"), library, model)
    with pytest.raises(DemonstrationError, match="names repeat"):
        build_tree([demo, demo], config)
    with pytest.raises(PluginError, match="unknown overlap test plugin 'boxes'"):
        merge_chain(forest, chain, Demonstration(demo.frame, name="c"), library, model,
                    overlap="boxes")


def test_missing_merge_statistics_are_computed_from_the_demonstration(rng):
    config = signal_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    demo = signal_demo("a", [(0.0, 1.0, np.sin), (0.0, 1.0, np.cos)], rng)
    with_stats = signal_chain(demo, 2, library, model)
    bare = SkillChain.from_labels([0, 40], ["pos", "pos"], 80, demo="a")
    f1 = merge_chain(SkillForest(), with_stats, demo, library, model, config.merge)
    f2 = merge_chain(SkillForest(), bare, demo, library, model, config.merge)
    for i in f1.nodes:
        np.testing.assert_allclose(f2.nodes[i].merge_stats.b, f1.nodes[i].merge_stats.b)
        assert f2.nodes[i].log_evidence == pytest.approx(f1.nodes[i].log_evidence, abs=1e-9)


def test_plot_draws_tree_and_state_space(rng):
    import matplotlib.pyplot as plt

    config = robot_config()
    library, model = config.build_merge_library(), config.build_merge_model()
    forest = SkillForest()
    for seed, seq in [(0, ("door", "key", "lock")), (1, ("key", "lock")), (3, ("door", "key"))]:
        demo, truth = robot_demo(config, seed, sequence=seq)
        forest = merge_chain(forest, chain_from_truth(demo, truth, library, model), demo,
                             library, model, config.merge)
    fig = plot_forest(forest)
    tree_ax, map_ax = fig.axes[:2]
    assert len(tree_ax.child_axes) == len(forest.nodes)  # one map per skill (Figure 10)
    assert map_ax.get_xlabel() == "x" and map_ax.get_ylabel() == "y"
    assert len(map_ax.get_legend().get_texts()) == len(forest.nodes)
    plt.close(fig)
