"""Online filtering of the last changepoint (Fearnhead and Liu 2007), exact or with particles.

The distribution of the last changepoint and its abstraction given the data so far,
``P(C_t = s, q | y[0:t]) ∝ F[s] + E[s, t+1, q] - log|Q| + log(1 - G(t - s))`` (the notation of
:mod:`cst_bayes.inference.posterior.forward_backward`), streamed step by step over fixed buffers
(:func:`filter_init`, :func:`filter_step`, :func:`filter_scan`). Optionally a particle filter
keeps at most ``N`` candidate changepoints, Stratified-Optimal-resampled to ``M`` with the
weight adjustment ``w -> max(w, c)`` that makes the filtering weights (and the evidence
estimate) unbiased.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.posterior.forward_backward import safe_exp
from cst_bayes.inference.pytree import broadcast, select
from cst_bayes.inference.resampling import sor_threshold, stratified_optimal
from cst_bayes.inference.score import log_survival
from cst_bayes.runtime.precision import float64

__all__ = ["ChangepointFilterState", "FilterOutput", "filter_init", "filter_step", "filter_scan"]


class ChangepointFilterState(NamedTuple):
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


@float64
def filter_init(model, m: int, Q: int, capacity: int, key: jax.Array | None = None
                ) -> ChangepointFilterState:
    """Empty buffers of ``capacity`` slots (``T`` for the exact filter, ``N + 1`` for particles)."""
    stats = broadcast(model.init(m), (capacity, Q))
    return ChangepointFilterState(
        stats=stats,
        start=jnp.full(capacity, -1, jnp.int32),
        feasible=jnp.zeros((capacity, Q), bool),
        log_prior=jnp.full(capacity, -jnp.inf),
        log_evidence=jnp.zeros(()),
        t=jnp.zeros((), jnp.int32),
        key=jax.random.key(0) if key is None else key,
    )


def filter_step(
    model, p: float, state: ChangepointFilterState, x: tuple, max_particles: int | None = None,
    resample_to: int | None = None,
) -> tuple[ChangepointFilterState, FilterOutput]:
    """Add step ``t``'s observation to the filter (pure; jit it with ``model``, ``p`` static).

    Args:
        model: the segment model.
        p: ``1/k``.
        state: the :class:`ChangepointFilterState` after steps ``0..t-1``.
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
    fresh = broadcast(model.init(phi_t.shape[-1]), (Q,))
    stats = jax.tree.map(lambda B, f: B.at[slot].set(f), state.stats, fresh)
    start = state.start.at[slot].set(t)
    alive = start >= 0
    feasible = jnp.where((jnp.arange(C) == slot)[:, None], allowed_t[None, :],
                         state.feasible & allowed_t[None, :] & ~forced_t)
    log_prior = state.log_prior.at[slot].set(new_prior)
    update = jax.vmap(jax.vmap(model.update, in_axes=(0, 0, None)), in_axes=(0, None, None))
    stats = select(alive, update(stats, phi_t, r_t), stats)
    n = (t + 1 - start).astype(phi_t.dtype)
    evidence = jax.vmap(jax.vmap(model.log_evidence, in_axes=(0, None)), in_axes=(0, 0))
    ev = evidence(stats, n)
    ok = alive[:, None] & feasible
    lw = jnp.where(ok, log_prior[:, None] + ev - log_q + log_survival(n, p)[:, None], -jnp.inf)
    log_evidence = logsumexp(lw)
    weights = safe_exp(lw, log_evidence)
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
    state = ChangepointFilterState(
        stats=stats, start=start, feasible=feasible & alive[:, None],
        log_prior=jnp.where(alive, log_prior, -jnp.inf), log_evidence=log_evidence, t=t + 1,
        key=key,
    )
    return state, out._replace(num_particles=jnp.sum(alive, dtype=jnp.int32))


@float64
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
