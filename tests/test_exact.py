"""Exact offline Viterbi against brute-force enumeration of every segmentation and labelling."""

from __future__ import annotations

import itertools
from functools import cache

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import multivariate_t

from cst_bayes.inference import exact
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.result import decode
from cst_bayes.inference.score import segmentation_log_map
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.returns import truncated_returns


def _data(T, Q=2, m=2, seed=0, allowed=None, forced=None, log_bias=None, valid=None):
    """Random features; rewards that follow abstraction 0, then abstraction 1 (a switch)."""
    rng = np.random.default_rng(seed)
    phi = np.concatenate([np.ones((T, Q, 1)), rng.uniform(-1, 1, (T, Q, m - 1))], axis=2)
    half = T // 2
    reward = np.concatenate([phi[:half, 0] @ np.array([1.0, 2.0][:m]),
                             phi[half:, 1 % Q] @ np.array([-1.0, 3.0][:m])])
    reward = reward + 0.3 * rng.standard_normal(T)
    return SegmentationData(
        phi=jnp.asarray(phi), reward=jnp.asarray(reward),
        allowed=jnp.ones((T, Q), bool) if allowed is None else jnp.asarray(allowed),
        forced=jnp.zeros(T, bool) if forced is None else jnp.asarray(forced),
        valid=jnp.ones(T, bool) if valid is None else jnp.asarray(valid),
        log_bias=jnp.zeros(T) if log_bias is None else jnp.asarray(log_bias, float),
    )


def _direct_log_evidence(model, phi, reward):
    """Eq. 12 from scratch: the returns truncated at the segment's end are multivariate
    Student-t (df v, location 0, shape (u/v)(I + Phi Phi^T / delta)); scipy's density."""
    targets = truncated_returns(reward, model.gamma)
    n = len(targets)
    shape = (model.u / model.v) * (np.eye(n) + phi @ phi.T / model.delta)
    return float(multivariate_t(np.zeros(n), shape, df=model.v).logpdf(targets))


def _compositions(T):
    """Every segmentation of [0, T) as a list of (start, end)."""
    for cuts in itertools.product([False, True], repeat=T - 1):
        starts = [0] + [t for t in range(1, T) if cuts[t - 1]]
        yield list(zip(starts, starts[1:] + [T], strict=True))


def _brute_force(data, model, p):
    """Max of log_map over every segmentation and labelling, from a direct per-segment oracle.

    Each segment's evidence is recomputed from its data by scipy (independent of the
    incremental statistics); the prior terms are written out from their definitions.
    """
    T, Q = data.phi.shape[:2]
    phi, reward = np.asarray(data.phi), np.asarray(data.reward)
    allowed, forced = np.asarray(data.allowed), np.asarray(data.forced)
    bias = np.asarray(data.log_bias)

    @cache
    def seg(s, e, q):
        if not allowed[s:e, q].all() or forced[s + 1:e].any():
            return -np.inf
        return _direct_log_evidence(model, phi[s:e, q], reward[s:e]) - np.log(Q)

    best, best_segs = -np.inf, None
    for comp in _compositions(T):
        prior = sum((e - s - 1) * np.log1p(-p) + np.log(p) + bias[e] for s, e in comp[:-1])
        prior += (comp[-1][1] - comp[-1][0] - 1) * np.log1p(-p)
        for labels in itertools.product(range(Q), repeat=len(comp)):
            total = prior + sum(seg(s, e, q) for (s, e), q in zip(comp, labels, strict=True))
            if total > best:
                best = total
                best_segs = [(s, e, q) for (s, e), q in zip(comp, labels, strict=True)]
    return best, best_segs


@pytest.mark.parametrize("gamma", [0.0, 0.5, 1.0])
def test_exact_equals_brute_force(gamma):
    data = _data(T=10, seed=int(gamma * 10))
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=gamma)
    p = 0.2
    result = exact.exact_map_segmentation(model, data, p)
    want, want_segs = _brute_force(data, model, p)
    assert decode(result) == want_segs
    assert float(result.log_map) == pytest.approx(want, abs=1e-9, rel=0)
    # and the batch oracle of the project agrees on the winner
    assert segmentation_log_map(data, model, p, want_segs) == pytest.approx(want, abs=1e-9, rel=0)


