"""The log marginal likelihood of a demonstration as a function of traced hyperparameters.

The exact forward pass (:func:`cst_bayes.inference.posterior.forward`) sums the joint probability
over every segmentation, but it takes the segment model and ``p = 1/k`` as static arguments of
``jit``: one compile per setting. Fitting hyperparameters evaluates many settings, so this
module runs the same sum-product recursion with the hyperparameters as arrays:

    F[t + 1] = logsumexp_{s <= t, q} F[s] + E[s, t+1, q] - log|Q| + log g(t+1-s) + bias[t+1]
    log p(y[0:t+1]) = logsumexp_{s <= t, q} F[s] + E[s, t+1, q] - log|Q| + log(1 - G(t-s))

(the conventions of :mod:`cst_bayes.inference.score`). The model is rebuilt inside the traced
function by :meth:`~cst_bayes.SegmentModel.with_values`, so its options may be tracers; ``log p``
and ``log(1 - p)`` travel in the scan's carry for the same reason. The evidence of the data up
to step ``t`` depends only on steps ``0..t``, so trailing padding (a common bucketed length) does
not change ``log p(y[0:last+1])``.

Derivatives are taken in forward mode (:func:`jax.jvp`, :func:`jax.jacfwd`): reverse mode
through the ``T``-step scan would store the carry of every step, and that carry holds the
statistics of every candidate start, ``O(T^2 |Q| m^2)`` numbers in all.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from cst_bayes.inference.data import SegmentationData
from cst_bayes.inference.evidence import scan_evidence
from cst_bayes.inference.score import next_changepoint_bias
from cst_bayes.runtime.precision import float64

__all__ = ["log_marginal_likelihood", "log_marginal_from_log_values"]


def _logsumexp(x, axis=None):
    """``logsumexp`` whose derivative is 0, not NaN, where every term is ``-inf``.

    The derivative of ``log(sum(exp(x)))`` is ``0 / 0`` when the sum is empty; a ``-inf`` term
    with a NaN tangent would then spoil every sum it enters (``exp(-inf) * nan``). Selecting
    the value with :func:`jnp.where` also selects the tangent, which is 0 on the ``-inf`` side.
    """
    out = logsumexp(x, axis=axis)
    return jnp.where(jnp.isfinite(out), out, -jnp.inf)


def _sum_product(carry, t, ev_t):
    """One step of the forward sum-product recursion; ``log p`` rides in the carry."""
    F, log_p, log_1mp, bias_next = carry
    T, Q = ev_t.shape
    starts = jnp.arange(T)
    active = starts <= t
    n = t + 1 - starts
    # (n - 1) log(1 - p), written so that p = 1 (every segment one step long) gives 0 at n = 1
    decay = jnp.where(n == 1, 0.0, (n - 1) * log_1mp)
    log_gap = jnp.where(active, decay + log_p, -jnp.inf)
    log_surv = jnp.where(active, decay, -jnp.inf)
    per_start = _logsumexp(F[:T, None] + ev_t - jnp.log(Q), axis=1)
    F = F.at[t + 1].set(_logsumexp(per_start + log_gap) + bias_next[t])
    return (F, log_p, log_1mp, bias_next), _logsumexp(per_start + log_surv)


def log_marginal_likelihood(model, data: SegmentationData, log_p, last) -> jnp.ndarray:
    """``log p(y[0:last+1])`` under ``model`` and geometric lengths with ``log p`` (traceable).

    Args:
        model: a :class:`~cst_bayes.SegmentModel`; its options may be tracers.
        data: the arrays (steps after ``last`` may be padding).
        log_p: ``log(1/k)``, an array or a float (``<= 0``).
        last: index of the last real step.

    Returns:
        ``()`` the log evidence summed over every segmentation, in the convention of the exact
        posterior's ``log_evidence``.
    """
    T = data.phi.shape[0]
    log_p = jnp.asarray(log_p, data.phi.dtype)
    log_1mp = jnp.log1p(-jnp.exp(log_p))
    F0 = jnp.full(T + 1, -jnp.inf).at[0].set(0.0)
    init = (F0, log_p, log_1mp, next_changepoint_bias(data.log_bias))
    _, prefix = scan_evidence(model, data, _sum_product, init)
    return prefix[last]


@float64
@partial(jax.jit, static_argnames=("model", "names"))
def log_marginal_from_log_values(model, names: tuple[str, ...], log_values: jnp.ndarray,
                                 data: SegmentationData, log_p, last) -> jnp.ndarray:
    """The log evidence at hyperparameters given by their natural logs.

    Args:
        model: the segment model built from the config (static).
        names: the fitted options, in the order of ``log_values`` (static);
            ``"expected_length"`` is ``k`` and replaces ``log_p``, the others go to
            :meth:`~cst_bayes.SegmentModel.with_values`.
        log_values: ``(len(names),)`` natural logs of the values.
        data: the demonstration's arrays.
        log_p: ``log(1/k)`` used when ``expected_length`` is not among ``names``.
        last: index of the last real step.
    """
    values: dict[str, Any] = {n: jnp.exp(log_values[i]) for i, n in enumerate(names)}
    if "expected_length" in values:
        log_p = -jnp.log(values.pop("expected_length"))
    fitted = model.with_values(values) if values else model
    return log_marginal_likelihood(fitted, data, log_p, last)


def values_of(names: tuple[str, ...], log_values) -> Mapping[str, float]:
    """``{name: exp(log_value)}`` as Python floats."""
    return {n: float(jnp.exp(log_values[i])) for i, n in enumerate(names)}
