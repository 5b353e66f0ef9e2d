"""The quantity every detector maximises: the log joint probability of a segmentation.

Conventions shared by the online MAP detector, the exact Viterbi and the exact posterior:
steps are ``0..T-1``; a segment is ``[start, end)``; segment lengths are geometric with
``p = 1/k``, ``g(n) = (1-p)^(n-1) p`` and ``G(n) = 1 - (1-p)^n``; each segment's abstraction has
prior ``1/|Q|``; the regression target inside a segment is the return truncated at its end.

    log_map = sum_segments [log(1/|Q|) + log P(segment | q)]          (Eq. 12)
            + sum_{segments followed by a changepoint} log g(n)
            + log(1 - G(n_last - 1))
            + sum_{changepoints c} log_bias[c]                         (alignment bias)

Figure 4 starts from ``max MAP = 1/|Q|``, which multiplies every path by one more constant
``1/|Q|``; we leave that factor out, so ``log_map`` is exactly the log joint probability
``log p(changepoints, abstractions, returns)`` and the exact posterior's log evidence is the
log-sum-exp of ``log_map`` over all segmentations.

A segmentation is feasible only if every segment's abstraction is allowed at all its steps and
every forced changepoint (a motor switch) starts a segment; infeasible ones score ``-inf``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import SegmentationError
from cst_bayes.inference.data import SegmentationData
from cst_bayes.runtime.precision import float64

__all__ = ["log_g", "log_survival", "next_changepoint_bias", "segmentation_log_map"]


def log_g(n, p: float):
    """``log g(n) = (n - 1) log(1 - p) + log p`` (jnp; ``p = 1`` gives ``log 1 = 0`` at n=1)."""
    return (n - 1) * jnp.log1p(-p) + jnp.log(p) if p < 1 else jnp.where(n == 1, 0.0, -jnp.inf)


def log_survival(n, p: float):
    """``log(1 - G(n - 1)) = (n - 1) log(1 - p)``: probability a segment lasts >= n steps."""
    return (n - 1) * jnp.log1p(-p) if p < 1 else jnp.where(n == 1, 0.0, -jnp.inf)


def next_changepoint_bias(log_bias: jnp.ndarray) -> jnp.ndarray:
    """``out[t] = log_bias[t + 1]``: the bias of a changepoint right after step ``t`` (0 after
    the last step, where no changepoint can follow)."""
    return jnp.concatenate([log_bias[1:], jnp.zeros(1, log_bias.dtype)])


@float64
def segmentation_log_map(
    data: SegmentationData,
    model,
    p: float,
    segments: Sequence[tuple[int, int, int]],
) -> float:
    """Batch recomputation of ``log_map`` for ``segments`` = ``[(start, end, q), ...]``.

    The oracle of the detectors: it refits every segment from its data. ``segments`` must tile
    ``0..T-1`` in order.
    """
    T = int(np.sum(np.asarray(data.valid)))
    Q = data.phi.shape[1]
    try:
        segments = [(int(s), int(e), int(q)) for s, e, q in segments]
    except (TypeError, ValueError) as exc:
        raise SegmentationError(f"segments must be (start, end, q) triples of integers: {exc}"
                                ) from exc
    if not segments:
        raise SegmentationError(f"segments is empty; give (start, end, q) triples tiling [0, {T})")
    bad_q = [q for _, _, q in segments if not 0 <= q < Q]
    if bad_q:
        raise SegmentationError(f"abstraction index {bad_q[0]} out of range [0, {Q})")
    starts = [s for s, _, _ in segments]
    ends = [e for _, e, _ in segments]
    gaps = any(e != s for e, s in zip(ends[:-1], starts[1:], strict=True))
    empty = any(e <= s for s, e, _ in segments)
    if starts[0] != 0 or ends[-1] != T or gaps or empty:
        raise SegmentationError(f"segments must tile [0, {T}) in order as (start, end, q) "
                                f"with start < end and each end the next start; got "
                                f"{list(segments)}")
    allowed = np.asarray(data.allowed)
    forced = np.flatnonzero(np.asarray(data.forced)[:T])
    if not set(forced.tolist()) <= set(starts):
        return -np.inf
    if any(not allowed[s:e, q].all() for s, e, q in segments):
        return -np.inf
    from cst_bayes.inference.evidence import stacked_log_evidence, stacked_segment_stats

    stats = stacked_segment_stats(model, data.phi[:T], data.reward[:T], segments)
    lengths = jnp.asarray([e - s for s, e, _ in segments], dtype=data.phi.dtype)
    evidence = np.asarray(stacked_log_evidence(model, stats, lengths))
    total = 0.0
    for i, (s, e, _) in enumerate(segments):
        n = e - s
        total += float(evidence[i]) - np.log(Q)
        if i + 1 < len(segments):
            total += float(log_g(n, p)) + float(data.log_bias[e])
        else:
            total += float(log_survival(n, p))
    return total
