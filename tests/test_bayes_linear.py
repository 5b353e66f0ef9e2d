"""Eq. 12-15 and Figure 6 against independent references (scipy densities, batch recomputation)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import multivariate_t

from cst_bayes import ConfigError, noise_prior, truncated_returns
from cst_bayes.models.bayes_linear import BayesLinear


def batch_stats(phi, reward, gamma):
    """Figure 6's quantities recomputed from stored data."""
    R = truncated_returns(reward, gamma)
    return phi.T @ phi, phi.T @ R, R @ R


@pytest.mark.parametrize("m", [1, 3, 16])
@pytest.mark.parametrize("delta,u,v", [(1e-4, 1.0, 1.0), (0.5, 3.6e-3, 1e-6), (2.0, 20.0, 7.5)])
def test_log_evidence_is_multivariate_t_density(rng, m, delta, u, v):
    n = 25
    phi = rng.normal(size=(n, m))
    y = rng.normal(scale=3.0, size=n)
    model = BayesLinear(delta=delta, u=u, v=v, gamma=0.0)  # gamma 0: the targets are y itself
    stats = model.stats_of(jnp.asarray(phi), jnp.asarray(y))
    shape = (u / v) * (np.eye(n) + phi @ phi.T / delta)
    ref = multivariate_t(loc=np.zeros(n), shape=shape, df=v).logpdf(y)
    got = float(model.log_evidence(stats, n))
    assert got == pytest.approx(ref, rel=1e-9)
    assert float(model.direct_log_evidence(phi, y)) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.99, 1.0])
