"""The option machinery on a 1-D corridor whose optimal values are known exactly.

Corridor: cells ``0..N-1``, start at 0, actions right (0) and left (1, a wall at 0), reward -1
a step, the task ends on entering cell ``N-1``. With gamma = 1, ``V*(s) = -(N-1-s)``. Two
options with tabular (one-hot) features: ``far`` (a root) can start in ``[H, N-1)`` and its goal
is the task's end; ``near`` can start in ``[0, H)`` and its goal is ``far``'s initiation set.
Then ``Q*(s, right) = -1 + V*(s+1)``, ``Q*(s, left) = -1 + V*(max(s-1, 0))``, ``Q*(s, near) =
V*(s)`` (near walks to H, then the best continuation), ``Q*(s, far) = V*(s)``; the options'
own values on their pseudo-reward (+G at their goal) are ``Q_o*(s, right) = G - d_o(s)`` and
``Q_o*(s, left) = G - d_o(s) - 2`` (or ``G - d_o(0) - 1`` at the wall), with ``d_o`` the steps
to the goal (where "left" stays in the option's domain: outside it an option's values are never
updated, so a step out of it bootstraps from the initial 0). Deterministic Q-learning with a
constant rate on a tabular basis converges to these fixed points exactly; the
tolerance 1e-6 allows only the geometric tail of the updates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cst_bayes.options import (
    AgentConfig,
    Task,
    Transitions,
    add_negative,
    can_initiate,
    episode,
    in_goal,
    make_agent,
    make_options,
    replay,
)
from cst_bayes.options.fourier import coefficients, features, rate_scale
from cst_bayes.runtime.precision import float64

N, H, G = 8, 4, 100.0


def corridor() -> Task:
    def reset(key):
        return jnp.asarray(0)

    def step(s, a, key):
        s2 = jnp.where(a == 0, s + 1, jnp.maximum(s - 1, 0))
        return s2, -1.0, s2 == N - 1

    def feats(s):
        return jax.nn.one_hot(s, N, dtype=jnp.float64)

    return Task(reset, step, feats, 2)


def options_for_corridor():
    cells = np.arange(N)
    w_far = np.where((cells >= H) & (cells < N - 1), 20.0, -20.0)
    w_near = np.where(cells < H, 20.0, -20.0)
    return make_options(jnp.array([w_far, w_near]), jnp.zeros(2), [-1, 0], num_actions=2)


def v_star(s):
    return -(N - 1 - s)


@float64
def test_smdp_and_intra_option_values_converge_to_the_exact_optimum():
    task = corridor()
    # the options execute greedily (the top level's values are those of the options' greedy
    # policies); their policies still learn from everything, intra-option, off-policy
    cfg = AgentConfig(alpha=0.5, option_alpha=0.5, gamma=1.0, epsilon=0.5,
                      option_epsilon=0.0, budget=50, max_steps=500, goal_reward=G)
    agent = make_agent(options_for_corridor(), 2, jnp.ones(N))
    run = jax.jit(lambda ag, k: episode(task, cfg, ag, k))
    key = jax.random.PRNGKey(0)
    for _ in range(800):
        key, k = jax.random.split(key)
        res = run(agent, k)
        agent = res.agent
    assert bool(res.done)
    q = np.asarray(agent.q_w)  # (4, N): right, left, far, near
    for s in range(N - 1):
        assert q[0, s] == pytest.approx(-1 + v_star(s + 1), abs=1e-6)
        assert q[1, s] == pytest.approx(-1 + v_star(max(s - 1, 0)), abs=1e-6)
        if s >= H:
            assert q[2, s] == pytest.approx(v_star(s), abs=1e-6)
        else:
            assert q[3, s] == pytest.approx(v_star(s), abs=1e-6)
    pw = np.asarray(agent.options.policy_w)  # (2 options, 2 actions, N)
    for o, (lo, hi, goal) in enumerate([(H, N - 1, N - 1), (0, H, H)]):
        for s in range(lo, hi):
            d = goal - s
            assert pw[o, 0, s] == pytest.approx(G - d, abs=1e-6)
            left = G - d - 1 if s == 0 else G - d - 2
            if s == lo and lo > 0:
                continue  # "left" leaves the option's domain, where its values are not learned
            assert pw[o, 1, s] == pytest.approx(left, abs=1e-6)
    # no option ever timed out, so the initiation sets are unchanged
    np.testing.assert_array_equal(agent.options.init_w, options_for_corridor().init_w)


@float64
def test_a_flat_agent_learns_the_same_primitive_values():
    task = corridor()
    cfg = AgentConfig(alpha=0.5, gamma=1.0, epsilon=0.5, max_steps=500)
    empty = make_options(jnp.zeros((0, N)), jnp.zeros(0), np.zeros(0, int), num_actions=2)
    agent = make_agent(empty, 2, jnp.ones(N))
    run = jax.jit(lambda ag, k: episode(task, cfg, ag, k))
    for i in range(300):
        agent = run(agent, jax.random.PRNGKey(i)).agent
    q = np.asarray(agent.q_w)
    np.testing.assert_allclose(q[0, :N - 1], [-1 + v_star(s + 1) for s in range(N - 1)],
                               atol=1e-6)


@float64
def test_termination_at_the_next_skills_initiation_set():
    opts = options_for_corridor()
    eye = np.eye(N)
    for s in range(N):
        goal = np.asarray(in_goal(opts, jnp.asarray(eye[s]), jnp.asarray(s == N - 1)))
        assert goal[1] == (H <= s < N - 1)   # near ends where far can start
        assert goal[0] == (s == N - 1)       # far (a root) ends with the task
    # an executed option stops exactly there: near from 0, greedy right, no learning needed
    task = corridor()
    cfg = AgentConfig(alpha=0.0, option_alpha=0.0, epsilon=0.0, option_epsilon=0.0,
                      budget=50, max_steps=H)
    q_w = np.zeros((4, N))
    q_w[3] = 1.0  # the top level prefers near at every state
    agent = make_agent(opts, 2, jnp.ones(N), q_w=q_w)
    res = episode(task, cfg, agent, jax.random.PRNGKey(0))
    assert int(res.steps) == H and int(res.option_calls) == 1


@float64
def test_a_timed_out_option_adds_a_negative_and_only_shrinks_the_initiation_set():
    task = corridor()
    opts = options_for_corridor()
    # near's policy prefers left: it can never reach H and times out after `budget` steps
    pw = np.zeros((2, 2, N))
    pw[1, 1] = 1.0
    opts = opts._replace(policy_w=jnp.asarray(pw))
    q_w = np.zeros((4, N))
    q_w[3] = 1.0
    cfg = AgentConfig(alpha=0.0, option_alpha=0.0, epsilon=0.0, option_epsilon=0.0,
                      budget=5, max_steps=5, negative_rate=1.0)
    agent = make_agent(opts, 2, jnp.ones(N), q_w=q_w)
    res = episode(task, cfg, agent, jax.random.PRNGKey(0))
    before = np.asarray(opts.init_w @ np.eye(N).T + opts.init_b[:, None])
    after = np.asarray(res.agent.options.init_w @ np.eye(N).T
                       + res.agent.options.init_b[:, None])
    assert after[1, 0] < before[1, 0]              # the start state's score fell
    assert np.all(after <= before + 1e-12)         # nothing anywhere rose
    # direct: many negatives at one state never make any state more likely
    o2 = opts._replace(init_b=opts.init_b + 30.0)  # start inside, where steps are large
    rng = np.random.default_rng(0)
    for _ in range(50):
        phi = jnp.asarray(rng.uniform(-1, 1, N))
        z0 = o2.init_w @ phi + o2.init_b
        o2 = add_negative(o2, 1, phi, 0.5)
        z1 = float((o2.init_w @ phi + o2.init_b)[1])
        assert z1 <= float(z0[1])
        if float(z0[1]) > -30:  # sigmoid(z) not yet 0 in float64: a strict decrease
            assert z1 < float(z0[1])
    assert bool(can_initiate(opts, jnp.asarray(np.eye(N)[0]))[1])


@float64
def test_replay_reaches_the_demonstrated_segments_values():
    # near's demonstrated segment: 0 -> H by "right"; replayed backwards 10 times at rate 1
    opts = options_for_corridor()
    eye = np.eye(N)
    s = np.arange(H)[::-1]
    tr = Transitions(option=jnp.ones(H, int), phi=jnp.asarray(eye[s]), action=jnp.zeros(H, int),
                     reward=-jnp.ones(H), phi2=jnp.asarray(eye[s + 1]),
                     goal=jnp.asarray(s + 1 == H), done=jnp.zeros(H, bool))
    out = replay(opts, tr, jnp.ones(N), alpha=1.0, gamma=1.0, goal_reward=G, passes=10)
    np.testing.assert_allclose(np.asarray(out.policy_w)[1, 0, :H], G - (H - np.arange(H)),
                               atol=1e-12)


def test_fourier_basis_against_its_formula():
    C = coefficients(3, 2)
    assert C.shape == (27, 3)
    x = np.array([0.1, 0.7, 0.3])
    with jax.enable_x64(True):
        got = np.asarray(features(jnp.asarray(x), C))
    np.testing.assert_allclose(got, [np.cos(np.pi * np.dot(c, x)) for c in C], atol=1e-12)
    sc = rate_scale(C)
    assert sc[0] == 1.0 and sc[-1] == pytest.approx(1 / np.sqrt(12))


def test_bad_parents_are_rejected():
    with pytest.raises(ValueError, match="parent"):
        make_options(jnp.zeros((2, 3)), jnp.zeros(2), [1, 1], num_actions=2)


@float64
def test_a_negative_lowers_the_score_at_its_state_by_rate_times_the_probability():
    opts = options_for_corridor()._replace(init_b=jnp.array([0.3, -0.2]))
    phi = jnp.asarray(np.random.default_rng(1).uniform(-1, 1, N))
    z0 = np.asarray(opts.init_w @ phi + opts.init_b)
    after = add_negative(opts, 0, phi, 0.5)
    z1 = np.asarray(after.init_w @ phi + after.init_b)
    assert z1[0] == pytest.approx(z0[0] - 0.5 / (1 + np.exp(-z0[0])), abs=1e-12)
    assert z1[1] == z0[1]  # other options untouched
    off = add_negative(opts, 0, phi, 0.5, enabled=False)
    np.testing.assert_array_equal(off.init_w, opts.init_w)


@pytest.mark.parametrize("d,order", [(1, 0), (1, 4), (2, 3), (4, 3), (3, 5)])
def test_full_basis_equals_the_cosine_formula(d, order):
    """The product-of-harmonics basis against ``cos(pi C x)`` (Eq. 1), in the same order, at
    random points and the corners of the unit cube, for JAX and NumPy inputs (float64;
    tolerance: rounding of the ``3 d`` multiplications per function)."""
    from cst_bayes.options.fourier import coefficients, features, full_basis

    rng = np.random.default_rng(d * 10 + order)
    X = np.concatenate([rng.uniform(size=(20, d)), np.zeros((1, d)), np.ones((1, d))])
    with jax.enable_x64(True):
        C = coefficients(d, order)
        want = np.stack([np.asarray(features(jnp.asarray(x), C)) for x in X])
        got = np.asarray(full_basis(jnp.asarray(X), order))
        assert got.shape == (len(X), (order + 1) ** d)
        np.testing.assert_allclose(got, want, atol=1e-12)
        one = np.asarray(full_basis(jnp.asarray(X[0]), order))  # a single state, (F,)
        np.testing.assert_allclose(one, want[0], atol=1e-12)
    host = full_basis(X, order)                 # a NumPy input: computed in NumPy
    assert isinstance(host, np.ndarray) and host.dtype == np.float64
    np.testing.assert_allclose(host, want, atol=1e-12)
    with pytest.raises(ValueError, match="order"):
        full_basis(np.zeros(2), -1)


@float64
@pytest.mark.parametrize("record", [False, True])
def test_batch_episode_equals_vmapped_episodes(record):
    """``batch_episode`` (one loop over the batch, a finished run's step undone, the path
    written in place) gives exactly ``vmap(episode)``'s results, with runs that end at
    different steps (8 runs of the corridor with its two options, exploring: some
    reach the end, some hit the cap of 12), agents included, over 3 chained episodes."""
    from cst_bayes.options.agent import batch_episode

    task = corridor()
    cfg = AgentConfig(alpha=0.5, option_alpha=0.5, epsilon=0.5, option_epsilon=0.3,
                      budget=6, max_steps=12, goal_reward=G, lam=0.9, option_lam=0.9)
    one = make_agent(options_for_corridor(), 2, jnp.ones(N))
    agents = jax.tree.map(lambda x: jnp.stack([x] * 8), one)
    a_ref, a_new = agents, agents
    steps = []
    for e in range(3):
        keys = jax.random.split(jax.random.PRNGKey(e), 8)
        ref = jax.vmap(lambda a, k: episode(task, cfg, a, k, record=record))(a_ref, keys)
        new = batch_episode(task, cfg, a_new, keys, record=record)
        for x, y in zip(jax.tree.leaves(ref), jax.tree.leaves(new), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        a_ref, a_new = ref.agent, new.agent
        steps += np.asarray(ref.steps).tolist()
    assert min(steps) < cfg.max_steps and max(steps) == cfg.max_steps  # runs end apart


@float64
def test_runs_back_to_back_equal_one_batched_call_per_episode():
    """``run_episodes`` (each run starts its next episode as soon as its own ended) gives
    exactly the returns, steps, end flags and final agents of ``vmap(episode)`` called once per
    episode with the keys ``fold_in(fold_in(key, e), run)``: 6 runs (numbered 3..8) of the
    exploring corridor with its two options over 5 episodes, some ending in the goal and some
    at the cap of 12, so the runs' episodes end at different loop steps. The host callback sees
    the completed episodes grow to 5 for every run."""
    from cst_bayes.options.agent import run_episodes

    task = corridor()
    cfg = AgentConfig(alpha=0.5, option_alpha=0.5, epsilon=0.5, option_epsilon=0.3,
                      budget=6, max_steps=12, goal_reward=G, lam=0.9, option_lam=0.9)
    one = make_agent(options_for_corridor(), 2, jnp.ones(N))
    agents = jax.tree.map(lambda x: jnp.stack([x] * 6), one)
    base, ids, E = jax.random.PRNGKey(4), jnp.arange(3, 9), 5
    seen = []
    final, rec = jax.jit(lambda a, r: run_episodes(
        task, cfg, a, base, r, E, on_episode=lambda e: seen.append(np.asarray(e))))(agents, ids)
    jax.block_until_ready(rec)
    a = agents
    for e in range(E):
        keys = jax.vmap(lambda r, e=e: jax.random.fold_in(jax.random.fold_in(base, e), r))(ids)
        ref = jax.vmap(lambda ag, k: episode(task, cfg, ag, k))(a, keys)
        np.testing.assert_array_equal(np.asarray(rec.ret[:, e]), np.asarray(ref.ret))
        np.testing.assert_array_equal(np.asarray(rec.steps[:, e]), np.asarray(ref.steps))
        np.testing.assert_array_equal(np.asarray(rec.done[:, e]), np.asarray(ref.done))
        a = ref.agent
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(final), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    steps = np.asarray(rec.steps)
    assert steps.min() < cfg.max_steps and steps.max() == cfg.max_steps
    assert len({tuple(row) for row in steps}) > 1          # the runs' episodes end apart
    assert np.array_equal(seen[-1], np.full(6, E)) and all(
        np.all(b >= a_) for a_, b in zip(seen, seen[1:], strict=False))
