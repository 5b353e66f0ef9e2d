"""Segment evidence for every candidate start, vectorised: the engine of the exact methods.

At step ``t`` the exact Viterbi and the exact posterior need ``log P([s, t+1) | q)`` for every
start ``s <= t`` and abstraction ``q`` (Eq. 12). :func:`scan_evidence` keeps one set of
sufficient statistics per (start, abstraction), ``(T, Q)`` of them, updates them all with the new
observation (O(T |Q| m^2) per step, O(T^2 |Q| m^2) in all) and hands the ``(T, Q)`` evidence row to
a recursion. Infeasible segments score ``-inf``: the abstraction is not allowed at one of its steps,
or a forced changepoint (motor switch) falls strictly inside it.

All functions assume every step is valid (no :func:`~cst_bayes.inference.data.stack_padded`
padding).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.inference.buckets import bucket_count, bucket_length
from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.pytree import broadcast, select
from cst_bayes.runtime.precision import float64

__all__ = ["scan_evidence", "evidence_matrix", "segment_evidence_from", "segment_stats",
           "stacked_segment_stats", "stacked_log_evidence"]


@float64
@partial(jax.jit, static_argnames=("model", "body"))
def scan_evidence(model, data: SegmentationData, body: Callable, init: Any):
    """Run ``carry, out = body(carry, t, ev_t)`` for ``t = 0..T-1``.

    Args:
        model: a :class:`~cst_bayes.SegmentModel` (static: hashed by identity).
        data: the demonstration's arrays.
        body: ``(carry, t, ev_t) -> (carry, out)``; ``ev_t[s, q] = log P([s, t+1) | q)``,
            ``-inf`` for ``s > t`` and infeasible segments. Must be a stable (module-level)
            function so that the compiled scan is reused.
        init: the initial carry.

    Returns:
        ``(carry, outs)`` as from ``lax.scan``.

    Only starts ``s <= t`` can matter at step ``t``, so the steps are scanned in
    :func:`evidence_chunks` chunks, and chunk ``c`` keeps statistics for the starts before its
    own end only (a prefix of static size that grows from chunk to chunk; new starts join with
    the model's empty statistics): ``(C + 1) / (2 C)`` of the full ``T x T`` square, 0.625 of
    it for the default ``C = 4``. Every kept start is updated and scored exactly as in one scan
    over all ``T`` starts, so the results are identical.
    """
    T, Q, m = data.phi.shape
    update = jax.vmap(jax.vmap(model.update, in_axes=(0, 0, None)), in_axes=(0, None, None))
    evidence = jax.vmap(jax.vmap(model.log_evidence, in_axes=(0, None)), in_axes=(0, 0))
    C = evidence_chunks(T)
    L = -(-T // C)
    empty = model.init(m)

    def chunk_step(P):
        s_idx = jnp.arange(P)

        def step(carry, t):
            stats, feasible, user = carry
            cont = feasible & data.allowed[t][None, :] & ~data.forced[t]
            feasible = jnp.where((s_idx == t)[:, None], data.allowed[t][None, :], cont)
            stats = select(s_idx <= t, update(stats, data.phi[t], data.reward[t]), stats)
            ev = evidence(stats, (t + 1 - s_idx).astype(data.phi.dtype))
            ev = jnp.where((s_idx <= t)[:, None] & feasible, ev, -jnp.inf)
            if P < T:  # starts after this chunk's end: not begun yet
                ev = jnp.concatenate([ev, jnp.full((T - P, Q), -jnp.inf, ev.dtype)])
            user, out = body(user, t, ev)
            return (stats, feasible, user), out

        return step

    stats = broadcast(empty, (0, Q))
    feasible = jnp.zeros((0, Q), dtype=bool)
    user, outs = init, []
    for c in range(C):
        lo, hi = c * L, min((c + 1) * L, T)
        if lo >= hi:
            break
        grow = hi - feasible.shape[0]
        stats = jax.tree.map(lambda x, e: jnp.concatenate([x, e]), stats,
                             broadcast(empty, (grow, Q)))
        feasible = jnp.concatenate([feasible, jnp.zeros((grow, Q), dtype=bool)])
        (stats, feasible, user), out = jax.lax.scan(chunk_step(hi), (stats, feasible, user),
                                                    jnp.arange(lo, hi))
        outs.append(out)
    return user, jax.tree.map(lambda *xs: jnp.concatenate(xs), *outs)


EVIDENCE_CHUNK_MIN = 512
"""Inputs shorter than this are scanned in one chunk (the chunks' compile time is not worth
it there)."""

EVIDENCE_CHUNKS = 4
"""Chunks of :func:`scan_evidence` for inputs of :data:`EVIDENCE_CHUNK_MIN` steps or more.

Each chunk is a scan of its own inside the compiled program, so more chunks do less work,
``(C + 1) / (2 C)`` of the square, but compile for longer; 4 chunks keep 0.625 of the work for
about half the extra compile time of 8 (benchmarks/README.md has the figures)."""


def evidence_chunks(T: int) -> int:
    """How many chunks :func:`scan_evidence` splits ``T`` steps into."""
    return 1 if T < EVIDENCE_CHUNK_MIN else min(EVIDENCE_CHUNKS, T)


def _emit_row(carry, t, ev):
    return carry, ev


@float64
def evidence_matrix(model, data: SegmentationData) -> jnp.ndarray:
    """``E[s, e - 1, q] = log P([s, e) | q)`` for all segments; ``(T, T, Q)``, small ``T`` only."""
    _, rows = scan_evidence(model, data, _emit_row, jnp.zeros(()))
    return jnp.transpose(rows, (1, 0, 2))


@float64
@partial(jax.jit, static_argnames=("model",))
def segment_evidence_from(model, data: SegmentationData, start) -> jnp.ndarray:
    """``out[e - 1, q] = log P([start, e) | q)`` for every end ``e > start``; ``-inf`` before.

    O(T |Q| m^2): used to extend one sampled segment without the full evidence matrix.
    """
    T, Q, m = data.phi.shape
    update = jax.vmap(model.update, in_axes=(0, 0, None))
    evidence = jax.vmap(model.log_evidence, in_axes=(0, None))

    def step(carry, t):
        stats, feasible = carry
        on = t >= start
        stats = select(jnp.broadcast_to(on, (Q,)), update(stats, data.phi[t], data.reward[t]),
                        stats)
        cont = feasible & data.allowed[t] & ~data.forced[t]
        feasible = jnp.where(t == start, data.allowed[t], cont)
        ev = evidence(stats, (t + 1 - start).astype(data.phi.dtype))
        return (stats, feasible), jnp.where(on & feasible, ev, -jnp.inf)

    init = (broadcast(model.init(m), (Q,)), jnp.zeros(Q, dtype=bool))
    _, out = jax.lax.scan(step, init, jnp.arange(T))
    return out


@partial(jax.jit, static_argnames=("model", "num_segments"))
def _segment_stats(model, phi, reward, seg_id, model_id, is_start, is_end, num_segments):
    m = phi.shape[-1]
    empty = model.init(m)

    def step(carry, t):
        cur, buf = carry
        cur = select(is_start[t], empty, cur)
        cur = model.update(cur, phi[t, model_id[t]], reward[t])
        k = seg_id[t]
        # written only at a segment's last step: a select over the whole buffer every step
        # cost a third of the scan with the merge library's 216 x 216 statistics
        buf = jax.lax.cond(is_end[t],
                           lambda b: jax.tree.map(lambda B, c: B.at[k].set(c), b, cur),
                           lambda b: b, buf)
        return (cur, buf), None

    buf0 = broadcast(empty, (num_segments,))
    (_, buf), _ = jax.lax.scan(step, (empty, buf0), jnp.arange(phi.shape[0]))
    return buf


@float64
def stacked_segment_stats(
    model, phi: jnp.ndarray, reward: jnp.ndarray, segments: Sequence[tuple[int, int, int]]
) -> Any:
    """Like :func:`segment_stats`, but one pytree whose leaves have a leading segment axis."""
    T = phi.shape[0]
    # length and segment-count buckets: one compiled scan for similar demonstrations; the
    # padding steps start and end no segment, so they change no segment's statistics
    L, K = bucket_length(T), bucket_count(len(segments))
    seg_id = np.zeros(L, np.int32)
    model_id = np.zeros(L, np.int32)
    is_start = np.zeros(L, bool)
    is_end = np.zeros(L, bool)
    for k, (s, e, q) in enumerate(segments):
        seg_id[s:e], model_id[s:e] = k, q
        is_start[s], is_end[e - 1] = True, True
    phi, reward = np.asarray(phi), np.asarray(reward)
    phi = np.pad(phi, [(0, L - T)] + [(0, 0)] * (phi.ndim - 1))
    reward = np.pad(reward, [(0, L - T)] + [(0, 0)] * (reward.ndim - 1))
    buf = _segment_stats(model, jnp.asarray(phi), jnp.asarray(reward), jnp.asarray(seg_id),
                         jnp.asarray(model_id), jnp.asarray(is_start), jnp.asarray(is_end), K)
    return _first(buf, len(segments)) if K != len(segments) else buf


@partial(jax.jit, static_argnums=1)
def _first(tree, n: int):
    return jax.tree.map(lambda x: x[:n], tree)


@float64
@partial(jax.jit, static_argnames=("model",))
def stacked_log_evidence(model, stats: Any, n: jnp.ndarray) -> jnp.ndarray:
    """``log_evidence`` of stacked statistics (leading segment axis) with lengths ``n``."""
    return jax.vmap(model.log_evidence)(stats, n)


@float64
def segment_stats(
    model, phi: jnp.ndarray, reward: jnp.ndarray, segments: Sequence[tuple[int, int, int]]
) -> list[Any]:
    """Sufficient statistics of every segment ``(start, end, q)``, in one scan over the features.

    Args:
        model: the segment model.
        phi: ``(T, Q, m)`` features (the segmentation or the merge library's).
        reward: ``(T,)`` rewards.
        segments: ``[(start, end, q), ...]`` tiling ``0..T-1`` in order.

    Returns:
        One statistics pytree (NumPy arrays) per segment.
    """
    buf = jax.tree.map(np.asarray, stacked_segment_stats(model, phi, reward, segments))
    return [jax.tree.map(lambda x, k=k: x[k], buf) for k in range(len(segments))]
