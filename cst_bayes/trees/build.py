"""Merging skill chains into skill forests (Section 4, Figure 7, Section 8): the build.

**What is compared.** Two segments ``a`` and ``b`` (or a tree node, whose statistics are the
sum over the segments merged into it, and a new segment) may become one skill when they use the
same abstraction, pass the boundary test (:mod:`cst_bayes.trees.overlap`), and

    log P(merged)  = Eq. 12 on A_a + A_b, b_a + b_b, R_a + R_b, n_a + n_b
    log P(separate) = Eq. 12 on the block basis [Phi_a 0; 0 Phi_b] (Eq. 15)

favours the merge. Both are the probability of the same data, so they compare directly; the
separate model has twice the basis functions and pays Eq. 12's Bayesian penalty for it.

**Statistics.** Merging uses the *merge* model and basis (``[merge]``: the paper's 5th or 3rd
order Fourier, with its own noise prior and ``delta``), segmentation the low-order one. Each
segment's merge statistics (``Segment.merge_stats``) are accumulated by
:func:`cst_bayes.segment` in one extra scan over the merge features of the steps
already read, so merging never re-reads a segment's data (Section 4, last paragraph). The cost:
the merge features of the whole demonstration (``T x |Q| x m_merge`` floats, computed once) and
one ``O(T m_merge^2)`` scan; only the segmentation's statistics enter the ``O(T^2)`` evidence
computations. Stored per segment: ``O(m_merge^2)`` numbers.

**Chains into a tree** (Figure 7). A chain is merged from its final segment backwards. At each
step the candidates are the children of the node the previous segment merged into (for the final
segment: the roots of every tree in the forest, Section 8). With candidates ``c_1..c_J`` and the
new segment ``s`` the hypotheses are "no merge" and "``s`` merges with ``c_j``" for every ``c_j``
of the same abstraction that passes the overlap test; each is scored as the probability of the
data of *all* ``J + 1`` segments (a block basis with one block per skill and one noise variance,
Eq. 15 generalised), so every case is over the same data and comparable (Section 4). The most
likely wins (ties: no merge). On "no merge" the rest of the chain branches off at that node (or
starts a new tree at the root level); with one candidate this is exactly the pairwise Eq. 12
versus Eq. 15 test.

**Alignment**: :mod:`cst_bayes.trees.alignment`.

**Before merging**, wait skills are excised (:mod:`cst_bayes.trees.waits`, footnote 7) when
``[merge] excise_waits`` is on.

Example: returns that grow with ``x`` in two demonstrations and fall in a third (gamma = 0, so
the target is the reward itself): the first two merge, the third starts a second tree.

>>> import numpy as np, pandas as pd
>>> from cst_bayes import CSTConfig, Demonstration, MergeConfig, SkillChain
>>> prior = {"delta": 1e-4, "sigma2_v": 0.01, "beta_v": 1.0}
>>> config = CSTConfig(model_options={**prior, "gamma": 0.0},
...     merge=MergeConfig(model_options=prior),
...     abstractions=[{"name": "pos", "columns": ["x"], "basis": "fourier", "ranges": [[0, 1]]}])
>>> library, model = config.build_merge_library(), config.build_merge_model()
>>> rng, x = np.random.default_rng(0), np.linspace(0, 1, 40)
>>> forest = SkillForest()
>>> for name, slope in [("a", 2.0), ("b", 2.0), ("c", -3.0)]:
...     frame = pd.DataFrame({"x": x, "reward": slope * x + rng.normal(0, 0.1, 40)})
...     chain = SkillChain.from_labels([0], ["pos"], 40, demo=name)
...     forest = merge_chain(forest, chain, Demonstration(frame, name=name), library, model,
...                          config.merge)
>>> [[s.demo for s in node.segments] for node in forest.nodes.values()]
[['a', 'b'], ['c']]
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import pandas as pd

from cst_bayes.config import CSTConfig, MergeConfig, as_config
from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.runtime.cores import thread_map
from cst_bayes.runtime.precision import float64
from cst_bayes.segmentation.chain import Segment, SkillChain
from cst_bayes.segmentation.pipeline import segment
from cst_bayes.trees.alignment import alignment_log_bias
from cst_bayes.trees.decision import MergeDecision, decide
from cst_bayes.trees.forest import SkillForest
from cst_bayes.trees.node import SegmentRef, SkillNode
from cst_bayes.trees.overlap import overlap_test
from cst_bayes.trees.states import ScaledStates
from cst_bayes.trees.waits import ExcisedWait, excise_waits

__all__ = ["merge_chain", "build_tree"]


def _with_merge_stats(chain: SkillChain, demo: Demonstration, library, model) -> list[Segment]:
    """The chain's segments, computing missing merge statistics (one scan; re-reads data)."""
    segs = list(chain.segments)
    if all(s.merge_stats is not None for s in segs):
        return segs
    tiling, pos, index = [], 0, []
    for s in segs:
        if s.start > pos:
            tiling.append((pos, s.start, 0))
        index.append(len(tiling))
        tiling.append((s.start, s.end, library.index(s.abstraction)))
        pos = s.end
    if pos < demo.num_steps:
        tiling.append((pos, demo.num_steps, 0))
    stats = segment_stats(model, library.features(demo), model.targets_of(demo), tiling)
    return [dataclasses.replace(s, merge_stats=stats[i]) for s, i in zip(segs, index, strict=True)]


