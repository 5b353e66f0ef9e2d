"""Resamplers: the SOR threshold, sure survivors, survivor counts and inclusion frequencies.

Frequencies are checked over R independent keys (one ``vmap``-ped call). For a particle kept
with probability ``pi``, the empirical frequency has standard error ``sqrt(pi (1 - pi) / R)``;
we allow 5 standard errors per particle, so with ~100 particles the chance that a correct
implementation fails is below 100 * 5.7e-7 (two-sided normal tail), while an error of 0.02 in
any ``pi`` near 1/2 fails (5 SE at R = 20,000 is 0.018).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.config import RESAMPLERS as CONFIG_RESAMPLERS
from cst_bayes.inference.resampling import (
    RESAMPLERS,
    sor_threshold,
    stratified_optimal,
    systematic,
)

R = 20_000


def _weights(seed, S=100, dead=10):
    """Log weights spread over many orders of magnitude, a few heavy ones, some dead slots."""
    rng = np.random.default_rng(seed)
    lw = rng.normal(0, 2.0, S)
    lw[:3] += 6.0  # a few particles far above the threshold
    lw -= 500.0  # far from 0: the resamplers must work in log space
    alive = np.ones(S, bool)
    alive[rng.choice(S, dead, replace=False)] = False
    return jnp.asarray(lw), jnp.asarray(alive)


def _threshold_by_sorting(w, M):
    """Reference: try every number k of sure particles on the sorted weights."""
    w = np.sort(w)[::-1]
    for k in range(M):
        c = w[k:].sum() / (M - k)
        if w[k] <= c and (k == 0 or w[k - 1] > c):
            return c
    raise AssertionError("no threshold")


def _keeps(fn, lw, alive, M):
    keys = jax.random.split(jax.random.key(0), R)
    run = jax.jit(jax.vmap(lambda k: fn(k, lw, alive, M)))
    return np.asarray(run(keys))


def test_registry_matches_the_config_names():
    assert tuple(RESAMPLERS) == CONFIG_RESAMPLERS
    assert RESAMPLERS["stratified_optimal"] is stratified_optimal
    assert RESAMPLERS["systematic"] is systematic


@pytest.mark.parametrize("seed", range(5))
def test_sor_threshold_solves_the_equation(seed):
    lw, alive = _weights(seed)
    M = 30
    log_c = float(sor_threshold(lw, alive, M))
    w = np.exp(np.asarray(lw)[np.asarray(alive)] + 500.0)
    c = np.exp(log_c + 500.0)
    assert np.minimum(1.0, w / c).sum() == pytest.approx(M, rel=1e-12)
    assert c == pytest.approx(_threshold_by_sorting(w, M), rel=1e-12)


def test_sor_sure_particles_always_survive_and_counts_are_m():
    lw, alive = _weights(1)
    M = 30
    keep = _keeps(stratified_optimal, lw, alive, M)
    log_c = float(sor_threshold(lw, alive, M))
    sure = np.asarray(alive) & (np.asarray(lw) >= log_c)
    assert sure.sum() >= 3
    assert keep[:, sure].all()
    assert not keep[:, ~np.asarray(alive)].any()
    counts = keep.sum(axis=1)
    assert counts.max() <= M
    # E[count] = M; stratification makes the count exactly M up to rounding of the cumsum,
    # so the 5-standard-error band is tiny: check it, and that the mean is within it
    se = counts.std() / np.sqrt(R)
    assert abs(counts.mean() - M) <= max(5 * se, 1e-3)


def test_sor_inclusion_frequencies_are_w_over_c():
    lw, alive = _weights(2)
    M = 30
    keep = _keeps(stratified_optimal, lw, alive, M)
    log_c = float(sor_threshold(lw, alive, M))
    lw_np, alive_np = np.asarray(lw), np.asarray(alive)
    rest = alive_np & (lw_np < log_c)
    pi = np.exp(lw_np[rest] - log_c)
    freq = keep[:, rest].mean(axis=0)
    se = np.sqrt(pi * (1 - pi) / R)
    assert np.all(np.abs(freq - pi) <= 5 * se + 1e-12)
    assert pi.max() > 0.2  # the check has power: some probabilities are far from 0 and 1


def test_systematic_keeps_a_subset_with_probability_min_one_mw():
    lw, alive = _weights(3)
    M = 30
    keep = _keeps(systematic, lw, alive, M)
    lw_np, alive_np = np.asarray(lw), np.asarray(alive)
    w = np.where(alive_np, np.exp(lw_np - lw_np[alive_np].max()), 0.0)
    share = M * w / w.sum()
    assert keep.sum(axis=1).max() <= M
    assert keep[:, share >= 1].all()  # a particle spanning a whole spacing is always hit
    assert not keep[:, ~alive_np].any()
    small = alive_np & (share < 1)
    pi = share[small]
    se = np.sqrt(pi * (1 - pi) / R)
    assert np.all(np.abs(keep[:, small].mean(axis=0) - pi) <= 5 * se + 1e-12)


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_keeps_everything_when_at_most_m_are_alive(name):
    fn = RESAMPLERS[name]
    lw = jnp.asarray(np.random.default_rng(0).normal(size=20))
    alive = jnp.asarray(np.arange(20) < 8)
    keep = jax.jit(fn, static_argnums=3)(jax.random.key(1), lw, alive, 8)
    assert np.array_equal(np.asarray(keep), np.asarray(alive))


def test_sor_ignores_particles_of_probability_zero():
    lw = jnp.asarray([0.0, -1.0, -jnp.inf, -jnp.inf, -jnp.inf, -2.0])
    keep = stratified_optimal(jax.random.key(0), lw, jnp.ones(6, bool), 4)
    assert np.asarray(keep).tolist() == [True, True, False, False, False, True]


def test_sor_survives_extreme_weight_ratios():
    lw = jnp.asarray([0.0, -2000.0, -2000.5, -3000.0, -1.0])
    keep = stratified_optimal(jax.random.key(0), lw, jnp.ones(5, bool), 2)
    assert np.asarray(keep).tolist() == [True, False, False, False, True]
