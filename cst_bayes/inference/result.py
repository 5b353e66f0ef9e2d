"""The array-level result of a MAP detector and the backtracking that builds it.

Both detectors (the online particle filter of :mod:`cst_bayes.inference.online` and the exact
Viterbi) record, for every step ``t``, the start and the abstraction of the best segment that
ends at ``t`` (the argmax of Eq. 11 at ``t + 1``): a changepoint table of O(1) memory per step.
The MAP segmentation is read off that table backwards from the last step (Figure 4's
"follow the back-pointers"), inside ``jit``, with static shapes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.errors import SegmentationError

__all__ = ["MapSegmentation", "backtrack", "decode", "unstack"]


class MapSegmentation(NamedTuple):
    """The MAP segmentation of one demonstration, as fixed-size arrays (a pytree).

    Attributes:
        log_map: ``()`` float64, the log MAP value in the convention of
            :mod:`cst_bayes.inference.score` (no extra initial ``1/|Q|``).
        starts: ``(K,)`` int32 segment starts in time order, padded with ``-1`` (``K = T``).
        models: ``(K,)`` int32 abstraction index of each segment, padded with ``-1``.
        num_segments: ``()`` int32, the number of segments.
        num_steps: ``()`` int32, the number of valid steps ``T`` (the end of the last
            segment); ``None`` when the producer did not record it (then pass it to
            :func:`decode`).
    """

    log_map: jnp.ndarray
    starts: jnp.ndarray
    models: jnp.ndarray
    num_segments: jnp.ndarray
    num_steps: jnp.ndarray | None = None


def backtrack(
    best_pos: jnp.ndarray, best_model: jnp.ndarray, num_steps: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Follow a changepoint table back from the last valid step (jittable).

    Args:
        best_pos: ``(T,)`` int; ``best_pos[t]`` is the start of the MAP segment that ends at
            step ``t`` (segment ``[best_pos[t], t + 1)``), i.e. the argmax of Eq. 11 at
            ``t + 1``. The entry at ``num_steps - 1`` must describe the *final* segment (its
            argmax uses the survival ``1 - G(n - 1)`` instead of ``g(n)``): the caller writes it
            in before backtracking.
        best_model: ``(T,)`` int; the abstraction of that segment.
        num_steps: ``()`` int, the valid length ``T_valid <= T`` (entries beyond are ignored).

    Returns:
        ``(starts, models, num_segments)``: ``(T,)`` int32 starts and models in time order,
        padded with ``-1``, and the segment count.

    >>> import jax.numpy as jnp
    >>> # segments [0, 2) q=1 and [2, 5) q=0: the table at t=1 and t=4 is all that is read
    >>> pos = jnp.array([0, 0, 9, 9, 2]); mod = jnp.array([0, 1, 9, 9, 0])
    >>> starts, models, k = backtrack(pos, mod, 5)
    >>> starts.tolist(), models.tolist(), int(k)
    ([0, 2, -1, -1, -1], [1, 0, -1, -1, -1], 2)
    """
    best_pos = jnp.asarray(best_pos, jnp.int32)
    best_model = jnp.asarray(best_model, jnp.int32)
    T = best_pos.shape[0]
    num_steps = jnp.asarray(num_steps, jnp.int32)

    def cond(carry):
        end, k, _, _ = carry
        return (end > 0) & (k < T)

    def body(carry):
        end, k, rev_s, rev_q = carry
        s = best_pos[end - 1]
        q = best_model[end - 1]
        # a start must move strictly back; guard against a corrupt table looping forever
        s = jnp.clip(s, 0, end - 1)
        return s, k + 1, rev_s.at[k].set(s), rev_q.at[k].set(q)

    empty = jnp.full((T,), -1, jnp.int32)
    _, k, rev_s, rev_q = jax.lax.while_loop(
        cond, body, (num_steps, jnp.zeros((), jnp.int32), empty, empty)
    )
    idx = k - 1 - jnp.arange(T, dtype=jnp.int32)
    keep = idx >= 0
    safe = jnp.clip(idx, 0, T - 1)
    starts = jnp.where(keep, rev_s[safe], -1)
    models = jnp.where(keep, rev_q[safe], -1)
    return starts, models, k


def decode(result: MapSegmentation, num_steps: int | None = None) -> list[tuple[int, int, int]]:
    """Host-side list ``[(start, end, q), ...]`` of one (unbatched) result.

    Args:
        result: a single :class:`MapSegmentation` (use :func:`unstack` on a batch).
        num_steps: the valid length ``T``; defaults to ``result.num_steps``.

    >>> import jax.numpy as jnp
    >>> r = MapSegmentation(jnp.zeros(()), jnp.array([0, 2, -1]), jnp.array([1, 0, -1]),
    ...                     jnp.array(2), jnp.array(3))
    >>> decode(r)
    [(0, 2, 1), (2, 3, 0)]
    """
    if num_steps is None:
        if result.num_steps is None:
            raise SegmentationError("decode: the result does not record num_steps; pass "
                                    "num_steps=T")
        num_steps = int(result.num_steps)
    starts = np.asarray(result.starts)
    if starts.ndim != 1:
        raise SegmentationError(f"decode takes one result, got starts of shape "
                                f"{starts.shape}; use unstack() on a batch")
    k = int(result.num_segments)
    starts = [int(s) for s in starts[:k]]
    models = [int(q) for q in np.asarray(result.models)[:k]]
    ends = starts[1:] + [int(num_steps)]
    return list(zip(starts, ends, models, strict=True))


def unstack(batch: MapSegmentation) -> list[MapSegmentation]:
    """Split a result with a leading batch axis (from ``segment_many``) into single results.

    The batch is copied to host memory once and sliced there (NumPy arrays): slicing every
    leaf of every member on the device would cost one dispatch each.
    """
    n = int(np.shape(batch.log_map)[0])
    host = jax.device_get(batch)
    return [jax.tree_util.tree_map(lambda x, i=i: x[i], host) for i in range(n)]
