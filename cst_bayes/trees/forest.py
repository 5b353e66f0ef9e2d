"""Skill trees and forests as data: nodes, trees, the forest, their tables and JSON.

A :class:`SkillForest` is what merging demonstrations produces (:mod:`cst_bayes.trees.build`):
one tree per distinct task goal (Section 8), each node a skill with the segments merged into it
and their merge statistics, plus every merge decision made and the wait segments excised.
Figures of a forest are :func:`cst_bayes.plotting.plot_forest`.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from cst_bayes.demonstration import Demonstration
from cst_bayes.errors import CSTError, DemonstrationError, SegmentationError
from cst_bayes.trees.decision import MergeDecision
from cst_bayes.trees.node import SkillNode
from cst_bayes.trees.skill import Skill
from cst_bayes.trees.waits import ExcisedWait

__all__ = ["SkillTree", "SkillForest"]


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

    def __repr__(self) -> str:
        root = self.nodes[self.root]
        return (f"SkillTree(root={self.root} ({root.abstraction}), {len(self)} skills, "
                f"demos={self.demos})")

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
        skills: fitted :class:`~cst_bayes.trees.skill.Skill` per node id (see :meth:`fit_skills`).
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

    def __repr__(self) -> str:
        """Counts only: trees, skills, demonstrations, merge decisions.

        >>> SkillForest()
        SkillForest(0 trees, 0 skills, 0 demonstrations, 0 merge decisions)
        """
        demos = {ref.demo for n in self.nodes.values() for ref in n.segments}
        return (f"SkillForest({len(self)} tree{'s' * (len(self) != 1)}, {len(self.nodes)} "
                f"skills, {len(demos)} demonstration{'s' * (len(demos) != 1)}, "
                f"{len(self.decisions)} merge decision{'s' * (len(self.decisions) != 1)})")

    def segments_of(self, demo: str) -> list[tuple[int, int, str, int]]:
        """``(start, end, abstraction, node id)`` of demonstration ``demo``'s segments held by
        the forest, in time order (excised wait segments are not in it)."""
        return sorted((ref.start, ref.end, node.abstraction, node.id)
                      for node in self.nodes.values() for ref in node.segments
                      if ref.demo == demo)

    def tree_of(self, node_id: int) -> int:
        """Index of the tree holding ``node_id``."""
        node = self.nodes[node_id]
        while node.parent is not None:
            node = self.nodes[node.parent]
        return self.roots.index(node.id)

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
        are summarised, not stored: refit them with :meth:`fit_skills`.

        The document is indented, except each ``merge_stats`` value, written on one line:
        indenting every number of the statistics doubles the file's size and keeps ``json`` on
        its slow pure-Python encoder; the parsed document is the same."""
        doc = self.to_dict(with_stats)
        compact: list[str] = []
        for tree in doc["trees"]:
            for skill in tree["skills"]:
                if skill.get("merge_stats") is not None:
                    compact.append(json.dumps(skill["merge_stats"]))
                    skill["merge_stats"] = f"\x00merge_stats {len(compact) - 1}\x00"
        text = json.dumps(doc, indent=1)
        return re.sub(r'"\\u0000merge_stats (\d+)\\u0000"', lambda m: compact[int(m[1])],
                      text)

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
            raise SegmentationError(f"not a skill-forest JSON document (SkillForest.to_json): "
                                    f"{exc!r}") from exc
        return cls(nodes=nodes, roots=tuple(roots), decisions=decisions, excised=excised,
                   demos={dm.name: dm for dm in demos}, library=library,
                   config=d.get("config"))

    # -- skills and plots -------------------------------------------------------------------
    def fit_skills(self, actions: Sequence[str] | None = None, model=None, policy_order: int = 5,
                   folds: int = 10, seed: int = 0) -> SkillForest:
        """Fit a :class:`~cst_bayes.trees.skill.Skill` for every node (needs ``demos`` and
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
