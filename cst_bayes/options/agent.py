"""A learning agent over options and primitive actions (SMDP Q(lambda), intra-option Q(lambda)).

One episode is a :func:`jax.lax.while_loop` of primitive steps (the pair :func:`episode_init`,
:func:`episode_step`), pure in its inputs, so that :func:`jax.vmap` runs many independent agents
(runs) at once. A step carries the features of the state it ends in (the top level's and every
option's) into the next step, which would otherwise evaluate them again. At every decision point
the agent chooses, epsilon-greedily over linear values ``q_w @ phi(s)``, among the ``A``
primitive actions (always available) and the options whose initiation set holds ``s`` (not
gestating, and whose goal does not already hold); greedy ties go to the last choice, so an
option that can start is tried before a primitive action of equal value (with zero-initialised
values, the first decision at a state starts a skill rather than pushing the ball away from it).
Then:

* **Top level: SMDP Q-learning** (Bradtke & Duff 1995; Sutton, Precup & Singh 1999) with
  Watkins-style eligibility traces over decisions. When the choice ``c`` made at ``s`` ends after
  ``k`` steps at ``s'`` with discounted reward ``R = sum_i gamma^i r_i``, ``delta = R + gamma^k
  max_{c' available at s'} q(s', c') - q(s, c)`` (the bootstrap is 0 when the task ended),
  ``e[c] += phi(s)``, ``q_w += alpha delta e`` (per feature scaled), then ``e *= lambda
  gamma^k`` if the next choice is greedy, else ``e = 0``. With ``lam = 0`` this is one-step SMDP
  Q-learning; a primitive action is the case ``k = 1``. The next choice is made right at the
  decision point, from the just-updated values' state ``s'``.
* **Option policies: intra-option Q(lambda)** (Sutton, Precup & Singh 1998; Watkins traces).
  Every primitive transition ``(s, a, r, s')``, whoever chose ``a``, updates the action values
  ``Q_o`` of every option ``o`` whose initiation set holds ``s`` (or that is gestating, or
  executing), on the option's pseudo-reward ``r + goal_reward [s' in goal(o)]``, bootstrapping
  ``gamma max_a' Q_o(s', a')`` unless ``s'`` is in the option's goal or the task ended. Option
  ``o``'s trace decays by ``gamma option_lam`` when ``a`` is ``o``'s greedy action at ``s`` and
  is cut otherwise (Watkins: off-policy, the trace follows only ``o``'s own greedy choices), and
  also outside ``o``'s domain and at ``o``'s goal. ``option_lam = 0`` is one-step intra-option
  Q-learning. Intra-option updates of the *top-level* values of options are not made: the
  options here are learned while used, so the top level learns from their actual executions.
* **Termination and negatives**: an option stops in its goal, at the task's end, or after
  ``budget`` steps; a timed-out option's start state becomes a new negative example of its
  initiation set (:func:`~cst_bayes.options.option.add_negative`), as in skill chaining.

**Policy features**: an option's action values read the task's features ``phi(s)``, or, for an
option set with state boxes, ``task.policy_features`` of the state rescaled to each option's
box (:func:`option_features`; the boxes are data, so runs with different trees batch together).

Each gradient step uses ``alpha * rate_scale`` per feature (``1 / ||c||`` for the Fourier basis,
:func:`~cst_bayes.options.fourier.rate_scale`; ones for a tabular basis).

With ``record=True`` the episode also returns the visited observations (``task.observe``) for
the caller's between-episode learning (skill chaining's initiation classifiers).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from cst_bayes.options.option import OptionSet, add_negative, can_initiate, in_goal, local_state

__all__ = ["Task", "AgentConfig", "Agent", "EpisodeResult", "make_agent",
           "episode", "episode_init", "episode_step", "episode_running", "episode_result",
           "batch_episode", "EpisodeRecord", "run_episodes", "advance", "restart", "egreedy",
           "available",
           "option_features"]


class Task(NamedTuple):
    """An environment as pure functions (static; closed over by the jitted episode).

    Attributes:
        reset: ``key -> env_state``.
        step: ``(env_state, action, key) -> (env_state, reward, done)``.
        features: ``env_state -> phi`` ``(F,)``.
        num_actions: ``A``.
        observe: ``env_state -> (d,)`` the state as a vector, recorded with ``record=True``
            (None: the features).
        policy_features: ``x01 (d,) -> (F_o,)`` the option policies' basis over a state
            rescaled to an option's box (needs ``observe``; used for option sets with boxes).
    """

    reset: Callable[[Any], Any]
    step: Callable[[Any, Any, Any], tuple[Any, Any, Any]]
    features: Callable[[Any], jax.Array]
    num_actions: int
    observe: Callable[[Any], jax.Array] | None = None
    policy_features: Callable[[jax.Array], jax.Array] | None = None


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
        lam: the top level's trace decay (0: one-step SMDP Q-learning).
        option_lam: the option policies' trace decay (0: one-step intra-option Q-learning).
        intra_option: update every option whose initiation set holds ``s`` (True), or only the
            executing one (False; gestating options learn everywhere either way).
        primitives: primitive actions are choosable everywhere (True), or only where no option
            can start (False).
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
    lam: float = 0.0
    option_lam: float = 0.0
    intra_option: bool = True
    primitives: bool = True


class Agent(NamedTuple):
    """A learner's parameters.

    Attributes:
        q_w: ``(A + n_opt, F)`` top-level values (primitive actions first, then the options).
        options: the :class:`~cst_bayes.options.option.OptionSet` (``n_opt`` may be 0).
        scale: ``(F,)`` per-feature learning-rate factors.
        option_scale: ``(F_o,)`` the option policies' factors (None: ``scale``).
    """

    q_w: jax.Array
    options: OptionSet
    scale: jax.Array
    option_scale: jax.Array | None = None


class EpisodeResult(NamedTuple):
    """One episode's outcome: the updated agent, the return, the steps taken, whether the task
    ended (not the step cap), the options executed, and (``record=True``) the observations
    ``(max_steps + 1, d)`` visited (rows past ``steps`` repeat the last); ``timeouts``: option
    executions that ran out of ``budget``; ``primitive_steps``: steps the top level chose a
    primitive action (the rest ran inside options)."""

    agent: Agent
    ret: jax.Array
    steps: jax.Array
    done: jax.Array
    option_calls: jax.Array
    path: jax.Array | None = None
    timeouts: jax.Array | None = None
    primitive_steps: jax.Array | None = None


def make_agent(options: OptionSet, num_actions: int, scale, q_w=None,
               option_scale=None) -> Agent:
    """An agent with zero top-level values (unless ``q_w`` is given)."""
    n_opt, F = options.init_w.shape
    dt = options.init_w.dtype
    if q_w is None:
        q_w = jnp.zeros((num_actions + n_opt, F), dt)
    osc = None if option_scale is None else jnp.asarray(option_scale, dt)
    return Agent(jnp.asarray(q_w), options, jnp.asarray(scale, dt), osc)


def option_features(task: Task, opts: OptionSet, env, phi) -> jax.Array:
    """``(n_opt, F_o)``: each option policy's features at ``env`` (the initiation features
    ``phi`` for every option when the set has no boxes)."""
    if opts.box_lo is None:
        return jnp.broadcast_to(phi, (opts.init_w.shape[0],) + phi.shape)
    if task.policy_features is None or task.observe is None:
        raise ValueError("an option set with boxes needs a Task with observe and "
                         "policy_features")
    return jax.vmap(task.policy_features)(local_state(opts, task.observe(env)))


def egreedy(values, mask, epsilon, key, last: bool = False):
    """Epsilon-greedy over the entries where ``mask`` holds (the first maximum when greedy, the
    last with ``last``)."""
    k1, k2 = jax.random.split(key)
    v = jnp.where(mask, values, -jnp.inf)
    greedy = v.shape[0] - 1 - jnp.argmax(v[::-1]) if last else jnp.argmax(v)
    rand = jax.random.categorical(k2, jnp.where(mask, 0.0, -jnp.inf))
    return jnp.where(jax.random.uniform(k1) < epsilon, rand, greedy)


def available(opts: OptionSet, phi, num_actions: int, primitives_everywhere: bool = True):
    """``(A + n_opt,)`` bool: primitive actions (everywhere, or only where no option can start),
    and options that can start at ``phi``, are not gestating and are not already at their goal."""
    ok = can_initiate(opts, phi) & ~opts.gestating & ~in_goal(opts, phi, jnp.asarray(False))
    prim = jnp.asarray(True) if primitives_everywhere else ~jnp.any(ok)
    return jnp.concatenate([jnp.broadcast_to(prim, (num_actions,)), ok])


def episode_init(task: Task, cfg: AgentConfig, agent: Agent, key, record: bool = False
                 ) -> dict[str, Any]:
    """The state of a new episode: the start state, its features and the first choice (pure;
    ``record`` is static). With :func:`episode_step` it is the ``init``/``step`` pair that
    :func:`episode` loops over."""
    A = task.num_actions
    n_opt = agent.options.init_w.shape[0]
    key, k0, kc = jax.random.split(key, 3)
    env = task.reset(k0)
    phi_init = task.features(env)
    dt = phi_init.dtype
    observe = task.observe or task.features
    avail0 = available(agent.options, phi_init, A, cfg.primitives)
    choice0 = egreedy(agent.q_w @ phi_init, avail0, cfg.epsilon, kc, last=True)
    pf_init = (option_features(task, agent.options, env, phi_init) if n_opt > 0
               else jnp.zeros((0,) + phi_init.shape, dt))
    init = {"env": env, "phi": phi_init, "pf": pf_init, "done": jnp.asarray(False),
            "t": jnp.asarray(0), "agent": agent,
            "choice": choice0, "phi0": phi_init,
            "R": jnp.asarray(0.0, dt), "k": jnp.asarray(0), "disc": jnp.asarray(1.0, dt),
            "key": key, "ret": jnp.asarray(0.0, dt), "calls": (choice0 >= A).astype(jnp.int32),
            "e_top": jnp.zeros_like(agent.q_w), "e_opt": jnp.zeros_like(agent.options.policy_w),
            "timeouts": jnp.asarray(0, jnp.int32), "prim": jnp.asarray(0, jnp.int32)}
    if record:
        o0 = observe(env)
        init["path"] = jnp.broadcast_to(o0, (cfg.max_steps + 1,) + o0.shape)
    return init


def episode_running(cfg: AgentConfig, c: dict[str, Any]) -> jax.Array:
    """Whether the episode state ``c`` has steps left (not ended, not at the cap)."""
    return ~c["done"] & (c["t"] < cfg.max_steps)


def episode_step(task: Task, cfg: AgentConfig, c: dict[str, Any], record: bool = False
                 ) -> dict[str, Any]:
    """One primitive step of an episode state from :func:`episode_init` (pure)."""
    A = task.num_actions
    n_opt = c["agent"].options.init_w.shape[0]
    dt = c["R"].dtype
    observe = task.observe or task.features
    ag: Agent = c["agent"]
    opts = ag.options
    key, kc, ka, ks = jax.random.split(c["key"], 4)
    phi = c["phi"]                      # the features of c["env"], from the previous step
    choice = c["choice"]
    is_opt = choice >= A
    o = jnp.clip(choice - A, 0, max(n_opt - 1, 0))
    if n_opt > 0:
        pf = c["pf"]                                             # (n_opt, F_o)
        a_opt = egreedy(opts.policy_w[o] @ pf[o], jnp.ones(A, bool), cfg.option_epsilon,
                        ka)
        a = jnp.where(is_opt, a_opt, choice)
    else:
        a = choice
    env2, r, done2 = task.step(c["env"], a, ks)
    r = jnp.asarray(r, dt)
    phi2 = task.features(env2)
    R = c["R"] + c["disc"] * r
    disc = c["disc"] * cfg.gamma
    k = c["k"] + 1
    e_opt = c["e_opt"]
    if n_opt > 0:
        # intra-option Q(lambda) of every option whose domain holds s
        q_now = jnp.einsum("oaf,of->oa", opts.policy_w, pf)     # (n_opt, A)
        executing = is_opt & (jnp.arange(n_opt) == o)
        domain = can_initiate(opts, phi) if cfg.intra_option else jnp.zeros(n_opt, bool)
        mask = domain | opts.gestating | executing
        greedy = q_now[:, a] >= jnp.max(q_now, axis=1)
        keep = jnp.where(mask & greedy, cfg.gamma * cfg.option_lam, 0.0)
        e_opt = e_opt * keep[:, None, None]
        # one-hot sums, not .at[...].add: under vmap a scatter at a per-run index cost 1.3x
        # the whole step on CPU (benchmarks/bench_options.py)
        e_opt = e_opt + (jnp.where(mask, 1.0, 0.0)[:, None, None]
                         * (jnp.arange(A) == a).astype(dt)[None, :, None] * pf[:, None, :])
        goal2 = in_goal(opts, phi2, done2)
        r_o = r + jnp.where(goal2, cfg.goal_reward, 0.0)
        pf2 = option_features(task, opts, env2, phi2)   # boxes are fixed: carried on
        nxt = jnp.max(jnp.einsum("oaf,of->oa", opts.policy_w, pf2), axis=1)
        target = r_o + jnp.where(goal2 | done2, 0.0, cfg.gamma * nxt)
        delta = jnp.where(mask, target - q_now[:, a], 0.0)
        osc = ag.scale if ag.option_scale is None else ag.option_scale
        pw = opts.policy_w + cfg.option_alpha * delta[:, None, None] * e_opt * osc
        e_opt = jnp.where((goal2 | done2)[:, None, None], 0.0, e_opt)
        opts = opts._replace(policy_w=pw)
        opt_goal = goal2[o]
    else:
        opt_goal = jnp.asarray(False)
        pf2 = c["pf"]
    t = c["t"] + 1
    timeout = is_opt & (k >= cfg.budget) & ~opt_goal & ~done2
    term = ~is_opt | opt_goal | done2 | timeout | (t >= cfg.max_steps)
    if n_opt > 0:
        opts = add_negative(opts, o, c["phi0"], cfg.negative_rate, timeout)
    # SMDP Q(lambda) at the top level, when the choice ends
    avail2 = available(opts, phi2, A, cfg.primitives)
    boot = jnp.max(jnp.where(avail2, ag.q_w @ phi2, -jnp.inf))
    target = R + disc * jnp.where(done2, 0.0, boot)
    d = target - ag.q_w[choice] @ c["phi0"]
    e_top = c["e_top"] + (jnp.arange(ag.q_w.shape[0]) == choice).astype(dt)[:, None] * c["phi0"]
    q_w = jnp.where(term, ag.q_w + cfg.alpha * d * e_top * ag.scale, ag.q_w)
    # the next choice, from the updated values; the trace survives a greedy one only
    q2 = jnp.where(avail2, q_w @ phi2, -jnp.inf)
    nc = egreedy(q2, avail2, cfg.epsilon, kc, last=True)
    e_next = e_top * jnp.where(q2[nc] >= jnp.max(q2), cfg.lam * disc, 0.0)
    e_top = jnp.where(term, e_next, c["e_top"])
    out = {"env": env2, "phi": phi2, "pf": pf2, "done": done2, "t": t,
           "agent": Agent(q_w, opts, ag.scale, ag.option_scale),
           "choice": jnp.where(term, nc, choice),
           "phi0": jnp.where(term, phi2, c["phi0"]),
           "R": jnp.where(term, 0.0, R), "k": jnp.where(term, 0, k),
           "disc": jnp.where(term, 1.0, disc), "key": key, "ret": c["ret"] + r,
           "calls": c["calls"] + (term & (nc >= A) & ~done2 & (t < cfg.max_steps)),
           "e_top": e_top, "e_opt": e_opt,
           "timeouts": c["timeouts"] + timeout.astype(jnp.int32),
           "prim": c["prim"] + (~is_opt).astype(jnp.int32)}
    if record:
        out["path"] = jax.lax.dynamic_update_slice(
            c["path"], jnp.broadcast_to(observe(env2), (1,) + c["path"].shape[1:]),
            (t, 0))
    return out


def episode_result(cfg: AgentConfig, out: dict[str, Any], record: bool = False
                   ) -> EpisodeResult:
    """The :class:`EpisodeResult` of a finished episode state."""
    path = None
    if record:
        # rows past the episode's end repeat its last observation
        last = out["path"][out["t"]]
        rows = jnp.arange(cfg.max_steps + 1)[:, None] > out["t"]
        path = jnp.where(rows, last[None, :], out["path"])
    return EpisodeResult(out["agent"], out["ret"], out["t"], out["done"], out["calls"], path,
                         out["timeouts"], out["prim"])


def episode(task: Task, cfg: AgentConfig, agent: Agent, key, record: bool = False
            ) -> EpisodeResult:
    """One learning episode (pure; vmap it over agents and keys; ``record`` is static)."""
    init = episode_init(task, cfg, agent, key, record)
    out = jax.lax.while_loop(lambda c: episode_running(cfg, c),
                             lambda c: episode_step(task, cfg, c, record), init)
    return episode_result(cfg, out, record)


def _step_where(task: Task, cfg: AgentConfig, c: dict[str, Any], go) -> dict[str, Any]:
    """One step of an episode state where ``go`` (a traced bool) holds, else ``c`` unchanged;
    a recorded ``path`` gets the step's observation in place, in row ``t`` (a state left
    unchanged writes its own row ``t`` again, which already holds that observation)."""
    observe = task.observe or task.features
    c = dict(c)
    path = c.pop("path", None)
    new = episode_step(task, cfg, c, record=False)
    out = jax.tree.map(lambda n, o: jnp.where(go, n, o), new, c)
    if path is not None:
        row = jnp.where(go, observe(new["env"]), observe(c["env"]))
        out["path"] = jax.lax.dynamic_update_slice(path, row[None, :], (out["t"], 0))
    return out


def batch_episode(task: Task, cfg: AgentConfig, agents: Agent, keys, record: bool = False
                  ) -> EpisodeResult:
    """One episode of each of ``B`` agents (a batch: every leaf of ``agents`` and ``keys``
    has a leading ``B`` axis); the same results as ``jax.vmap(episode)``, faster with
    ``record``.

    ``jax.vmap`` of a ``while_loop`` whose condition differs between runs selects every run's
    whole carry after each step (finished runs keep theirs), the recorded path included: a
    copy of ``(B, max_steps + 1, d)`` a step. Here the loop runs while any run has steps left;
    a finished run's step is undone field by field, and the path gets one row a run in place:
    the next observation for a running run, for a finished run its own row ``t`` again (which
    already holds that observation).
    """
    init = jax.vmap(lambda a, k: episode_init(task, cfg, a, k, record))(agents, keys)

    def one(c):
        return _step_where(task, cfg, c, episode_running(cfg, c))

    def cond(c):
        return jnp.any(jax.vmap(lambda x: episode_running(cfg, x))(c))

    out = jax.lax.while_loop(cond, jax.vmap(one), init)
    return jax.vmap(lambda o: episode_result(cfg, o, record))(out)


class EpisodeRecord(NamedTuple):
    """The outcomes of ``E`` episodes of ``B`` runs (:func:`run_episodes`), each ``(B, E)``:
    the return, the steps taken and whether the task ended (not the step cap)."""

    ret: jax.Array
    steps: jax.Array
    done: jax.Array


def run_episodes(task: Task, cfg: AgentConfig, agents: Agent, base_key, run_ids, episodes: int,
                 on_episode: Callable[[jax.Array], None] | None = None,
                 at_episode: Callable[[Agent, jax.Array], Agent] | None = None
                 ) -> tuple[Agent, EpisodeRecord]:
    """``episodes`` learning episodes of each of ``B`` runs, back to back: a run starts its next
    episode as soon as its own has ended, so no run waits for a batch's slowest episode.

    Run ``r`` (its number ``run_ids[r]``) draws episode ``e``'s key from ``fold_in(fold_in(
    base_key, e), run_ids[r])`` and starts it with the agent its episode ``e - 1`` left, so its
    episodes are those of :func:`episode` called once per episode with those keys (the tests
    compare them). Every leaf of ``agents`` has a leading ``B`` axis; ``episodes`` is static.

    The loop steps every run that has episodes left until one of them ends an episode; then
    the ended runs record their outcomes and start their next episode (:func:`episode_init`),
    and the stepping resumes, until every run has run ``episodes`` episodes. ``on_episode``, if
    given, is called on the host (:func:`jax.debug.callback`) after each of those pauses with
    the ``(B,)`` episodes completed so far. ``at_episode(agent, e)``, if given, prepares one
    run's agent for its episode ``e`` (a learning-rate schedule) before the episode starts.

    Returns:
        The agents after their last episode, and an :class:`EpisodeRecord`.
    """
    B = run_ids.shape[0]
    lanes = jnp.arange(B)

    def key_of(e, r):
        return jax.random.fold_in(jax.random.fold_in(base_key, e), r)

    def start(ag, e, r):
        if at_episode is not None:
            ag = at_episode(ag, e)
        return episode_init(task, cfg, ag, key_of(e, r))

    c0 = jax.vmap(start)(agents, jnp.zeros(B, jnp.int32), run_ids)
    dt = c0["ret"].dtype
    rec0 = EpisodeRecord(jnp.zeros((B, episodes), dt), jnp.zeros((B, episodes), jnp.int32),
                         jnp.zeros((B, episodes), bool))

    def lane_step(c, active):
        new = episode_step(task, cfg, c)
        go = active & episode_running(cfg, c)
        return jax.tree.map(lambda n, o: jnp.where(go, n, o), new, c)

    def stepping(state):
        c, e, _ = state
        return jnp.all(jax.vmap(lambda x: episode_running(cfg, x))(c) | (e >= episodes))

    def step_all(state):
        c, e, rec = state
        return jax.vmap(lane_step)(c, e < episodes), e, rec

    def pause(state):
        c, e, rec = jax.lax.while_loop(stepping, step_all, state)
        ended = (e < episodes) & ~jax.vmap(lambda x: episode_running(cfg, x))(c)
        at = jnp.minimum(e, episodes - 1)

        def put(table, value):
            return table.at[lanes, at].set(jnp.where(ended, value, table[lanes, at]))

        rec = EpisodeRecord(put(rec.ret, c["ret"]), put(rec.steps, c["t"].astype(jnp.int32)),
                            put(rec.done, c["done"]))
        e2 = e + ended.astype(e.dtype)
        fresh = jax.vmap(start)(c["agent"], jnp.minimum(e2, episodes - 1), run_ids)
        again = ended & (e2 < episodes)
        c = jax.vmap(lambda f, o, g: jax.tree.map(lambda a, b: jnp.where(g, a, b), f, o))(
            fresh, c, again)
        if on_episode is not None:
            jax.debug.callback(on_episode, e2)
        return c, e2, rec

    c, _, rec = jax.lax.while_loop(lambda s: jnp.any(s[1] < episodes), pause,
                                   (c0, jnp.zeros(B, jnp.int32), rec0))
    return c["agent"], rec


def advance(task: Task, cfg: AgentConfig, c: dict[str, Any], active, record: bool = False
            ) -> dict[str, Any]:
    """Step every ``active`` run of a batch of episode states (a leading ``B`` axis, from
    ``vmap(episode_init)``) until one of them ends its episode (or none is active); the others
    are left as they were. With ``record`` each step writes its observation into the run's
    ``path`` in place, as :func:`batch_episode` does. With :func:`restart` it is the driver of
    runs whose episodes follow each other without waiting for the batch, when something must
    happen on the host between one run's episodes (skill chaining's bookkeeping)."""

    def running(x):
        return jax.vmap(lambda y: episode_running(cfg, y))(x)

    def one(x, go):
        return _step_where(task, cfg, x, go & episode_running(cfg, x))

    def cond(x):
        return jnp.any(active) & jnp.all(running(x) | ~active)

    return jax.lax.while_loop(cond, lambda x: jax.vmap(one)(x, active), c)


def restart(task: Task, cfg: AgentConfig, c: dict[str, Any], options: OptionSet, keys,
            learned, again, record: bool = False) -> dict[str, Any]:
    """The runs of a batch that ended an episode (:func:`advance`): where ``learned``, the
    run's option set becomes ``options``' (its between-episode learning); where ``again``, the
    run starts a new episode with ``keys`` (:func:`episode_init`). Other runs are unchanged."""

    def pick(mask, new, old):
        return jax.vmap(lambda m, n, o: jax.tree.map(lambda a, b: jnp.where(m, a, b), n, o))(
            mask, new, old)

    agent = c["agent"]
    agent = agent._replace(options=pick(learned, options, agent.options))
    fresh = jax.vmap(lambda a, k: episode_init(task, cfg, a, k, record))(agent, keys)
    c = dict(c, agent=agent)
    return pick(again, fresh, c)
