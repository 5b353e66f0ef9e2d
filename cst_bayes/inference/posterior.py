"""The exact posterior over segmentations: forward-backward recursions, sampling, online filter.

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

**Sampling** runs forwards from step 0 with the backward messages: given a changepoint at ``s``,
the next segment's end and abstraction have probabilities ``exp(E[s, e, q] - log|Q| +
trans(s, e) + B[e] - B[s])``, one evidence row per distinct current start.

**Online filtering** (Fearnhead and Liu 2007): the distribution of the last changepoint and its
abstraction given the data so far, ``P(C_t = s, q | y[0:t]) ∝ F[s] + E[s, t+1, q] - log|Q| +
log(1 - G(t - s))``, streamed step by step over fixed buffers (:func:`filter_init`,
:func:`filter_step`, :func:`filter_scan`); optionally a particle filter keeps at most ``N``
candidate changepoints, Stratified-Optimal-resampled to ``M`` with the weight adjustment
``w -> max(w, c)`` that makes the filtering weights unbiased.

Every step must be valid (no ``segment_many`` padding).
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from cst_bayes.abstraction import SegmentationData
from cst_bayes.inference.evidence import scan_evidence, segment_evidence_from
from cst_bayes.inference.resampling import sor_threshold, stratified_optimal
from cst_bayes.inference.result import MapSegmentation, backtrack
from cst_bayes.inference.score import log_g, log_survival

__all__ = [
    "ForwardPass", "BackwardPass", "PosteriorArrays", "SegmentationSamples", "FilterState",
    "FilterOutput", "forward", "backward", "posterior_arrays", "map_segmentation",
    "sample_segmentations", "filter_init", "filter_step", "filter_scan", "default_block_size",
    "default_count_window",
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


def default_block_size(T: int, Q: int) -> int:
    """Starts per backward block: at most 256, and one ``(block, T, Q)`` block within 64 MiB."""
    return int(max(1, min(T, 256, _BLOCK_BUDGET // max(1, T * Q))))


def default_count_window(T: int) -> int:
    """``T + 1`` counts (exact) up to ``T = 127``, else a window of 128 counts."""
    return int(min(T + 1, 128))


def _safe_exp(x: jnp.ndarray, log_norm: jnp.ndarray) -> jnp.ndarray:
    """``exp(x - log_norm)`` with 0 where the normaliser is ``-inf`` (nothing feasible)."""
    ok = jnp.isfinite(log_norm)
    return jnp.where(ok, jnp.exp(x - jnp.where(ok, log_norm, 0.0)), 0.0)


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
    bias_next = jnp.concatenate([data.log_bias[1:], jnp.zeros(1)])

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
        filt = _safe_exp(log_filter, log_prefix)
        out_filter = (log_prefix, jnp.sum(filt[t]), jnp.sum(filt, axis=0),
                      jnp.sum(filt, axis=1) @ n.astype(filt.dtype))
        # max-product (Viterbi, Eq. 11) in the same scan
        cont = jnp.where(active[:, None], V[:T, None] + ev_t - log_q + lg[:, None], -jnp.inf)
        flat = jnp.argmax(cont.reshape(-1))
        V = V.at[t + 1].set(cont.reshape(-1)[flat] + bias_next[t])
        out_map = ((flat // Q).astype(jnp.int32), (flat % Q).astype(jnp.int32))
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


def _transition(starts: jnp.ndarray, T: int, p: float, log_bias: jnp.ndarray) -> jnp.ndarray:
    """``trans(s, j + 1)`` for every start ``s`` in ``starts`` and end index ``j``: ``(S, T)``."""
    ends = jnp.arange(1, T + 1)
    n = ends[None, :] - starts[:, None]
    bias_end = jnp.concatenate([log_bias[1:], jnp.zeros(1)])
    inner = log_g(n, p) + bias_end[None, :]
    last = log_survival(n, p)
    out = jnp.where(ends[None, :] < T, inner, last)
    return jnp.where(n >= 1, out, -jnp.inf)


def _rows(model, data: SegmentationData, starts: jnp.ndarray) -> jnp.ndarray:
    """``E[s, j + 1, q]`` for each ``s`` in ``starts``: ``(S, T, Q)`` (rows of fixed start)."""
    return jax.vmap(lambda s: segment_evidence_from(model, data, s))(starts)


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
        rows = _rows(model, data, idx) - log_q  # (L, T, Q)
        trans = _transition(idx, T, p, data.log_bias)  # (L, T)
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
        v = _safe_exp(per_end + B[1:][None, :], B[idx][:, None])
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
    >>> from cst_bayes.abstraction import SegmentationData
    >>> from models.bayes_linear import BayesLinear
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
    cp = _safe_exp(fw.log_forward[:T] + bw.log_backward[:T], fw.log_evidence)
    labels = jnp.cumsum(bw.start_mass - bw.end_mass[:T], axis=0)
    offset, counts = _count_law(bw.count_charfn, bw.count_mean, T, W)
    return PosteriorArrays(
        log_evidence=fw.log_evidence, log_forward=fw.log_forward, log_backward=bw.log_backward,
        changepoint_prob=cp, label_prob=jnp.clip(labels, 0.0, 1.0), count_offset=offset,
        count_prob=counts, count_mean=bw.count_mean, count_var=bw.count_var, forward=fw,
    )


def map_segmentation(fw: ForwardPass) -> MapSegmentation:
    """The MAP segmentation from the forward pass's max-product tables (equals exact Viterbi)."""
    T = fw.map_pos.shape[0]
    starts, models, num = backtrack(fw.map_pos, fw.map_model, T)
    return MapSegmentation(fw.map_log, starts, models, num, jnp.asarray(T, jnp.int32))


