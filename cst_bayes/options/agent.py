"""A learning agent over options and primitive actions (SMDP Q-learning, intra-option updates).

One episode is a :func:`jax.lax.while_loop` of primitive steps, pure in its inputs, so that
:func:`jax.vmap` runs many independent agents (runs) at once. At every decision point the agent
chooses, epsilon-greedily over linear values ``q_w @ phi(s)``, among the ``A`` primitive actions
(always available) and the options whose initiation set holds ``s`` (and whose goal does not
already hold); greedy ties go to the last choice, so an option that can start is tried before a
primitive action of equal value (with zero-initialised values, the first decision at a state
starts a skill rather than pushing the ball away from it). Then:

* **Top level: SMDP Q-learning** (Bradtke & Duff 1995; Sutton, Precup & Singh 1999). When the
  choice ``c`` made at ``s`` ends after ``k`` steps at ``s'`` with discounted reward
  ``R = sum_i gamma^i r_i``, ``q_w[c] += alpha (R + gamma^k max_{c' available at s'} q(s', c')
  - q(s, c)) phi(s)`` (the bootstrap is 0 when the task ended); a primitive action is the case
  ``k = 1``.
* **Option policies: intra-option Q-learning** (Sutton, Precup & Singh 1998). Every primitive
  transition ``(s, a, r, s')``, whoever chose ``a``, updates the action value ``Q_o(s, a)`` of
  every option ``o`` whose initiation set holds ``s`` (and of the executing option), on the
  option's pseudo-reward ``r + goal_reward [s' in goal(o)]``, bootstrapping ``gamma max_a'
  Q_o(s', a')`` unless ``s'`` is in the option's goal or the task ended. Intra-option updates of
  the *top-level* values of options (for every state an option passes through) are not made: the
  options here are learned while used, so their policies change under the top level, and the
  top level learns from the options' actual executions only.
* **Termination and negatives**: an option stops in its goal, at the task's end, or after
  ``budget`` steps; a timed-out option's start state becomes a new negative example of its
  initiation set (:func:`~cst_bayes.options.option.add_negative`), as in skill chaining.

Each gradient step uses ``alpha * rate_scale`` per feature (``1 / ||c||`` for the Fourier basis,
:func:`~cst_bayes.options.fourier.rate_scale`; ones for a tabular basis).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from cst_bayes.options.option import OptionSet, add_negative, can_initiate, in_goal

__all__ = ["Task", "AgentConfig", "Agent", "EpisodeResult", "make_agent", "episode",
           "egreedy", "available"]


class Task(NamedTuple):
    """An environment as pure functions (static; closed over by the jitted episode).

    Attributes:
        reset: ``key -> env_state``.
        step: ``(env_state, action, key) -> (env_state, reward, done)``.
        features: ``env_state -> phi`` ``(F,)``.
        num_actions: ``A``.
    """

    reset: Callable[[Any], Any]
    step: Callable[[Any, Any, Any], tuple[Any, Any, Any]]
    features: Callable[[Any], jax.Array]
    num_actions: int


class AgentConfig(NamedTuple):
    """Learning settings (hashable: static under jit).

    Attributes:
        alpha: top-level learning rate.
        option_alpha: option-policy learning rate.
        gamma: discount.
        epsilon: top-level exploration rate.
        option_epsilon: option-policy exploration rate.
        budget: steps after which an executing option fails.
        max_steps: the episode's step cap.
        goal_reward: an option's pseudo-reward on reaching its goal.
        negative_rate: step size of an initiation-set update on a new negative.
    """

    alpha: float = 0.001
    option_alpha: float = 0.001
    gamma: float = 1.0
    epsilon: float = 0.01
    option_epsilon: float = 0.01
    budget: int = 250
    max_steps: int = 2000
    goal_reward: float = 10_000.0
    negative_rate: float = 0.1


class Agent(NamedTuple):
    """A learner's parameters.

    Attributes:
        q_w: ``(A + n_opt, F)`` top-level values (primitive actions first, then the options).
        options: the :class:`~cst_bayes.options.option.OptionSet` (``n_opt`` may be 0).
        scale: ``(F,)`` per-feature learning-rate factors.
    """

    q_w: jax.Array
    options: OptionSet
    scale: jax.Array


class EpisodeResult(NamedTuple):
    """One episode's outcome: the updated agent, the return, the steps taken, whether the task
    ended (not the step cap), and the options executed."""

    agent: Agent
    ret: jax.Array
    steps: jax.Array
    done: jax.Array
    option_calls: jax.Array


def make_agent(options: OptionSet, num_actions: int, scale, q_w=None) -> Agent:
    """An agent with zero top-level values (unless ``q_w`` is given)."""
    n_opt, F = options.init_w.shape
    if q_w is None:
        q_w = jnp.zeros((num_actions + n_opt, F), options.init_w.dtype)
    return Agent(jnp.asarray(q_w), options, jnp.asarray(scale, options.init_w.dtype))


def egreedy(values, mask, epsilon, key, last: bool = False):
    """Epsilon-greedy over the entries where ``mask`` holds (the first maximum when greedy, the
    last with ``last``)."""
    k1, k2 = jax.random.split(key)
    v = jnp.where(mask, values, -jnp.inf)
    greedy = v.shape[0] - 1 - jnp.argmax(v[::-1]) if last else jnp.argmax(v)
    rand = jax.random.categorical(k2, jnp.where(mask, 0.0, -jnp.inf))
    return jnp.where(jax.random.uniform(k1) < epsilon, rand, greedy)


def available(opts: OptionSet, phi, num_actions: int):
    """``(A + n_opt,)`` bool: primitive actions, and options that can start at ``phi`` and are not
    already at their goal."""
    ok = can_initiate(opts, phi) & ~in_goal(opts, phi, jnp.asarray(False))
    return jnp.concatenate([jnp.ones(num_actions, bool), ok])


def episode(task: Task, cfg: AgentConfig, agent: Agent, key) -> EpisodeResult:
    """One learning episode (pure; vmap it over agents and keys)."""
    A = task.num_actions
    n_opt = agent.options.init_w.shape[0]
    key, k0 = jax.random.split(key)
    env = task.reset(k0)
    phi_init = task.features(env)
    dt = phi_init.dtype

    def cond(c):
        return ~c["done"] & (c["t"] < cfg.max_steps)

    def body(c):
        ag: Agent = c["agent"]
        opts = ag.options
        key, kc, ka, ks = jax.random.split(c["key"], 4)
        phi = task.features(c["env"])
        need = c["choice"] < 0
        new_choice = egreedy(ag.q_w @ phi, available(opts, phi, A), cfg.epsilon, kc, last=True)
        choice = jnp.where(need, new_choice, c["choice"])
        phi0 = jnp.where(need, phi, c["phi0"])
        R = jnp.where(need, 0.0, c["R"])
        k = jnp.where(need, 0, c["k"])
        disc = jnp.where(need, 1.0, c["disc"])
        is_opt = choice >= A
        o = jnp.clip(choice - A, 0, max(n_opt - 1, 0))
        if n_opt > 0:
            a_opt = egreedy(opts.policy_w[o] @ phi, jnp.ones(A, bool), cfg.option_epsilon, ka)
            a = jnp.where(is_opt, a_opt, choice)
        else:
            a = choice
        env2, r, done2 = task.step(c["env"], a, ks)
        r = jnp.asarray(r, dt)
        phi2 = task.features(env2)
        R = R + disc * r
        disc = disc * cfg.gamma
        k = k + 1
        if n_opt > 0:
            # intra-option Q-learning of every option whose initiation set holds s
            goal2 = in_goal(opts, phi2, done2)
            r_o = r + jnp.where(goal2, cfg.goal_reward, 0.0)
            nxt = jnp.max(opts.policy_w @ phi2, axis=1)
            target = r_o + jnp.where(goal2 | done2, 0.0, cfg.gamma * nxt)
            pred = opts.policy_w[:, a, :] @ phi
            mask = can_initiate(opts, phi) | (is_opt & (jnp.arange(n_opt) == o))
            delta = jnp.where(mask, target - pred, 0.0)
            pw = opts.policy_w.at[:, a, :].add(
                cfg.option_alpha * delta[:, None] * (ag.scale * phi)[None, :])
            opts = opts._replace(policy_w=pw)
            opt_goal = goal2[o]
        else:
            opt_goal = jnp.asarray(False)
        t = c["t"] + 1
        timeout = is_opt & (k >= cfg.budget) & ~opt_goal & ~done2
        term = ~is_opt | opt_goal | done2 | timeout | (t >= cfg.max_steps)
        if n_opt > 0:
            opts = add_negative(opts, o, phi0, cfg.negative_rate, timeout)
        boot = jnp.max(jnp.where(available(opts, phi2, A), ag.q_w @ phi2, -jnp.inf))
        target = R + disc * jnp.where(done2, 0.0, boot)
        d = target - ag.q_w[choice] @ phi0
        q_w = jnp.where(term, ag.q_w.at[choice].add(cfg.alpha * d * ag.scale * phi0), ag.q_w)
        return {"env": env2, "done": done2, "t": t, "agent": Agent(q_w, opts, ag.scale),
                "choice": jnp.where(term, -1, choice), "phi0": phi0, "R": R, "k": k,
                "disc": disc, "key": key, "ret": c["ret"] + r,
                "calls": c["calls"] + (need & is_opt)}

    init = {"env": env, "done": jnp.asarray(False), "t": jnp.asarray(0), "agent": agent,
            "choice": jnp.asarray(-1), "phi0": jnp.zeros_like(phi_init),
            "R": jnp.asarray(0.0, dt), "k": jnp.asarray(0), "disc": jnp.asarray(1.0, dt),
            "key": key, "ret": jnp.asarray(0.0, dt), "calls": jnp.asarray(0)}
    out = jax.lax.while_loop(cond, body, init)
    return EpisodeResult(out["agent"], out["ret"], out["t"], out["done"], out["calls"])
