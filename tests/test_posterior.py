"""The exact posterior over segmentations against independent oracles.

Oracles: full enumeration of every segmentation and labelling with each segment's evidence
recomputed from its data (``direct_log_evidence`` on ``truncated_returns``), the convention
oracle ``segmentation_log_map``, the exact Viterbi, a peer library's recursions (fixture), and
the recursions' own invariances (block size, count window, streaming filter).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from _oracles import binomial_band, raw_segment_evidence
from scipy import stats
from scipy.special import logsumexp

from cst_bayes.errors import ConfigError, DemonstrationError
from cst_bayes.inference import exact
from cst_bayes.inference import posterior as P
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.result import decode
from cst_bayes.inference.score import segmentation_log_map
from cst_bayes.models.bayes_linear import BayesLinear
from cst_bayes.plotting import plot_posterior
from cst_bayes.segmentation.posterior import SegmentationPosterior, online_filter

FIXTURE = Path(__file__).parent / "fixtures" / "hildensia_changepoint.npz"


def _small_problem(T: int, seed: int, motor: bool = True):
    """Two abstractions (constant, linear in x), gamma > 0, a motor rule and an alignment bias."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, T)
    phi = np.zeros((T, 2, 2))
    phi[:, :, 0] = 1.0
    phi[:, 1, 1] = x
    half = T // 2
    y = np.r_[rng.normal(0, 1, half), rng.normal(3, 1, T - half) + 2 * x[half:]]
    allowed = np.ones((T, 2), bool)
    forced = np.zeros(T, bool)
    if motor:
        allowed[2, 1] = False
        forced[T - 3] = True
    bias = rng.normal(0, 0.3, T) if motor else np.zeros(T)
    data = SegmentationData(jnp.asarray(phi), jnp.asarray(y), jnp.asarray(allowed),
                            jnp.asarray(forced), jnp.ones(T, bool), jnp.asarray(bias))
    return data, BayesLinear(delta=0.5, u=1.0, v=2.0, gamma=0.7)


def _enumerate(data: SegmentationData, model: BayesLinear, p: float):
    """Every segmentation; labels summed per segment; evidence recomputed from raw data."""
    T, Q = data.phi.shape[:2]
    bias = np.asarray(data.log_bias)
    ev = raw_segment_evidence(data, model)
    log_w, configs = [], []
    for mask in itertools.product([0, 1], repeat=T - 1):
        starts = [0] + [t + 1 for t, b in enumerate(mask) if b]
        ends = starts[1:] + [T]
        total = 0.0
        for i, (s, e) in enumerate(zip(starts, ends, strict=True)):
            n = e - s
            total += logsumexp([ev[s, e, q] for q in range(Q)]) - np.log(Q)
            if i + 1 < len(starts):
                total += (n - 1) * np.log1p(-p) + np.log(p) + bias[e]
            else:
                total += (n - 1) * np.log1p(-p)
        log_w.append(total)
        configs.append(list(zip(starts, ends, strict=True)))
    log_w = np.array(log_w)
    Z = logsumexp(log_w)
    w = np.exp(log_w - Z)
    cp, lab, count = np.zeros(T), np.zeros((T, Q)), np.zeros(T + 1)
    best, best_val = None, -np.inf
    for wi, lw, segs in zip(w, log_w, configs, strict=True):
        count[len(segs)] += wi
        for s, e in segs:
            cp[s] += wi
            evq = np.array([ev[s, e, q] for q in range(Q)])
            if np.isfinite(evq).any():
                lab[s:e] += wi * np.exp(evq - logsumexp(evq))[None, :]
        if np.isfinite(lw):  # the best labelling: best abstraction per segment
            labels = [int(np.argmax([ev[s, e, q] for q in range(Q)])) for s, e in segs]
            val = lw - sum(logsumexp([ev[s, e, q] for q in range(Q)]) for s, e in segs) + sum(
                ev[s, e, q] for (s, e), q in zip(segs, labels, strict=True))
            if val > best_val:
                best_val, best = val, [(s, e, q) for (s, e), q in zip(segs, labels, strict=True)]
    return Z, cp, lab, count, best, best_val