@partial(jax.jit, static_argnames=("model", "p"))
def _draw_next(key, data, model, p: float, log_backward, unique_starts, which):
    """One segment for every chain: ``(end, q)`` drawn given its current start."""
    T, Q = data.phi.shape[:2]
    rows = _rows(model, data, unique_starts) - jnp.log(Q)
    trans = _transition(unique_starts, T, p, data.log_bias)
    logits = rows + trans[:, :, None] + log_backward[1:][None, :, None]
    keys = jax.random.split(key, which.shape[0])
    flat = jax.vmap(lambda k, i: jax.random.categorical(k, logits[i].reshape(-1)))(keys, which)
    return (flat // Q + 1).astype(jnp.int32), (flat % Q).astype(jnp.int32)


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
        log_backward: ``(T + 1,)`` backward messages from :func:`backward`.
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


# -- online filtering (Fearnhead and Liu 2007) ------------------------------------------------


class FilterState(NamedTuple):
    """Fixed buffers of the online filter: one slot per candidate last changepoint.

    Attributes:
        stats: ``(C, Q)`` segment statistics of ``[start, t)`` under each abstraction.
        start: ``(C,)`` int32 changepoint position of each slot; ``-1`` for a free slot.
        feasible: ``(C, Q)`` bool, the segment is feasible under the motor rule.
        log_prior: ``(C,)`` ``F[start]``, adjusted by resampling.
        log_evidence: ``()`` ``log p(y[0:t])`` (an estimate once particles are dropped).
        t: ``()`` int32, steps seen.
        key: the resampler's PRNG key.
    """

    stats: Any
    start: jnp.ndarray
    feasible: jnp.ndarray
    log_prior: jnp.ndarray
    log_evidence: jnp.ndarray
    t: jnp.ndarray
    key: jax.Array


class FilterOutput(NamedTuple):
    """The filtering distribution after one step ``t``.

    Attributes:
        log_evidence: ``()`` ``log p(y[0:t+1])``.
        changepoint_prob: ``()`` ``P(a segment starts at t | y[0:t+1])``.
        label_prob: ``(Q,)`` ``P(abstraction of the current segment | y[0:t+1])``.
        run_length: ``()`` ``E[t + 1 - C_t | y[0:t+1]]``.
        num_particles: ``()`` int32, live candidate changepoints after the step.
        start: ``(C,)`` int32 slot positions (``-1`` free) before resampling.
        weights: ``(C, Q)`` ``P(C_t = start, abstraction q | y[0:t+1])``.
    """

    log_evidence: jnp.ndarray
    changepoint_prob: jnp.ndarray
    label_prob: jnp.ndarray
    run_length: jnp.ndarray
    num_particles: jnp.ndarray
    start: jnp.ndarray
    weights: jnp.ndarray


def filter_init(model, m: int, Q: int, capacity: int, key: jax.Array | None = None) -> FilterState:
    """Empty buffers of ``capacity`` slots (``T`` for the exact filter, ``N + 1`` for particles)."""
    stats = jax.tree.map(lambda x: jnp.broadcast_to(x, (capacity, Q) + x.shape), model.init(m))
    return FilterState(
        stats=stats,
        start=jnp.full(capacity, -1, jnp.int32),
        feasible=jnp.zeros((capacity, Q), bool),
        log_prior=jnp.full(capacity, -jnp.inf),
        log_evidence=jnp.zeros(()),
        t=jnp.zeros((), jnp.int32),
        key=jax.random.key(0) if key is None else key,
    )


def _where_tree(mask, new, old):
    def pick(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim)), a, b)

    return jax.tree.map(pick, new, old)


