"""Shared pieces of the brute-force oracles in the tests (not a test module)."""

from __future__ import annotations

import numpy as np
from scipy import stats

from cst_bayes.inference.data import SegmentationData
from cst_bayes.returns import truncated_returns


def raw_segment_evidence(data: SegmentationData, model) -> dict[tuple[int, int, int], float]:
    """Log evidence of every segment ``[s, e)`` under every abstraction ``q``, recomputed from
    the raw data (``model.direct_log_evidence``; no sufficient statistics); ``-inf`` where the
    motor rule forbids the segment (a disallowed step, or a forced changepoint inside it)."""
    T, Q = data.phi.shape[:2]
    phi, reward = np.asarray(data.phi), np.asarray(data.reward)
    allowed, forced = np.asarray(data.allowed), np.asarray(data.forced)
    ev = {}
    for s in range(T):
        for e in range(s + 1, T + 1):
            targets = truncated_returns(reward[s:e], model.gamma)
            for q in range(Q):
                feasible = allowed[s:e, q].all() and not forced[s + 1:e].any()
                ev[s, e, q] = (float(model.direct_log_evidence(phi[s:e, q], targets))
                               if feasible else -np.inf)
    return ev


def binomial_band(prob, n: int, k: float):
    """Acceptance band ``[lo, hi]`` (counts) for ``X ~ Binomial(n, prob)`` and its exact
    false-alarm probability ``P(X < lo) + P(X > hi)``.

    The band is ``n * prob +- k`` binomial standard errors, widened on a side only where that
    side's exact tail exceeds the normal one, ``Phi(-k)``, up to the exact binomial quantile:
    so the normal claim ``2 Phi(-k)`` holds for every check, including cells with an expected
    count of a few draws, where ``k`` standard errors are less than one draw.
    """
    prob = np.clip(np.asarray(prob, float), 0.0, 1.0)
    half = k * np.sqrt(prob * (1 - prob) / n) * n
    side = stats.norm.sf(k)
    lo = np.maximum(np.minimum(np.ceil(n * prob - half - 1e-9),
                               stats.binom.ppf(side, n, prob)), 0.0)
    hi = np.maximum(np.floor(n * prob + half + 1e-9), stats.binom.isf(side, n, prob))
    return lo, hi, stats.binom.cdf(lo - 1, n, prob) + stats.binom.sf(hi, n, prob)