@pytest.mark.slow
@pytest.mark.parametrize("T, seed, motor", [(10, 0, True), (9, 1, False), (7, 2, True)])
def test_recursion_equals_full_enumeration(T, seed, motor):
    """Log evidence, changepoint, label and count probabilities, MAP: all to 1e-9.

    Tolerance: both sides are float64 sums of at most 2^(T-1) * |Q|^T terms of O(10) size;
    rounding is ~1e-13, so 1e-9 leaves four orders of margin and still catches any wrong term.
    """
    data, model = _small_problem(T, seed, motor)
    p = 0.3
    Z, cp, lab, count, best, best_val = _enumerate(data, model, p)
    post = P.posterior_arrays(data, model, p)
    assert float(post.log_evidence) == pytest.approx(Z, abs=1e-9)
    np.testing.assert_allclose(np.asarray(post.changepoint_prob), cp, atol=1e-9)
    np.testing.assert_allclose(np.asarray(post.label_prob), lab, atol=1e-9)
    full = np.zeros(T + 1)
    off = int(post.count_offset)
    full[off:off + post.count_prob.shape[0]] = np.asarray(post.count_prob)
    np.testing.assert_allclose(full, count, atol=1e-9)
    mean = float(np.sum(count * np.arange(T + 1)))
    assert float(post.count_mean) == pytest.approx(mean, abs=1e-9)
    assert float(post.count_var) == pytest.approx(
        float(np.sum(count * np.arange(T + 1) ** 2)) - mean**2, abs=1e-9)
    mapseg = decode(P.viterbi_from_forward(post.forward))
    assert mapseg == best
    assert float(post.forward.map_log) == pytest.approx(best_val, abs=1e-9)
    # the oracle follows the convention of score.py
    assert segmentation_log_map(data, model, p, best) == pytest.approx(best_val, abs=1e-9)


@pytest.mark.slow
def test_block_size_and_count_window_do_not_change_the_answer():
    """Blocked backward pass: any block size gives the same messages (1e-12, rounding only);
    a count window narrower than T folds the exact law modulo W (checked by folding it)."""
    data, model = _small_problem(10, 3)
    ref = P.posterior_arrays(data, model, 0.3, block_size=10)
    for L in (1, 3, 4, 7):
        other = P.posterior_arrays(data, model, 0.3, block_size=L)
        np.testing.assert_allclose(np.asarray(other.log_backward), np.asarray(ref.log_backward),
                                   atol=1e-12)
        np.testing.assert_allclose(np.asarray(other.label_prob), np.asarray(ref.label_prob),
                                   atol=1e-12)
        np.testing.assert_allclose(np.asarray(other.count_prob), np.asarray(ref.count_prob),
                                   atol=1e-12)
    full = np.zeros(11)
    full[int(ref.count_offset):] = np.asarray(ref.count_prob)
    W = 4
    narrow = P.posterior_arrays(data, model, 0.3, count_window=W, block_size=3)
    ks = int(narrow.count_offset) + np.arange(W)
    folded = np.array([full[np.arange(11) % W == k % W].sum() for k in ks])
    np.testing.assert_allclose(np.asarray(narrow.count_prob), folded, atol=1e-12)


@pytest.mark.slow
def test_map_equals_exact_viterbi():
    """The posterior's max-product pass and the exact Viterbi agree (segments; log_map 1e-9)."""
    from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config

    frame, _ = piecewise_linear(400, seed=4, mean_length=60)
    cfg = piecewise_linear_config(mean_length=60)
    data = cfg.build_library().prepare(cfg.demonstration(frame))
    model = cfg.build_model()
    post = P.posterior_arrays(data, model, cfg.p)
    ours = P.viterbi_from_forward(post.forward)
    theirs = exact.exact_map_segmentation(data=data, model=model, p=cfg.p)
    assert decode(ours) == decode(theirs)
    assert float(ours.log_map) == pytest.approx(float(theirs.log_map), abs=1e-9)
    assert float(ours.log_map) == pytest.approx(
        segmentation_log_map(data, model, cfg.p, decode(ours)), abs=1e-7)
    assert float(ours.log_map) <= float(post.log_evidence)


