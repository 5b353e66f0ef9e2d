"""Skills (Sections 5.2 and 6.1): initiation sets, value fits and ridge policies.

The skills are built from point-robot demonstrations merged on their true segmentations. The
abstractions here read the robot's position relative to each object (``{o}_dx``, ``{o}_dy``)
rather than the default distance and bearing: the demonstrated actions ``vx``, ``vy`` are
world-frame velocities, a function of the relative position but not of (distance, bearing)
alone (the bearing is ~0 while the robot heads for the object), so only this abstraction makes
a policy regression from the abstraction's state to the actions identifiable. (With distance and
bearing the held-out R^2 is about 0.)
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import Ridge
from sklearn.metrics import r2_score
from sklearn.model_selection import KFold, cross_val_score, train_test_split

from cst_bayes import CSTConfig, MergeConfig, Segment, SkillChain
from cst_bayes.domains import synthetic
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.returns import truncated_returns
from cst_bayes.trees import SkillForest, merge_chain
from cst_bayes.trees.skill import POLICY_ALPHAS, Skill, fit_policy, policy_basis

ACTIONS = ("vx", "vy")
INITIATION_RATE = 0.9
"""Held-out states of a skill's own segments classified inside, and other held-out states
outside, at least this often (measured: 1.0 inside, >= 0.95 outside)."""
POLICY_R2 = 0.95
"""Held-out R^2 of the ridge policy on the demonstrated (vx, vy) (measured >= 0.99)."""


def relative_frame(frame):
    frame = frame.copy()
    for name, (ox, oy) in synthetic.OBJECTS.items():
        frame[f"{name}_dx"] = ox - frame["x"]
        frame[f"{name}_dy"] = oy - frame["y"]
    return frame


@pytest.fixture(scope="module")
def forest():
    W, H = synthetic.ROOM
    abstractions = tuple(
        {"name": o, "columns": [f"{o}_dx", f"{o}_dy"], "basis": "fourier", "order": 2,
         "ranges": [[-W, W], [-H, H]]} for o in synthetic.OBJECTS)
    config = CSTConfig(
        model_options={"delta": 1e-4, "gamma": 1.0, "sigma2_v": 4.0, "beta_v": 1e-4},
        abstractions=abstractions,
        merge=MergeConfig(model_options={"delta": 1e-4, "sigma2_v": 4.0, "beta_v": 100.0}))
    library, model = config.build_merge_library(), config.build_merge_model()
    forest = SkillForest()
    for seed in range(4):
        frame, truth = synthetic.point_robot(seed)
        demo = config.demonstration(relative_frame(frame), f"demo{seed}")
        segs = [(s, e, library.index(n)) for s, e, n in truth]
        stats = segment_stats(model, library.features(demo), demo.rewards, segs)
        chain = SkillChain(tuple(Segment(s, e, library.names[q], float("nan"), None, st,
                                         demo.name)
                                 for (s, e, q), st in zip(segs, stats, strict=True)),
                           float("nan"), "truth", demo=demo.name)
        forest = merge_chain(forest, chain, demo, library, model, config.merge)
    return forest, model


def split_and_fit(forest, model, node_id, seed=0):
    node = forest.nodes[node_id]
    data = forest.skill_data(node_id, ACTIONS)
    ii, io = train_test_split(np.arange(len(data["inside"])), test_size=0.25, random_state=seed)
    oi, oo = train_test_split(np.arange(len(data["outside"])), test_size=0.25,
                              random_state=seed)
    skill = Skill.fit(node_id, forest.library[node.abstraction], data["inside"][ii],
                      data["outside"][oi], data["actions"][ii], ACTIONS, node.merge_stats, model,
                      node.parent)
    held = {"inside": data["inside"][io], "outside": data["outside"][oo],
            "actions": data["actions"][io]}
    return skill, held, data, ii


def test_tree_has_several_skills(forest):
    forest, _ = forest
    assert len(forest.trees) == 1
    assert [forest.nodes[i].abstraction for i in sorted(forest.nodes)][:3] == \
        ["lock", "key", "door"]


def test_initiation_sets_classify_held_out_states(forest):
    forest, model = forest
    for node_id in forest.nodes:
        skill, held, _, _ = split_and_fit(forest, model, node_id)
        inside = skill.can_initiate(held["inside"]).mean()
        outside = 1.0 - skill.can_initiate(held["outside"]).mean()
        assert inside >= INITIATION_RATE, (node_id, inside)
        assert outside >= INITIATION_RATE, (node_id, outside)
        p = skill.initiation_probability(held["inside"])
        assert np.all((p >= 0) & (p <= 1))


def test_ridge_policies_reproduce_demonstrated_actions(forest):
    forest, model = forest
    for node_id in forest.nodes:
        skill, held, _, _ = split_and_fit(forest, model, node_id)
        predicted = skill.act(held["inside"])
        assert predicted.shape == held["actions"].shape
        assert r2_score(held["actions"], predicted) >= POLICY_R2, node_id
        assert skill.policy_abstraction.order == 5  # Section 6.1: 5th-order Fourier


def test_policy_lambda_is_chosen_by_ten_fold_cross_validation(forest, rng):
    forest, model = forest
    node_id = forest.roots[0]
    _, _, data, ii = split_and_fit(forest, model, node_id)
    node = forest.nodes[node_id]
    basis = policy_basis(forest.library[node.abstraction], 5)
    X = np.asarray(basis.features(data["inside"][ii]))
    # noisy actions make the choice interior; noise-free ones favour the smallest penalty
    for actions in (data["actions"][ii], data["actions"][ii] + rng.normal(0, 1.0, (len(ii), 2))):
        skill = Skill.fit(node_id, forest.library[node.abstraction], data["inside"][ii],
                          data["outside"], actions, ACTIONS, seed=3)
        folds = KFold(10, shuffle=True, random_state=3)
        scores = [cross_val_score(Ridge(alpha=a), X, actions, cv=folds).mean()
                  for a in POLICY_ALPHAS]
        assert skill.policy_lambda == POLICY_ALPHAS[int(np.argmax(scores))]
    assert skill.policy_lambda > POLICY_ALPHAS[0]  # the noisy case regularises


def test_value_fit_is_the_least_squares_fit_of_the_merged_segments(forest):
    forest, model = forest
    for node_id, node in forest.nodes.items():
        skill = Skill.fit(node_id, forest.library[node.abstraction],
                          *[forest.skill_data(node_id)[k] for k in ("inside", "outside")],
                          merge_stats=node.merge_stats, model=model, parent=node.parent)
        # oracle: ridge least squares (precision delta) on the re-read data of every segment
        phi, targets = [], []
        for s in node.segments:
            demo = forest.demos[s.demo]
            states = demo.states(forest.library[node.abstraction].columns)[s.start:s.end]
            phi.append(np.asarray(forest.library[node.abstraction].features(states)))
            targets.append(truncated_returns(demo.rewards[s.start:s.end], model.gamma))
        phi, targets = np.concatenate(phi), np.concatenate(targets)
        w = np.linalg.solve(phi.T @ phi + model.delta * np.eye(phi.shape[1]), phi.T @ targets)
        np.testing.assert_allclose(skill.weights[: len(w)], w, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(skill.value(forest.skill_data(node_id)["inside"]),
                                   phi @ w, rtol=1e-6, atol=1e-6)
        assert skill.goal == ("task" if node.parent is None
                              else f"initiation set of skill {node.parent}")


def test_fit_skills_fills_every_node_and_roots_get_task_goals(forest):
    forest, model = forest
    fitted = forest.fit_skills(actions=ACTIONS, model=model)
    assert set(fitted.skills) == set(forest.nodes)
    root = fitted.skills[forest.roots[0]]
    assert root.goal == "task" and root.goal_states.shape == (4, 2)
    assert fitted.to_dict()["skills"][str(root.id)]["policy_lambda"] == root.policy_lambda


def test_lone_skill_accepts_every_state():
    states = np.column_stack([np.linspace(0.0, 1.0, 20), np.zeros(20)])
    from cst_bayes.abstraction import AbstractionLibrary

    library = AbstractionLibrary.from_config(
        [{"name": "a", "columns": ["p", "q"], "basis": "fourier", "order": 2,
          "ranges": [[0, 1], [-1, 1]]}])
    skill = Skill.fit(0, library["a"], states, states[:0], actions=states, action_names=("p",
                                                                                          "q"))
    assert skill.initiation is None and skill.can_initiate(states).all()
    assert r2_score(states[:, 0], skill.act(states)[:, 0]) > 0.99


def test_fit_policy_chooses_what_sklearn_ridgecv_chooses():
    """The eigendecomposition CV of :func:`fit_policy` against ``RidgeCV`` itself, on
    near-collinear features (as Fourier bases are) and two outputs."""
    from sklearn.linear_model import RidgeCV

    rng = np.random.default_rng(1)
    X = rng.normal(size=(200, 12))
    X[:, 6:] = X[:, :6] + 1e-3 * rng.normal(size=(200, 6))
    Y = X[:, :2] @ np.array([[1.0, -2.0], [0.5, 0.3]]) + 0.1 * rng.normal(size=(200, 2))
    ours = fit_policy(X, Y, folds=10, seed=4)
    theirs = RidgeCV(alphas=POLICY_ALPHAS, cv=KFold(10, shuffle=True, random_state=4)).fit(X, Y)
    assert ours.alpha_ == theirs.alpha_
    np.testing.assert_allclose(ours.predict(X), theirs.predict(X), atol=1e-8)
    assert fit_policy(X[:3], Y[:3]) is None  # fewer than 4 samples: no two 2-sample folds