@pytest.mark.slow
def test_exact_equals_enumeration_with_segmentation_log_map():
    """T = 7 with a forced changepoint, a barred abstraction and a bias: every segmentation and
    labelling scored by the project's own batch oracle ``segmentation_log_map``."""
    T = 7
    forced = np.zeros(T, bool)
    forced[3] = True
    allowed = np.ones((T, 2), bool)
    allowed[5:, 0] = False
    bias = np.linspace(-1.0, 1.0, T)
    data = _data(T=T, seed=3, forced=forced, allowed=allowed, log_bias=bias)
    model = BayesLinear(delta=0.5, u=1.0, v=2.0, gamma=0.9)
    p = 0.3
    scores = {}
    for comp in _compositions(T):
        for labels in itertools.product(range(2), repeat=len(comp)):
            segs = tuple((s, e, q) for (s, e), q in zip(comp, labels, strict=True))
            scores[segs] = segmentation_log_map(data, model, p, segs)
    want_segs = max(scores, key=scores.get)
    result = exact.exact_map_segmentation(model, data, p)
    assert decode(result) == list(want_segs)
    assert float(result.log_map) == pytest.approx(scores[want_segs], abs=1e-9, rel=0)


def test_motor_rule_forced_and_allowed():
    """A forced changepoint at 4 and abstraction 1 barred from steps 6..9."""
    T = 10
    forced = np.zeros(T, bool)
    forced[4] = True
    allowed = np.ones((T, 2), bool)
    allowed[6:, 1] = False
    data = _data(T=T, seed=5, forced=forced, allowed=allowed)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=1.0)
    p = 0.05  # long expected segments: without the rule the MAP would not cut at 4
    segs = decode(exact.exact_map_segmentation(model, data, p))
    assert 4 in [s for s, _, _ in segs]
    for s, e, q in segs:
        assert np.asarray(allowed)[s:e, q].all()
    want, want_segs = _brute_force(data, model, p)
    assert segs == want_segs
    got = float(exact.exact_map_segmentation(model, data, p).log_map)
    assert got == pytest.approx(want, abs=1e-9)


def test_log_bias_moves_changepoints():
    T = 10
    data = _data(T=T, seed=7)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.0)
    p = 0.1
    plain = [s for s, _, _ in decode(exact.exact_map_segmentation(model, data, p))[1:]]
    target = next(t for t in range(2, T - 1) if t not in plain)
    bias = np.full(T, -5.0)
    bias[target] = 5.0
    biased_data = data._replace(log_bias=jnp.asarray(bias))
    biased = exact.exact_map_segmentation(model, biased_data, p)
    assert target in [s for s, _, _ in decode(biased)[1:]]
    want, want_segs = _brute_force(biased_data, model, p)
    assert decode(biased) == want_segs
    assert float(biased.log_map) == pytest.approx(want, abs=1e-9)


def test_infeasible_everywhere_is_minus_inf():
    allowed = np.ones((6, 2), bool)
    allowed[3] = False  # no abstraction may explain step 3
    data = _data(T=6, allowed=allowed)
    result = exact.exact_map_segmentation(BayesLinear(delta=0.1, u=1.0, v=2.0), data, 0.2)
    assert float(result.log_map) == -np.inf


def test_padding_is_ignored():
    """Trailing invalid steps (``segment_many`` padding) change nothing."""
    data = _data(T=12, seed=11)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=1.0)
    short = SegmentationData(*(x[:9] for x in data))
    padded = data._replace(valid=jnp.arange(12) < 9)
    a = exact.exact_map_segmentation(model, short, 0.2)
    b = exact.exact_map_segmentation(model, padded, 0.2)
    assert decode(a) == decode(b)
    assert int(b.num_steps) == 9
    assert float(a.log_map) == pytest.approx(float(b.log_map), abs=1e-9)


def test_longer_demonstration_against_dynamic_programme():
    """T = 40, three abstractions: an O(T^2) NumPy Viterbi over scipy's evidence."""
    T, Q = 40, 3
    data = _data(T=T, Q=Q, m=2, seed=13)
    model = BayesLinear(delta=0.1, u=1.0, v=2.0, gamma=0.95)
    p = 0.05
    phi, reward = np.asarray(data.phi), np.asarray(data.reward)
    ev = np.full((T, T + 1, Q), -np.inf)
    for s in range(T):
        for e in range(s + 1, T + 1):
            for q in range(Q):
                ev[s, e, q] = _direct_log_evidence(model, phi[s:e, q], reward[s:e]) - np.log(Q)
    best = np.full(T + 1, -np.inf)
    best[0] = 0.0
    for e in range(1, T + 1):
        n = e - np.arange(e)
        best[e] = np.max(best[:e, None] + ev[:e, e] + ((n - 1) * np.log1p(-p) + np.log(p))[:, None])
    n = T - np.arange(T)
    want = np.max(best[:T, None] + ev[:, T] + ((n - 1) * np.log1p(-p))[:, None])
    result = exact.exact_map_segmentation(model, data, p)
    assert float(result.log_map) == pytest.approx(want, abs=1e-8, rel=1e-12)
    segs = decode(result)
    assert segmentation_log_map(data, model, p, segs) == pytest.approx(want, abs=1e-8, rel=1e-12)
