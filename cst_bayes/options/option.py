"""Options built from skills: initiation set, policy and termination (Sections 2.3, 5.2).

An option set is a pytree of ``n_opt`` options over one feature map ``phi`` (``F`` features):

* **initiation set** of option ``o``: ``sigmoid(init_w[o] . phi + init_b[o]) > 1/2``, a logistic
  classifier (the tree skill's, trained on the demonstration data; :func:`add_negative` is the
  only update afterwards, Section 5.2: "only updated incrementally when new negative training
  examples were received"), its step scaled by ``init_rate[o]`` when given (a schedule that
  lets the set settle, :func:`settling`);
* **policy**: linear action values ``policy_w[o] @ phi`` (``(A, F)``), greedy (epsilon-greedy
  while learning), learned online by (intra-option) Q-learning on the option's pseudo-reward;
  ``phi`` is the initiation set's features, or, when the option set has boxes
  (``box_lo``/``box_hi``, ``(n_opt, d)``) and the task a policy basis, that basis over the state
  rescaled to the option's own box (:func:`local_state`): a skill's policy then spends its
  resolution on the region its segment covers (Section 2.1's per-skill abstraction);
* **termination**: the option's goal is reached (the initiation set of its ``parent``, the next
  skill toward the task's goal, or the task goal itself for a root, ``parent = -1``), the task
  ends, or the option has run ``budget`` steps (a failure).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["OptionSet", "make_options", "initiation_probability", "can_initiate", "in_goal",
           "add_negative", "local_state", "to_box", "settling"]


class OptionSet(NamedTuple):
    """``n_opt`` options over ``F`` features and ``A`` primitive actions.

    Attributes:
        init_w: ``(n_opt, F)`` initiation classifier weights.
        init_b: ``(n_opt,)`` its intercepts.
        parent: ``(n_opt,)`` int: the option whose initiation set is this one's goal, -1 for a root
            (whose goal is the task's goal).
        policy_w: ``(n_opt, A, F)`` the policies' action-value weights.
        gestating: ``(n_opt,)`` bool: an option in its gestation period (skill chaining,
            Konidaris & Barto 2009b) cannot be chosen yet, but its policy learns, intra-option,
            from every transition (its initiation set is not known yet). False for given skills.
        box_lo: ``(n_opt, d)`` the lower corner of each policy's state box, or None (the
            policies read the initiation features).
        box_hi: ``(n_opt, d)`` its upper corner (``> box_lo``), or None.
        init_rate: ``(n_opt,)`` a factor on :func:`add_negative`'s step, or None (1).
    """

    init_w: jax.Array
    init_b: jax.Array
    parent: jax.Array
    policy_w: jax.Array
    gestating: jax.Array
    box_lo: jax.Array | None = None
    box_hi: jax.Array | None = None
    init_rate: jax.Array | None = None


def make_options(init_w, init_b, parent, num_actions: int, policy_w=None,
                 gestating=None, box=None, policy_dim: int | None = None) -> OptionSet:
    """An :class:`OptionSet` (policies zero, none gestating, unless given); checks the shapes.

    ``box = (lo, hi)`` (each ``(n_opt, d)``) gives the policies their own state boxes, and
    ``policy_dim`` the size of their basis (default: the initiation features' ``F``).

    Raises:
        ValueError: inconsistent shapes, a box with ``hi <= lo``, or a parent index out of range
            or equal to the option.
    """
    init_w = jnp.asarray(init_w)
    n_opt, F_init = init_w.shape
    F = F_init if policy_dim is None else int(policy_dim)
    init_b = jnp.asarray(init_b, init_w.dtype).reshape(n_opt)
    parent_np = np.asarray(parent, dtype=np.int32).reshape(n_opt)
    if np.any((parent_np < -1) | (parent_np >= n_opt)) or np.any(parent_np == np.arange(n_opt)):
        raise ValueError(f"parent must be -1 or another option's index, got {parent_np}")
    if policy_w is None:
        policy_w = jnp.zeros((n_opt, num_actions, F), init_w.dtype)
    policy_w = jnp.asarray(policy_w, init_w.dtype)
    if policy_w.shape != (n_opt, num_actions, F):
        raise ValueError(f"policy_w must have shape {(n_opt, num_actions, F)}, got "
                         f"{policy_w.shape}")
    gest = np.zeros(n_opt, bool) if gestating is None else np.asarray(gestating, bool)
    if gest.shape != (n_opt,):
        raise ValueError(f"gestating must have shape {(n_opt,)}, got {gest.shape}")
    lo = hi = None
    if box is not None:
        lo, hi = (np.asarray(b, float) for b in box)
        if lo.ndim != 2 or lo.shape[0] != n_opt or hi.shape != lo.shape:
            raise ValueError(f"box must be two (n_opt={n_opt}, d) arrays, got {lo.shape} and "
                             f"{hi.shape}")
        if np.any(hi <= lo):
            raise ValueError("box: every upper corner must exceed its lower corner")
        lo, hi = jnp.asarray(lo, init_w.dtype), jnp.asarray(hi, init_w.dtype)
    return OptionSet(init_w, init_b, jnp.asarray(parent_np), policy_w, jnp.asarray(gest), lo, hi)


def to_box(x, lo, hi) -> jax.Array:
    """The state ``x`` rescaled so that the box ``[lo, hi]`` becomes [0, 1] (broadcasting),
    clipped to [0, 1]."""
    return jnp.clip((x - lo) / (hi - lo), 0.0, 1.0)


def local_state(opts: OptionSet, x) -> jax.Array:
    """``(n_opt, d)``: the state ``x`` ``(d,)`` rescaled to each option's box (:func:`to_box`)."""
    return to_box(x[None, :], opts.box_lo, opts.box_hi)


def initiation_probability(opts: OptionSet, phi) -> jax.Array:
    """``(n_opt,)`` P(in the initiation set) at features ``phi``."""
    return jax.nn.sigmoid(opts.init_w @ phi + opts.init_b)


def can_initiate(opts: OptionSet, phi) -> jax.Array:
    """``(n_opt,)`` bool: the classifiers accept ``phi``."""
    return opts.init_w @ phi + opts.init_b > 0.0


def in_goal(opts: OptionSet, phi, task_done) -> jax.Array:
    """``(n_opt,)`` bool: each option's goal holds at ``phi`` (the parent's initiation set, or the
    task's end for a root)."""
    inside = can_initiate(opts, phi)
    parent_in = inside[jnp.maximum(opts.parent, 0)]
    return jnp.where(opts.parent < 0, task_done, parent_in)


def add_negative(opts: OptionSet, o, phi, rate, enabled=True) -> OptionSet:
    """One logistic-regression gradient step on the *negative* example ``phi`` for option ``o``.

    The log-loss gradient of a label-0 example is ``sigmoid(z) phi`` (and ``sigmoid(z)`` for the
    intercept); the step is normalised by ``|phi|^2 + 1`` so that ``z`` at ``phi`` falls by
    exactly ``rate sigmoid(z)`` whatever the basis size (an unnormalised step on 256 Fourier
    features moves ``z`` by ~65 ``rate``: one failure would erase the set around it). It can only
    lower ``z`` at ``phi``: the update shrinks the initiation set there and never adds a
    positive. ``enabled`` (a traced bool) turns it off. ``opts.init_rate[o]`` (when given)
    scales ``rate``.

    At a constant rate the negatives add up without end: each step lowers the score over the
    whole width of the basis's kernel ``phi(x) . phi(x')``, so failures scattered over a set
    lower it everywhere, demonstrated states included, until nothing is left.
    :func:`settling` gives the steps a summable schedule: the total of all later steps is
    bounded, so the set learns from its early failures and then settles.
    """
    z = opts.init_w[o] @ phi + opts.init_b[o]
    if opts.init_rate is not None:
        rate = rate * opts.init_rate[o]
    g = jnp.where(enabled, rate * jax.nn.sigmoid(z) / (phi @ phi + 1.0), 0.0)
    return opts._replace(init_w=opts.init_w.at[o].add(-g * phi),
                         init_b=opts.init_b.at[o].add(-g))


def settling(e: float, tau: float, power: int = 1) -> float:
    """The rate factor ``(tau / (tau + e)) ** power`` of episode ``e`` (from 0).

    ``power = 1`` is a Robbins-Monro schedule (the factors sum to infinity, their squares do
    not): values learned at ``alpha * settling(e, tau)`` keep learning but average out the
    noise of their targets, where a constant rate leaves them fluctuating by an amount that
    grows with the rate. ``power = 2`` is summable: ``sum_e (tau / (tau + e))^2 < tau + 1``,
    so every later step together weighs less than ``tau + 1`` episodes at the full rate (the
    initiation sets' schedule: they learn from the first failures, then settle).
    """
    return (tau / (tau + e)) ** power
