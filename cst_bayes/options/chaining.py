"""Skill chaining (Konidaris & Barto 2009b): options discovered back from the goal.

The agent's episodes run in JAX (:func:`~cst_bayes.options.agent.episode` with
``record=True``); this module is the between-episode bookkeeping, in NumPy, one run at a time:

* **The chain.** Option 0's goal is the task's goal (its ``parent`` is -1). When an option's
  initiation set has been learned (its gestation ended), a new option is created whose goal is
  that initiation set (``parent`` = that option), until some learned initiation set holds every
  start state or ``max_options`` exist. Option 0 exists from the first episode.
* **Gestation.** A new option is *gestating*: the top level cannot choose it, but its policy
  learns from every transition (intra-option, off-policy; :class:`~.option.OptionSet`'s
  ``gestating``). Each episode whose path enters the option's goal gives training examples for
  its initiation classifier: the ``window`` states before the first entry are positives (the
  goal was reached from them within ``window`` steps), the states before those are negatives
  (it was not). The gestation lasts ``gestation`` episodes counted from the first episode whose
  path enters the option's goal (``ChainConfig.count="episodes"``, the default), or until
  ``gestation`` episodes have entered it (``count="goal_episodes"``); then a logistic-regression
  classifier is fitted on the examples so far (:func:`cst_bayes.trees.skill.fit_initiation`,
  balanced classes) and the option becomes available; afterwards only new negatives change it
  (time-outs in :func:`~.agent.episode`), as for the CST agents.

**Why gestation counts episodes** (docs/options.md): in Konidaris & Barto (2009b) an option is
created when its goal is first reached and gestates for a number of *episodes*, learning its
policy and collecting examples meanwhile; the CST paper's Section 2.3 describes the same cost
("several episodes for a new skill to be learned followed by another several episodes to learn
its initiation set"). Counting only goal-reaching episodes (``count="goal_episodes"``) is
stricter: with a step cap that a flat learner rarely beats on Pinball, the first option never
finishes gestating and skill chaining learns no skill at all.

Further choices: positives and negatives come from the on-policy path as above (the "states
visited before the goal"), each episode's negatives are thinned to at most ``max_negatives``
evenly spaced states (bounding the classifier's cost), and option 0 is created at the first
episode instead of at the first goal reach (its gestation counts from the first goal entry
either way, so its classifier is the same; its policy merely starts learning earlier).

>>> st = ChainState.start(max_options=3, num_features=2)
>>> st.created, st.parent.tolist()
(1, [-1, -1, -1])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["ChainConfig", "ChainState", "goal_entry", "chain_update"]

NEVER = -1e6
"""Intercept of an option that does not exist yet (no state is in its initiation set)."""


class ChainConfig(NamedTuple):
    """Skill-chaining settings.

    Attributes:
        max_options: options a chain may hold.
        gestation: the gestation's length in episodes (see ``count``).
        window: steps before a goal entry whose states are positives.
        max_negatives: per episode, at most this many (evenly spaced) negatives are kept.
        count: ``"episodes"``: the gestation ends ``gestation`` episodes after the first that
            entered the option's goal (that one included); ``"goal_episodes"``: after
            ``gestation`` episodes that entered it.
    """

    max_options: int = 8
    gestation: int = 10
    window: int = 100
    max_negatives: int = 200
    count: str = "episodes"


@dataclass
class ChainState:
    """One run's chain: per option its initiation classifier, parent, status and examples."""

    init_w: np.ndarray
    init_b: np.ndarray
    parent: np.ndarray
    gestating: np.ndarray
    created: int
    episodes_with_data: np.ndarray
    episodes_since_entry: np.ndarray
    positives: list[list[np.ndarray]] = field(default_factory=list)
    negatives: list[list[np.ndarray]] = field(default_factory=list)
    complete: bool = False

    @classmethod
    def start(cls, max_options: int, num_features: int) -> ChainState:
        """A chain holding only option 0 (gestating, goal = the task's goal)."""
        gest = np.zeros(max_options, bool)
        gest[0] = True
        return cls(np.zeros((max_options, num_features)), np.full(max_options, NEVER),
                   np.full(max_options, -1), gest, 1, np.zeros(max_options, int),
                   np.zeros(max_options, int),
                   [[] for _ in range(max_options)], [[] for _ in range(max_options)])

    def learned(self) -> np.ndarray:
        """``(max_options,)`` bool: options whose initiation set has been fitted."""
        idx = np.arange(len(self.parent))
        return (idx < self.created) & ~self.gestating


