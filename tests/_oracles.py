"""Shared pieces of the brute-force oracles in the tests (not a test module)."""

from __future__ import annotations

import numpy as np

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