# False alarms of test_samples_follow_the_exact_marginals (S = 4000 exact draws, 31 binomial
# checks; exact binomial tails under the test's own null, computed with binomial_band):
#   check                        tolerance                                 per-check rate
#   changepoint freq, 8 free t   4.5 SE, heavy side +1..2 draws (binomial)   5.4e-6 .. 6.5e-6
#   label freq, 9 free t         4.5 SE, heavy side +1..2 draws (binomial)   5.3e-6 .. 6.3e-6
#   count freq, K = 2..10        4.5 SE, upper side +1..4 draws: the exact   1.8e-6 .. 6.1e-6
#                                binomial quantile (K = 9, E = 4.6 draws:
#                                <= 17 not 14; K = 10, E = 0.2: <= 4 not 2)
#   5 cells of probability 0/1   exact (t = 0, forced t = 7, label at t = 2,  <= 1.4e-11
#                                K = 0, 1)
#   total (union bound): 1.33e-4 (4.7e-5 changepoints + 5.2e-5 labels + 3.4e-5 counts).
# The plain 4.5-SE band (normal 6.8e-6 per check) had an exact total of 1.5e-3: the K = 10 cell
# alone (expected 0.2 draws, band <= 2 draws) failed a correct sampler with probability 1.2e-3.
# File total with test_particle_filter_evidence_is_unbiased (7.0e-5): 2.0e-4; every other test
# here is deterministic.


@pytest.mark.slow
def test_samples_follow_the_exact_marginals():
    """4000 exact draws: changepoint, label and count frequencies within their binomial bands
    (4.5 standard errors, widened to the exact binomial quantile where that is wider; see the
    table above): per-check false-alarm rate <= 2 Phi(-4.5) = 6.8e-6, 1.33e-4 over the 31
    checks (computed here from the exact binomial tails and asserted, so the figure stays true).
    """
    data, model = _small_problem(10, 5)
    post = P.posterior_arrays(data, model, 0.3)
    S = 4000
    draws = P.sample_segmentations(jax.random.key(7), data, model, 0.3, post.log_backward, S)
    assert draws.changepoints[:, 0].all()
    forced = np.flatnonzero(np.asarray(data.forced))
    assert draws.changepoints[:, forced].all()

    rates = []

    def check(hits, prob):
        lo, hi, rate = binomial_band(prob, S, 4.5)
        rates.append(rate)
        assert np.all((hits >= lo) & (hits <= hi)), (hits, lo, hi, prob)

    check(draws.changepoints.sum(0), np.asarray(post.changepoint_prob))
    check((draws.labels == 1).sum(0), np.asarray(post.label_prob)[:, 1])
    hits = np.bincount(draws.num_segments, minlength=11)[int(post.count_offset):][
        : post.count_prob.shape[0]]
    check(hits, np.asarray(post.count_prob))
    rates = np.concatenate(rates)
    assert rates.size == 31 and rates.max() <= 2 * stats.norm.sf(4.5)
    assert rates.sum() <= 1.34e-4  # the total stated above
    seg = draws.segments(0)
    assert seg[0][0] == 0 and seg[-1][1] == 10


@pytest.mark.slow
def test_online_filter_equals_forward_pass_and_particles_bound_memory():
    """The streaming filter (its own buffers) reproduces the scan_evidence forward pass to 1e-10;
    with N >= T particles it never resamples (identical); with N = 6 it holds <= 6 candidates
    and its weights sum to 1 (1e-10, rounding). Its evidence estimate is checked for bias by
    ``test_particle_filter_evidence_is_unbiased``."""
    data, model = _small_problem(10, 6)
    T = 10
    fw = P.forward(data, model, 0.3)
    out = P.filter_scan(data, model, 0.3, jax.random.key(0), keep=True)
    np.testing.assert_allclose(np.asarray(out.log_evidence), np.asarray(fw.log_evidence_prefix),
                               atol=1e-10)
    np.testing.assert_allclose(np.asarray(out.changepoint_prob),
                               np.asarray(fw.filter_changepoint), atol=1e-10)
    np.testing.assert_allclose(np.asarray(out.label_prob), np.asarray(fw.filter_labels),
                               atol=1e-10)
    np.testing.assert_allclose(np.asarray(out.run_length), np.asarray(fw.filter_run_length),
                               atol=1e-10)
    big = P.filter_scan(data, model, 0.3, jax.random.key(0), max_particles=T, resample_to=5)
    np.testing.assert_allclose(np.asarray(big.log_evidence), np.asarray(fw.log_evidence_prefix),
                               atol=1e-10)
    from cst_bayes.domains.synthetic import piecewise_linear, piecewise_linear_config

    frame, _ = piecewise_linear(300, seed=1, mean_length=50)
    cfg = piecewise_linear_config(mean_length=50)
    long = cfg.build_library().prepare(cfg.demonstration(frame))
    model = cfg.build_model()
    pf = P.filter_scan(long, model, cfg.p, jax.random.key(1), max_particles=6, resample_to=3,
                       keep=True)
    assert int(np.max(pf.num_particles)) <= 6
    np.testing.assert_allclose(np.asarray(pf.weights).sum(axis=(1, 2)), 1.0, atol=1e-10)
    assert np.isfinite(np.asarray(pf.log_evidence)).all()


