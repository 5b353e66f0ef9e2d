"""Learning that settles (:func:`cst_bayes.options.option.settling`) on small tasks whose right
answers are known.

**Initiation sets.** The line: ``x`` in [0, 1], actions right (+0.05) and left (-0.05), reward
-1 a step; the task ends at ``x >= 0.6``. One option, a root (its goal is the task's end),
whose true initiation set is ``[0.3, 0.6)``: its policy (set by hand: "right" is worth more
everywhere) walks to the goal in at most 6 steps. Episodes start uniformly in the true set. The
initiation classifier is :func:`cst_bayes.trees.skill.fit_initiation` on demonstration states
(positives in the true set, negatives outside) over the Fourier basis of order 5, and nothing
else learns (both value rates 0). With option epsilon 0.3 and a budget of 7 steps, exploration
makes some executions time out, always from inside the true set: occasional timeouts whose
start states become new negatives. At a constant negative rate about 40 of them erase the set
(after which it is never tried again);
with the summable schedule ``settling(e, TAU, 2)`` all the negatives together weigh less than
``TAU + 1`` episodes at the full rate, and after more than twice as many timeouts the set still
holds at least 90% of the true set (measured: 98%; the tolerance lets the edge states with the
smallest demonstration margins, at 0.3 where failures concentrate, leave) and at most 5% of the
rest (the demonstration fit's own error).

**Option values.** A corridor of ``N`` cells with tabular features, reward ``-1 + u`` a step
(``u`` uniform on [-3, 3], mean 0), one root option walking right; its values on the
pseudo-reward are ``Q*(s, right) = G - (N - 1 - s)`` exactly. One-step Q-learning at a constant
rate fluctuates around them for ever (by about ``sqrt(alpha / (2 - alpha))`` times the noise);
at ``alpha * settling(e, TAU)`` it averages the noise out. Over the last 100 of 400 episodes
(alpha = 0.5, TAU = 10, fixed seed) the root-mean-square error is 1.45 at the constant rate and
0.24 under the schedule; the test asks for above 1.0 and below 0.35.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.options import AgentConfig, Task, episode, make_agent, make_options
from cst_bayes.options.fourier import coefficients, full_basis, rate_scale
from cst_bayes.options.option import settling
from cst_bayes.runtime.precision import float64
from cst_bayes.trees.skill import fit_initiation

ORDER, LO, HI, STEP = 5, 0.3, 0.6, 0.05
RATE, TAU, BUDGET = 0.5, 10.0, 7
EPISODES = 500
GRID = np.linspace(0.0, 0.995, 200)


def line() -> Task:
    def reset(key):
        return jax.random.uniform(key, (), minval=LO, maxval=HI)

    def step(x, a, key):
        x2 = jnp.clip(jnp.where(a == 0, x + STEP, x - STEP), 0.0, 1.0)
        return x2, -1.0, x2 >= HI

    return Task(reset, step, lambda x: full_basis(x[None], ORDER), 2)


def phi(x) -> np.ndarray:
    with jax.enable_x64(True):
        return np.asarray(full_basis(jnp.asarray(np.asarray(x, float))[:, None], ORDER))


def demonstration_fit():
    xs = np.linspace(0.0, 0.995, 400)
    inside = (xs >= LO) & (xs < HI)
    clf = fit_initiation(phi(xs[inside]), phi(xs[~inside]))
    return clf.coef_[0], clf.intercept_[0]


def learn_set(settle: bool):
    """The option's initiation scores on :data:`GRID` after :data:`EPISODES` episodes, and the
    timeouts met."""
    w, b = demonstration_fit()
    policy = np.zeros((1, 2, len(w)))
    policy[0, 0, 0] = 1.0  # "right" worth 1 everywhere (the constant feature), "left" 0
    opts = make_options(jnp.asarray(w[None]), jnp.asarray([b]), [-1], 2,
                        policy_w=jnp.asarray(policy))
    opts = opts._replace(init_rate=jnp.ones(1))
    cfg = AgentConfig(alpha=0.0, option_alpha=0.0, gamma=1.0, epsilon=0.0, option_epsilon=0.3,
                      budget=BUDGET, max_steps=40, negative_rate=RATE, primitives=False)
    agent = make_agent(opts, 2, rate_scale(coefficients(1, ORDER)))
    run = jax.jit(lambda ag, k: episode(line(), cfg, ag, k))
    key = jax.random.PRNGKey(0)
    timeouts = 0
    for e in range(EPISODES):
        key, k = jax.random.split(key)
        if settle:
            agent = agent._replace(options=agent.options._replace(
                init_rate=jnp.full(1, settling(e, TAU, 2))))
        res = run(agent, k)
        agent = res.agent
        timeouts += int(res.timeouts)
    o = agent.options
    return phi(GRID) @ np.asarray(o.init_w[0]) + float(o.init_b[0]), timeouts


def test_the_set_schedule_is_summable():
    total = sum(settling(e, TAU, 2) for e in range(100_000))
    assert 1.0 + TAU / 2 < total < TAU + 1.0
    assert settling(0, TAU) == 1.0 and settling(TAU, TAU) == 0.5


@float64
def test_timeouts_erase_a_set_at_a_constant_rate_and_not_under_the_schedule():
    w, b = demonstration_fit()
    z0 = phi(GRID) @ w + b
    true = (GRID >= LO) & (GRID < HI)
    assert np.mean(z0[true] > 0) == 1.0 and np.mean(z0[~true] > 0) < 0.05  # the fit is right

    z_old, t_old = learn_set(settle=False)
    z_new, t_new = learn_set(settle=True)
    assert t_old > 20 and t_new > 2 * t_old  # occasional timeouts in both
    assert np.mean(z_old[true] > 0) < 0.1  # a constant rate: the set is gone
    assert np.mean(z_new[true] > 0) >= 0.9  # the schedule: the set is kept
    assert np.mean(z_new[~true] > 0) < 0.05  # and does not grow


N, G, NOISE = 6, 100.0, 3.0


def corridor() -> Task:
    def step(s, a, key):
        s2 = jnp.where(a == 0, s + 1, jnp.maximum(s - 1, 0))
        return s2, -1.0 + NOISE * jax.random.uniform(key, (), minval=-1.0, maxval=1.0), s2 == N - 1

    return Task(lambda key: jnp.asarray(0), step, lambda s: jax.nn.one_hot(s, N), 2)


def value_errors(settle: bool, episodes: int = 400, last: int = 100) -> np.ndarray:
    """``|Q(s, right) - Q*(s, right)|`` over the cells ``0..N-2`` in each of the last ``last``
    episodes."""
    domain = np.where(np.arange(N) < N - 1, 20.0, -20.0)
    policy = np.zeros((1, 2, N))
    policy[0, 0] = 1.0
    opts = make_options(jnp.asarray(domain[None]), jnp.zeros(1), [-1], 2,
                        policy_w=jnp.asarray(policy))
    cfg = AgentConfig(alpha=0.0, option_alpha=0.5, gamma=1.0, epsilon=0.0, option_epsilon=0.0,
                      budget=50, max_steps=50, goal_reward=G, primitives=False)
    agent = make_agent(opts, 2, jnp.ones(N), option_scale=jnp.ones(N))
    run = jax.jit(lambda ag, k: episode(corridor(), cfg, ag, k))
    q_star = G - (N - 1 - np.arange(N - 1))
    key = jax.random.PRNGKey(0)
    errs = []
    for e in range(episodes):
        key, k = jax.random.split(key)
        if settle:
            agent = agent._replace(option_scale=jnp.full(N, settling(e, TAU)))
        agent = run(agent, k).agent
        if e >= episodes - last:
            errs.append(np.abs(np.asarray(agent.options.policy_w[0, 0, :N - 1]) - q_star))
    return np.array(errs)


@float64
def test_option_values_fluctuate_at_a_constant_rate_and_settle_under_the_schedule():
    const, settled = value_errors(False), value_errors(True)
    # a constant rate: errors of about sqrt(0.5 / 1.5) times the noise, for ever
    assert np.sqrt(np.mean(const ** 2)) > 1.0
    # the schedule: the noise averaged out
    assert np.sqrt(np.mean(settled ** 2)) < 0.35
