"""Resamplers: the SOR threshold, sure survivors, survivor counts and inclusion frequencies.

Frequencies are checked over R = 20,000 independent keys (one ``vmap``-ped call). A particle
kept with probability ``pi`` is kept ``X ~ Binomial(R, pi)`` times; the band is 5 standard
errors ``sqrt(R pi (1 - pi))``, widened on a side only where that side's exact binomial tail
exceeds the normal ``Phi(-5) = 2.9e-7`` (``binomial_band``), so every check's false-alarm rate
is at most ``2 Phi(-5) = 5.7e-7``. Exact binomial tails under each test's own null (computed by
the tests, which assert the totals below):

    check                                  tolerance                           per-check rate
    SOR inclusion, 74 particles            5 SE; heavy side +1..5 draws        1.8e-7 .. 5.7e-7
      (pi 1.2e-3 .. 0.94)                                                     sum 3.2e-5
    systematic inclusion, 88 particles     5 SE; heavy side +1..5 draws; for   1.9e-8 .. 4.5e-7
      (pi 7.9e-6 .. 0.89)                  the 21 with R pi < 5 draws the      sum 1.8e-5
                                           binomial quantile (R pi = 0.16:
                                           <= 5 draws, not <= 2)
    SOR mean survivor count = M            max(5 SE, 1e-3); the count is M     < 1e-13 per key
                                           for every key (stratification) up   (fails only if
                                           to rounding at ~90 stratum          >= 26 keys err)
                                           boundaries (gap <= 1.8e-15 each)
    file total (union bound)                                                   5.0e-5

The plain 5-SE band had exact totals of 6.0e-5 (SOR: its rarest particles, R pi = 24, at
6.2e-6 each) and 5.4e-3 (systematic: particles with R pi < 1, whose band was under one draw
wide, at up to 9.3e-4 each). Power: a bias of 0.03 in a ``pi`` near 1/2 (8.5 SE) fails with
probability 0.9998, a bias of 0.02 (5.7 SE) with probability 0.74.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _oracles import binomial_band

from cst_bayes import CSTConfig, plugins
from cst_bayes.errors import ConfigError, PluginError
from cst_bayes.inference.resampling import (
    load_resampler,
    sor_threshold,
    stratified_optimal,
    systematic,
)

R = 20_000
K_SE = 5.0  # standard errors per frequency check: two-sided normal rate 2 Phi(-5) = 5.7e-7

PLAIN = {"gamma": 0.0}  # a plain signal: the noise prior comes from the data


def _check_frequencies(keep, pi):
    """Every column's hit count inside its band; returns the per-check false-alarm rates."""
    lo, hi, rate = binomial_band(pi, keep.shape[0], K_SE)
    hits = keep.sum(axis=0)
    assert np.all((hits >= lo) & (hits <= hi)), (hits, lo, hi, pi)
    return rate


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


BUILT_IN = ("stratified_optimal", "systematic")


def test_resamplers_are_entry_points_and_the_config_reads_the_registry():
    assert set(BUILT_IN) <= set(plugins.names(plugins.RESAMPLERS))
    assert load_resampler("stratified_optimal") is stratified_optimal
    assert load_resampler("systematic") is systematic
    assert CSTConfig(resampler="systematic", model_options=PLAIN).resampler == "systematic"
    with pytest.raises(ConfigError, match=r"\[cst\] resampler .*'stratified_optimal'.*'multi'"):
        CSTConfig(resampler="multi", model_options=PLAIN)
    with pytest.raises(PluginError, match="unknown resampler plugin 'multi'; installed"):
        load_resampler("multi")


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
    # E[count] = M; stratification makes the count exactly M up to rounding of the cumsum
    # (measured: M for all 20,000 keys), so the 5-standard-error band is tiny: check it, and
    # that the mean is within it (false alarm < 1e-13 per key; see the module docstring)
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
    rate = _check_frequencies(keep[:, rest], pi)
    assert rate.size == 74 and rate.sum() <= 3.3e-5  # the rates of the module docstring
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
    rate = _check_frequencies(keep[:, small], share[small])
    assert rate.size == 88 and rate.sum() <= 1.9e-5  # the rates of the module docstring


@pytest.mark.parametrize("name", BUILT_IN)
def test_keeps_everything_when_at_most_m_are_alive(name):
    fn = load_resampler(name)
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
