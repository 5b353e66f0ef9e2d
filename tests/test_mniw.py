"""The mniw segment model: Eq. 12 with vector targets, proven against independent references.

* one target: equal to ``bayes_linear`` with ``v = nu``, ``u = psi`` to 1e-10 (the same closed
  form; the two implementations share no code, so only rounding separates them);
* two and three targets: the matrix-t evidence against the product of the sequential
  multivariate Student-t predictives of the rows (scipy.stats.multivariate_t, parameters from
  a NumPy posterior computed here from scratch), to 1e-9: both are exact, so the tolerance is
  rounding (sums of about n log-densities of size 10);
* the config, its errors, and every engine path (exact, online, posterior, tree merging).
"""

import numpy as np
import pandas as pd
import pytest
from scipy.stats import multivariate_t

from cst_bayes import ConfigError, CSTConfig, DemonstrationError, MergeConfig, SkillChain, segment
from cst_bayes.domains import synthetic
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.models.mniw import MNIW
from cst_bayes.returns import truncated_returns


def _sequential_t(phi, Y, delta, nu, psi):
    """log p(Y) as the product of one-row-ahead predictives: row i given rows < i is a
    multivariate t with nu + i - d + 1 degrees of freedom (conjugate MNIW updating)."""
    n, m = phi.shape
    d = Y.shape[1]
    Lam, B, S, df = delta * np.eye(m), np.zeros((m, d)), psi * np.eye(d), nu
    total = 0.0
    for i in range(n):
        x = phi[i]
        mean_w = np.linalg.solve(Lam, B)
        scale = S * (1.0 + x @ np.linalg.solve(Lam, x))
        dof = df - d + 1
        total += multivariate_t(loc=mean_w.T @ x, shape=scale / dof, df=dof).logpdf(Y[i])
        # posterior after row i (from scratch: S is psi I + the residual of rows 0..i)
        Lam = Lam + np.outer(x, x)
        B = B + np.outer(x, Y[i])
        Yi = Y[: i + 1]
        S = psi * np.eye(d) + Yi.T @ Yi - B.T @ np.linalg.solve(Lam, B)
        df = df + 1
    return total


def _evidence_after_every_step(model, phi, reward):
    """log_evidence of every prefix of the segment, from one jitted scan of ``update``."""
    import jax
    import jax.numpy as jnp

    def body(s, xs):
        s = model.update(s, *xs)
        return s, s

    @jax.jit
    def run(phi, reward):
        _, stacked = jax.lax.scan(body, model.init(phi.shape[1]), (phi, reward))
        return jax.vmap(model.log_evidence)(stacked, jnp.arange(1, phi.shape[0] + 1))

    return np.asarray(run(jnp.asarray(phi), jnp.asarray(reward)))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("gamma", [0.0, 0.6, 1.0])
def test_one_target_equals_bayes_linear(seed, gamma):
    """Every step's evidence, the merge and Eq. 15 agree to 1e-10 (5 seeds x 3 discounts)."""
    rng = np.random.default_rng(seed)
    n, m = 25, 3
    phi, r = rng.normal(size=(n, m)), rng.normal(size=n) * 3
    delta, nu, psi = 10.0 ** rng.uniform(-3, 0), rng.uniform(0.5, 6), rng.uniform(0.1, 5)
    ours = MNIW(["r"], delta=delta, nu=nu, psi=psi, gamma=gamma)
    ref = BayesLinear(delta=delta, u=psi, v=nu, gamma=gamma)
    import jax

    with jax.enable_x64(True):
        a = _evidence_after_every_step(ours, phi, r[:, None])
        b = _evidence_after_every_step(ref, phi, r)
        assert np.max(np.abs(a - b)) <= 1e-10, (a, b)
        h = 11
        oa, ob = ours.stats_of(phi[:h], r[:h, None]), ours.stats_of(phi[h:], r[h:, None])
        ra, rb = ref.stats_of(phi[:h], r[:h]), ref.stats_of(phi[h:], r[h:])
        merged = float(ours.log_evidence(ours.merge(oa, ob), n))
        assert abs(merged - float(ref.log_evidence(ref.merge(ra, rb), n))) <= 1e-10
        sep = float(ours.log_evidence_separate(oa, ob, h, n - h))
        assert abs(sep - float(ref.log_evidence_separate(ra, rb, h, n - h))) <= 1e-10


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("d,gamma", [(2, 0.0), (3, 0.0), (2, 0.8), (3, 1.0)])
def test_matrix_t_equals_sequential_multivariate_t(seed, d, gamma):
    """The closed-form evidence of the discounted targets vs scipy's multivariate t, row by
    row, to 1e-9 (4 seeds x 4 settings); correlated targets, so Sigma is not diagonal."""
    import jax

    rng = np.random.default_rng(100 + seed)
    n, m = 20, 4
    phi = rng.normal(size=(n, m))
    mix = rng.normal(size=(d, d))
    r = rng.normal(size=(n, m)) @ rng.normal(size=(m, d)) + rng.normal(size=(n, d)) @ mix
    delta, nu, psi = 0.3, d + 0.5 + seed, 1.5
    model = MNIW([f"y{j}" for j in range(d)], delta=delta, nu=nu, psi=psi, gamma=gamma)
    Y = np.stack([truncated_returns(r[:, j], gamma) for j in range(d)], axis=1)
    ref = _sequential_t(phi, Y, delta, nu, psi)
    with jax.enable_x64(True):
        ours = float(model.log_evidence(model.stats_of(phi, r), n))
        direct = float(model.direct_log_evidence(phi, Y))
    assert abs(ours - ref) <= 1e-9 * max(1.0, abs(ref)), (ours, ref)
    assert abs(direct - ref) <= 1e-9 * max(1.0, abs(ref))