@pytest.mark.slow
def test_particle_filter_evidence_is_unbiased():
    """The particle filter's evidence estimate is unbiased: ``E[exp(est - exact)] = 1``.

    Stratified Optimal Resampling keeps a particle below the threshold ``c`` with probability
    ``w / c`` and lifts its weight to ``c``, so every weight, and the evidence (linear in them),
    is unbiased. Data: the T = 10 problem, N = 3 candidates resampled to M = 2 (a resampling at
    almost every step); 4000 keys in one vmapped call (~2 s). Tolerance: 4 sample standard
    errors of the mean ratio (SE 0.0017): false-alarm rate 6.3e-5 (two-sided normal), 7.0e-5
    with the O(1/K) Edgeworth term of a Studentized mean (the ratio takes 13 values in
    [0.74, 1.10], skewness -1.15, excess kurtosis 0.38, measured over 100,000 keys, whose mean
    ratio was 1.00045 +- 0.00033). Over 300 other key seeds of 4000 keys the statistic had sd
    0.95 and max |z| 2.6. Power: without the lift (survivors keep their own weight) the mean
    ratio is 0.6195 (SE 0.0016, 239 SE below 1); with it 0.99996 (SE 0.0017).
    """
    data, model = _small_problem(10, 6)
    exact_log_z = float(P.forward(data, model, 0.3).log_evidence)
    K = 4000
    run = jax.jit(jax.vmap(lambda k: P.filter_scan(
        data, model, 0.3, k, max_particles=3, resample_to=2).log_evidence[-1]))
    ratio = np.exp(np.asarray(run(jax.random.split(jax.random.key(2012), K))) - exact_log_z)
    se = ratio.std(ddof=1) / np.sqrt(K)
    assert ratio.std() > 0.05  # particles really are dropped: the estimate is not exact
    assert se < 0.005  # the test has power: a 2% bias is > 4 SE
    assert abs(ratio.mean() - 1.0) <= 4 * se, (ratio.mean(), se)


@pytest.mark.slow
def test_matches_hildensia_fixture():
    """Ours against hildensia's bayesian_changepoint_detection 0.2.dev1 (fixture), to 1e-6.

    The fixture (``tests/fixtures/README.md``, generator ``benchmarks/make_hildensia_fixture.py``)
    holds the peer's Fearnhead (2006) backward recursion and its Adams-MacKay online
    recursion for a constant-mean series with the Normal-Gamma ``StudentT(alpha, beta, kappa,
    mu=0)``. Convention mapping onto ours:

    * model: constant basis, one abstraction, ``gamma = 0``,
      ``BayesLinear(delta=kappa, u=2 beta, v=2 alpha)`` (mu0 = 0, kappa0 = lambda,
      alpha = v/2, beta = u/2);
    * segment-length prior: theirs is a function of the length, ``prior(l) = p (1-p)^(l-1)``,
      which is our ``g``; the library also evaluates it at ``l = 0`` inside its cumulative
      ``G``, where the generator returns 0 so that its ``1 - G`` is our survival
      ``(1-p)^(n-1)``; the hazard of the online recursion is the constant ``p``;
    * index origin: their ``Q[t]`` is the log probability of ``data[t:]`` given a changepoint
      at ``t`` (0-based), our ``log_backward[t]``; ``Q[0]`` is our ``log_evidence``;
    * changepoints: their ``p * exp(Z[0:t] + Q[t] - Q[0])`` is our ``changepoint_prob[t]``;
    * online: their ``R[r, t+1]`` is the run length of the point ``t+1`` given ``data[0:t+1]``:
      ``R[0, t+1] = p`` and ``R[r, t+1] = (1-p) P(C_t = t+1-r | data[0:t+1])`` for ``r >= 1``,
      with our filtering distribution of the last changepoint ``C_t``.

    Tolerance 1e-6 as required; the measured agreement is ~1e-13 (both float64).
    """
    f = np.load(FIXTURE)
    prov = json.loads(str(f["provenance"]))
    y = f["data"]
    n = len(y)
    p = prov["p"]
    data = SegmentationData(jnp.ones((n, 1, 1)), jnp.asarray(y), jnp.ones((n, 1), bool),
                            jnp.zeros(n, bool), jnp.ones(n, bool), jnp.zeros(n))
    model = BayesLinear(delta=prov["kappa"], u=2 * prov["beta"], v=2 * prov["alpha"], gamma=0.0)
    assert prov["mu"] == 0.0
    post = P.posterior_arrays(data, model, p)
    assert float(post.log_evidence) == pytest.approx(float(f["log_evidence"]), abs=1e-6)
    np.testing.assert_allclose(np.asarray(post.log_backward[:n]), f["log_backward"], atol=1e-6)
    np.testing.assert_allclose(np.asarray(post.changepoint_prob), f["changepoint_prob"],
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(post.forward.log_evidence_prefix[:-1]),
                               f["log_evidence_prefix"][1:], atol=1e-6)
    out = P.filter_scan(data, model, p, jax.random.key(0), keep=True)
    R = np.zeros((n + 1, n + 1))
    R[0, 0] = 1.0
    starts, weights = np.asarray(out.start), np.asarray(out.weights)[..., 0]
    for t in range(n):
        R[0, t + 1] = p
        live = starts[t] >= 0
        np.add.at(R[:, t + 1], t + 1 - starts[t][live], (1 - p) * weights[t][live])
    np.testing.assert_allclose(R, f["run_length"], atol=1e-6)


