"""Exact draws from the posterior over segmentations (forward sampling, backward messages).

Given a changepoint at ``s``, the next segment's end ``e`` and abstraction ``q`` have
probabilities ``exp(E[s, e, q] - log|Q| + trans(s, e) + B[e] - B[s])`` (the notation of
:mod:`cst_bayes.inference.posterior.forward_backward`): all chains advance one segment per
round, with one evidence row per *distinct* current start.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.posterior.forward_backward import evidence_rows, transition_log_probs
from cst_bayes.runtime.precision import float64

__all__ = ["SegmentationSamples", "sample_segmentations"]


class SegmentationSamples(NamedTuple):
    """Exact posterior draws of segmentations, as host arrays.

    Attributes:
        changepoints: ``(S, T)`` bool, ``True`` where a segment starts (always at 0).
        labels: ``(S, T)`` int, the abstraction of the segment covering each step.
        num_segments: ``(S,)`` int.
    """

    changepoints: np.ndarray
    labels: np.ndarray
    num_segments: np.ndarray

    def segments(self, i: int) -> list[tuple[int, int, int]]:
        """Draw ``i`` as ``[(start, end, q), ...]``."""
        starts = np.flatnonzero(self.changepoints[i]).tolist()
        ends = starts[1:] + [self.changepoints.shape[1]]
        return [(s, e, int(self.labels[i, s])) for s, e in zip(starts, ends, strict=True)]


@partial(jax.jit, static_argnames=("model", "p"))
def _draw_next(key, data, model, p: float, log_backward, unique_starts, which):
    """One segment for every chain: ``(end, q)`` drawn given its current start."""
    T, Q = data.phi.shape[:2]
    rows = evidence_rows(model, data, unique_starts) - jnp.log(Q)
    trans = transition_log_probs(unique_starts, T, p, data.log_bias)
    logits = rows + trans[:, :, None] + log_backward[1:][None, :, None]
    keys = jax.random.split(key, which.shape[0])
    flat = jax.vmap(lambda k, i: jax.random.categorical(k, logits[i].reshape(-1)))(keys, which)
    return (flat // Q + 1).astype(jnp.int32), (flat % Q).astype(jnp.int32)


@float64
def sample_segmentations(
    key: jax.Array, data: SegmentationData, model, p: float, log_backward: jnp.ndarray,
    num_samples: int,
) -> SegmentationSamples:
    """Exact draws from the posterior over segmentations and abstractions.

    Forward sampling with the backward messages (see the module docstring): all chains advance
    one segment per round, and each round computes one evidence row per *distinct* current
    start (O(T |Q| m^2) each), so a concentrated posterior costs little.

    Args:
        key: a JAX PRNG key.
        data: the demonstration's arrays.
        model: the segment model.
        p: ``1/k``.
        log_backward: ``(T + 1,)`` backward messages from
            :func:`~cst_bayes.inference.posterior.forward_backward.backward`.
        num_samples: the number of draws.

    Returns:
        A :class:`SegmentationSamples`.
    """
    T = data.phi.shape[0]
    S = int(num_samples)
    pos = np.zeros(S, np.int64)
    cps = np.zeros((S, T), bool)
    labels = np.zeros((S, T), np.int64)
    count = np.zeros(S, np.int64)
    while np.any(pos < T):
        active = np.flatnonzero(pos < T)
        uniq, inverse = np.unique(pos[active], return_inverse=True)
        size = 1 << int(np.ceil(np.log2(len(uniq))))  # few shapes, few compilations
        padded = np.concatenate([uniq, np.full(size - len(uniq), uniq[0])])
        which = np.zeros(S, np.int32)
        which[active] = inverse
        key, sub = jax.random.split(key)
        ends, qs = _draw_next(sub, data, model, float(p), log_backward,
                              jnp.asarray(padded, jnp.int32), jnp.asarray(which))
        ends, qs = np.asarray(ends), np.asarray(qs)
        for i in active:
            s, e = pos[i], ends[i]
            cps[i, s] = True
            labels[i, s:e] = qs[i]
            pos[i] = e
        count[active] += 1
    return SegmentationSamples(cps, labels, count)
