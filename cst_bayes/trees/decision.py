"""One merge decision: the hypotheses compared for a segment against its candidate skills."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cst_bayes.errors import CSTError
from cst_bayes.segmentation.chain import Segment
from cst_bayes.trees.evidence import log_evidence_blocks
from cst_bayes.trees.node import SkillNode
from cst_bayes.trees.overlap import OverlapTest
from cst_bayes.trees.states import ScaledStates

__all__ = ["MergeHypothesis", "MergeDecision", "decide"]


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


def decide(seg: Segment, demo: str, candidates: Sequence[int], nodes: Mapping[int, SkillNode],
            states: ScaledStates, model, test: OverlapTest, level: int,
            at: int | None) -> MergeDecision:
    """Compare "no merge" with merging ``seg`` into each candidate (Figure 7, one level).

    Every hypothesis is the probability of the data of the segment and all candidates
    (:func:`~cst_bayes.trees.evidence.log_evidence_blocks`); a merge is eligible only with the
    same abstraction and a passed boundary test. The most likely eligible case wins (ties: no
    merge).
    """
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