def test_segmentation_posterior_api():
    """User-facing result: consistent fields, DataFrames, figure, errors naming the fix."""
    data, model = _small_problem(10, 8)
    post = SegmentationPosterior.compute(data, model, 0.3, names=("flat", "slope"))
    assert post.num_segments.sum() == pytest.approx(1.0, abs=1e-9)
    assert post.num_segments_mean == pytest.approx(float(post.changepoint_prob.sum()), abs=1e-9)
    frame = post.to_dataframe()
    assert list(frame.columns) == ["step", "signal", "changepoint_prob", "p_flat", "p_slope",
                                   "map_abstraction", "map_changepoint"]
    np.testing.assert_allclose(frame[["p_flat", "p_slope"]].sum(axis=1), 1.0, atol=1e-9)
    assert post.map_chain.abstractions == [q for _, _, q in post.map_segments]
    lp = post.log_posterior(post.map_segments)
    assert lp == pytest.approx(post.map_log - post.log_evidence, abs=1e-9)
    assert isinstance(post.filtering(), pd.DataFrame)
    fig = plot_posterior(post)
    assert len(fig.axes) == 3
    frame = online_filter(data, model, 0.3, names=("flat", "slope"))
    np.testing.assert_allclose(frame["changepoint_prob"], post.filtering()["changepoint_prob"],
                               atol=1e-10)
    padded = data._replace(valid=data.valid.at[-1].set(False))
    with pytest.raises(DemonstrationError, match="valid"):
        SegmentationPosterior.compute(padded, model, 0.3)
    with pytest.raises(ConfigError, match="p must be"):
        SegmentationPosterior.compute(data, model, 0.0)
    with pytest.raises(ConfigError, match="resample_to"):
        online_filter(data, model, 0.3, max_particles=4, resample_to=4)
    impossible = data._replace(allowed=jnp.zeros_like(data.allowed))
    with pytest.raises(DemonstrationError, match="feasible"):
        SegmentationPosterior.compute(impossible, model, 0.3)


def test_point_robot_posterior_recovers_the_objects():
    """On a Figure-5 demonstration (door, key, lock) the most probable abstraction over the
    middle half of each true segment is its object, with probability > 0.8 (measured >= 0.877:
    late in the lock approach the key's features explain the returns almost as well)."""
    from cst_bayes.domains.synthetic import point_robot, point_robot_config

    frame, truth = point_robot(seed=0)
    cfg = point_robot_config()
    post = SegmentationPosterior.from_config(cfg, cfg.demonstration(frame))
    for s, e, name in truth:
        mid = slice(s + (e - s) // 4, e - (e - s) // 4)
        q = post.abstractions.index(name)
        assert (post.label_prob[mid].argmax(axis=1) == q).all(), name
        assert post.label_prob[mid, q].min() > 0.8, name
