"""Alignment bias: the mixture density against scipy, its plumbing, and its effect."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from cst_bayes import SegmentationData
from cst_bayes.errors import ConfigError, DemonstrationError, PluginError
from cst_bayes.inference import online
from cst_bayes.inference.bias import GaussianMixtureBias
from cst_bayes.inference.data import with_log_bias
from cst_bayes.inference.result import decode
from cst_bayes.models.bayes_linear import BayesLinear


def test_mixture_density_matches_scipy(rng):
    centres = rng.normal(size=(4, 3))
    states = rng.normal(size=(25, 3))
    bias = GaussianMixtureBias(centres, variance=0.7)
    ref = logsumexp(
        [multivariate_normal(c, 0.7 * np.eye(3)).logpdf(states) for c in centres], axis=0
    ) - np.log(4)
    np.testing.assert_allclose(np.asarray(bias(states)), ref, rtol=1e-12, atol=1e-12)


def test_far_states_stay_finite():
    bias = GaussianMixtureBias(np.zeros((1, 2)), variance=1e-4)
    out = np.asarray(bias(np.array([[100.0, 100.0]])))
    assert np.isfinite(out).all() and out[0] < -1e7


def test_from_changepoints_uses_the_states_at_the_changepoints():
    states = np.arange(20.0).reshape(10, 2)
    bias = GaussianMixtureBias.from_changepoints(states, [3, 7], variance=1.0)
    np.testing.assert_array_equal(bias.centres, states[[3, 7]])
    with pytest.raises(ConfigError, match="changepoints"):
        GaussianMixtureBias.from_changepoints(states, [10], variance=1.0)


def test_no_changepoints_means_no_bias():
    bias = GaussianMixtureBias.from_changepoints(np.zeros((5, 2)), [], variance=1.0)
    assert np.asarray(bias(np.ones((5, 2)))).tolist() == [0.0] * 5


@pytest.mark.parametrize("variance", [0.0, -1.0, float("nan"), "1"])
def test_bad_variance_is_rejected(variance):
    with pytest.raises(ConfigError, match="alignment_variance"):
        GaussianMixtureBias(np.zeros((1, 1)), variance=variance)


def test_bias_rejects_states_of_the_wrong_dimension():
    with pytest.raises(PluginError, match="shape"):
        GaussianMixtureBias(np.zeros((2, 3)), 1.0)(np.zeros((5, 2)))


def _ramp(T, seed, delay=0):
    """A mean that ramps from 0 to 6 over 40 steps: changepoints fall at function-approximation
    boundaries (not at a change of abstraction), so they vary with the noise. The state is
    the position along the ramp, ``t - delay``."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    y = np.clip((t - delay - 40) / 40, 0, 1) * 6 + rng.normal(0, 0.7, T)
    data = SegmentationData(
        phi=jnp.ones((T, 1, 1)), reward=jnp.asarray(y), allowed=jnp.ones((T, 1), bool),
        forced=jnp.zeros(T, bool), valid=jnp.ones(T, bool), log_bias=jnp.zeros(T),
    )
    return data, (t - delay).astype(float)[:, None]


def test_with_log_bias_replaces_log_bias_and_validates():
    data, states = _ramp(30, 0)
    out = with_log_bias(data, jnp.arange(30.0))
    assert np.asarray(out.log_bias).tolist() == list(range(30))
    assert out.phi is data.phi
    assert with_log_bias(data, None) is data
    with pytest.raises(DemonstrationError, match="shape"):
        with_log_bias(data, jnp.zeros(29))
    with pytest.raises(DemonstrationError, match="NaN"):
        with_log_bias(data, jnp.full(30, jnp.nan))
    with pytest.raises(DemonstrationError, match=r"\+inf at step 3"):
        with_log_bias(data, jnp.zeros(30).at[3].set(jnp.inf))


def test_bias_moves_changepoints_towards_the_first_chain():
    model = BayesLinear(delta=0.01, u=1.0, v=2.0, gamma=0.0)
    params = online.OnlineParams(p=1 / 60, max_particles=60, resample_to=30)
    first, states1 = _ramp(150, 0)
    cps1 = [s for s, _, _ in decode(online.online_map_segmentation(model, first, params, 0))][1:]
    assert len(cps1) >= 2
    bias = GaussianMixtureBias.from_changepoints(states1, cps1, variance=4.0)
    centres = bias.centres[:, 0]

    def distance(cps, states):  # mean distance in state space to the nearest earlier changepoint
        return np.mean([np.min(np.abs(states[c, 0] - centres)) for c in cps])

    before, after = [], []
    for seed in range(1, 7):
        # the second demonstration starts 10 steps earlier: aligned in state, not in time
        second, states2 = _ramp(150, seed, delay=10)
        plain = decode(online.online_map_segmentation(model, second, params, 0))
        plain = [s for s, _, _ in plain][1:]
        biased_data = with_log_bias(second, bias(states2))
        biased = decode(online.online_map_segmentation(model, biased_data, params, 0))
        biased = [s for s, _, _ in biased][1:]
        assert plain and biased
        before.append(distance(plain, states2))
        after.append(distance(biased, states2))
    assert all(a <= b for a, b in zip(after, before, strict=True))
    assert sum(after) < 0.75 * sum(before)
