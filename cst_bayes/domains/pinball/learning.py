"""Options that learn on Pinball (Section 5.3, Figure 11): CST, skill-chaining and other agents.

**The task.** The paper's instance (:data:`~.experiment.MAP`); each episode starts, at rest, at
one of the map's two start states drawn uniformly (the paper's Figure 8 has two starts and does
not say how episodes pick one). An episode ends in the hole or after ``max_steps`` steps (the
paper states no cap; its Figure 11 starts near -18 x 10^4, i.e. tens of thousands of steps,
which 100 runs cannot afford on a CPU: the cap is ours and bounds the worst return at about
``-5 max_steps``).

**Features.** Everything (top-level values, option policies, initiation sets) reads one full
Fourier basis of order :data:`ORDER` over ``(x, y, xdot, ydot)`` scaled to [0, 1] by the
segmentation's declared ranges (:data:`~.config.RANGES`: velocities over [-1.5, 1.5]): the
merge basis of Section 5.2, so the initiation classifiers are the tree skills' classifiers.

**CST agents** (Section 5.2): one option per skill of a pair's tree. The initiation set is
:func:`cst_bayes.trees.skill.fit_initiation` (logistic regression, the skill's segment states as
positives, every other state of the pair's two demonstrations as negatives, balanced classes)
on those features, then changed only by new negatives (a timed-out execution's start state,
:func:`cst_bayes.options.add_negative`). The goal of a skill is its parent's initiation set, of
a root the hole. The policies start at zero and are then initialised by 10 episodes of
experience replay of the demonstrated segments (:func:`cst_bayes.options.replay`); the final
step into the hole, excised as a wait skill before merging, is replayed into the skill it
follows. The top level starts at zero.

**Flat agent**: the same learner with no options (primitive actions only).

**Skill chaining** (:data:`CHAIN`, :mod:`cst_bayes.options.chaining`; an option's gestation
lasts 10 episodes from the first that enters its goal) and **pre-learned**
agents (the skills a skill-chaining run learned in ``pretrain`` episodes, without its top-level
values); ``replay_chaining`` replays the whole demonstrations into the task's values first
(:func:`task_replay`, Section 5.3's side remark).

**Parameters** (:data:`AGENT`; docs/options.md has the table and the measurements behind
it): gamma = 1; Watkins traces lambda = 0.9 at both levels (traces learn about twice as fast as
one-step updates with a reward reached after hundreds of steps); rates 0.001 with the Fourier
per-function scaling ``1 / ||c||`` (with traces the effective step is about half way to the
target); epsilon = 0.01 at both levels; an option's pseudo-reward on reaching its goal +10,000,
the hole's reward; initiation-set step 0.5 per new negative; replay at :data:`REPLAY_ALPHA` =
0.01 (0.001 leaves the values far below the bonus). The option budget is 70 steps, the longest
demonstrated segment (69) rounded up: every demonstrated execution fits, and a failing option
hands control back early.

**Option learning settles** (:data:`SETTLE`, for the agents in :data:`SETTLED`): in episode
``e`` the option policies learn at ``option_alpha * 25 / (25 + e)`` and the initiation sets'
negative step is ``negative_rate * (100 / (100 + e))^2``; a skill-chaining option counts ``e``
from the episode it was created in, so a new option learns at the full rate while older ones
settle. At constant rates the policies, updated on targets that jump by the +10,000 bonus
between a success and a failure, keep changing their greedy actions, their failures keep adding
negatives, and the negatives erase the sets: CST drifted down after episode 60, and skill
chaining reached the hole less often the more skills it had (docs/options.md, "Why CST drifted,
and the fix" and "The baselines settle too").

**CST option policies read their own box** (:func:`skill_box`): the same order-3 Fourier basis,
but over the state rescaled to the bounding box of the skill's demonstrated segment (widened by
:data:`BOX_PAD` of each range), so a policy's resolution is spent where its skill acts, as each
skill has its own abstraction in CST. The initiation sets and the top level keep the whole-table
basis (the merge basis). Skill-chaining options keep the whole-table basis for their policies:
their region is not known while they gestate.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from cst_bayes.options import (
    AgentConfig,
    Task,
    Transitions,
    episode,
    make_agent,
    make_options,
)
from cst_bayes.options import replay as replay_options
from cst_bayes.options.agent import advance, batch_episode, episode_init, restart, run_episodes
from cst_bayes.options.chaining import NEVER, ChainConfig, ChainState, chain_update
from cst_bayes.options.fourier import coefficients, full_basis, rate_scale
from cst_bayes.options.option import settling

__all__ = ["ORDER", "AGENT", "SETTLE", "PAPER_MAX_STEPS", "REPLAY_ALPHA", "REPLAY_PASSES",
           "CHAIN", "GROUP", "pinball_task",
           "scale_state", "skill_data", "tree_order",
           "cst_options", "task_replay", "learn", "AGENTS"]

ORDER = 3
"""Fourier order of every linear function here (the merge basis, 256 functions)."""

AGENT = AgentConfig(alpha=0.001, option_alpha=0.001, gamma=1.0, epsilon=0.01,
                    option_epsilon=0.01, budget=70, max_steps=2000, goal_reward=10_000.0,
                    negative_rate=0.5, lam=0.9, option_lam=0.9, intra_option=True,
                    primitives=False)
"""The learners' settings (module docstring)."""