def goal_entry(phi_path: np.ndarray, steps: int, done: bool, parent: int, init_w: np.ndarray,
               init_b: np.ndarray) -> int | None:
    """The first index ``t >= 1`` of the path at which an option's goal holds, or None.

    A root's goal (``parent = -1``) is the task's end: index ``steps`` when ``done``. Otherwise
    the goal is the parent's initiation set (``init_w[parent] . phi + init_b[parent] > 0``); a
    path that starts inside it gives no entry.
    """
    if parent < 0:
        return steps if done and steps >= 1 else None
    inside = phi_path[: steps + 1] @ init_w[parent] + init_b[parent] > 0
    if inside[0]:
        return None
    hits = np.flatnonzero(inside)
    return int(hits[0]) if len(hits) else None


def chain_update(st: ChainState, path: np.ndarray, steps: int, done: bool,
                 featurize: Callable[[np.ndarray], np.ndarray], starts: np.ndarray,
                 cfg: ChainConfig | None = None,
                 current_w: np.ndarray | None = None,
                 current_b: np.ndarray | None = None) -> ChainState:
    """One episode's bookkeeping for one run (see the module docstring).

    Args:
        st: the run's chain (updated in place and returned).
        path: ``(max_steps + 1, d)`` observations of the episode.
        steps: its length.
        done: whether it reached the task's goal.
        featurize: ``(n, d) -> (n, F)`` the features the classifiers read (called on the whole
            path and on ``starts``: two fixed shapes).
        starts: ``(S, d)`` the task's start observations (the chain is complete when a learned
            initiation set holds all of them).
        cfg: the settings (default :class:`ChainConfig`'s).
        current_w, current_b: the agent's current initiation classifiers (learned ones change
            online by negatives); copied into ``st`` first.
    """
    from cst_bayes.trees.skill import fit_initiation

    cfg = ChainConfig() if cfg is None else cfg
    if cfg.count not in ("episodes", "goal_episodes"):
        raise ValueError(f"ChainConfig.count must be 'episodes' or 'goal_episodes', got "
                         f"{cfg.count!r}")
    if current_w is not None:
        learned = st.learned()
        st.init_w[learned] = current_w[learned]
        st.init_b[learned] = current_b[learned]
    phi = featurize(path)[: steps + 1]  # the whole (fixed-shape) path: one compiled featurizer
    for i in range(st.created):
        if not st.gestating[i]:
            continue
        t = goal_entry(phi, steps, done, int(st.parent[i]), st.init_w, st.init_b)
        if t is not None:
            lo = max(0, t - cfg.window)
            st.positives[i].append(phi[lo:t])
            neg = phi[:lo]
            if len(neg) > cfg.max_negatives:
                neg = neg[np.linspace(0, len(neg) - 1, cfg.max_negatives).astype(int)]
            st.negatives[i].append(neg)
            st.episodes_with_data[i] += 1
        if st.episodes_with_data[i] > 0:
            st.episodes_since_entry[i] += 1
        counted = (st.episodes_since_entry[i] if cfg.count == "episodes"
                   else st.episodes_with_data[i])
        if counted < cfg.gestation:   # (with "goal_episodes" it only grows on an entry)
            continue
        pos = np.concatenate(st.positives[i])
        negs = np.concatenate(st.negatives[i])
        clf = fit_initiation(pos, negs)
        if clf is None:
            st.init_w[i], st.init_b[i] = 0.0, 1e6
        else:
            st.init_w[i], st.init_b[i] = clf.coef_[0], clf.intercept_[0]
        st.gestating[i] = False
        st.positives[i], st.negatives[i] = [], []
        phi_s = featurize(starts)
        learned = st.learned()
        covered = (phi_s @ st.init_w[learned].T + st.init_b[learned] > 0).any(axis=1).all()
        if covered:
            st.complete = True
        elif st.created < cfg.max_options:
            j = st.created
            st.parent[j] = i
            st.gestating[j] = True
            st.created += 1
    return st
