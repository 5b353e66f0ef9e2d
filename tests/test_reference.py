"""The numpyro reference model against the closed forms and the exact posterior.

The reference samples every segment's (w, sigma^2) explicitly and never calls Eq. 12, so these
tests check the closed-form evidence, the Normal-Inverse-Gamma posterior and the recursion from
an independent direction; simulation-based calibration checks the exact posterior against
draws from the generative model itself.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.special import logsumexp

from cst_bayes import reference as ref
from cst_bayes.errors import ConfigError
from cst_bayes.inference import posterior as P
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.evidence import evidence_matrix
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.returns import truncated_returns


def _features(T: int, seed: int) -> np.ndarray:
    """Two abstractions: a constant and a line in a covariate x in [-1, 1]."""
    x = np.random.default_rng(seed).uniform(-1, 1, T)
    phi = np.zeros((T, 2, 2))
    phi[:, :, 0] = 1.0
    phi[:, 1, 1] = x
    return phi


def _data(phi, reward) -> SegmentationData:
    T, Q = phi.shape[:2]
    return SegmentationData(jnp.asarray(phi), jnp.asarray(reward), jnp.ones((T, Q), bool),
                            jnp.zeros(T, bool), jnp.ones(T, bool), jnp.zeros(T))


def test_nig_posterior_closed_form_matches_scipy(rng):
    """``weight_posterior`` is Bayes' rule: at random (w, sigma^2), the scipy log density of the
    Normal-Inverse-Gamma posterior equals log likelihood + log prior - log evidence (Eq. 12),
    all from scipy densities, to 1e-9 (float64 rounding of O(100) terms)."""
    model = BayesLinear(delta=0.3, u=2.0, v=3.0, gamma=0.6)
    n, m = 25, 3
    phi = rng.normal(size=(n, m))
    reward = rng.normal(size=n)
    targets = truncated_returns(reward, model.gamma)
    post = model.weight_posterior(model.stats_of(jnp.asarray(phi), jnp.asarray(reward)), n)
    log_z = float(model.direct_log_evidence(phi, targets))
    for _ in range(5):
        s2 = float(stats.invgamma.rvs(3.0, scale=2.0, random_state=rng))
        w = rng.normal(size=m)
        log_post = (stats.invgamma.logpdf(s2, float(post.shape), scale=float(post.scale))
                    + stats.multivariate_normal.logpdf(w, np.asarray(post.mean),
                                                       s2 * np.asarray(post.cov)))
        log_joint = (stats.norm.logpdf(targets, phi @ w, np.sqrt(s2)).sum()
                     + stats.invgamma.logpdf(s2, model.v / 2, scale=model.u / 2)
                     + stats.multivariate_normal.logpdf(w, np.zeros(m),
                                                        s2 / model.delta * np.eye(m)))
        assert log_post == pytest.approx(log_joint - log_z, abs=1e-9)


@pytest.mark.slow
def test_numpyro_segment_posterior_matches_nig(rng):
    """NUTS on one segment's (w, sigma^2) agrees with the closed form: the posterior means of
    sigma^2 and of each weight, and the variance of each weight, lie within 4.5 Monte-Carlo
    standard errors (sd / sqrt(ESS); false-alarm rate ~1e-5 per statistic, 7 statistics)."""
    import arviz as az

    model = BayesLinear(delta=0.5, u=2.0, v=4.0, gamma=0.5)
    n, m = 30, 2
    phi = np.c_[np.ones(n), rng.uniform(-1, 1, n)]
    reward = rng.normal(1.0, 0.7, n)
    targets = truncated_returns(reward, model.gamma)
    post = model.weight_posterior(model.stats_of(jnp.asarray(phi), jnp.asarray(reward)), n)
    idata = ref.sample_segment_parameters(phi, targets, model, num_warmup=500,
                                          num_samples=2000, num_chains=2, seed=1)
    s2 = np.asarray(idata.posterior["sigma2"]).reshape(-1)
    w = np.asarray(idata.posterior["w"]).reshape(-1, m)
    ess = az.ess(idata)
    shape, scale = float(post.shape), float(post.scale)
    mean_s2 = scale / (shape - 1)
    var_s2 = scale**2 / ((shape - 1) ** 2 * (shape - 2))
    assert abs(s2.mean() - mean_s2) < 4.5 * np.sqrt(var_s2 / float(ess["sigma2"]))
    cov_w = mean_s2 * np.asarray(post.cov)  # marginal covariance of w (a Student-t)
    for j in range(m):
        ess_j = float(ess["w"][j])
        sd = np.sqrt(cov_w[j, j])
        assert abs(w[:, j].mean() - float(post.mean[j])) < 4.5 * sd / np.sqrt(ess_j)
        # the sample variance's standard error, for a t with 2*shape > 8 dof: ~ var * sqrt(2/n)
        # inflated by the t's excess kurtosis 6/(2 shape - 4)
        kurt = 6.0 / (2 * shape - 4)
        se_var = cov_w[j, j] * np.sqrt((2 + kurt) / ess_j)
        assert abs(w[:, j].var() - cov_w[j, j]) < 4.5 * se_var


def _three_segment_problem(T: int = 36, seed: int = 3):
    phi = _features(T, seed)
    rng = np.random.default_rng(seed)
    gamma = 0.5
    cuts = [0, T // 3, 2 * T // 3, T]
    truth = [(cuts[0], cuts[1], 0, [2.5, 0.0]), (cuts[1], cuts[2], 1, [0.0, 4.0]),
             (cuts[2], cuts[3], 0, [-2.5, 0.0])]
    reward = np.empty(T)
    for s, e, q, w in truth:
        R = phi[s:e, q] @ np.array(w) + rng.normal(0, 0.4, e - s)
        reward[s:e] = R - gamma * np.append(R[1:], 0.0)
    model = BayesLinear(delta=0.5, u=3.0, v=6.0, gamma=gamma)
    return _data(phi, reward), model, 1 / 30


def _restricted_exact(data, model, p, K_max):
    """log P(changepoints, labels | data, K <= K_max) for every configuration, by enumeration
    over the closed-form evidence matrix (the recursion is not used)."""
    E = np.asarray(evidence_matrix(model, data))  # E[s, e - 1, q]
    T, Q = data.phi.shape[:2]
    out = {}
    for j in range(K_max):
        for cps in itertools.combinations(range(1, T), j):
            starts = (0, *cps)
            ends = (*cps, T)
            prior = j * np.log(p) + (T - 1 - j) * np.log1p(-p) - (j + 1) * np.log(Q)
            for labels in itertools.product(range(Q), repeat=j + 1):
                ev = sum(E[s, e - 1, q] for s, e, q in zip(starts, ends, labels, strict=True))
                out[(cps, labels)] = prior + ev
    keys = list(out)
    vals = np.array([out[k] for k in keys])
    total = logsumexp(vals)
    return keys, vals - total, total


def _tv_bound(prob: np.ndarray, n_eff: float, delta: float = 1e-3) -> float:
    """High-probability bound on the TV distance between ``prob`` and an empirical law of
    ``n_eff`` independent draws: ``E[TV] <= 1/2 sum sqrt(p (1 - p) / n)`` (Jensen) plus the
    McDiarmid deviation ``sqrt(log(1/delta) / (2 n))`` (TV moves by <= 1/n per draw)."""
    return 0.5 * np.sum(np.sqrt(prob * (1 - prob) / n_eff)) + np.sqrt(np.log(1 / delta)
                                                                      / (2 * n_eff))


def _numpyro_vs_exact(seed: int = 0) -> dict[str, tuple[float, float]]:
    """DiscreteHMCGibbs + NUTS on the explicit-parameter model against the exact posterior.

    T = 36, two abstractions, up to three segments; the exact law is the recursion's model
    restricted to K <= 3, enumerated from the closed-form evidence and checked against the
    recursion's P(K <= 3). Three laws are compared in total variation: the joint law of
    (changepoints, labels), the law of the first changepoint, and every step's label. Each
    distance should stay below the bound an i.i.d. sample of size ESS would satisfy with
    probability 1 - 1e-3 (:func:`_tv_bound`), with ESS the smallest bulk ESS of the first
    changepoint, the last changepoint and the labels of the uncertain steps.

    Returns:
        ``{"n_eff": (ess, required), law: (tv, bound), ...}``.
    """
    import arviz as az

    data, model, p = _three_segment_problem()
    T = data.phi.shape[0]
    keys, log_prob, log_total = _restricted_exact(data, model, p, K_max=3)
    prob = np.exp(log_prob)
    # the enumeration's mass of K <= 3 is the recursion's P(K <= 3) (1e-9: float64 rounding)
    post = P.posterior_arrays(data, model, p)
    assert np.exp(log_total - float(post.log_evidence)) == pytest.approx(
        float(post.count_prob[:4].sum()), abs=1e-9)
    idata = ref.sample_posterior(data, model, p, max_segments=3, num_warmup=400,
                                 num_samples=1000, num_chains=2, seed=seed)
    d = ref.draws(idata)
    chains = idata.posterior.sizes["chain"]
    cps, labels = d["changepoints"], d["labels"]
    last = np.array([np.flatnonzero(c).max() for c in cps])
    uncertain = [t for t in range(T) if 0.05 < (labels[:, t] == 1).mean() < 0.95]
    stats_for_ess = [d["first_changepoint"], last] + [labels[:, t] == 1 for t in uncertain]
    n_eff = min(float(az.ess(np.asarray(s, float).reshape(chains, -1))) for s in stats_for_ess)
    # joint law of (changepoints, labels)
    index = {k: i for i, k in enumerate(keys)}
    counts = np.zeros(len(keys))
    for c, lab in zip(cps, labels, strict=True):
        starts = np.flatnonzero(c)
        counts[index[(tuple(int(s) for s in starts[1:]), tuple(int(lab[s]) for s in starts))]] += 1
    tv_joint = 0.5 * np.abs(counts / counts.sum() - prob).sum()
    # first changepoint (T when there is none)
    first_exact = np.zeros(T + 1)
    for (c, _), pr in zip(keys, prob, strict=True):
        first_exact[c[0] if c else T] += pr
    first_emp = np.bincount(d["first_changepoint"], minlength=T + 1) / len(last)
    tv_first = 0.5 * np.abs(first_emp - first_exact).sum()
    # every step's label
    label_exact = np.zeros(T)
    for (c, lab), pr in zip(keys, prob, strict=True):
        bounds = [0, *c, T]
        for k, q in enumerate(lab):
            if q == 1:
                label_exact[bounds[k]:bounds[k + 1]] += pr
    tv_label = np.abs((labels == 1).mean(0) - label_exact)
    bound_label = np.array([_tv_bound(np.array([q, 1 - q]), n_eff) for q in label_exact])
    worst = int(np.argmax(tv_label - bound_label))
    return {"n_eff": (n_eff, 200.0), "joint": (tv_joint, _tv_bound(prob, n_eff)),
            "first_changepoint": (tv_first, _tv_bound(first_exact, n_eff)),
            "labels": (float(tv_label[worst]), float(bound_label[worst]))}


@pytest.mark.slow
def test_numpyro_matches_exact_posterior():
    """numpyro's posterior is within the TV distance its ESS allows (see
    :func:`_numpyro_vs_exact` for the laws compared and :func:`_tv_bound` for the bound)."""
    result = _numpyro_vs_exact()
    n_eff, minimum = result.pop("n_eff")
    assert n_eff > minimum, n_eff
    for name, (tv, bound) in result.items():
        assert tv < bound, (name, tv, bound)


def _sbc_pvalues(N: int = 300, L: int = 49, T: int = 24, seed: int = 0) -> dict[str, float]:
    """Chi-square p-values of the SBC ranks of the segment count and the first changepoint."""
    phi = _features(T, seed=11)
    model = BayesLinear(delta=1.0, u=4.0, v=4.0, gamma=0.5)
    p = 1 / 8
    rng = np.random.default_rng(seed)
    key = jax.random.key(seed)
    ranks = {"count": [], "first": []}
    for _ in range(N):
        key, k_sim, k_post = jax.random.split(key, 3)
        reward, segments, _ = ref.simulate_prior(k_sim, phi, model, p)
        data = _data(phi, reward)
        post = P.posterior_arrays(data, model, p)
        draws = P.sample_segmentations(k_post, data, model, p, post.log_backward, L)
        first = np.array([np.flatnonzero(c[1:])[0] + 1 if c[1:].any() else T
                          for c in draws.changepoints])
        true = {"count": len(segments), "first": segments[1][0] if len(segments) > 1 else T}
        for name, sample in (("count", draws.num_segments), ("first", first)):
            below = int(np.sum(sample < true[name]))
            ties = int(np.sum(sample == true[name]))
            ranks[name].append(below + rng.integers(0, ties + 1))
    bins = 10
    return {name: float(stats.chisquare(np.bincount(np.asarray(r) * bins // (L + 1),
                                                    minlength=bins)).pvalue)
            for name, r in ranks.items()}


@pytest.mark.slow
def test_simulation_based_calibration():
    """SBC of the exact posterior (Talts et al. 2018): 300 demonstrations drawn from the
    generative model (numpyro distributions, gamma = 0.5, two abstractions, T = 24); for each,
    the rank of the true number of segments and of the true first changepoint among 49 exact
    posterior draws (ties broken uniformly at random). Under a calibrated posterior the ranks
    are uniform on 0..49; a chi-square test over 10 equal bins must not reject at the
    false-alarm rate 1e-3 (per statistic). Measured p-values are in the closing note of
    issue 4 (``_sbc_pvalues()`` prints them).
    """
    for name, pvalue in _sbc_pvalues().items():
        assert pvalue > 1e-3, (name, pvalue)


def test_simulate_prior_is_the_generative_model():
    """The simulated rewards give back the sampled returns: truncated at each segment's end,
    they equal Phi w + noise (checked by inverting the reward transform exactly)."""
    phi = _features(40, seed=2)
    model = BayesLinear(delta=1.0, u=4.0, v=4.0, gamma=0.8)
    reward, segments, params = ref.simulate_prior(jax.random.key(3), phi, model, 1 / 10)
    assert segments[0][0] == 0 and segments[-1][1] == 40
    assert all(e == s for (_, e, _), (s, _, _) in zip(segments[:-1], segments[1:], strict=True))
    for k, (s, e, q) in enumerate(segments):
        R = truncated_returns(reward[s:e], model.gamma)
        resid = R - phi[s:e, q] @ params["w"][k]
        # the residuals are N(0, sigma2): standardised, |z| < 5 (false alarm ~1e-6 per point)
        assert np.all(np.abs(resid) < 5 * np.sqrt(params["sigma2"][k]))


def test_reference_rejects_what_it_does_not_model():
    data, model, p = _three_segment_problem(T=12)
    with pytest.raises(ConfigError, match="motor rule"):
        ref.sample_posterior(data._replace(forced=data.forced.at[3].set(True)), model, p)
    with pytest.raises(ConfigError, match="alignment bias"):
        ref.sample_posterior(data._replace(log_bias=data.log_bias + 1.0), model, p)
    with pytest.raises(ConfigError, match="BayesLinear-like"):
        ref.sample_posterior(data, object(), p)