SETTLED = ("cst", "skill_chaining", "pre_learned", "replay_chaining")
"""The agents that learn on the :data:`SETTLE` schedule by default: every agent with options
(skill chaining's each on its own age; docs/options.md has the measurements)."""

SETTLE = (25.0, 100.0)
"""The option-learning schedule (:func:`~cst_bayes.options.option.settling`): in episode ``e``
(from 0; a skill-chaining option's from its creation) the option policies learn at
``option_alpha * 25 / (25 + e)`` and a new negative moves an initiation set by
``negative_rate * (100 / (100 + e))^2`` (module docstring)."""

PAPER_MAX_STEPS = 20_000
"""The step cap of the paper's setting (``cst-bayes pinball learn --paper``): Figure 11's
returns reach about -18 x 10^4, so the paper's baselines ran episodes of tens of thousands of
steps, and a cap that binds in most episodes keeps the baselines from ever solving the task
(docs/options.md measures the share of episodes that end at the cap; ``summary.json`` records
it per agent and episode)."""

REPLAY_ALPHA = 0.01
"""Learning rate of the 10 replay episodes (module docstring)."""

REPLAY_PASSES = 10
"""Section 5.2: "10 episodes of experience replay"."""

AGENTS = ("cst", "skill_chaining", "pre_learned", "flat", "replay_chaining")


PRECISION = "float32"
"""The learners' floating-point precision (values, traces, features, initiation sets); the
simulator stays in float64. Float32 made a CST agent's learning step 1.4x (10 runs) to 2.1x
(100 runs) faster than float64 (``benchmarks/bench_options.py``), and linear TD with a +10,000
bonus needs no more than float32's 7 digits (every return, a sum of integers below 2^24, is
exact). ``learn(..., precision="float64")`` runs the learners in float64."""


def _dtype(precision: str):
    if precision not in ("float32", "float64"):
        raise ValueError(f"precision must be 'float32' or 'float64', got {precision!r}")
    return jnp.float32 if precision == "float32" else jnp.float64


def _order(C: np.ndarray) -> int:
    """The order of a full basis's coefficient table (:func:`~cst_bayes.options.fourier.
    coefficients`)."""
    C = np.asarray(C)
    order = int(C.max())
    if not np.array_equal(C, coefficients(C.shape[1], order)):
        raise ValueError("C must be a full basis's table, coefficients(d, order)")
    return order


def _cast(tree, dt):
    """Every floating array of a pytree in ``dt`` (integers and booleans unchanged)."""
    return jax.tree.map(
        lambda a: a.astype(dt) if jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating) else a,
        tree)


def scale_state(s):
    """``(x, y, xdot, ydot)`` to [0, 1]^4 by :data:`~.config.RANGES` (clipped)."""
    from cst_bayes.domains.pinball.config import RANGES

    lo = jnp.asarray([r[0] for r in RANGES], s.dtype)
    hi = jnp.asarray([r[1] for r in RANGES], s.dtype)
    return jnp.clip((s - lo) / (hi - lo), 0.0, 1.0)


def pinball_task(pinball_map, order: int = ORDER, precision: str = PRECISION
                 ) -> tuple[Task, np.ndarray]:
    """The learning task over a map, and the basis's coefficients (Fourier order ``order``).

    The simulator runs in float64 (the oracle's numbers); the features, and so every learner
    that reads them, are in ``precision`` (:data:`PRECISION`).
    """
    from cst_bayes.domains.pinball.sim import step

    dt = _dtype(precision)

    with jax.enable_x64(True):
        m = jax.tree.map(jnp.asarray, pinball_map.arrays())
        starts = jnp.asarray(np.asarray(pinball_map.starts, float))
    sd = int(pinball_map.step_duration)
    C = coefficients(4, order)

    def reset(key):
        i = jax.random.randint(key, (), 0, starts.shape[0])
        return (jnp.concatenate([starts[i], jnp.zeros(2, starts.dtype)]), jnp.asarray(False))

    def env_step(env, a, key):
        out = step(m, sd, env[0], env[1], a, None)
        return (out.state, out.done), out.reward, out.done

    def feats(env):
        return full_basis(scale_state(env[0]).astype(dt), order)

    def policy_feats(x01):
        return full_basis(x01.astype(dt), order)

    return Task(reset, env_step, feats, int(pinball_map.num_actions), lambda env: env[0],
                policy_feats), C


def _host_box(states: np.ndarray, lo, hi) -> np.ndarray:
    """``states`` rescaled so that ``[lo, hi]`` becomes [0, 1], clipped, in NumPy float64
    (the host twin of :func:`~cst_bayes.options.option.to_box`)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.clip((np.asarray(states, float) - lo) / (hi - lo), 0.0, 1.0)


def _phi(states: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The basis at ``states`` scaled by :data:`~.config.RANGES` (as :func:`scale_state`),
    computed on the host in float64."""
    from cst_bayes.domains.pinball.config import RANGES

    lo, hi = zip(*RANGES, strict=True)
    return full_basis(_host_box(states, lo, hi), _order(C))


