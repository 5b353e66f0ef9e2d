"""Resamplers that keep a subset of particles: one signature, log-space, static shapes.

Every resampler has the signature ``resample(key, log_weights, alive, M) -> keep``:

* ``key``: a JAX PRNG key;
* ``log_weights``: ``(S,)`` unnormalised log weights (entries of dead slots are ignored);
* ``alive``: ``(S,)`` bool, the live slots;
* ``M``: a static int, the largest number of survivors;

and returns ``keep``, an ``(S,)`` bool mask of at most ``M`` live slots. A particle is kept or
dropped, never duplicated, and its weight is never changed: the MAP recursion of
:mod:`cst_bayes.inference.online` needs each survivor's exact value (a Viterbi recursion must
not be reweighted). When ``M`` or fewer particles are alive, all are kept.

Stratified Optimal Resampling (Fearnhead and Clifford 2003; Fearnhead and Liu 2007, Section 3)
finds the threshold ``c`` with ``sum_i min(1, w_i / c) = M``. Particles with ``w_i >= c``
survive surely; each other particle survives with probability ``w_i / c`` (and would carry the
weight ``c`` in a filtering recursion), decided by stratified sampling: one uniform ``u`` and the
points ``u, u + 1, ..., u + L - 1`` laid over the cumulative sums of ``w_i / c``, so that exactly
``L = M - #sure`` of them survive (up to rounding) and no two neighbours in the slot order are
both dropped by chance alone. Among all resamplers that keep ``M`` particles with unbiased
weights it minimises the expected squared error (the "optimal" of its name).

The order of the slots is the stratification order, and the callers pass their particles in
slot order, not sorted by changepoint position: the online detector
(:mod:`cst_bayes.inference.online`) puts the particles of a new changepoint, one per allowed
abstraction, into the first free slots, and the online filter of
:mod:`cst_bayes.inference.posterior` puts a new candidate into the first free slot; slots freed
by resampling or by the motor rule are reused, so after the first resampling neighbouring slots
can hold changepoints far apart in time. The marginal survival probabilities ``min(1, w_i / c)``
(hence the unbiased weights) do not depend on the order; only the joint law of who is dropped
together does: the stratification spreads the survivors evenly over the slot order (one per
unit of cumulative ``w_i / c``), not over the changepoint positions as Fearnhead and Liu's
ordering by position does.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from cst_bayes import plugins
from cst_bayes.errors import PluginError

__all__ = ["Resampler", "load_resampler", "sor_threshold", "stratified_optimal", "systematic"]

Resampler = Callable[[jax.Array, jnp.ndarray, jnp.ndarray, int], jnp.ndarray]


def _normalised(log_weights: jnp.ndarray, alive: jnp.ndarray) -> jnp.ndarray:
    """``w_i / max_j w_j`` for live slots, 0 for dead ones (and for weights that underflow)."""
    lw = jnp.where(alive, log_weights, -jnp.inf)
    top = jnp.max(lw)
    top = jnp.where(jnp.isfinite(top), top, 0.0)
    return jnp.where(alive, jnp.exp(lw - top), 0.0)


def sor_threshold(log_weights: jnp.ndarray, alive: jnp.ndarray, M: int) -> jnp.ndarray:
    """``log c`` of Stratified Optimal Resampling: ``sum_i min(1, w_i / c) = M`` (jittable).

    Solved without sorting, by the fixed-point iteration ``K_j = {i: w_i >= c_j}``,
    ``c_{j+1} = sum_{i not in K_j} w_i / (M - |K_j|)`` from ``c_0 = sum_i w_i / M``. Each
    iterate stays above the solution ``c*`` (for ``i`` not in ``K_j``,
    ``M - |K_j| = sum min(1, w_i / c*) <= sum w_i / c*``) and decreases while ``K_j`` grows,
    so it stops, exactly at ``c*``, after at most ``M`` rounds of O(S) work (a few in
    practice). Weights are normalised by the largest, so only particles below ``e^-745`` of
    the best are lost to underflow (they could never survive anyway). Returns ``-inf`` when at
    most ``M`` particles are alive (keep all).

    Args:
        log_weights: ``(S,)`` log weights.
        alive: ``(S,)`` bool.
        M: number of particles to keep (static).

    >>> import jax.numpy as jnp, numpy as np
    >>> w = np.array([8.0, 1.0, 1.0, 1.0, 1.0])  # c = 4 / (2 - 1): the 8 is sure, the rest 1/4
    >>> round(float(jnp.exp(sor_threshold(jnp.log(w), jnp.ones(5, bool), 2))), 12)
    4.0
    """
    lw = jnp.where(alive, log_weights, -jnp.inf)
    top = jnp.max(lw)
    top = jnp.where(jnp.isfinite(top), top, 0.0)
    w = _normalised(log_weights, alive)
    c = _threshold(w, M)
    log_c = jnp.log(c) + top
    return jnp.where(jnp.sum(alive) <= M, -jnp.inf, log_c)


def _threshold(w: jnp.ndarray, M: int) -> jnp.ndarray:
    """The SOR threshold of normalised weights ``w`` (``max w = 1``) by fixed-point iteration."""

    def cond(carry):
        c, k_prev, k, it = carry
        return (k != k_prev) & (it <= M)

    def body(carry):
        c, _, k, it = carry
        sure = (w >= c) & (w > 0)
        k_new = jnp.sum(sure, dtype=jnp.int32)
        rest = jnp.sum(jnp.where(sure, 0.0, w))
        c_new = rest / jnp.maximum(M - k_new, 1)
        return c_new, k, k_new, it + 1

    c0 = jnp.sum(w) / M
    c, _, _, _ = jax.lax.while_loop(cond, body, (c0, jnp.int32(-1), jnp.int32(0), jnp.int32(0)))
    return c


def stratified_optimal(
    key: jax.Array, log_weights: jnp.ndarray, alive: jnp.ndarray, M: int
) -> jnp.ndarray:
    """Stratified Optimal Resampling (Fearnhead and Clifford 2003): keep at most ``M`` slots.

    Every live particle with ``w_i >= c`` is kept; each other one is kept with probability
    ``w_i / c``, by stratified sampling in slot order (see the module docstring).

    >>> import jax, jax.numpy as jnp, numpy as np
    >>> lw = jnp.log(jnp.array([8.0, 1.0, 1.0, 1.0, 1.0, 0.0]))
    >>> alive = jnp.array([True, True, True, True, True, False])
    >>> keep = stratified_optimal(jax.random.key(0), lw, alive, 2)
    >>> bool(keep[0]), int(keep.sum()), bool(keep[5])
    (True, 2, False)
    """
    w = _normalised(log_weights, alive)
    c = _threshold(w, M)
    sure = (w >= c) & (w > 0)
    prob = jnp.where(sure, 0.0, w / jnp.where(c > 0, c, 1.0))
    prob = jnp.minimum(prob, 1.0)
    u = jax.random.uniform(key, (), dtype=w.dtype)
    upper = jnp.cumsum(prob)
    lower = upper - prob
    # slot i is hit iff an integer j with lower <= u + j < upper exists; prob < 1, so at most one
    hits = jnp.floor(upper - u) - jnp.floor(lower - u)
    chosen = (hits > 0) & (prob > 0)
    return jnp.where(jnp.sum(alive) <= M, alive, sure | chosen)


def systematic(
    key: jax.Array, log_weights: jnp.ndarray, alive: jnp.ndarray, M: int
) -> jnp.ndarray:
    """Systematic resampling as a subset: keep the slots hit by ``M`` evenly spaced points.

    The points ``(u + j) / M``, ``j = 0..M-1``, are laid over the normalised cumulative
    weights; a slot hit by one or more points is kept once (no duplicates), so heavy particles
    use up several points and fewer than ``M`` may survive. Simpler than
    :func:`stratified_optimal` and kept for comparison: it does not guarantee that the heaviest
    particles survive.

    >>> import jax, jax.numpy as jnp
    >>> lw = jnp.log(jnp.array([8.0, 1.0, 1.0, 1.0, 1.0]))
    >>> keep = systematic(jax.random.key(0), lw, jnp.ones(5, bool), 2)
    >>> bool(keep[0]), int(keep.sum()) <= 2
    (True, True)
    """
    lw = jnp.where(alive, log_weights, -jnp.inf)
    top = jnp.max(lw)
    top = jnp.where(jnp.isfinite(top), top, 0.0)
    w = jnp.where(alive, jnp.exp(lw - top), 0.0)
    total = jnp.maximum(jnp.sum(w), jnp.finfo(w.dtype).tiny)
    upper = jnp.cumsum(w) / total * M
    lower = upper - w / total * M
    u = jax.random.uniform(key, (), dtype=w.dtype)
    hits = jnp.floor(upper - u) - jnp.floor(lower - u)
    keep = alive & (hits > 0) & (w > 0)
    return jnp.where(jnp.sum(alive) <= M, alive, keep)


def load_resampler(name: str) -> Resampler:
    """The resampler registered as ``name`` in the ``cst_bayes.resamplers`` entry-point group.

    The built-ins are ``stratified_optimal`` and ``systematic``; a third-party package adds one
    with the signature above under the same group.

    Raises:
        PluginError: an unknown name (the message lists the installed ones).

    >>> load_resampler("systematic") is systematic
    True
    """
    return plugins.load(plugins.RESAMPLERS, name, error=PluginError)
