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
from cst_bayes.precision import float64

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
    """
    T, Q, m = data.phi.shape
    starts = jnp.arange(T)
    update = jax.vmap(jax.vmap(model.update, in_axes=(0, 0, None)), in_axes=(0, None, None))
    evidence = jax.vmap(jax.vmap(model.log_evidence, in_axes=(0, None)), in_axes=(0, 0))
    # starts in blocks of Bk: at step t only the blocks holding a start s <= t are updated and
    # scored (the others pass through a lax.cond), about half of the O(T^2) work
    Bk = min(EVIDENCE_BLOCK, T)
    nb = -(-T // Bk)
    Tp = nb * Bk

    def step(carry, t):
        stats, feasible, user = carry
        cont = feasible & data.allowed[t][None, :] & ~data.forced[t]
        feasible = jnp.where((starts == t)[:, None], data.allowed[t][None, :], cont)

        def update_block(args):
            st, b = args
            s_idx = b * Bk + jnp.arange(Bk)
            st = select(s_idx <= t, update(st, data.phi[t], data.reward[t]), st)
            return st, evidence(st, (t + 1 - s_idx).astype(data.phi.dtype))

        def idle_block(args):
            ev_type = jax.eval_shape(update_block, args)[1]  # the model's evidence dtype
            return args[0], jnp.full(ev_type.shape, -jnp.inf, ev_type.dtype)

        # a scan over the blocks writes each block in place (no copy of the whole table)
        stats, ev = jax.lax.map(
            lambda a: jax.lax.cond(a[1] <= t // Bk, update_block, idle_block, a),
            (stats, jnp.arange(nb)))
        ev = ev.reshape(Tp, Q)
        ev = jnp.where((starts <= t)[:, None] & feasible, ev[:T], -jnp.inf)
        user, out = body(user, t, ev)
        return (stats, feasible, user), out

    stats0 = broadcast(model.init(m), (nb, Bk, Q))
    feasible0 = jnp.zeros((T, Q), dtype=bool)
    (_, _, carry), outs = jax.lax.scan(step, (stats0, feasible0, init), jnp.arange(T))
    return carry, outs


EVIDENCE_BLOCK = 16384
"""Starts per block of :func:`scan_evidence`. A block is updated only once its first start is
reached, which skips up to half of the O(T^2) triangle, but each block costs a dispatch per step:
measured on the shared 2-core machine (Viterbi, T = 5,000, one process), blocks of 256 took
8.3 s, of 1,024 5.6 s, one block 3.5 s. So the default is one block up to 16,384 steps; the
blocked layout is kept for longer inputs, where the skipped half grows with T."""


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