def skill_data(forest, frames: dict[str, Any], sim) -> list[dict[str, Any]]:
    """Per skill of ``forest``: its id, parent id, positive and negative states and its
    demonstrated transitions ``(s, a, r, s', done)`` in reverse time order.

    ``frames`` maps demonstration names to their CSV tables (:data:`~.expert.COLUMNS`); the
    next states come from replaying the actions in ``sim`` (the CSVs are exact trajectories).
    """
    cols = ["x", "y", "xdot", "ydot"]
    demo = {}
    for name, f in frames.items():
        s = f[cols].to_numpy(float)
        a = f["action"].to_numpy(int)
        out = sim.rollout(s[0], a)
        demo[name] = (s, a, f["reward"].to_numpy(float), np.asarray(out.state),
                      np.asarray(out.done))
    waits = {(w.demo, w.start): w for w in forest.excised}
    rows = []
    for node in forest.nodes.values():
        member = {n: np.zeros(len(v[0]), bool) for n, v in demo.items()}
        idx: list[tuple[str, int, bool]] = []
        for ref in node.segments:
            member[ref.demo][ref.start:ref.end] = True
            end = ref.end
            w = waits.get((ref.demo, ref.end))
            if w is not None:  # the excised step into the hole follows this segment
                end = w.end
            for t in range(ref.start, end):
                idx.append((ref.demo, t, t == ref.end - 1 and w is None))
        pos = np.concatenate([demo[n][0][member[n]] for n in demo])
        neg = np.concatenate([demo[n][0][~member[n]] for n in demo])
        idx.sort(key=lambda x: (x[0], -x[1]))
        tr = {"s": np.array([demo[n][0][t] for n, t, _ in idx]),
              "a": np.array([demo[n][1][t] for n, t, _ in idx]),
              "r": np.array([demo[n][2][t] for n, t, _ in idx]),
              "s2": np.array([demo[n][3][t] for n, t, _ in idx]),
              "done": np.array([demo[n][4][t] for n, t, _ in idx]),
              "end": np.array([e for *_, e in idx])}
        rows.append({"id": node.id, "parent": node.parent, "positives": pos, "negatives": neg,
                     "transitions": tr})
    return rows


