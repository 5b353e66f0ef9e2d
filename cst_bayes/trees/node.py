"""A skill node and the segments merged into it (records of a skill tree)."""

from __future__ import annotations

import dataclasses
from typing import Any

from cst_bayes.segmentation.chain import stats_from_json, stats_to_json

__all__ = ["SegmentRef", "SkillNode"]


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

    def __repr__(self) -> str:
        spans = " ".join(f"{s.demo}[{s.start}:{s.end}]" for s in self.segments)
        return (f"SkillNode(id={self.id}, {self.abstraction!r}, parent={self.parent}, "
                f"children={list(self.children)}, n={self.n}: {spans})")

    def to_dict(self, with_stats: bool = True) -> dict[str, Any]:
        out = {"id": self.id, "parent": self.parent, "children": list(self.children),
               "abstraction": self.abstraction, "n": self.n,
               "log_evidence": self.log_evidence,
               "segments": [s.to_dict() for s in self.segments]}
        if with_stats:
            out["merge_stats"] = stats_to_json(self.merge_stats)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], model=None) -> SkillNode:
        return cls(id=int(d["id"]), abstraction=d["abstraction"],
                   segments=tuple(SegmentRef(s["demo"], int(s["start"]), int(s["end"]))
                                  for s in d["segments"]),
                   merge_stats=stats_from_json(d.get("merge_stats"), model),
                   n=int(d.get("n", sum(int(s["end"]) - int(s["start"])
                                        for s in d["segments"]))),
                   log_evidence=float(d.get("log_evidence", float("nan"))),
                   parent=None if d.get("parent") is None else int(d["parent"]),
                   children=tuple(int(c) for c in d.get("children", ())))