def filter_step(
    model, p: float, state: FilterState, x: tuple, max_particles: int | None = None,
    resample_to: int | None = None,
) -> tuple[FilterState, FilterOutput]:
    """Add step ``t``'s observation to the filter (pure; jit it with ``model``, ``p`` static).

    Args:
        model: the segment model.
        p: ``1/k``.
        state: the :class:`FilterState` after steps ``0..t-1``.
        x: ``(phi_t (Q, m), r_t, allowed_t (Q,), forced_t, log_bias_t)``.
        max_particles: ``N``; ``None`` keeps every candidate (exact, capacity >= T needed).
        resample_to: ``M < N``, survivors of a Stratified Optimal Resampling.

    Returns:
        ``(state, output)``.
    """
    phi_t, r_t, allowed_t, forced_t, bias_t = x
    C, Q = state.feasible.shape
    t = state.t
    log_q = jnp.log(Q)
    # a new candidate changepoint at t: F[t] = log p(y[0:t]) + log p + log_bias[t] (F[0] = 0)
    new_prior = jnp.where(t == 0, 0.0, state.log_evidence + jnp.log(p) + bias_t)
    slot = jnp.argmax(state.start < 0)
    fresh = jax.tree.map(lambda x: jnp.broadcast_to(x, (Q,) + x.shape), model.init(phi_t.shape[-1]))
    stats = jax.tree.map(lambda B, f: B.at[slot].set(f), state.stats, fresh)
    start = state.start.at[slot].set(t)
    alive = start >= 0
    feasible = jnp.where((jnp.arange(C) == slot)[:, None], allowed_t[None, :],
                         state.feasible & allowed_t[None, :] & ~forced_t)
    log_prior = state.log_prior.at[slot].set(new_prior)
    update = jax.vmap(jax.vmap(model.update, in_axes=(0, 0, None)), in_axes=(0, None, None))
    stats = _where_tree(alive, update(stats, phi_t, r_t), stats)
    n = (t + 1 - start).astype(phi_t.dtype)
    evidence = jax.vmap(jax.vmap(model.log_evidence, in_axes=(0, None)), in_axes=(0, 0))
    ev = evidence(stats, n)
    ok = alive[:, None] & feasible
    lw = jnp.where(ok, log_prior[:, None] + ev - log_q + log_survival(n, p)[:, None], -jnp.inf)
    log_evidence = logsumexp(lw)
    weights = _safe_exp(lw, log_evidence)
    out = FilterOutput(
        log_evidence=log_evidence,
        changepoint_prob=jnp.sum(jnp.where((start == t)[:, None], weights, 0.0)),
        label_prob=jnp.sum(weights, axis=0),
        run_length=jnp.sum(weights, axis=1) @ jnp.where(alive, n, 0.0),
        num_particles=jnp.zeros((), jnp.int32),
        start=start,
        weights=weights,
    )
    # free the slots that no abstraction can continue (a forced changepoint, the motor rule)
    lw_pos = logsumexp(lw, axis=1)
    alive = alive & jnp.isfinite(lw_pos)
    key = state.key
    if max_particles is not None:
        key, sub = jax.random.split(key)
        M = int(resample_to)
        over = jnp.sum(alive) > max_particles
        keep = jnp.where(over, stratified_optimal(sub, lw_pos, alive, M), alive)
        log_c = sor_threshold(lw_pos, alive, M)
        # a survivor below the threshold c carries the weight c (unbiased filtering weights)
        lift = jnp.where(over & keep, jnp.maximum(lw_pos, log_c) - lw_pos, 0.0)
        log_prior = log_prior + jnp.where(keep, lift, 0.0)
        alive = keep
    start = jnp.where(alive, start, -1)
    state = FilterState(
        stats=stats, start=start, feasible=feasible & alive[:, None],
        log_prior=jnp.where(alive, log_prior, -jnp.inf), log_evidence=log_evidence, t=t + 1,
        key=key,
    )
    return state, out._replace(num_particles=jnp.sum(alive, dtype=jnp.int32))


@partial(jax.jit, static_argnames=("model", "p", "max_particles", "resample_to", "keep"))
def filter_scan(
    data: SegmentationData, model, p: float, key: jax.Array, max_particles: int | None = None,
    resample_to: int | None = None, keep: bool = False,
) -> FilterOutput:
    """Run the online filter over a whole demonstration.

    Args:
        data: the demonstration's arrays (every step valid).
        model: the segment model (static).
        p: ``1/k`` (static).
        key: PRNG key of the resampler.
        max_particles: ``N``; ``None`` gives the exact filter (``T`` slots).
        resample_to: ``M``.
        keep: also return every step's slot positions and weights (``(T, C)``, ``(T, C, Q)``:
            ``O(T^2 |Q|)`` memory for the exact filter; small ``T`` only).

    Returns:
        A :class:`FilterOutput` stacked over steps (``start``/``weights`` empty unless ``keep``).
    """
    T, Q, m = data.phi.shape
    C = T if max_particles is None else max_particles + 1
    state = filter_init(model, m, Q, C, key)
    xs = (data.phi, data.reward, data.allowed, data.forced, data.log_bias)

    def body(state, x):
        state, out = filter_step(model, p, state, x, max_particles, resample_to)
        if not keep:
            out = out._replace(start=jnp.zeros(0, jnp.int32), weights=jnp.zeros((0, Q)))
        return state, out

    _, outs = jax.lax.scan(body, state, xs)
    return outs
