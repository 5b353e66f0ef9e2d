"""The all-starts evidence scan against per-segment batch recomputation, motor rule included."""

import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes import SegmentationData
from cst_bayes.inference.evidence import evidence_matrix, segment_evidence_from, segment_stats
from cst_bayes.models.bayes_linear import BayesLinear


@pytest.fixture
def problem(rng):
    T, Q, m = 9, 2, 3
    allowed = np.ones((T, Q), bool)
    allowed[5, 1] = False
    forced = np.zeros(T, bool)
    forced[3] = True
    data = SegmentationData(jnp.asarray(rng.normal(size=(T, Q, m))),
                            jnp.asarray(rng.normal(size=T)), jnp.asarray(allowed),
                            jnp.asarray(forced), jnp.ones(T, bool), jnp.zeros(T))
    return data, BayesLinear(delta=0.5, u=1.0, v=2.0, gamma=0.9)


def reference(data, model, s, e, q):
    allowed, forced = np.asarray(data.allowed), np.asarray(data.forced)
    if not allowed[s:e, q].all() or forced[s + 1:e].any():
        return -np.inf
    return float(model.log_evidence(model.stats_of(data.phi[s:e, q], data.reward[s:e]), e - s))


def test_evidence_matrix_equals_batch_refits(problem):
    data, model = problem
    E = np.asarray(evidence_matrix(model, data))
    T, Q = data.allowed.shape
    for s in range(T):
        for q in range(Q):
            assert np.all(E[s, :s, q] == -np.inf)
            for e in range(s + 1, T + 1):
                ref = reference(data, model, s, e, q)
                if ref == -np.inf:
                    assert E[s, e - 1, q] == -np.inf, (s, e, q)
                else:
                    assert E[s, e - 1, q] == pytest.approx(ref, rel=1e-10), (s, e, q)


def test_segment_evidence_from_matches_matrix_row(problem):
    data, model = problem
    E = np.asarray(evidence_matrix(model, data))
    for start in (0, 3, 6):
        row = np.asarray(segment_evidence_from(model, data, start))
        np.testing.assert_array_equal(row[:start], -np.inf)
        np.testing.assert_allclose(row[start:], E[start, start:], rtol=1e-12)


def test_segment_stats_in_one_scan_equal_stats_of(problem):
    data, model = problem
    segs = [(0, 3, 0), (3, 5, 1), (5, 9, 0)]
    stats = segment_stats(model, data.phi, data.reward, segs)
    for (s, e, q), got in zip(segs, stats, strict=True):
        ref = model.stats_of(data.phi[s:e, q], data.reward[s:e])
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
