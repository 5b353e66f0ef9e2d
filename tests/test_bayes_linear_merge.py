"""``BayesLinear.merge`` against a batch recomputation of the merged statistics.

The merge refactorises ``A + lambda I`` once (a Cholesky factor gives both the inverse ``P``
and ``log|A + lambda I|``); these tests check every field against ``numpy`` on the stacked
data, to 1e-12 relative on well-conditioned problems, and check that the inverse stays a
backward-stable inverse (residual ``P M - I`` at rounding level) on the ill-conditioned 5th
order Fourier features the skill-tree merge uses.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.abstractions.fourier import Fourier
from cst_bayes.models.bayes_linear import BayesLinear


def _stats(model, phi, y):
    return model.stats_of(jnp.asarray(phi), jnp.asarray(y))


@pytest.mark.parametrize("m", [1, 3, 8])
@pytest.mark.parametrize("delta", [1e-2, 0.2, 2.0])
def test_merge_equals_batch_statistics_of_stacked_data(rng, m, delta):
    """gamma = 0 (the targets are the rewards): the merged statistics are exactly those of the
    concatenated segments."""
    model = BayesLinear(delta=delta, u=1.0, v=2.0, gamma=0.0)
    pa, pb = rng.normal(size=(30, m)), rng.normal(size=(25, m))
    ya, yb = rng.normal(size=30), rng.normal(size=25)
    merged = model.merge(_stats(model, pa, ya), _stats(model, pb, yb))

    phi, y = np.vstack([pa, pb]), np.concatenate([ya, yb])
    M = phi.T @ phi + delta * np.eye(m)
    P_ref = np.linalg.inv(M)
    _, logdet_ref = np.linalg.slogdet(M)
    np.testing.assert_allclose(merged.A, phi.T @ phi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(merged.P, P_ref, rtol=1e-12, atol=1e-12 * np.abs(P_ref).max())
    np.testing.assert_array_equal(merged.P, np.asarray(merged.P).T)  # exactly symmetric
    assert float(merged.logdet) == pytest.approx(logdet_ref, rel=1e-12)
    np.testing.assert_allclose(merged.b, phi.T @ y, rtol=1e-12, atol=1e-12)
    assert float(merged.sum_r2) == pytest.approx(float(y @ y), rel=1e-12)
    assert not np.any(merged.z) and float(merged.tr1) == 0.0 and float(merged.tr2) == 0.0
    ref = float(model.direct_log_evidence(phi, y))
    assert float(model.log_evidence(merged, 55)) == pytest.approx(ref, rel=1e-12)


def test_merge_sums_discounted_statistics(rng):
    """gamma > 0: A, b and sum R^2 are the sums of the two segments' own statistics."""
    model = BayesLinear(delta=0.1, u=1.0, v=1.0, gamma=0.9)
    a = _stats(model, rng.normal(size=(20, 4)), rng.normal(size=20))
    b = _stats(model, rng.normal(size=(15, 4)), rng.normal(size=15))
    merged = model.merge(a, b)
    np.testing.assert_array_equal(merged.A, np.asarray(a.A) + np.asarray(b.A))
    np.testing.assert_array_equal(merged.b, np.asarray(a.b) + np.asarray(b.b))
    assert float(merged.sum_r2) == float(a.sum_r2) + float(b.sum_r2)
    M = np.asarray(merged.A) + 0.1 * np.eye(4)
    np.testing.assert_allclose(merged.P, np.linalg.inv(M), rtol=1e-12, atol=1e-14)
    assert float(merged.logdet) == pytest.approx(np.linalg.slogdet(M)[1], rel=1e-12)


def test_merge_inverse_is_backward_stable_on_ill_conditioned_fourier_features(rng):
    """5th-order Fourier over two variables (m = 36) with lambda = 1e-4, as the merge model
    uses: cond(A + lambda I) is about 1e6, so no two inverses agree to 1e-12 elementwise; the
    residual and the evidence do."""
    basis = Fourier("f", ["d", "a"], order=5, ranges=[[0.0, 721.0], [-np.pi, np.pi]])
    states = np.column_stack([np.linspace(20.0, 700.0, 90), rng.uniform(-0.5, 0.5, 90)])
    phi = np.asarray(basis.features(jnp.asarray(states)))
    y = rng.normal(size=90)
    model = BayesLinear(delta=1e-4, u=1.0, v=2.0, gamma=0.0)
    merged = model.merge(_stats(model, phi[:40], y[:40]), _stats(model, phi[40:], y[40:]))
    M = phi.T @ phi + 1e-4 * np.eye(36)
    assert np.linalg.cond(M) > 1e5  # the regime the test is about
    residual = np.abs(np.asarray(merged.P) @ M - np.eye(36)).max()
    assert residual < 1e-8, residual
    # Cholesky and LU log-determinants agree to about m * cond * eps here (both are exact up
    # to rounding; neither is the reference)
    assert float(merged.logdet) == pytest.approx(np.linalg.slogdet(M)[1], abs=1e-8)
    ref = float(model.direct_log_evidence(phi, y))
    assert float(model.log_evidence(merged, 90)) == pytest.approx(ref, rel=1e-9)
