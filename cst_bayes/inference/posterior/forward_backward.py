"""The exact posterior over segmentations: the forward and backward recursions and marginals.

Same model as the detectors (Fearnhead 2006; the paper's Section 8 names this as the fully
Bayesian version), in the conventions of :mod:`cst_bayes.inference.score`: steps ``0..T-1``,
segments ``[s, e)``, geometric lengths ``g(n) = (1-p)^(n-1) p``, abstraction prior ``1/|Q|``,
the Eq. 12 evidence ``E[s, e, q] = log P([s, e) | q)`` of the returns truncated at ``e``, the
motor rule (``-inf`` for infeasible segments) and the alignment bias ``log_bias``. Write
``L[s, e] = logsumexp_q E[s, e, q] - log|Q|`` and

    trans(s, e) = log g(e - s) + log_bias[e]      (e < T: a changepoint follows at e)
    trans(s, T) = log(1 - G(T - s - 1))           (the last segment survives to the end)

**Forward** (``F[s]`` = log p(y[0:s), changepoint at s), ``F[0] = 0``):

    F[e] = logsumexp_{s < e} F[s] + L[s, e] + trans(s, e),     log Z = logsumexp_s F[s] + L[s, T]
                                                                        + trans(s, T)

``log Z`` is the log evidence of the whole demonstration: the log-sum-exp of ``log_map`` over
every segmentation (it excludes Figure 4's extra ``1/|Q|``, like ``log_map``). Because ``g`` is
geometric, ``trans(s, T) = log g(T - s) - log p``, so ``F[T] := log Z + log p`` closes the
recursion and the filtering weights at ``t`` are ``F[s] + L[s, t+1] + log(1 - G(t - s))``.

**Backward** (``B[s]`` = log p(y[s:T) | changepoint at s), ``B[T] = 0``):

    B[s] = logsumexp_{e > s} L[s, e] + trans(s, e) + B[e]

A second forward scan on the time-reversed data is *not* this recursion: the targets of a segment
are returns truncated at its **end**, so reversing time changes every segment's data. Instead the
rows ``E[s, :, :]`` (fixed start, every end) are computed for a block of starts at a time with
:func:`~cst_bayes.inference.evidence.segment_evidence_from`, latest block first; memory is
``O(block * T * |Q|)``, never the whole ``(T, T, |Q|)`` matrix. Then

    P(segment [s, e) with abstraction q | y) = exp(F[s] + E[s, e, q] - log|Q| + trans(s, e)
                                                   + B[e] - log Z)
    P(changepoint at s | y) = exp(F[s] + B[s] - log Z)

and the label marginal ``P(abstraction of the segment covering t = q)`` is a cumulative sum of
the segment masses that start minus those that end.

**Number of segments.** Its characteristic function given a changepoint at ``s``,
``psi_s(theta) = E[exp(i theta K[s:T)) | changepoint at s, y[s:T)]``, obeys ``psi_T = 1``,
``psi_s = exp(i theta) sum_e v(e | s) psi_e`` with the normalised backward weights
``v(e | s) = exp(L[s, e] + trans(s, e) + B[e] - B[s])``: a convex combination of unit-bounded
numbers, numerically stable, computed in the backward blocks (a matrix product for the ends
beyond the block). At ``W`` frequencies an inverse FFT of ``psi_0`` returns ``P(K = k)`` folded
modulo ``W``; with ``W = T + 1`` (the default for ``T < 128``) that is exact, otherwise the window
of ``W`` counts centred on the exact mean is exact up to the mass outside it (the exact mean and
variance are returned to check that it is negligible).

Exact draws (:mod:`.sampling`) and the online filter (:mod:`.filtering`) reuse these
messages and helpers.

Every step must be valid (no :func:`~cst_bayes.inference.data.stack_padded` padding).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.evidence import scan_evidence, segment_evidence_from
from cst_bayes.inference.exact import viterbi_step
from cst_bayes.inference.result import MapSegmentation, backtrack
from cst_bayes.inference.score import log_g, log_survival, next_changepoint_bias
from cst_bayes.runtime.precision import float64

__all__ = [
    "ForwardPass", "BackwardPass", "PosteriorArrays", "forward", "backward", "posterior_arrays",
    "viterbi_from_forward", "transition_log_probs", "evidence_rows", "safe_exp",
    "default_block_size", "default_count_window",
]

_BLOCK_BUDGET = 2**23  # float64 entries of one (block, T, Q) evidence block: 64 MiB


class ForwardPass(NamedTuple):
    """Results of the forward scan (one pass of :func:`scan_evidence`).

    Attributes:
        log_forward: ``(T + 1,)`` ``F[s]``; ``F[T] = log Z + log p``.
        log_evidence: ``()`` ``log Z``.
        log_evidence_prefix: ``(T,)`` ``log p(y[0:t+1])``, the evidence of the data so far.
        filter_changepoint: ``(T,)`` ``P(a segment starts at t | y[0:t+1])``.
        filter_labels: ``(T, Q)`` ``P(abstraction of the current segment | y[0:t+1])``.
        filter_run_length: ``(T,)`` ``E[t + 1 - C_t | y[0:t+1]]``, the current segment's length.
        map_log: ``()`` the log MAP value (``log_map`` of the MAP segmentation).
        map_pos: ``(T,)`` int32 back-pointers (start of the best last segment of ``[0, t+1)``).
        map_model: ``(T,)`` int32 its abstraction.
    """

    log_forward: jnp.ndarray
    log_evidence: jnp.ndarray
    log_evidence_prefix: jnp.ndarray
    filter_changepoint: jnp.ndarray
    filter_labels: jnp.ndarray
    filter_run_length: jnp.ndarray
    map_log: jnp.ndarray
    map_pos: jnp.ndarray
    map_model: jnp.ndarray


class BackwardPass(NamedTuple):
    """Results of the blocked backward pass.

    Attributes:
        log_backward: ``(T + 1,)`` ``B[s]``; ``B[T] = 0``.
        start_mass: ``(T, Q)`` ``P(a segment starts at s and has abstraction q | y)``.
        end_mass: ``(T + 1, Q)`` ``P(a segment with abstraction q ends at e | y)``.
        count_charfn: ``(W // 2 + 1,)`` complex, ``E[exp(2 pi i j K / W) | y]``, ``j = 0..W/2``
            (the other half are the complex conjugates).
        count_mean: ``()`` exact ``E[K | y]``.
        count_var: ``()`` exact ``Var[K | y]``.
    """

    log_backward: jnp.ndarray
    start_mass: jnp.ndarray
    end_mass: jnp.ndarray
    count_charfn: jnp.ndarray
    count_mean: jnp.ndarray
    count_var: jnp.ndarray


class PosteriorArrays(NamedTuple):
    """Every exact posterior summary of one demonstration, as arrays.

    Attributes:
        log_evidence: ``()`` log p(y).
        log_forward: ``(T + 1,)`` forward messages ``F``.
        log_backward: ``(T + 1,)`` backward messages ``B``.
        changepoint_prob: ``(T,)`` ``P(a segment starts at t | y)`` (``1`` at ``t = 0``).
        label_prob: ``(T, Q)`` ``P(abstraction of the segment covering t = q | y)``.
        count_offset: ``()`` int, the smallest count of the window ``count_prob`` covers.
        count_prob: ``(W,)`` ``P(K = count_offset + j | y)``.
        count_mean: ``()`` exact ``E[K | y]``.
        count_var: ``()`` exact ``Var[K | y]``.
        forward: the :class:`ForwardPass` (filtering summaries, MAP tables).
    """

    log_evidence: jnp.ndarray
    log_forward: jnp.ndarray
    log_backward: jnp.ndarray
    changepoint_prob: jnp.ndarray
    label_prob: jnp.ndarray
    count_offset: jnp.ndarray
    count_prob: jnp.ndarray
    count_mean: jnp.ndarray
    count_var: jnp.ndarray
    forward: ForwardPass


def default_block_size(T: int, Q: int) -> int:
    """Starts per backward block: at most 256, and one ``(block, T, Q)`` block within 64 MiB."""
    return int(max(1, min(T, 256, _BLOCK_BUDGET // max(1, T * Q))))


def default_count_window(T: int) -> int:
    """``T + 1`` counts (exact) up to ``T = 127``, else a window of 128 counts."""
    return int(min(T + 1, 128))


def safe_exp(x: jnp.ndarray, log_norm: jnp.ndarray) -> jnp.ndarray:
    """``exp(x - log_norm)`` with 0 where the normaliser is ``-inf`` (nothing feasible)."""
    ok = jnp.isfinite(log_norm)
    return jnp.where(ok, jnp.exp(x - jnp.where(ok, log_norm, 0.0)), 0.0)


@float64
@partial(jax.jit, static_argnames=("model", "p"))
def forward(data: SegmentationData, model, p: float) -> ForwardPass:
    """The forward pass: log evidence, filtering summaries and the MAP tables.

    Args:
        data: the demonstration's arrays (every step valid).
        model: a :class:`~cst_bayes.SegmentModel` (static).
        p: ``1/k`` (static).

    Returns:
        A :class:`ForwardPass`.
    """
    T, Q = data.phi.shape[:2]
    log_q = jnp.log(Q)
    starts = jnp.arange(T)
    bias_next = next_changepoint_bias(data.log_bias)

    def body(carry, t, ev_t):
        F, V = carry
        active = starts <= t
        n = t + 1 - starts
        lg = jnp.where(active, log_g(n, p), -jnp.inf)
        ls = jnp.where(active, log_survival(n, p), -jnp.inf)
        base = F[:T, None] + ev_t - log_q  # (T, Q)
        per_start = logsumexp(base, axis=1)
        # sum-product: a changepoint at t + 1, and the evidence of y[0:t+1]
        log_cp = per_start + lg
        norm = logsumexp(log_cp)
        F = F.at[t + 1].set(norm + bias_next[t])
        log_filter = base + ls[:, None]
        log_prefix = logsumexp(log_filter)
        # filtering distribution of (last changepoint, abstraction)
        filt = safe_exp(log_filter, log_prefix)
        out_filter = (log_prefix, jnp.sum(filt[t]), jnp.sum(filt, axis=0),
                      jnp.sum(filt, axis=1) @ n.astype(filt.dtype))
        # max-product (Viterbi, Eq. 11) in the same scan
        V, best_s, best_q, _ = viterbi_step(V, t, ev_t, p, bias_next[t])
        out_map = (best_s, best_q)
        return (F, V), (out_filter, out_map)

    F0 = jnp.full(T + 1, -jnp.inf).at[0].set(0.0)
    (F, V), (filt, (pos, mod)) = scan_evidence(model, data, body, (F0, F0))
    log_p = jnp.log(p)
    return ForwardPass(
        log_forward=F,
        log_evidence=filt[0][T - 1],
        log_evidence_prefix=filt[0],
        filter_changepoint=filt[1],
        filter_labels=filt[2],
        filter_run_length=filt[3],
        map_log=V[T] - log_p,
        map_pos=pos,
        map_model=mod,
    )


def transition_log_probs(starts: jnp.ndarray, T: int, p: float, log_bias: jnp.ndarray
                         ) -> jnp.ndarray:
    """``trans(s, j + 1)`` for every start ``s`` in ``starts`` and end index ``j``: ``(S, T)``."""
    ends = jnp.arange(1, T + 1)
    n = ends[None, :] - starts[:, None]
    inner = log_g(n, p) + next_changepoint_bias(log_bias)[None, :]
    last = log_survival(n, p)
    out = jnp.where(ends[None, :] < T, inner, last)
    return jnp.where(n >= 1, out, -jnp.inf)


def evidence_rows(model, data: SegmentationData, starts: jnp.ndarray) -> jnp.ndarray:
    """``E[s, j + 1, q]`` for each ``s`` in ``starts``: ``(S, T, Q)`` (rows of fixed start)."""
    return jax.vmap(lambda s: segment_evidence_from(model, data, s))(starts)


@float64
@partial(jax.jit, static_argnames=("model", "p", "block_size", "count_window"))
def backward(
    data: SegmentationData, model, p: float, log_forward: jnp.ndarray,
    log_evidence: jnp.ndarray, block_size: int, count_window: int,
) -> BackwardPass:
    """Backward messages, segment masses and the count law, one block of starts at a time.

    Blocks of starts are visited latest first. Inside a block the messages ``B[s]`` and the
    count characteristic functions ``psi_s(theta) = E[exp(i theta K[s:T)) | changepoint at s,
    y[s:T)]`` (``psi_T = 1``, ``psi_s = exp(i theta) sum_e v(e | s) psi_e`` with
    ``v(e | s) = exp(L[s, e] + trans(s, e) + B[e] - B[s])``) are sequential in ``s``; the
    contribution of the ends beyond the block is one matrix product.

    Args:
        data: the demonstration's arrays (every step valid).
        model: the segment model (static).
        p: ``1/k`` (static).
        log_forward: ``(T + 1,)`` from :func:`forward`.
        log_evidence: ``()`` from :func:`forward`.
        block_size: starts per block (static); memory ``O(block_size * T * Q)``.
        count_window: ``W``, frequencies of the count characteristic function (static).

    Returns:
        A :class:`BackwardPass`.
    """
    T, Q = data.phi.shape[:2]
    L = block_size
    H = count_window // 2 + 1
    num_blocks = -(-T // L)
    log_q = jnp.log(Q)
    rotate = jnp.exp(2j * jnp.pi * jnp.arange(H) / count_window)
    ends = jnp.arange(1, T + 1)

    def block(carry, b):
        B, start_mass, end_mass, psi, moments = carry
        first = b * L
        starts = first + jnp.arange(L)
        real = starts < T
        idx = jnp.minimum(starts, T - 1)  # for gathers
        out = jnp.where(real, starts, T + 1)  # for scatters: padding rows are dropped
        rows = evidence_rows(model, data, idx) - log_q  # (L, T, Q)
        trans = transition_log_probs(idx, T, p, data.log_bias)  # (L, T)
        rows = jnp.where(real[:, None, None], rows + trans[:, :, None], -jnp.inf)
        per_end = logsumexp(rows, axis=2)  # (L, T): end e = j + 1

        def one(B, i):
            val = logsumexp(per_end[i] + B[1:])
            return B.at[out[i]].set(val, mode="drop"), None

        B, _ = jax.lax.scan(one, B, jnp.arange(L)[::-1])
        # segment masses
        log_seg = log_forward[idx][:, None, None] + rows + B[1:][None, :, None] - log_evidence
        mass = jnp.where(real[:, None, None], jnp.exp(log_seg), 0.0)
        start_mass = start_mass.at[out].add(jnp.sum(mass, axis=1), mode="drop")
        end_mass = end_mass.at[1:].add(jnp.sum(mass, axis=0))
        # count law: v(e | s), split into ends beyond the block (one product) and inside it
        v = safe_exp(per_end + B[1:][None, :], B[idx][:, None])
        v = jnp.where(real[:, None], v, 0.0)
        beyond = (ends[None, :] >= first + L) | (ends[None, :] == T)
        v_out = jnp.where(beyond, v, 0.0)
        psi_out = v_out.astype(psi.dtype) @ psi[1:]  # (L, H)
        mom_out = v_out @ jnp.concatenate([jnp.ones((T, 1)), moments[1:]], axis=1)  # (L, 3)
        inner_end = starts  # end e = first + i', its column j = e - 1
        col = jnp.clip(inner_end - 1, 0, T - 1)
        v_in = jnp.where(((inner_end >= 1) & (inner_end < T))[None, :], v[:, col], 0.0)
        v_in = jnp.where(beyond[:, col] | ~real[None, :], 0.0, v_in)

        def two(carry, i):
            psi_b, mom_b = carry
            w = v_in[i]
            new_psi = rotate * (psi_out[i] + w.astype(psi_b.dtype) @ psi_b)
            total = mom_out[i, 0] + jnp.sum(w)
            mean_e = mom_out[i, 1] + w @ mom_b[:, 0]
            second_e = mom_out[i, 2] + w @ mom_b[:, 1]
            new_mom = jnp.stack([total + mean_e, second_e + 2.0 * mean_e + total])
            return (psi_b.at[i].set(new_psi), mom_b.at[i].set(new_mom)), None

        init_b = (jnp.zeros((L, H), psi.dtype), jnp.zeros((L, 2)))
        (psi_b, mom_b), _ = jax.lax.scan(two, init_b, jnp.arange(L)[::-1])
        psi = psi.at[out].set(psi_b, mode="drop")
        moments = moments.at[out].set(mom_b, mode="drop")
        return (B, start_mass, end_mass, psi, moments), None

    B0 = jnp.full(T + 1, -jnp.inf).at[T].set(0.0)
    psi0 = jnp.zeros((T + 1, H), jnp.complex128).at[T].set(1.0)
    init = (B0, jnp.zeros((T, Q)), jnp.zeros((T + 1, Q)), psi0, jnp.zeros((T + 1, 2)))
    (B, start_mass, end_mass, psi, moments), _ = jax.lax.scan(
        block, init, jnp.arange(num_blocks)[::-1]
    )
    mean, second = moments[0, 0], moments[0, 1]
    return BackwardPass(B, start_mass, end_mass, psi[0], mean, second - mean**2)


@partial(jax.jit, static_argnames=("T", "W"))
def _count_law(charfn_half: jnp.ndarray, mean: jnp.ndarray, T: int, W: int):
    # P(K = k mod W) = (1/W) sum_j phi_j exp(-2 pi i j k / W), phi_{W-j} = conj(phi_j)
    folded = jnp.fft.irfft(jnp.conj(charfn_half), n=W)
    offset = jnp.clip(jnp.round(mean).astype(jnp.int32) - W // 2, 0, max(T + 1 - W, 0))
    ks = offset + jnp.arange(W)
    return offset, jnp.clip(folded[ks % W], 0.0, 1.0)


@float64
def posterior_arrays(
    data: SegmentationData, model, p: float, count_window: int | None = None,
    block_size: int | None = None,
) -> PosteriorArrays:
    """Forward pass, backward pass and every marginal of the exact posterior.

    Args:
        data: the demonstration's arrays (every step valid).
        model: the segment model.
        p: ``1/k``.
        count_window: frequencies ``W`` of the count law (default :func:`default_count_window`).
        block_size: starts per backward block (default :func:`default_block_size`).

    Returns:
        A :class:`PosteriorArrays`; ``log_evidence`` is ``-inf`` when nothing is feasible.

    Example: the posterior of a mean jump at step 5.

    >>> import jax.numpy as jnp
    >>> from cst_bayes.inference.data import SegmentationData
    >>> from cst_bayes.models.bayes_linear import BayesLinear
    >>> y = jnp.array([0.1, -0.2, 0.0, 0.2, -0.1, 5.1, 4.9, 5.0, 5.2, 4.8])
    >>> data = SegmentationData(jnp.ones((10, 1, 1)), y, jnp.ones((10, 1), bool),
    ...                         jnp.zeros(10, bool), jnp.ones(10, bool), jnp.zeros(10))
    >>> post = posterior_arrays(data, BayesLinear(delta=0.01, u=0.1, v=1.0, gamma=0.0), p=0.1)
    >>> int(post.changepoint_prob[1:].argmax()) + 1, round(float(post.changepoint_prob[5]), 3)
    (5, 1.0)
    """
    T, Q = data.phi.shape[:2]
    W = default_count_window(T) if count_window is None else int(count_window)
    L = default_block_size(T, Q) if block_size is None else int(block_size)
    fw = forward(data, model, float(p))
    bw = backward(data, model, float(p), fw.log_forward, fw.log_evidence, L, W)
    cp = safe_exp(fw.log_forward[:T] + bw.log_backward[:T], fw.log_evidence)
    labels = jnp.cumsum(bw.start_mass - bw.end_mass[:T], axis=0)
    offset, counts = _count_law(bw.count_charfn, bw.count_mean, T, W)
    return PosteriorArrays(
        log_evidence=fw.log_evidence, log_forward=fw.log_forward, log_backward=bw.log_backward,
        changepoint_prob=cp, label_prob=jnp.clip(labels, 0.0, 1.0), count_offset=offset,
        count_prob=counts, count_mean=bw.count_mean, count_var=bw.count_var, forward=fw,
    )


@float64
def viterbi_from_forward(fw: ForwardPass) -> MapSegmentation:
    """The MAP segmentation from the forward pass's max-product tables (equals exact Viterbi)."""
    T = fw.map_pos.shape[0]
    starts, models, num = backtrack(fw.map_pos, fw.map_model, T)
    return MapSegmentation(fw.map_log, starts, models, num, jnp.asarray(T, jnp.int32))