def test_figure6_statistics_equal_batch_after_every_step(rng, gamma):
    n, m = 60, 4
    phi = rng.normal(size=(n, m))
    reward = rng.normal(size=n) - 1.0
    model = BayesLinear(delta=0.1, u=1.0, v=1.0, gamma=gamma)
    step = jax.jit(model.update)
    stats = model.init(m)
    for t in range(n):
        stats = step(stats, jnp.asarray(phi[t]), jnp.asarray(reward[t]))
        A, b, r2 = batch_stats(phi[: t + 1], reward[: t + 1], gamma)
        np.testing.assert_allclose(stats.A, A, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(stats.b, b, rtol=1e-10, atol=1e-10)
        assert float(stats.sum_r2) == pytest.approx(r2, rel=1e-10)


def test_gamma_zero_regresses_the_reward_itself(rng):
    phi, reward = rng.normal(size=(10, 2)), rng.normal(size=10)
    stats = BayesLinear(gamma=0.0).stats_of(jnp.asarray(phi), jnp.asarray(reward))
    np.testing.assert_allclose(stats.b, phi.T @ reward, rtol=1e-12)
    assert float(stats.sum_r2) == pytest.approx(reward @ reward)


def test_rank_one_updates_do_not_drift_over_ten_thousand_steps(rng):
    """P and log|A + lambda I| by Sherman-Morrison stay within 1e-8 of direct recomputation,
    including near-collinear features (two columns equal up to 1e-6 noise)."""
    n, m, delta = 10_000, 6, 1e-4
    base = rng.normal(size=(n, m - 1))
    phi = np.concatenate([base, base[:, :1] + 1e-6 * rng.normal(size=(n, 1))], axis=1)
    reward = rng.normal(size=n)
    model = BayesLinear(delta=delta, u=1.0, v=1.0, gamma=0.9)
    stats = model.stats_of(jnp.asarray(phi), jnp.asarray(reward))
    M = phi.T @ phi + delta * np.eye(m)
    _, logdet = np.linalg.slogdet(M)
    assert float(stats.logdet) == pytest.approx(logdet, rel=1e-8)
    R = truncated_returns(reward, 0.9)
    ref = float(model.direct_log_evidence(phi, R))
    assert float(model.log_evidence(stats, n)) == pytest.approx(ref, rel=1e-8)
    # the evidence only uses P through b^T P b: check that product directly
    bPb_ref = (phi.T @ R) @ np.linalg.solve(M, phi.T @ R)
    assert float(stats.b @ stats.P @ stats.b) == pytest.approx(bPb_ref, rel=1e-8)


def test_zero_padded_features_leave_evidence_unchanged(rng):
    phi, reward = rng.normal(size=(30, 3)), rng.normal(size=30)
    model = BayesLinear(delta=0.3, u=2.0, v=3.0, gamma=0.7)
    plain = model.log_evidence(model.stats_of(jnp.asarray(phi), jnp.asarray(reward)), 30)
    padded = np.concatenate([phi, np.zeros((30, 5))], axis=1)
    pad = model.log_evidence(model.stats_of(jnp.asarray(padded), jnp.asarray(reward)), 30)
    assert float(pad) == pytest.approx(float(plain), rel=1e-12)


def test_merge_equals_evidence_of_concatenated_data(rng):
    model = BayesLinear(delta=0.2, u=1.0, v=2.0, gamma=0.0)
    pa, pb = rng.normal(size=(12, 3)), rng.normal(size=(9, 3))
    ya, yb = rng.normal(size=12), rng.normal(size=9)
    a, b = model.stats_of(pa, ya), model.stats_of(pb, yb)
    merged = model.log_evidence(model.merge(a, b), 21)
    ref = model.direct_log_evidence(np.vstack([pa, pb]), np.concatenate([ya, yb]))
    assert float(merged) == pytest.approx(float(ref), rel=1e-9)


def test_separate_equals_block_diagonal_basis(rng):
    """Eq. 15 equals Eq. 12 on the explicit basis [Phi_a 0; 0 Phi_b]."""
    model = BayesLinear(delta=0.2, u=1.0, v=2.0, gamma=0.0)
    pa, pb = rng.normal(size=(12, 3)), rng.normal(size=(9, 3))
    ya, yb = rng.normal(size=12), rng.normal(size=9)
    sep = model.log_evidence_separate(model.stats_of(pa, ya), model.stats_of(pb, yb), 12, 9)
    block = np.block([[pa, np.zeros((12, 3))], [np.zeros((9, 3)), pb]])
    ref = model.direct_log_evidence(block, np.concatenate([ya, yb]))
    assert float(sep) == pytest.approx(float(ref), rel=1e-9)


def test_weight_posterior_is_the_conjugate_update(rng):
    phi, y = rng.normal(size=(40, 2)), rng.normal(size=40)
    model = BayesLinear(delta=0.5, u=1.0, v=2.0, gamma=0.0)
    post = model.weight_posterior(model.stats_of(phi, y), 40)
    M = phi.T @ phi + 0.5 * np.eye(2)
    np.testing.assert_allclose(post.mean, np.linalg.solve(M, phi.T @ y), rtol=1e-10)
    np.testing.assert_allclose(post.cov, np.linalg.inv(M), rtol=1e-10)
    resid = y @ y - (phi.T @ y) @ np.linalg.solve(M, phi.T @ y)
    assert float(post.shape) == pytest.approx(21.0)
    assert float(post.scale) == pytest.approx(0.5 * (1.0 + resid))


@pytest.mark.parametrize(
    "kwargs,field",
    [({"delta": 0.0}, "delta"), ({"delta": -1.0}, "delta"), ({"u": 0.0}, "u"),
     ({"v": -2.0}, "v"), ({"gamma": 1.5}, "gamma"), ({"gamma": -0.1}, "gamma"),
     ({"delta": float("nan")}, "delta"), ({"u": float("inf")}, "u")],
)
def test_invalid_hyperparameters_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        BayesLinear(**kwargs)


def test_from_config_noise_prior_pairs():
    m = BayesLinear.from_config({"delta": 1e-4, "sigma2_v": 3600.0, "beta_v": 1e-6})
    assert (m.u, m.v) == pytest.approx(noise_prior(3600.0, 1e-6))
    m = BayesLinear.from_config({"u": 2.0, "v": 3.0})
    assert (m.u, m.v) == (2.0, 3.0)
    with pytest.raises(ConfigError, match="not both"):
        BayesLinear.from_config({"u": 2.0, "v": 3.0, "sigma2_v": 1.0, "beta_v": 1.0})
    with pytest.raises(ConfigError, match="beta_v"):
        BayesLinear.from_config({"sigma2_v": 1.0})
    with pytest.raises(ConfigError, match="sigm2_v"):
        BayesLinear.from_config({"sigm2_v": 1.0, "beta_v": 1.0})


def test_noise_prior_reading_and_errors():
    u, v = noise_prior(60.0**2, 1e-6)
    assert v > 0 and u == pytest.approx(3.6e-3)
    with pytest.raises(ConfigError, match="sigma2_v"):
        noise_prior(-1.0, 1e-6)
    with pytest.raises(ConfigError, match="beta_v"):
        noise_prior(1.0, 0.0)


def test_evidence_is_finite_for_exact_fits():
    """A perfect fit (y = 0 up to rounding) must not produce NaN or -inf."""
    phi = np.stack([np.ones(50), np.arange(50.0)], axis=1)
    y = 2.0 + 3.0 * np.arange(50.0)
    model = BayesLinear(delta=1e-8, u=1e-9, v=1e-6, gamma=0.0)
    assert np.isfinite(float(model.log_evidence(model.stats_of(phi, y), 50)))


def test_ill_conditioned_segment_evidence_matches_direct():
    """A real point-robot segment: cond(A + lambda I) ~ 2e6 and sum R^2 / y ~ 7e4; the
    incremental evidence must still match the direct solve (refined weights, quadratic form)."""
    from cst_bayes.domains.synthetic import point_robot, point_robot_config

    frame, truth = point_robot(0)
    cfg = point_robot_config()
    lib, model = cfg.build_library(), cfg.build_model()
    data = lib.prepare(cfg.demonstration(frame))
    s, e, name = truth[1]
    phi, r = np.asarray(data.phi[s:e, lib.index(name)]), np.asarray(data.reward[s:e])
    R = truncated_returns(r, 1.0)
    got = float(model.log_evidence(model.stats_of(phi, r), e - s))
    assert got == pytest.approx(float(model.direct_log_evidence(phi, R)), rel=1e-8)


def test_models_with_equal_hyperparameters_are_equal_static_arguments():
    a, b = BayesLinear(0.1, 1.0, 2.0, 0.5), BayesLinear(0.1, 1.0, 2.0, 0.5)
    assert a == b and hash(a) == hash(b)
    assert a != BayesLinear(0.2, 1.0, 2.0, 0.5)
