"""``reward_noise`` against the correlated-return model it is derived from.

Oracle: the returns truncated at a segment's end, ``R = Phi w + L eta``, are multivariate
Student-t with ``v`` degrees of freedom, location 0 and shape ``(u / v) (L L^T + Phi Phi^T /
lambda)``, ``L_ik = gamma^(k-i)`` (``k >= i``): scipy's density of the returns, computed with
no differencing, against the model's incremental evidence of the rewards.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.models.reward_noise import RewardNoise
from cst_bayes.returns import truncated_returns


def _returns_density(model: RewardNoise, phi: np.ndarray, reward: np.ndarray) -> float:
    n = len(reward)
    g = model.gamma
    i, k = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    L = np.where(k >= i, g ** np.maximum(k - i, 0).astype(float), 0.0)
    shape = (model.u / model.v) * (L @ L.T + phi @ phi.T / model.delta)
    R = truncated_returns(reward, g)
    return float(stats.multivariate_t(loc=np.zeros(n), shape=shape, df=model.v).logpdf(R))


@pytest.mark.parametrize(("gamma", "n", "m", "seed"),
                         [(0.9, 12, 3, 0), (1.0, 20, 2, 1), (0.5, 7, 4, 2), (0.0, 9, 3, 3)])
def test_evidence_is_the_density_of_the_returns(gamma, n, m, seed):
    """1e-9 relative: the same density by two routes (a dense t density of the returns, and
    the incremental rank-one statistics of the differenced rows), float64."""
    rng = np.random.default_rng(seed)
    phi, reward = rng.normal(size=(n, m)), rng.normal(size=n)
    model = RewardNoise(delta=0.3, u=2.0, v=3.0, gamma=gamma)
    got = float(model.log_evidence(model.stats_of(jnp.asarray(phi), jnp.asarray(reward)), n))
    assert got == pytest.approx(_returns_density(model, phi, reward), rel=1e-9)


def test_gamma_zero_is_bayes_linear():
    rng = np.random.default_rng(4)
    phi, reward = jnp.asarray(rng.normal(size=(10, 3))), jnp.asarray(rng.normal(size=10))
    a = RewardNoise(delta=0.3, u=2.0, v=3.0, gamma=0.0)
    b = BayesLinear(delta=0.3, u=2.0, v=3.0, gamma=0.0)
    assert float(a.log_evidence(a.stats_of(phi, reward), 10)) == pytest.approx(
        float(b.log_evidence(b.stats_of(phi, reward), 10)), rel=1e-12)


def test_return_noise_grows_with_the_remaining_length():
    """The model's premise: under it the return at i has variance proportional to
    1 + gamma^2 + ... + gamma^(2(e-1-i)), largest at the segment's start (Monte Carlo, 4,000
    draws: the ratio of first to last variance within 10% of its value 5.69 for gamma = 0.9,
    n = 8; the sampling sd of that ratio is about 3%)."""
    rng = np.random.default_rng(5)
    n, g = 8, 0.9
    eta = rng.normal(size=(4000, n))
    R = np.stack([truncated_returns(e, g) for e in eta])
    want = sum(g ** (2 * j) for j in range(n))
    assert R[:, 0].var() / R[:, -1].var() == pytest.approx(want, rel=0.1)