def tree_order(skills: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The skills deepest first, the roots last (stable within a depth).

    The agent breaks ties between equal top-level values in favour of the *last* available
    choice, so in this order a state where several skills can start (initiation sets overlap
    where consecutive segments meet, and off the demonstrated paths) starts the skill nearest
    to the task's goal, the way a chain is executed. Before the top level has learned anything
    (all values zero), ties broken in demonstration order can send the ball back and forth
    between two skills whose sets overlap for a whole episode (docs/options.md).
    """
    by_id = {s["id"]: s for s in skills}

    def depth(s):
        return 0 if s["parent"] is None else 1 + depth(by_id[s["parent"]])

    return sorted(skills, key=lambda s: -depth(s))


def cst_options(skills: list[dict[str, Any]], C: np.ndarray, num_actions: int,
                cfg: AgentConfig = AGENT, passes: int = REPLAY_PASSES, pad_to: int | None = None,
                replay_alpha: float | None = None, local: bool = True):
    """The option set of one tree: initiation sets fitted on the demonstration data, policies
    initialised by ``passes`` replay episodes; padded with never-available options to
    ``pad_to`` (so trees of different sizes batch together). The replay's learning rate is
    ``replay_alpha`` (default :data:`REPLAY_ALPHA`)."""
    from cst_bayes.trees.skill import fit_initiation

    skills = tree_order(skills)
    ids = [s["id"] for s in skills]
    n = len(skills)
    pad = n if pad_to is None else pad_to
    F = len(C)
    W, b = np.zeros((pad, F)), np.full(pad, -1e6)
    parent = np.full(pad, -1)
    from cst_bayes.domains.pinball.config import RANGES

    box_lo = np.tile([r[0] for r in RANGES], (pad, 1)).astype(float)
    box_hi = np.tile([r[1] for r in RANGES], (pad, 1)).astype(float)
    if local:
        for i, s in enumerate(skills):
            box_lo[i], box_hi[i] = skill_box(s)
    for i, s in enumerate(skills):
        clf = fit_initiation(_phi(s["positives"], C), _phi(s["negatives"], C))
        if clf is None:
            b[i] = 1e6
        else:
            W[i], b[i] = clf.coef_[0], clf.intercept_[0]
        parent[i] = -1 if s["parent"] is None else ids.index(s["parent"])
    with jax.enable_x64(True):
        opts = make_options(jnp.asarray(W), jnp.asarray(b), parent, num_actions,
                            box=(box_lo, box_hi) if local else None)
        parts = []
        for i, s in enumerate(skills):
            tr = s["transitions"]
            is_root = s["parent"] is None
            if local:
                ph, ph2 = (_local_phi(tr[k], box_lo[i], box_hi[i], C) for k in ("s", "s2"))
            else:
                ph, ph2 = _phi(tr["s"], C), _phi(tr["s2"], C)
            parts.append(Transitions(
                option=jnp.full(len(tr["a"]), i), phi=jnp.asarray(ph),
                action=jnp.asarray(tr["a"]), reward=jnp.asarray(tr["r"]),
                phi2=jnp.asarray(ph2),
                goal=jnp.asarray(tr["done"] if is_root else tr["end"]),
                done=jnp.asarray(tr["done"])))
        tr_all = Transitions(*[jnp.concatenate(x) for x in zip(*parts, strict=True)])
        rate = REPLAY_ALPHA if replay_alpha is None else replay_alpha
        opts = replay_options(opts, tr_all, jnp.asarray(rate_scale(C)), rate,
                              cfg.gamma, cfg.goal_reward, passes)
    return opts


BOX_PAD = 0.05
"""A CST option policy's state box: its segment's bounding box (states before and after each
demonstrated step), widened by this fraction of each variable's declared range per side and
cut to the declared ranges (docs/options.md: the measurement behind it)."""


def skill_box(skill: dict[str, Any], pad: float = BOX_PAD) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` ``(4,)``: the state box of a skill's policy (:data:`BOX_PAD`)."""
    from cst_bayes.domains.pinball.config import RANGES

    LO = np.array([r[0] for r in RANGES], float)
    HI = np.array([r[1] for r in RANGES], float)
    tr = skill["transitions"]
    X = np.concatenate([tr["s"], tr["s2"]])
    lo = np.maximum(X.min(axis=0) - pad * (HI - LO), LO)
    hi = np.minimum(X.max(axis=0) + pad * (HI - LO), HI)
    return lo, np.maximum(hi, lo + 1e-6 * (HI - LO))


def _local_phi(states: np.ndarray, lo, hi, C: np.ndarray) -> np.ndarray:
    return full_basis(_host_box(states, lo, hi), _order(C))


CHAIN = ChainConfig(max_options=8, gestation=10, window=100, max_negatives=200)
"""Skill chaining's settings (:mod:`cst_bayes.options.chaining`; module docstring)."""


def _stack(sets):
    return jax.tree.map(lambda *x: jnp.stack(x), *sets)


GROUP = 10
"""Runs learned together in one batched episode: the runs of a call are split into groups of at
most this many (of equal size; the last padded with copies of its last run, whose results are
dropped), each group's episodes one call of the same compiled function. A CST run's option
values and traces are ``2 x 9 x 5 x 256`` float32 numbers (92 KB): 10 runs fit the 8 MB L3
cache of the 2-core machines, 100 do not. Side by side (``benchmarks/bench_options.py``) the
step cost the same as one batch of 100 within the machines' run-to-run noise (1.03x and 0.77x
in two runs on one core, 1.61x and 0.80x on two). A run's results do not depend on its group
(the runs are independent)."""


def _groups(runs: int, size: int = GROUP) -> list[np.ndarray]:
    """Index arrays of ``ceil(runs / size)`` groups of equal length (the last padded by
    repeating its last run)."""
    n = -(-runs // size)
    width = -(-runs // n)
    out = []
    for g in range(n):
        idx = np.arange(g * width, min((g + 1) * width, runs))
        out.append(np.concatenate([idx, np.full(width - len(idx), idx[-1])]))
    return out


def _settler(settle: tuple[float, float]):
    """``prepare(agent, e) -> agent``: the agent with episode ``e``'s rates of the schedule
    ``settle = (tau_policy, tau_sets)``: option-policy rates ``scale * settling(e, tau_policy)``
    (the policies' basis has the top level's coefficients, so ``scale`` is their factors too)
    and negative steps ``settling(e, tau_sets, 2)`` (:func:`~cst_bayes.options.option.
    settling`). Works on one run or a batch (``e`` a scalar, traced or not)."""

    def prepare(agent, e):
        opts = agent.options
        return agent._replace(
            option_scale=agent.scale * settling(e, settle[0]),
            options=opts._replace(init_rate=jnp.ones_like(opts.init_b)
                                  * settling(e, settle[1], 2)))

    return prepare


def _free_running(task, cfg, agent, name, runs, episodes, seed, progress, first_run, group,
                  prepare=None):
    """:func:`_episodes` for agents with nothing to do between episodes: each group's runs run
    all their episodes back to back in one call (:func:`~cst_bayes.options.agent.run_episodes`),
    so a run never waits for another's episode to end; the same episodes as one batched call
    per episode (the tests compare them)."""
    key = jax.random.PRNGKey(seed)
    ids = np.arange(first_run, first_run + runs)
    groups = _groups(runs, group)
    completed = np.zeros(runs, int)
    where = {"lanes": groups[0], "shown": 0}

    def on_episode(e):
        lanes = where["lanes"]
        completed[lanes] = np.asarray(e)
        k = int(completed.sum()) // runs
        while progress is not None and where["shown"] < k:
            where["shown"] += 1
            progress(name, where["shown"], episodes)

    # the progress callback only when progress is watched (a host callback keeps the program
    # out of the persistent compilation cache), and the key as an argument, not a constant of
    # the program: every seed and process then shares one cached executable
    run = jax.jit(lambda ag, k, r: run_episodes(
        task, cfg, ag, k, r, episodes, on_episode=None if progress is None else on_episode,
        at_episode=prepare))
    agents, recs = [], []
    for idx in groups:
        where["lanes"] = idx
        ag, rec = run(jax.tree.map(lambda x, idx=idx: x[jnp.asarray(idx)], agent), key,
                      jnp.asarray(ids[idx]))
        jax.block_until_ready(rec)
        keep = np.unique(idx, return_index=True)[1]
        agents.append(jax.tree.map(lambda x, keep=keep: x[keep], ag))
        recs.append(jax.tree.map(lambda x, keep=keep: np.asarray(x)[keep], rec))
    agent = jax.tree.map(lambda *xs: jnp.concatenate(xs), *agents)
    rets = np.concatenate([r.ret for r in recs]).astype(float)
    steps = np.concatenate([r.steps for r in recs]).astype(int)
    done = np.concatenate([r.done for r in recs]).astype(bool)
    return agent, rets, steps, done


def _featurizer(C: np.ndarray) -> Callable[[Any], np.ndarray]:
    """``states (n, 4) -> (n, F)``: the basis of ``C`` over scaled states, one compiled
    function (float64), for skill chaining's between-episode bookkeeping."""
    order = _order(C)
    f = jax.jit(lambda s: full_basis(scale_state(s), order))

    def featurize(x):
        with jax.enable_x64(True):
            return np.asarray(f(jnp.asarray(x, float)))

    return featurize


def _option_rates(born: np.ndarray, e: np.ndarray, scale: np.ndarray,
                  settle: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Per run and option, the settling factors of an option ``e - born`` episodes old
    (:func:`~cst_bayes.options.option.settling`): ``(B, n_opt, 1, F)`` policy-rate factors
    (``scale`` times the schedule) and ``(B, n_opt)`` negative-step factors. ``born`` ``(B,
    n_opt)`` is the episode in which each option was created, ``e`` ``(B,)`` the run's next
    episode; an option not yet created counts as new."""
    age = np.maximum(e[:, None] - born, 0).astype(float)
    policy = settling(age, settle[0])[:, :, None, None] * np.asarray(scale)[None, None, None, :]
    return policy, settling(age, settle[1], 2)


def _chaining_back_to_back(task, cfg, agent, name, runs, episodes, seed, progress, first_run,
                           group, C, starts, chain: ChainConfig, states: list[ChainState],
                           settle: tuple[float, float] | None = None):
    """:func:`_episodes` for skill chaining, each run's episodes back to back: the runs of a
    group step until one ends an episode (:func:`~cst_bayes.options.agent.advance`); its
    outcome is recorded, its chain updated from its path (:func:`~cst_bayes.options.chaining.
    chain_update`, as between batched episodes) and its next episode started
    (:func:`~cst_bayes.options.agent.restart`) while the others continue where they were. The
    same episodes as one batched call per episode (the tests compare them).

    With ``settle = (tau_policy, tau_sets)`` each option learns on the schedule of its own
    age: an option created in episode ``b`` updates its policy at ``option_alpha *
    settling(e - b, tau_policy)`` and takes negative steps of ``negative_rate * settling(e -
    b, tau_sets, 2)`` in episode ``e`` (:func:`_option_rates`), so a new option learns at the
    full rate while older ones settle."""
    featurize = _featurizer(C)
    n_opt = chain.max_options
    scale = np.asarray(agent.scale[0])
    born = np.zeros((runs, n_opt))          # option 0 exists from the first episode
    seen = np.array([st.created for st in states])

    def with_rates(c, idx, e):
        policy, sets = _option_rates(born[idx], e, scale, settle)
        ag = c["agent"]
        dt = ag.q_w.dtype
        return dict(c, agent=ag._replace(
            option_scale=jnp.asarray(policy, dt),
            options=ag.options._replace(init_rate=jnp.asarray(sets, dt))))
    key = jax.random.PRNGKey(seed)
    ids = np.arange(first_run, first_run + runs)
    fold = jax.jit(jax.vmap(lambda k, e, r: jax.random.fold_in(jax.random.fold_in(k, e), r),
                            in_axes=(None, 0, 0)))

    def key_of(e, r):
        return fold(key, e, r)

    init = jax.jit(jax.vmap(lambda a, k: episode_init(task, cfg, a, k, True)))
    step = jax.jit(lambda c, act: advance(task, cfg, c, act, record=True))
    again_ = jax.jit(lambda c, o, k, m1, m2: restart(task, cfg, c, o, k, m1, m2, record=True))
    rets, steps = np.zeros((runs, episodes)), np.zeros((runs, episodes), int)
    done = np.zeros((runs, episodes), bool)
    completed = np.zeros(runs, int)
    shown = 0
    finals = {}
    for idx in _groups(runs, group):
        real = np.zeros(len(idx), bool)
        real[np.unique(idx, return_index=True)[1]] = True
        run_ids = jnp.asarray(ids[idx])
        e = np.zeros(len(idx), int)
        ag0 = jax.tree.map(lambda x, idx=idx: x[jnp.asarray(idx)], agent)
        if settle is not None:
            ag0 = with_rates({"agent": ag0}, idx, e)["agent"]
        c = init(ag0, key_of(jnp.asarray(e), run_ids))
        active = real.copy()
        while active.any():
            c = step(c, jnp.asarray(active))
            t, fin = np.asarray(c["t"]), np.asarray(c["done"])
            ended = active & (fin | (t >= cfg.max_steps))
            if not ended.any():
                continue
            opts = c["agent"].options
            W, b = np.array(opts.init_w), np.array(opts.init_b)
            P, G = np.array(opts.parent), np.array(opts.gestating)
            ret = np.asarray(c["ret"])
            for lane in np.flatnonzero(ended):
                r = idx[lane]
                rets[r, e[lane]], steps[r, e[lane]] = ret[lane], t[lane]
                done[r, e[lane]] = fin[lane]
                path = np.array(c["path"][lane])    # only the ended run's path leaves
                path[t[lane] + 1:] = path[t[lane]]
                st = states[r]
                chain_update(st, path, int(t[lane]), bool(fin[lane]), featurize, starts, chain,
                             W[lane], b[lane])
                W[lane], b[lane], P[lane], G[lane] = st.init_w, st.init_b, st.parent, st.gestating
                born[r, seen[r]:st.created] = e[lane] + 1     # options it just created
                seen[r] = st.created
            e = e + ended
            completed[idx[real]] = e[real]
            active = real & (e < episodes)
            dt = opts.init_w.dtype
            new = opts._replace(init_w=jnp.asarray(W, dt), init_b=jnp.asarray(b, dt),
                                parent=jnp.asarray(P), gestating=jnp.asarray(G))
            if settle is not None:
                c = with_rates(c, idx, np.minimum(e, episodes - 1))
                new = new._replace(init_rate=c["agent"].options.init_rate)
            c = again_(c, new, key_of(jnp.asarray(np.minimum(e, episodes - 1)), run_ids),
                       jnp.asarray(ended), jnp.asarray(ended & active))
            while progress is not None and shown < int(completed.sum()) // runs:
                shown += 1
                progress(name, shown, episodes)
        for lane in np.flatnonzero(real):
            finals[int(idx[lane])] = jax.tree.map(lambda x, lane=lane: x[lane], c["agent"])
    final = jax.tree.map(lambda *xs: jnp.stack(xs), *[finals[r] for r in range(runs)])
    return final, rets, steps, done


def _episodes(task, cfg, agent, name, runs, episodes, seed, progress, after=None,
              first_run: int = 0, group: int = GROUP, back_to_back: bool = False,
              settle: tuple[float, float] | None = None):
    """``episodes`` batched episodes of ``runs`` agents; ``after(agent, res) -> agent`` runs
    between episodes (skill chaining's bookkeeping; it gets the recorded paths). With
    ``settle = (tau_policy, tau_sets)``, episode ``e`` scales the option policies' rates by
    ``settling(e, tau_policy)`` and the initiation sets' negative steps by
    ``settling(e, tau_sets, 2)`` (:func:`~cst_bayes.options.option.settling`; data, so nothing
    recompiles).

    Run ``r`` (``first_run <= r < first_run + runs``) draws episode ``e``'s key from
    ``fold_in(fold_in(PRNGKey(seed), e), r)``, so a run's episodes do not depend on which other
    runs share its batch (the runs can be split between processes). The runs are batched in
    groups of at most ``group`` (:data:`GROUP`)."""
    prepare = None if settle is None else _settler(settle)
    if after is None and back_to_back:
        return _free_running(task, cfg, agent, name, runs, episodes, seed, progress,
                             first_run, group, prepare)
    if after is None:
        run = jax.jit(jax.vmap(lambda ag, k: episode(task, cfg, ag, k)))
    else:  # the recorded path: batch_episode writes it in place (faster than vmap)
        run = jax.jit(lambda ag, k: batch_episode(task, cfg, ag, k, record=True))
    key = jax.random.PRNGKey(seed)
    ids = jnp.arange(first_run, first_run + runs)
    groups = _groups(runs, group)
    keep = [np.unique(idx, return_index=True)[1] for idx in groups]  # padding dropped

    def join(*xs):
        return jnp.concatenate([x[k] for x, k in zip(xs, keep, strict=True)])

    rets, steps = np.zeros((runs, episodes)), np.zeros((runs, episodes), int)
    done = np.zeros((runs, episodes), bool)
    for e in range(episodes):
        ke = jax.random.fold_in(key, e)
        keys = jax.vmap(lambda r, ke=ke: jax.random.fold_in(ke, r))(ids)
        if prepare is not None:
            agent = prepare(agent, e)
        parts = []
        for idx in groups:
            sel = jnp.asarray(idx)
            parts.append(run(jax.tree.map(lambda x, sel=sel: x[sel], agent), keys[sel]))
        res = jax.tree.map(join, *parts)
        agent = res.agent
        rets[:, e] = np.asarray(res.ret)
        steps[:, e] = np.asarray(res.steps)
        done[:, e] = np.asarray(res.done)
        if after is not None:
            agent = after(agent, res)
        if progress is not None:
            progress(name, e + 1, episodes)
    return agent, rets, steps, done


def _chainer(C, starts, chain: ChainConfig, states: list[ChainState]):
    """The between-episode update of skill-chaining agents (one :class:`ChainState` a run)."""

    featurize = _featurizer(C)

    def after(agent, res):
        opts = agent.options
        W, b = np.array(opts.init_w), np.array(opts.init_b)
        paths, steps, done = np.asarray(res.path), np.asarray(res.steps), np.asarray(res.done)
        for r, st in enumerate(states):
            chain_update(st, paths[r], int(steps[r]), bool(done[r]), featurize, starts, chain,
                         W[r], b[r])
        dt = opts.init_w.dtype
        new = opts._replace(init_w=jnp.asarray(np.stack([s.init_w for s in states]), dt),
                            init_b=jnp.asarray(np.stack([s.init_b for s in states]), dt),
                            parent=jnp.asarray(np.stack([s.parent for s in states])),
                            gestating=jnp.asarray(np.stack([s.gestating for s in states])))
        return agent._replace(options=new)

    return after


def task_replay(skills: list[dict[str, Any]], C: np.ndarray, num_actions: int,
                cfg: AgentConfig = AGENT, passes: int = REPLAY_PASSES,
                replay_alpha: float | None = None) -> jax.Array:
    """``(A, F)`` primitive-action values from ``passes`` episodes of backward experience replay
    of a pair's whole demonstrations on the task's own reward (no option pseudo-reward): the
    side remark of Section 5.3 ("experience replay using the demonstration trajectories to
    initialize their overall task value function")."""
    ids = {s["id"]: s for s in skills}

    def depth(s):
        return 0 if s["parent"] is None else 1 + depth(ids[s["parent"]])

    # root first, each skill's transitions already in reverse time: the goal's reward reaches
    # the demonstrations' starts in one pass
    tr = [s["transitions"] for s in sorted(skills, key=depth)]
    s_ = np.concatenate([t["s"] for t in tr])
    with jax.enable_x64(True):
        n = len(s_)
        T = Transitions(option=jnp.zeros(n, int), phi=jnp.asarray(_phi(s_, C)),
                        action=jnp.asarray(np.concatenate([t["a"] for t in tr])),
                        reward=jnp.asarray(np.concatenate([t["r"] for t in tr])),
                        phi2=jnp.asarray(_phi(np.concatenate([t["s2"] for t in tr]), C)),
                        goal=jnp.zeros(n, bool),
                        done=jnp.asarray(np.concatenate([t["done"] for t in tr])))
        one = make_options(jnp.zeros((1, len(C))), jnp.zeros(1), [-1], num_actions)
        rate = REPLAY_ALPHA if replay_alpha is None else replay_alpha
        out = replay_options(one, T, jnp.asarray(rate_scale(C)), rate, cfg.gamma, 0.0, passes)
    return out.policy_w[0]


def learn(agents: Sequence[str], runs: int, episodes: int, trees: list[list[dict[str, Any]]],
          pinball_map, seed: int = 0, cfg: AgentConfig = AGENT,
          progress: Callable[[str, int, int], None] | None = None,
          replay_alpha: float | None = None, chain: ChainConfig = CHAIN,
          pretrain: int | None = None, precision: str = PRECISION,
          first_run: int = 0, group: int = GROUP, back_to_back: bool = True,
          settled: Sequence[str] = SETTLED) -> dict[str, Any]:
    """Learning curves of each agent: ``{"returns": {name: (runs, episodes)}, "steps": ...,
    "reached": {name: (runs, episodes) bool, the episode ended in the hole},
    "seconds": {name: s}, "chains": {name: [learned skills per run]}, "chain_states":
    {"skill_chaining": [ChainState per run]}}``; runs are vmapped.

    The runs are numbered ``first_run .. first_run + runs - 1``; run ``r``'s episodes depend
    only on ``seed`` and ``r`` (:func:`_episodes`), so runs split between calls give the same
    curves as one call. CST run ``r`` uses tree ``r % len(trees)``. ``pre_learned`` run ``r``
    is given the skills that skill-chaining run ``r`` learned in ``pretrain`` episodes
    (default ``episodes``; the paper: 250) without its top-level values; when
    ``skill_chaining`` is also asked for (before ``pre_learned``), its run lasts
    ``max(episodes, pretrain)`` episodes, its curve is the first ``episodes`` and the
    pre-learned agents get its skills (no second pre-training; the ``chains`` count is then
    after ``pretrain`` episodes). The learners run in ``precision``
    (:data:`PRECISION`), in batches of at most ``group`` runs (:data:`GROUP`); with
    ``back_to_back`` (the default) each run starts its next episode as soon as its own ended,
    otherwise each episode is one batched call that waits for the batch's slowest run. The
    results depend on neither. The agents named in ``settled`` (:data:`SETTLED`) learn on the
    :data:`SETTLE` schedule; skill chaining's options each on their own age's
    (:func:`_chaining_back_to_back`), which needs ``back_to_back``.
    """
    unknown = [a for a in settled if a not in AGENTS or a == "flat"]
    if unknown:
        raise ValueError(f"settled: {unknown} have no options to settle; choose from "
                         f"{[a for a in AGENTS if a != 'flat']}")
    if group < 1:
        raise ValueError(f"group must be >= 1, got {group}")
    dt = _dtype(precision)
    task, C = pinball_task(pinball_map, precision=precision)
    scale = rate_scale(C)
    A = task.num_actions
    F = len(C)
    starts = np.array([[x, y, 0.0, 0.0] for x, y in pinball_map.starts])
    pretrain = episodes if pretrain is None else int(pretrain)
    run_ids = range(first_run, first_run + runs)
    out: dict[str, Any] = {"returns": {}, "steps": {}, "reached": {}, "seconds": {},
                           "chains": {}}
    chained: dict[str, Any] = {}

    def skill_chaining(n_ep, name, prog, q_init=None, settle=None):
        states = [ChainState.start(chain.max_options, F) for _ in range(runs)]
        one = make_options(jnp.zeros((chain.max_options, F)),
                           jnp.full(chain.max_options, NEVER), np.full(chain.max_options, -1),
                           A, gestating=states[0].gestating)
        agent = jax.vmap(lambda o: make_agent(o, A, scale))(_cast(_stack([one] * runs), dt))
        if q_init is not None:  # (runs, A, F): the primitive actions' initial values
            agent = agent._replace(q_w=agent.q_w.at[:, :A].set(q_init.astype(dt)))
        if back_to_back:
            agent, rets, steps, done = _chaining_back_to_back(
                task, cfg, agent, name, runs, n_ep, seed, prog, first_run, group, C, starts,
                chain, states, settle)
        elif settle is not None:
            raise ValueError("settled skill chaining needs back_to_back=True")
        else:
            agent, rets, steps, done = _episodes(task, cfg, agent, name, runs, n_ep, seed,
                                                 prog, after=_chainer(C, starts, chain, states),
                                                 first_run=first_run, group=group)
        return agent, rets, steps, done, states

    for name in agents:
        t0 = time.perf_counter()
        with jax.enable_x64(True):
            if name == "cst":
                pad = max(len(t) for t in trees)
                sets = [cst_options(t, C, A, cfg, pad_to=pad, replay_alpha=replay_alpha)
                        for t in trees]
                opts = _stack([sets[r % len(sets)] for r in run_ids])
            elif name == "flat":
                one = make_options(jnp.zeros((0, F)), jnp.zeros(0), np.zeros(0, int), A)
                opts = _stack([one] * runs)
            elif name == "skill_chaining":
                # one run serves both when the pre-learned agents need more episodes: its first
                # `episodes` are exactly a shorter run's (each episode's key is fold_in(seed, e))
                n = max(episodes, pretrain) if "pre_learned" in agents else episodes
                agent, rets, steps, done, states = skill_chaining(
                    n, name, progress, settle=SETTLE if name in settled else None)
                chained[name] = (n, agent, states)
                out["returns"][name], out["steps"][name] = rets[:, :episodes], steps[:, :episodes]
                out["reached"][name] = done[:, :episodes]
                out["chains"][name] = [int(s.learned().sum()) for s in states]
                out.setdefault("chain_states", {})[name] = states
                out["seconds"][name] = time.perf_counter() - t0
                continue
            elif name == "replay_chaining":
                # Section 5.3's side remark: replay the whole demonstrations into the task's
                # (primitive-action) values, then skill chaining
                flat_q = [task_replay(t, C, A, cfg) for t in trees]
                q0 = jnp.stack([flat_q[r % len(flat_q)] for r in run_ids])
                agent, rets, steps, done, states = skill_chaining(
                    episodes, name, progress, q0, settle=SETTLE if name in settled else None)
                out["returns"][name], out["steps"][name] = rets, steps
                out["reached"][name] = done
                out["chains"][name] = [int(s.learned().sum()) for s in states]
                out["seconds"][name] = time.perf_counter() - t0
                continue
            elif name == "pre_learned":
                if "skill_chaining" in chained and chained["skill_chaining"][0] == pretrain:
                    _, sc_agent, states = chained["skill_chaining"]
                else:
                    sc_agent, _, _, _, states = skill_chaining(
                        pretrain, "pre-training", progress,
                        settle=SETTLE if "skill_chaining" in settled else None)
                learned = np.stack([s.learned() for s in states])
                o = sc_agent.options
                opts = o._replace(
                    init_b=jnp.where(jnp.asarray(learned), o.init_b, NEVER),
                    gestating=jnp.zeros_like(o.gestating), init_rate=None)
                out["chains"][name] = [int(x) for x in learned.sum(axis=1)]
            else:
                raise ValueError(f"unknown agent {name!r}; choose from {AGENTS}")
            agent = jax.vmap(lambda o: make_agent(o, A, scale))(_cast(opts, dt))
            _, rets, steps, done = _episodes(task, cfg, agent, name, runs, episodes, seed,
                                             progress, first_run=first_run, group=group,
                                             back_to_back=back_to_back,
                                             settle=SETTLE if name in settled else None)
        out["returns"][name] = rets
        out["steps"][name] = steps
        out["reached"][name] = done
        out["seconds"][name] = time.perf_counter() - t0
    return out