@float64
def merge_chain(
    forest: SkillForest,
    chain: SkillChain,
    demo: Demonstration,
    library,
    model,
    merge: MergeConfig | None = None,
    overlap: str | Callable | None = None,
) -> SkillForest:
    """Merge one skill chain into a forest (Figure 7, backwards from the final segment).

    Args:
        forest: the forest so far (``SkillForest()`` for none).
        chain: the new chain; its segments' ``merge_stats`` are used (computed from ``demo``
            with one scan if missing).
        demo: the chain's demonstration (for the overlap test, waits, skills and plots).
        library: the merge-basis abstraction library (``CSTConfig.build_merge_library``).
        model: the merge model (``CSTConfig.build_merge_model``).
        merge: the ``[merge]`` settings (overlap test, wait excision); default ``MergeConfig()``.
        overlap: overrides ``merge.overlap`` (a name or a callable).

    Returns:
        A new forest (the input is not modified) with the chain merged, its decisions appended
        to ``decisions`` and its excised waits to ``excised``.
    """
    merge = merge if merge is not None else MergeConfig()
    test = overlap_test(overlap if overlap is not None else merge.overlap)
    name = chain.demo or demo.name
    if name in forest.demos:
        raise DemonstrationError(f"a demonstration named {name!r} is already in the forest; "
                                 "give each demonstration a unique name")
    missing = sorted({s.abstraction for s in chain.segments} - set(library.names))
    if missing:
        raise ConfigError(f"{name}: abstraction(s) {missing} are not in the merge library "
                          f"{list(library.names)}")
    template = type(model.init(1))
    untyped = sorted(i for i, n in forest.nodes.items() if not isinstance(n.merge_stats, template))
    if untyped:
        raise CSTError(f"skill(s) {untyped} carry no {template.__name__} merge statistics; read "
                       "the forest with SkillForest.from_json(text, model=merge_model) and the "
                       "same [merge] model to merge more chains into it")
    excised: list[ExcisedWait] = []
    if merge.excise_waits:
        chain, excised = excise_waits(chain, demo, library, merge.wait_tolerance)
    segs = _with_merge_stats(chain, demo, library, model)
    demos = {**forest.demos, name: demo}
    states = ScaledStates(demos, library)
    nodes = dict(forest.nodes)
    roots = list(forest.roots)
    decisions: list[MergeDecision] = []
    order = list(reversed(segs))
    candidates, at, level = list(roots), None, 0
    while level < len(order) and candidates:
        seg = order[level]
        decision = decide(seg, name, candidates, nodes, states, model, test, level, at)
        decisions.append(decision)
        if decision.chosen is None:
            break
        node = nodes[decision.chosen]
        stats = model.merge(node.merge_stats, seg.merge_stats)
        nodes[node.id] = dataclasses.replace(
            node, segments=(*node.segments, SegmentRef(name, seg.start, seg.end)),
            merge_stats=stats, n=node.n + seg.n,
            log_evidence=float(model.log_evidence(stats, node.n + seg.n)))
        at, candidates, level = node.id, list(nodes[node.id].children), level + 1
    next_id = max(nodes, default=-1) + 1
    parent = at
    for seg in order[level:]:
        new = SkillNode(next_id, seg.abstraction, (SegmentRef(name, seg.start, seg.end),),
                        seg.merge_stats, seg.n, float(model.log_evidence(seg.merge_stats, seg.n)),
                        parent=parent)
        nodes[next_id] = new
        if parent is None:
            roots.append(next_id)
        else:
            nodes[parent] = dataclasses.replace(nodes[parent],
                                                children=(*nodes[parent].children, next_id))
        parent, next_id = next_id, next_id + 1
    return dataclasses.replace(
        forest, nodes=nodes, roots=tuple(roots), decisions=(*forest.decisions, *decisions),
        excised=(*forest.excised, *excised), demos=demos,
        library=forest.library if forest.library is not None else library, skills={})


