"""Experience replay of demonstrated transitions into option policies (Lin 1991; Section 5.2).

Section 5.2 initialises the CST skill policies "using 10 episodes of experience replay of the
demonstrated trajectories, rather than using the sufficient statistics to perform a batch
least-squares value function fit". One replay episode here is one pass of Q-learning updates,
in the order given, over every demonstrated transition of every option; callers pass each
segment's transitions in *reverse* time order (Lin's backward replay, so that the goal's reward
reaches the segment's start in one pass).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from cst_bayes.options.option import OptionSet

__all__ = ["Transitions", "replay"]


class Transitions(NamedTuple):
    """``N`` demonstrated transitions, each belonging to one option.

    Attributes:
        option: ``(N,)`` int, the option whose segment holds the transition.
        phi: ``(N, F)`` features of ``s``.
        action: ``(N,)`` int.
        reward: ``(N,)`` the task reward.
        phi2: ``(N, F)`` features of ``s'``.
        goal: ``(N,)`` bool, ``s'`` is in the option's goal (the segment's last transition).
        done: ``(N,)`` bool, the task ended.
    """

    option: jax.Array
    phi: jax.Array
    action: jax.Array
    reward: jax.Array
    phi2: jax.Array
    goal: jax.Array
    done: jax.Array


def replay(opts: OptionSet, tr: Transitions, scale, alpha: float, gamma: float,
           goal_reward: float, passes: int = 10) -> OptionSet:
    """``passes`` sweeps of Q-learning over ``tr`` into the options' policies."""

    def one(w, x):
        o, phi, a, r, phi2, goal, done = x
        r_o = r + jnp.where(goal, goal_reward, 0.0)
        target = r_o + jnp.where(goal | done, 0.0, gamma * jnp.max(w[o] @ phi2))
        delta = target - w[o, a] @ phi
        return w.at[o, a].add(alpha * delta * scale * phi), None

    def sweep(w, _):
        return jax.lax.scan(one, w, tuple(tr))[0], None

    w, _ = jax.lax.scan(sweep, opts.policy_w, None, length=passes)
    return opts._replace(policy_w=w)
