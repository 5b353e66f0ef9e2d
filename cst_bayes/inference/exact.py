"""Exact offline Viterbi: the MAP segmentation by the recursion of Eqs. 10-11, with no pruning.

The online detector (Figure 4) keeps at most ``N`` candidate changepoints; this module keeps all
of them, so it returns the exact maximiser of ``log_map`` (the convention of
:mod:`cst_bayes.inference.score`, without Figure 4's extra initial ``1/|Q|``). It costs
``O(T^2 |Q|)`` evidence evaluations, vectorised over the candidate starts: one ``lax.scan`` over
the steps, each step updating the sufficient statistics of every (start, abstraction) pair at
once (:func:`cst_bayes.inference.evidence.scan_evidence`).

Recursion, in log space. ``MAP[s]`` is the best log joint probability of the steps ``[0, s)``
with a changepoint at ``s`` (``MAP[0] = 0``), including the length prior of the segment that
ends at ``s`` and the alignment bias ``log_bias[s]``. With ``ev_t[s, q] = log P([s, t+1) | q)``
(Eq. 12; ``-inf`` when infeasible under the motor rule),

    MAP[t+1] = max_{s <= t, q} MAP[s] + ev_t[s, q] - log|Q| + log g(t+1-s)  + log_bias[t+1]
    log_map  = max_{s, q}      MAP[s] + ev_{T-1}[s, q] - log|Q| + log(1 - G(T-s-1))

The first line is Eq. 11 applied to Eq. 10 (``P_t(j, q) g / (1 - G)``). Because ``g`` is
geometric, ``log g(n)`` and ``log(1 - G(n - 1))`` differ by the constant ``log p``, so the
argmax of the first line at ``t = T-1`` is also the argmax of the second: one back-pointer per
step, ``best_pos[t], best_model[t]`` = the start and abstraction of the last segment of the best
path through ``[0, t+1)``, serves both the intermediate and the final decision.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from cst_bayes.inference.buckets import bucket_length, pad_steps
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.evidence import scan_evidence
from cst_bayes.inference.result import MapSegmentation, backtrack
from cst_bayes.inference.score import log_g, log_survival, next_changepoint_bias
from cst_bayes.runtime.precision import float64

__all__ = ["viterbi_step", "viterbi_tables", "exact_map_segmentation", "BUCKET_MAX_STEPS"]


def viterbi_step(map_values: jnp.ndarray, t, ev_t: jnp.ndarray, p: float, bias_next_t):
    """One max-product step: ``MAP[t+1]`` of Eq. 11 from the evidence row ``ev_t`` (jittable).

    Shared by :func:`viterbi_tables` and the exact posterior's forward pass
    (:func:`cst_bayes.inference.posterior.forward`), which runs it in the same scan as the
    sum-product recursion.

    Args:
        map_values: ``(T + 1,)`` ``MAP[s]`` so far (``-inf`` beyond ``t``).
        t: the step.
        ev_t: ``(T, Q)`` ``log P([s, t+1) | q)``, ``-inf`` where infeasible.
        p: ``1/k``.
        bias_next_t: ``log_bias[t + 1]`` (0 after the last step).

    Returns:
        ``(map_values, best_pos, best_model, base)``: ``MAP[t+1]`` written in; the start and
        abstraction of its argmax (int32); ``base[s, q] = MAP[s] + ev_t[s, q] - log|Q|``.
    """
    T, Q = ev_t.shape
    starts = jnp.arange(T)
    n = (t + 1 - starts)[:, None]  # length of [s, t+1)
    base = map_values[:T, None] + ev_t - jnp.log(Q)  # (T, Q)
    cont = jnp.where(starts[:, None] <= t, base + log_g(n, p), -jnp.inf)
    flat = jnp.argmax(cont.reshape(-1))
    map_values = map_values.at[t + 1].set(cont.reshape(-1)[flat] + bias_next_t)
    return map_values, (flat // Q).astype(jnp.int32), (flat % Q).astype(jnp.int32), base


@float64
@partial(jax.jit, static_argnames=("model", "p"))
def viterbi_tables(model, data: SegmentationData, p: float):
    """Run the exact recursion over every step.

    Args:
        model: a :class:`~cst_bayes.SegmentModel` (static: hashed by identity).
        data: the demonstration's arrays (``valid`` may mark trailing padding).
        p: the geometric changepoint probability ``1/k`` (static).

    Returns:
        ``(map_values, best_pos, best_model, final)``: ``map_values[t]`` is ``MAP[t]`` above
        (``map_values[0] = 0``); ``best_pos[t]``, ``best_model[t]`` the back-pointers of step
        ``t``; ``final[t]`` the log MAP value of the whole demonstration if it ended after step
        ``t`` (so ``final[T_valid - 1]`` is ``log_map``).
    """
    T = data.phi.shape[0]
    starts = jnp.arange(T)
    bias_next = next_changepoint_bias(data.log_bias)

    def body(map_values, t, ev_t):
        map_values, best_s, best_q, base = viterbi_step(map_values, t, ev_t, p, bias_next[t])
        n = (t + 1 - starts)[:, None]
        final = jnp.max(jnp.where(starts[:, None] <= t, base + log_survival(n, p), -jnp.inf))
        return map_values, (best_s, best_q, final)

    init = jnp.full(T + 1, -jnp.inf).at[0].set(0.0)
    map_values, (best_pos, best_model, final) = scan_evidence(model, data, body, init)
    return map_values, best_pos, best_model, final


@float64
def exact_map_segmentation(model, data: SegmentationData, p: float) -> MapSegmentation:
    """Exact MAP segmentation of one demonstration (the offline Viterbi).

    Args:
        model: the segment model (the argument order of
            :func:`cst_bayes.inference.online.online_map_segmentation`).
        data: from :meth:`~cst_bayes.AbstractionLibrary.prepare`; its ``log_bias`` is added to
            the log probability of a changepoint at each step.
        p: ``1/k``.

    Returns:
        A :class:`~cst_bayes.inference.result.MapSegmentation` (decode it with
        :func:`~cst_bayes.inference.result.decode`). ``log_map`` is ``-inf`` when no
        segmentation is feasible.

    Example: a signal whose mean jumps at step 5 (gamma = 0 regresses the signal itself).

    >>> import jax.numpy as jnp, numpy as np
    >>> from cst_bayes.inference.data import SegmentationData
    >>> from cst_bayes.inference.result import decode
    >>> from cst_bayes.models.bayes_linear import BayesLinear
    >>> y = jnp.array([0.1, -0.2, 0.0, 0.2, -0.1, 5.1, 4.9, 5.0, 5.2, 4.8])
    >>> data = SegmentationData(jnp.ones((10, 1, 1)), y, jnp.ones((10, 1), bool),
    ...                         jnp.zeros(10, bool), jnp.ones(10, bool), jnp.zeros(10))
    >>> model = BayesLinear(delta=0.01, u=0.1, v=1.0, gamma=0.0)
    >>> result = exact_map_segmentation(model, data, p=0.1)
    >>> decode(result)
    [(0, 5, 0), (5, 10, 0)]
    """
    T = int(data.phi.shape[0])
    T_valid = jnp.sum(data.valid).astype(jnp.int32)
    # a length bucket: similar lengths share one compiled pass; the rows of the trailing
    # padding steps are never read (backtracking and ``final`` stop at T_valid). Only up to
    # BUCKET_MAX_STEPS: the pass is O(T^2), so beyond it the padding (up to 13% more work)
    # costs more than the compilation it saves
    padded = pad_steps(data, bucket_length(T)) if T <= BUCKET_MAX_STEPS else data
    _, best_pos, best_model, final = viterbi_tables(model, padded, float(p))
    starts, models, num = _backtrack_jit(best_pos, best_model, T_valid)
    return MapSegmentation(final[T_valid - 1], starts[:T], models[:T], num, T_valid)


_backtrack_jit = jax.jit(backtrack)

BUCKET_MAX_STEPS = 4096
"""Demonstrations up to this length run the exact pass in a length bucket."""
