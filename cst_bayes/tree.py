"""Merging skill chains into skill trees and forests (Section 4, Figure 7, Section 8).

**What is compared.** Two segments ``a`` and ``b`` (or a tree node, whose statistics are the
sum over the segments merged into it, and a new segment) may become one skill when they use the
same abstraction, pass the boundary test (:mod:`cst_bayes.overlap`), and

    log P(merged)  = Eq. 12 on A_a + A_b, b_a + b_b, R_a + R_b, n_a + n_b
    log P(separate) = Eq. 12 on the block basis [Phi_a 0; 0 Phi_b] (Eq. 15)

favours the merge. Both are the probability of the same data, so they compare directly; the
separate model has twice the basis functions and pays Eq. 12's Bayesian penalty for it.

**Statistics.** Merging uses the *merge* model and basis (``[merge]``: the paper's 5th or 3rd
order Fourier, with its own noise prior and ``delta``), segmentation the low-order one. Each
segment's merge statistics (``Segment.merge_stats``) are accumulated by
:func:`cst_bayes.segmentation.segment` in one extra scan over the merge features of the steps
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

**Before merging**, wait skills are excised (:mod:`cst_bayes.waits`, footnote 7) when
``[merge] excise_waits`` is on.

**Alignment** (end of Section 4). :func:`build_tree` segments the demonstrations one after
another; from the second on, the changepoint prior is multiplied by a mixture of isotropic
Gaussians (:class:`~cst_bayes.inference.bias.GaussianMixtureBias`, variance ``[merge]
alignment_variance``) centred at every changepoint of the chains already in the forest. The space
is each abstraction's *scaled* state (columns mapped to [0, 1] by their declared ranges,
:func:`~cst_bayes.overlap.abstraction_states`): a changepoint at step ``c`` of an earlier
demonstration, ending a segment of abstraction ``a``, gives a centre at that demonstration's
scaled ``a``-state at ``c`` (the place that skill's goal was reached), and the new
demonstration's density at step ``t`` is evaluated on its own scaled ``a``-state at ``t``. All
centres have equal weight: ``log_bias[t] = log (1/K) sum_k N(sigma_{a_k}(s_t); c_k, var I)``.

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
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np
import pandas as pd
import scipy.linalg
from jax.scipy.special import logsumexp

from cst_bayes.chain import Segment, SkillChain, _stats_from_json, _stats_to_json
from cst_bayes.config import CSTConfig, MergeConfig
from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import ConfigError, CSTError, DemonstrationError, PluginError
from cst_bayes.inference.evidence import segment_stats
from cst_bayes.overlap import OverlapTest, abstraction_states, get_overlap_test
from cst_bayes.skill import Skill
from cst_bayes.waits import ExcisedWait, excise_waits

__all__ = ["SegmentRef", "SkillNode", "MergeHypothesis", "MergeDecision", "SkillTree",
           "SkillForest", "block_diagonal_stats", "log_evidence_blocks", "merge_chain",
           "alignment_log_bias", "build_tree", "abstraction_states"]


# -- evidence of a partition of segments into skills ------------------------------------------
def block_diagonal_stats(stats: Sequence[Any]) -> Any:
    """The statistics of the block basis ``diag(Phi_1, ..., Phi_K)`` (Eq. 15 for ``K = 2``).

    Each segment gets its own copy of the basis, non-zero only on its own steps. For additive
    statistics (sums over steps) this is exact field by field: matrices (``A``, and the inverse
    ``P`` of ``A + lambda I``, which is block diagonal too) become block diagonal, vectors
    (``b``) are stacked, scalars (``logdet``, ``sum_r2``) add. Per-step traces (``z``, ``tr1``,
    ``tr2``) are carried along the same way but no evidence reads them.
    """
    first = stats[0]
    if not hasattr(first, "_fields"):
        raise PluginError(f"block statistics need NamedTuple statistics, got {type(first)}")
    out = {}
    for name in first._fields:
        xs = [np.asarray(getattr(s, name), dtype=float) for s in stats]
        nd = xs[0].ndim
        if nd == 0:
            out[name] = np.sum(xs)
        elif nd == 1:
            out[name] = np.concatenate(xs)
        elif nd == 2:
            out[name] = scipy.linalg.block_diag(*xs)
        else:
            raise PluginError(f"statistic {name!r} has {nd} dimensions; block statistics "
                              "handle scalars, vectors and matrices")
    return type(first)(**out)


def log_evidence_blocks(model, stats: Sequence[Any], ns: Sequence[int]) -> float:
    """log P(data of all groups), each group with its own weights and one noise variance.

    One group is Eq. 12; two are the model's Eq. 15 (``log_evidence_separate``); more use
    :func:`block_diagonal_stats` (a model may provide ``log_evidence_blocks(stats, ns)`` to
    override). This is the quantity compared between merge hypotheses at a branch.
    """
    if len(stats) != len(ns) or not stats:
        raise ValueError("need one n per group and at least one group")
    if len(stats) == 1:
        return float(model.log_evidence(stats[0], ns[0]))
    if len(stats) == 2:
        return float(model.log_evidence_separate(stats[0], stats[1], ns[0], ns[1]))
    custom = getattr(model, "log_evidence_blocks", None)
    if custom is not None:
        return float(custom(list(stats), list(ns)))
    block = block_diagonal_stats(stats)
    block = type(block)(*(jnp.asarray(x) for x in block))
    return float(model.log_evidence(block, float(np.sum(ns))))


# -- records ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SegmentRef:
    """Where a piece of a skill came from: steps ``[start, end)`` of demonstration ``demo``."""

    demo: str
    start: int
    end: int

    @property
    def n(self) -> int:
        return self.end - self.start

    def to_dict(self) -> dict[str, Any]:
        return {"demo": self.demo, "start": self.start, "end": self.end}


@dataclasses.dataclass(frozen=True)
class SkillNode:
    """A node of a skill tree: one skill and the segments merged into it.

    Attributes:
        id: unique in its forest.
        abstraction: the abstraction's name.
        segments: the segments merged into it, in merge order.
        merge_stats: the merge model's statistics summed over ``segments``.
        n: total steps.
        log_evidence: Eq. 12 of ``merge_stats`` under the merge model.
        parent: the successor skill (the one whose initiation set is this skill's goal), or
            None for a root.
        children: the skills that lead into this one.
    """

    id: int
    abstraction: str
    segments: tuple[SegmentRef, ...]
    merge_stats: Any
    n: int
    log_evidence: float
    parent: int | None = None
    children: tuple[int, ...] = ()

    @property
    def demos(self) -> list[str]:
        return list(dict.fromkeys(s.demo for s in self.segments))

    def to_dict(self, with_stats: bool = True) -> dict[str, Any]:
        out = {"id": self.id, "parent": self.parent, "children": list(self.children),
               "abstraction": self.abstraction, "n": self.n,
               "log_evidence": self.log_evidence,
               "segments": [s.to_dict() for s in self.segments]}
        if with_stats:
            out["merge_stats"] = _stats_to_json(self.merge_stats)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], model=None) -> SkillNode:
        return cls(id=int(d["id"]), abstraction=d["abstraction"],
                   segments=tuple(SegmentRef(s["demo"], int(s["start"]), int(s["end"]))
                                  for s in d["segments"]),
                   merge_stats=_stats_from_json(d.get("merge_stats"), model),
                   n=int(d.get("n", sum(int(s["end"]) - int(s["start"])
                                        for s in d["segments"]))),
                   log_evidence=float(d.get("log_evidence", float("nan"))),
                   parent=None if d.get("parent") is None else int(d["parent"]),
                   children=tuple(int(c) for c in d.get("children", ())))


@dataclasses.dataclass(frozen=True)
class MergeHypothesis:
    """One case compared at a merge decision.

    Attributes:
        candidate: the node the segment would merge into; None for "no merge".
        candidate_abstraction: that node's abstraction (None for "no merge").
        log_prob: log P(data of the segment and every candidate | this case); NaN when the
            abstractions differ (the case is not defined).
        overlap: the boundary test's verdict (None for "no merge" or differing abstractions).
        eligible: whether the case could be chosen (same abstraction and overlap).
    """

    candidate: int | None
    candidate_abstraction: str | None
    log_prob: float
    overlap: bool | None
    eligible: bool

    @property
    def reason(self) -> str:
        if self.candidate is None:
            return "no merge"
        if self.overlap is None:
            return "abstraction differs"
        return "merge" if self.overlap else "no overlap"


@dataclasses.dataclass(frozen=True)
class MergeDecision:
    """The comparison made for one segment of a chain being merged.

    Attributes:
        demo: the chain's demonstration.
        start: the segment's first step.
        end: its last step + 1.
        abstraction: its abstraction.
        level: 0 for the chain's final segment, 1 for the one before, ...
        at: the node whose children were the candidates; None at the forest's roots.
        hypotheses: "no merge" first, then one per candidate.
        chosen: the node merged into, or None.
    """

    demo: str
    start: int
    end: int
    abstraction: str
    level: int
    at: int | None
    hypotheses: tuple[MergeHypothesis, ...]
    chosen: int | None

    def rows(self) -> list[dict[str, Any]]:
        best = self.hypotheses[0].log_prob
        return [{"demo": self.demo, "start": self.start, "end": self.end,
                 "abstraction": self.abstraction, "level": self.level, "at": self.at,
                 "candidate": h.candidate, "candidate_abstraction": h.candidate_abstraction,
                 "case": h.reason, "log_prob": h.log_prob,
                 "log_odds_vs_no_merge": h.log_prob - best,
                 "eligible": h.eligible, "chosen": h.candidate == self.chosen}
                for h in self.hypotheses]

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hypotheses"] = [
            {**dataclasses.asdict(h), "log_prob": None if np.isnan(h.log_prob) else h.log_prob}
            for h in self.hypotheses
        ]
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MergeDecision:
        hyps = tuple(MergeHypothesis(
            candidate=h["candidate"], candidate_abstraction=h["candidate_abstraction"],
            log_prob=float("nan") if h["log_prob"] is None else float(h["log_prob"]),
            overlap=h["overlap"], eligible=bool(h["eligible"])) for h in d["hypotheses"])
        return cls(demo=d["demo"], start=int(d["start"]), end=int(d["end"]),
                   abstraction=d["abstraction"], level=int(d["level"]), at=d["at"],
                   hypotheses=hyps, chosen=d["chosen"])


# -- trees and forests ------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SkillTree:
    """One tree of a forest: a root skill (reaching the task goal) and the skills leading to it.

    Attributes:
        root: the root's id.
        nodes: every node of this tree, by id.
    """

    root: int
    nodes: Mapping[int, SkillNode]

    @property
    def skills(self) -> list[SkillNode]:
        """Nodes breadth first from the root (children in merge order)."""
        out, queue = [], [self.root]
        while queue:
            node = self.nodes[queue.pop(0)]
            out.append(node)
            queue.extend(node.children)
        return out

    def __len__(self) -> int:
        return len(self.nodes)

    def depth(self, node_id: int) -> int:
        d, node = 0, self.nodes[node_id]
        while node.parent is not None:
            d, node = d + 1, self.nodes[node.parent]
        return d

    @property
    def demos(self) -> list[str]:
        return list(dict.fromkeys(s.demo for n in self.skills for s in n.segments))

    def to_dataframe(self) -> pd.DataFrame:
        """One row per skill of this tree (the columns of :meth:`SkillForest.to_dataframe`)."""
        return pd.DataFrame(_tree_rows(self, 0)).drop(columns="tree")

    def chain_of(self, demo: str) -> list[SkillNode]:
        """The skills demonstration ``demo`` went through, in time order."""
        nodes = [(min(s.start for s in n.segments if s.demo == demo), n)
                 for n in self.nodes.values() if any(s.demo == demo for s in n.segments)]
        return [n for _, n in sorted(nodes, key=lambda p: p[0])]


def _tree_rows(tree: SkillTree, index: int) -> list[dict[str, Any]]:
    return [{"id": n.id, "tree": index, "parent": n.parent, "depth": tree.depth(n.id),
             "abstraction": n.abstraction, "demos": n.demos,
             "segments": [f"{s.demo}[{s.start}:{s.end}]" for s in n.segments],
             "num_segments": len(n.segments), "n": n.n, "log_evidence": n.log_evidence}
            for n in tree.skills]


@dataclasses.dataclass(frozen=True)
class SkillForest:
    """The result of merging demonstrations: one tree per distinct task goal (Section 8).

    Attributes:
        nodes: every skill node, by id (ids are unique across the forest).
        roots: the root of each tree, in creation order.
        decisions: every merge comparison made, in order.
        excised: the wait segments removed before merging (footnote 7).
        demos: the demonstrations merged so far, by name (not serialised).
        library: the merge-basis abstraction library (not serialised).
        skills: fitted :class:`~cst_bayes.skill.Skill` per node id (see :meth:`fit_skills`).
        config: the configuration as a plain dict, if known.
    """

    nodes: Mapping[int, SkillNode] = dataclasses.field(default_factory=dict)
    roots: tuple[int, ...] = ()
    decisions: tuple[MergeDecision, ...] = ()
    excised: tuple[ExcisedWait, ...] = ()
    demos: Mapping[str, Demonstration] = dataclasses.field(default_factory=dict, compare=False)
    library: Any = dataclasses.field(default=None, compare=False)
    skills: Mapping[int, Skill] = dataclasses.field(default_factory=dict, compare=False)
    config: dict[str, Any] | None = None

    # -- views --------------------------------------------------------------------------------
    @property
    def trees(self) -> list[SkillTree]:
        out = []
        for r in self.roots:
            ids, queue = [], [r]
            while queue:
                i = queue.pop(0)
                ids.append(i)
                queue.extend(self.nodes[i].children)
            out.append(SkillTree(r, {i: self.nodes[i] for i in ids}))
        return out

    def __len__(self) -> int:
        return len(self.roots)

    def tree_of(self, node_id: int) -> int:
        """Index of the tree holding ``node_id``."""
        node = self.nodes[node_id]
        while node.parent is not None:
            node = self.nodes[node.parent]
        return self.roots.index(node.id)

    @property
    def next_id(self) -> int:
        return max(self.nodes, default=-1) + 1

    def to_dataframe(self) -> pd.DataFrame:
        """One row per skill: id, tree, parent, depth, abstraction, demos, segments, n,
        log_evidence (Eq. 12 of the merged statistics, merge model)."""
        rows = [r for i, t in enumerate(self.trees) for r in _tree_rows(t, i)]
        cols = ["id", "tree", "parent", "depth", "abstraction", "demos", "segments",
                "num_segments", "n", "log_evidence"]
        frame = pd.DataFrame(rows, columns=cols)
        frame["parent"] = frame["parent"].astype("Int64")
        return frame

    def decisions_dataframe(self) -> pd.DataFrame:
        """One row per hypothesis of every merge decision, with its log-probability."""
        cols = ["demo", "start", "end", "abstraction", "level", "at", "candidate",
                "candidate_abstraction", "case", "log_prob", "log_odds_vs_no_merge", "eligible",
                "chosen"]
        frame = pd.DataFrame([r for d in self.decisions for r in d.rows()], columns=cols)
        for c in ("at", "candidate"):
            frame[c] = frame[c].astype("Int64")
        return frame

    def excised_dataframe(self) -> pd.DataFrame:
        cols = ["demo", "start", "end", "abstraction", "movement", "tolerance"]
        return pd.DataFrame([w.to_dict() for w in self.excised], columns=cols)

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self, with_stats: bool = True) -> dict[str, Any]:
        return {
            "trees": [{"root": t.root, "skills": [n.to_dict(with_stats) for n in t.skills]}
                      for t in self.trees],
            "decisions": [d.to_dict() for d in self.decisions],
            "excised_waits": [w.to_dict() for w in self.excised],
            "skills": {str(k): s.summary() for k, s in self.skills.items()},
            "config": self.config,
        }

    def to_json(self, with_stats: bool = True) -> str:
        """JSON: ``{"trees": [{"root", "skills": [{"id", "parent", "children",
        "abstraction", "n", "log_evidence", "segments": [{"demo", "start", "end"}],
        "merge_stats"}]}], "decisions", "excised_waits", "skills", "config"}``. Fitted skills
        are summarised, not stored: refit them with :meth:`fit_skills`."""
        return json.dumps(self.to_dict(with_stats), indent=1)

    @classmethod
    def from_json(cls, text: str, model=None, demos: Iterable[Demonstration] = (),
                  library=None) -> SkillForest:
        """Read :meth:`to_json`; ``model`` (the merge model) restores typed statistics so that
        more chains can be merged, ``demos`` and ``library`` enable plots and skills."""
        try:
            d = json.loads(text)
            nodes, roots = {}, []
            for tree in d["trees"]:
                roots.append(int(tree["root"]))
                for s in tree["skills"]:
                    node = SkillNode.from_dict(s, model)
                    nodes[node.id] = node
            decisions = tuple(MergeDecision.from_dict(x) for x in d.get("decisions", ()))
            excised = tuple(ExcisedWait(**w) for w in d.get("excised_waits", ()))
        except (KeyError, TypeError, ValueError) as exc:
            raise CSTError(f"not a skill-forest JSON document: {exc!r}") from exc
        return cls(nodes=nodes, roots=tuple(roots), decisions=decisions, excised=excised,
                   demos={dm.name: dm for dm in demos}, library=library,
                   config=d.get("config"))

    # -- skills and plots -------------------------------------------------------------------
    def fit_skills(self, actions: Sequence[str] | None = None, model=None, policy_order: int = 5,
                   folds: int = 10, seed: int = 0) -> SkillForest:
        """Fit a :class:`~cst_bayes.skill.Skill` for every node (needs ``demos`` and
        ``library``).

        Args:
            actions: the action columns for the policies (None: no policies).
            model: the merge model (for the value weights); None skips the value fits.
            policy_order: Fourier order of the policy basis (the paper: 5).
            folds: cross-validation folds for the ridge penalty (the paper: 10).
            seed: shuffles the folds.
        """
        skills = {}
        for node in self.nodes.values():
            data = self.skill_data(node.id, actions)
            goal = None
            if node.parent is None:
                goal = np.stack([self._raw_states(s.demo, node.abstraction)[s.end - 1]
                                 for s in node.segments])
            skills[node.id] = Skill.fit(
                node.id, self.library[node.abstraction], data["inside"], data["outside"],
                data["actions"], tuple(actions or ()), node.merge_stats, model, node.parent,
                goal, policy_order=policy_order, folds=folds, seed=seed)
        return dataclasses.replace(self, skills=skills)

    def _raw_states(self, demo: str, abstraction: str) -> np.ndarray:
        if demo not in self.demos:
            raise CSTError(f"demonstration {demo!r} is not attached to the forest; pass it "
                           "(SkillForest.from_json(..., demos=[...]))")
        return self.demos[demo].states(self.library[abstraction].columns)

    def skill_data(self, node_id: int, actions: Sequence[str] | None = None) -> dict[str, Any]:
        """Training data of a skill: raw abstraction states ``inside`` its segments, states
        ``outside`` them (every other step of every attached demonstration), and the
        demonstrated ``actions`` at the inside states (or None)."""
        if self.library is None:
            raise CSTError("the forest has no abstraction library attached")
        node = self.nodes[node_id]
        inside, outside, acts = [], [], []
        for name, demo in self.demos.items():
            states = self._raw_states(name, node.abstraction)
            mask = np.zeros(demo.num_steps, bool)
            for s in node.segments:
                if s.demo == name:
                    mask[s.start:s.end] = True
            inside.append(states[mask])
            outside.append(states[~mask])
            if actions:
                missing = [c for c in actions if c not in demo.frame.columns]
                if missing:
                    raise DemonstrationError(f"{name}: action column(s) {missing} missing; "
                                             f"columns are {list(demo.frame.columns)}")
                acts.append(demo.states(list(actions))[mask])
        return {"inside": np.concatenate(inside), "outside": np.concatenate(outside),
                "actions": np.concatenate(acts) if actions else None}

    def plot(self, columns: Sequence[str] | None = None, **kw):
        """The tree(s) and the demonstrations in state space coloured by skill (Figures 9, 10);
        see :func:`cst_bayes.plotting_tree.plot_forest`."""
        from cst_bayes.plotting_tree import plot_forest

        return plot_forest(self, columns=columns, **kw)


# -- merging ----------------------------------------------------------------------------------
class _StateCache:
    """Scaled abstraction states of each (demonstration, abstraction), computed once."""

    def __init__(self, demos: Mapping[str, Demonstration], library) -> None:
        self.demos, self.library, self._cache = demos, library, {}

    def __call__(self, demo: str, abstraction: str) -> np.ndarray:
        key = (demo, abstraction)
        if key not in self._cache:
            self._cache[key] = abstraction_states(self.library[abstraction], self.demos[demo])
        return self._cache[key]

    def of_node(self, node: SkillNode) -> np.ndarray:
        return np.concatenate([self(s.demo, node.abstraction)[s.start:s.end]
                               for s in node.segments])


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
    stats = segment_stats(model, library.features(demo), demo.rewards, tiling)
    return [dataclasses.replace(s, merge_stats=stats[i]) for s, i in zip(segs, index, strict=True)]


def _decide(seg: Segment, demo: str, candidates: Sequence[int], nodes: Mapping[int, SkillNode],
            states: _StateCache, model, test: OverlapTest, level: int,
            at: int | None) -> MergeDecision:
    blocks = [nodes[c].merge_stats for c in candidates]
    ns = [nodes[c].n for c in candidates]
    none = log_evidence_blocks(model, [seg.merge_stats, *blocks], [seg.n, *ns])
    hyps = [MergeHypothesis(None, None, none, None, True)]
    seg_states = states(demo, seg.abstraction)[seg.start:seg.end]
    for j, c in enumerate(candidates):
        node = nodes[c]
        if node.abstraction != seg.abstraction:
            hyps.append(MergeHypothesis(c, node.abstraction, float("nan"), None, False))
            continue
        overlap = bool(test(states.of_node(node), seg_states))
        merged = model.merge(node.merge_stats, seg.merge_stats)
        rest = [b for k, b in enumerate(blocks) if k != j]
        rest_n = [n for k, n in enumerate(ns) if k != j]
        lp = log_evidence_blocks(model, [merged, *rest], [node.n + seg.n, *rest_n])
        hyps.append(MergeHypothesis(c, node.abstraction, lp, overlap, overlap))
    best = max((h for h in hyps if h.eligible), key=lambda h: h.log_prob)  # first max wins
    if not np.isfinite(best.log_prob):
        raise CSTError(f"{demo}[{seg.start}:{seg.end}]: merge log-probability is {best.log_prob}; "
                       "check the [merge] noise prior and delta")
    return MergeDecision(demo, seg.start, seg.end, seg.abstraction, level, at, tuple(hyps),
                         best.candidate)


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
    test = get_overlap_test(overlap if overlap is not None else merge.overlap)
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
    states = _StateCache(demos, library)
    nodes = dict(forest.nodes)
    roots = list(forest.roots)
    decisions: list[MergeDecision] = []
    order = list(reversed(segs))
    candidates, at, level = list(roots), None, 0
    while level < len(order) and candidates:
        seg = order[level]
        decision = _decide(seg, name, candidates, nodes, states, model, test, level, at)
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


def alignment_log_bias(forest: SkillForest, demo: Demonstration, library,
                       variance: float) -> np.ndarray:
    """The alignment bias for segmenting ``demo`` in anticipation of a merge (Section 4).

    Centres: every changepoint of every demonstration in ``forest`` (wait segments included),
    each in the scaled state space of the abstraction of the segment that ends there; see the
    module docstring. Returns ``(T,)`` log densities (zeros when there are no changepoints).
    """
    from cst_bayes.inference.bias import GaussianMixtureBias

    if demo.name in forest.demos:
        raise DemonstrationError(f"a demonstration named {demo.name!r} is already in the "
                                 "forest; give each demonstration a unique name")
    states = _StateCache({**forest.demos, demo.name: demo}, library)
    per_demo: dict[str, list[tuple[int, int, str]]] = {}
    for node in forest.nodes.values():
        for s in node.segments:
            per_demo.setdefault(s.demo, []).append((s.start, s.end, node.abstraction))
    for w in forest.excised:
        per_demo.setdefault(w.demo, []).append((w.start, w.end, w.abstraction))
    centres: dict[str, list[np.ndarray]] = {}
    for name, segs in per_demo.items():
        segs.sort()
        for (_, end, abstraction), (start_next, _, _) in zip(segs[:-1], segs[1:], strict=True):
            c = start_next if start_next == end else end
            centres.setdefault(abstraction, []).append(states(name, abstraction)[c])
    K = sum(len(v) for v in centres.values())
    T = demo.num_steps
    if K == 0:
        return np.zeros(T)
    parts = []
    for abstraction, cs in centres.items():
        mix = GaussianMixtureBias(np.stack(cs), float(variance))
        own = states(demo.name, abstraction)
        parts.append(np.asarray(mix(own)) + np.log(len(cs) / K))
    return np.asarray(logsumexp(jnp.asarray(np.stack(parts)), axis=0))


def _as_demo(demo, config: CSTConfig, i: int) -> Demonstration:
    if isinstance(demo, Demonstration):
        return demo
    if isinstance(demo, pd.DataFrame):
        return config.demonstration(demo, f"demo{i}")
    raise DemonstrationError(f"demonstration #{i}: expected a Demonstration or a DataFrame, "
                             f"got {type(demo).__name__}")


def build_tree(
    demos: Iterable[Demonstration | pd.DataFrame],
    library,
    config: CSTConfig,
    method: str = "online",
    actions: Sequence[str] | None = None,
    align: bool | None = None,
    seed: int | None = None,
    progress: Callable[[str, SkillChain], None] | None = None,
) -> SkillForest:
    """Segment demonstrations one after another and merge them into a forest of skill trees.

    Args:
        demos: the demonstrations (DataFrames are read with the config's columns, named
            ``demo0``, ``demo1``, ...). Names must be unique.
        library: the segmentation library (``config.build_library()``); the merge library is
            the same with ``[merge] order``.
        config: supplies both models, the detector settings and ``[merge]`` (defaults when
            the config has none).
        method: the detector, ``"online"`` (Figure 4) or ``"exact"``.
        actions: action columns for the skills' policies (default: the config's
            ``[columns] actions``; none there: no policies).
        align: use the alignment bias (default: when ``[merge] alignment_variance`` is set).
        seed: the online detector's seed (default ``config.seed``).
        progress: called with ``(demo name, chain)`` after each segmentation.

    Returns:
        The :class:`SkillForest`, with a :class:`~cst_bayes.skill.Skill` fitted per node.
    """
    from cst_bayes.segmentation import segment

    merge = config.merge if config.merge is not None else MergeConfig()
    library = library if library is not None else config.build_library()
    merge_library = library.with_options(order=merge.order)
    model, merge_model = config.build_model(), config.build_merge_model()
    align = merge.alignment_variance is not None if align is None else align
    if align and merge.alignment_variance is None:
        raise ConfigError("alignment requested but [merge] alignment_variance is not set")
    forest = SkillForest(config=config.to_dict())
    demos = [_as_demo(d, config, i) for i, d in enumerate(demos)]
    if not demos:
        raise DemonstrationError("build_tree: no demonstrations given")
    names = [d.name for d in demos]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise DemonstrationError(f"build_tree: demonstration names repeat: {dupes}; give each "
                                 "a unique name")
    for demo in demos:
        log_bias = None
        if align and forest.nodes:
            log_bias = alignment_log_bias(forest, demo, library, merge.alignment_variance)
        chain = segment(demo, library, model, config, method=method, key=seed,
                        merge_library=merge_library, merge_model=merge_model, log_bias=log_bias)
        if progress is not None:
            progress(demo.name, chain)
        forest = merge_chain(forest, chain, demo, merge_library, merge_model, merge)
    actions = actions if actions is not None else (config.action_columns or None)
    return forest.fit_skills(actions=actions, model=merge_model, policy_order=merge.policy_order,
                             folds=merge.policy_folds)