def test_separate_evidence_is_the_shared_sigma_block_model():
    """Eq. 15 for vector targets: the block basis diag(Phi_a, Phi_b) with one Sigma, checked
    against the sequential t of that basis (1e-9); three groups through log_evidence_blocks."""
    import jax

    rng = np.random.default_rng(7)
    d, m, sizes = 2, 3, (6, 9, 5)
    model = MNIW(["a", "b"], delta=0.5, nu=3.0, psi=2.0)
    phis = [rng.normal(size=(k, m)) for k in sizes]
    ys = [rng.normal(size=(k, d)) for k in sizes]
    block = np.zeros((sum(sizes), m * len(sizes)))
    row = 0
    for g, (p, k) in enumerate(zip(phis, sizes, strict=True)):
        block[row:row + k, g * m:(g + 1) * m] = p
        row += k
    with jax.enable_x64(True):
        stats = [model.stats_of(p, y) for p, y in zip(phis, ys, strict=True)]
        two = float(model.log_evidence_separate(stats[0], stats[1], sizes[0], sizes[1]))
        three = float(model.log_evidence_blocks(stats, list(sizes)))
    Y = np.concatenate(ys)
    k2 = sizes[0] + sizes[1]
    assert two == pytest.approx(_sequential_t(block[:k2, :2 * m], Y[:k2], 0.5, 3.0, 2.0),
                                abs=1e-9)
    assert three == pytest.approx(_sequential_t(block, Y, 0.5, 3.0, 2.0), abs=1e-9)


# -- config ------------------------------------------------------------------------------------
OPTS = {"targets": ["vx", "vy"], "delta": 1e-2, "nu": 3.0, "psi": 0.03}


def test_config_from_toml(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[cst]\nmodel = "mniw"\ntargets = ["vx", "vy"]\nnu = 3.0\npsi = 0.5\n'
                    'gamma = 0.0\ndelta = 0.01\n')
    model = CSTConfig.from_toml(path).build_model()
    assert isinstance(model, MNIW) and model.targets == ("vx", "vy") and model.psi == 0.5
    assert CSTConfig.from_toml(path).to_toml().count("targets") == 1


@pytest.mark.parametrize("options,match", [
    ({**OPTS, "sigma2_v": 1.0}, r"unknown key.*sigma2_v.*nu and psi"),
    ({**OPTS, "tagets": ["x"]}, r"unknown key.*tagets"),
    ({k: v for k, v in OPTS.items() if k != "psi"}, r"missing key.*psi"),
    ({k: v for k, v in OPTS.items() if k != "targets"}, r"missing key.*targets"),
    ({**OPTS, "nu": 0.5}, r"nu must be .*> d - 1 = 1.*'vx', 'vy'"),
    ({**OPTS, "targets": ["vx", "vx"]}, r"targets has duplicate.*vx"),
    ({**OPTS, "targets": "vx"}, r"targets must be a non-empty list"),
    ({**OPTS, "targets": []}, r"targets must be a non-empty list"),
    ({**OPTS, "psi": -1.0}, r"psi must be"),
    ({**OPTS, "gamma": 1.5}, r"gamma must be"),
    ({**OPTS, "delta": float("nan")}, r"delta must be"),
])
def test_bad_options_are_named(options, match):
    with pytest.raises(ConfigError, match=match):
        CSTConfig(model="mniw", model_options=options)