@float64
def build_tree(
    demos: Iterable[Demonstration | pd.DataFrame],
    config: CSTConfig | str | Path,
    method: str = "online",
    actions: Sequence[str] | None = None,
    align: bool | None = None,
    seed: int | None = None,
    progress: Callable[[str, SkillChain], None] | None = None,
    library=None,
) -> SkillForest:
    """Segment demonstrations and merge them, one after another, into a forest of skill trees.

    Without the alignment bias the demonstrations are segmented first, side by side in
    threads (:func:`cst_bayes.runtime.cores.thread_map`; the chains do not depend on it), then
    merged in order; with it, each segmentation needs the forest so far and they run in turn.

    Args:
        demos: the demonstrations (DataFrames are read with the config's columns, named
            ``demo0``, ``demo1``, ...). Names must be unique.
        config: a :class:`~cst_bayes.CSTConfig` or the path of a TOML config; supplies both
            models, the detector settings and ``[merge]`` (defaults when the config has none).
            The forest records it resolved (:meth:`~cst_bayes.CSTConfig.resolved`): every
            default, ``[merge]`` included, and any value estimated from the demonstrations
            (pooled over all of them) written out.
        method: the detector, ``"online"`` (Figure 4) or ``"exact"``.
        actions: action columns for the skills' policies (default: the config's
            ``[columns] actions``; none there: no policies).
        align: use the alignment bias (default: when ``[merge] alignment_variance`` is set).
        seed: the online detector's seed (default ``config.seed``).
        progress: called with ``(demo name, chain)`` after each segmentation.
        library: the segmentation library, when already built (default
            ``config.build_library()``); the merge library is the same with ``[merge] order``.

    Returns:
        The :class:`SkillForest`, with a :class:`~cst_bayes.trees.skill.Skill` fitted per node.
    """
    config = as_config(config)
    demos = [config.demonstration(d, f"demo{i}") for i, d in enumerate(demos)]
    if not demos:
        raise DemonstrationError("build_tree: no demonstrations given")
    names = [d.name for d in demos]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise DemonstrationError(f"build_tree: demonstration names repeat: {dupes}; give each "
                                 "a unique name")
    config = config.resolved(demos, merge=True)  # the forest records every setting used
    merge = config.merge_settings
    library = library if library is not None else config.build_library()
    merge_library = library.with_options(order=merge.order)
    model, merge_model = config.build_model(), config.build_merge_model()  # built once
    align = merge.alignment_variance is not None if align is None else align
    if align and merge.alignment_variance is None:
        raise ConfigError("alignment requested but [merge] alignment_variance is not set")
    forest = SkillForest(config=config.to_dict())
    def segmented(demo: Demonstration, log_bias=None) -> SkillChain:
        return segment(demo, config, method=method, seed=seed, with_merge=True,
                       log_bias=log_bias, library=library, model=model)

    # without the alignment bias the segmentations are independent of the forest: one per
    # core, in threads (cst_bayes.runtime.cores), then merged in order as before
    chains = None if align else thread_map(segmented, demos)
    for i, demo in enumerate(demos):
        if chains is not None:
            chain = chains[i]
        else:
            log_bias = None
            if forest.nodes:
                log_bias = alignment_log_bias(forest, demo, library, merge.alignment_variance)
            chain = segmented(demo, log_bias)
        if progress is not None:
            progress(demo.name, chain)
        forest = merge_chain(forest, chain, demo, merge_library, merge_model, merge)
    actions = actions if actions is not None else (config.action_columns or None)
    return forest.fit_skills(actions=actions, model=merge_model, policy_order=merge.policy_order,
                             folds=merge.policy_folds)