def test_missing_target_column_is_named():
    frame, _ = synthetic.point_robot(seed=0)
    config = synthetic.point_robot_config().replace(
        model="mniw", model_options={**OPTS, "targets": ["vx", "speed"]})
    with pytest.raises(DemonstrationError, match=r"targets.*\['speed'\]"):
        segment(config.demonstration(frame, "d"), config, method="exact")


# -- every engine path -------------------------------------------------------------------------
def _policy_config():
    return synthetic.point_robot_config().replace(model="mniw", model_options=dict(OPTS))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["exact", "online"])
def test_point_robot_segmented_by_its_actions(method):
    """The velocity commands turn at each object: every true changepoint is found within 2
    steps for seeds 0-4 (5/5), with at most one extra changepoint per demonstration (measured
    with the exact pass on seeds 0-7: 8/8 found, 6/8 with no extra; the extras sit a few steps
    before an object, where the commanded direction jitters as the distance shrinks)."""
    config = _policy_config()
    found = 0
    for seed in range(5):
        frame, truth = synthetic.point_robot(seed=seed)
        chain = segment(config.demonstration(frame, "d"), config, method=method)
        true_cps = [s for s, _, _ in truth[1:]]
        found += all(min(abs(c - t) for c in chain.changepoints) <= 2 for t in true_cps)
        assert len(chain.changepoints) <= len(true_cps) + 1
        assert np.isfinite(chain.log_map)
        assert chain.segments[0].stats.B.shape == (config.build_library().num_features, 2)
    assert found == 5


@pytest.mark.slow
def test_posterior_with_vector_targets():
    """The forward-backward posterior runs on (T, 2) targets; the probability of a changepoint
    within 2 steps of each true one exceeds 0.9."""
    from cst_bayes import SegmentationPosterior

    config = _policy_config()
    frame, truth = synthetic.point_robot(seed=0)
    post = SegmentationPosterior.from_config(config, config.demonstration(frame, "d"))
    assert np.isfinite(post.log_evidence)
    for s, _, _ in truth[1:]:
        assert post.changepoint_prob[s - 2:s + 3].sum() > 0.9


def test_tree_merging_with_vector_targets():
    """Merging (Section 4) with mniw: two demonstrations with the same linear policy merge,
    a third with another policy starts its own tree (the merge model inherits targets)."""
    from cst_bayes import Demonstration, merge_chain
    from cst_bayes.trees.forest import SkillForest

    prior = {"delta": 1e-2, "nu": 3.0, "psi": 0.03}
    config = CSTConfig(model="mniw", model_options={**prior, "targets": ["a0", "a1"]},
                       merge=MergeConfig(model_options=prior),
                       abstractions=[{"name": "pos", "columns": ["x"], "basis": "fourier",
                                      "ranges": [[0, 1]]}])
    library, model = config.build_merge_library(), config.build_merge_model()
    assert model.targets == ("a0", "a1")
    rng, x = np.random.default_rng(0), np.linspace(0, 1, 40)
    forest = SkillForest()
    for name, slope in [("a", 2.0), ("b", 2.0), ("c", -3.0)]:
        frame = pd.DataFrame({"x": x, "a0": slope * x + rng.normal(0, 0.1, 40),
                              "a1": -slope * x + rng.normal(0, 0.1, 40), "reward": -1.0})
        chain = SkillChain.from_labels([0], ["pos"], 40, demo=name)
        forest = merge_chain(forest, chain, Demonstration(frame, name=name), library, model,
                             config.merge)
    assert [[s.demo for s in node.segments] for node in forest.nodes.values()] == [["a", "b"],
                                                                                   ["c"]]


@pytest.mark.slow
def test_segment_many_batches_vector_targets():
    """The vmapped online detector pads (T, 2) targets like (T,) rewards: each demonstration
    of the batch finds its true changepoints within 2 steps."""
    from cst_bayes import segment_many

    config = _policy_config()
    runs = [synthetic.point_robot(seed=s) for s in (0, 1)]
    chains = segment_many([config.demonstration(f, f"d{i}") for i, (f, _) in enumerate(runs)],
                          config)
    for chain, (_, truth) in zip(chains, runs, strict=True):
        assert all(min(abs(c - s) for c in chain.changepoints) <= 2 for s, _, _ in truth[1:])
