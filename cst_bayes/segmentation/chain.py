"""Result types of segmentation: ``Segment`` and ``SkillChain`` (data, JSON, DataFrame).

Figures of a chain are :func:`cst_bayes.plotting.plot_chain`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["Segment", "SkillChain", "stats_to_json", "stats_from_json"]


def stats_to_json(stats: Any) -> dict[str, Any] | None:
    """A NamedTuple of arrays as ``{"type", "fields"}`` with nested lists (None stays None)."""
    if stats is None:
        return None
    return {"type": type(stats).__name__,
            "fields": {k: np.asarray(v).tolist() for k, v in stats._asdict().items()}}


def stats_from_json(obj: dict[str, Any] | None, model=None) -> Any:
    """Rebuild statistics; with ``model`` as its own NamedTuple type, else a plain dict."""
    if obj is None:
        return None
    fields = {k: np.asarray(v, dtype=float) for k, v in obj["fields"].items()}
    if model is not None:
        m = np.asarray(next(iter(fields.values()))).shape
        template = model.init(m[-1] if m else 1)
        if type(template).__name__ == obj["type"]:
            return type(template)(**fields)
    return fields


@dataclasses.dataclass(frozen=True)
class Segment:
    """One skill segment ``[start, end)`` of a demonstration.

    Attributes:
        start: first step (inclusive).
        end: last step + 1 (exclusive).
        abstraction: name of the abstraction that explains it.
        log_evidence: log P(segment | abstraction), Eq. 12, with the segmentation model.
        stats: the segmentation model's sufficient statistics (a NamedTuple of arrays), or None.
        merge_stats: the merge model's statistics over the merge basis (Section 4), or None.
        demo: name of the demonstration it came from.
    """

    start: int
    end: int
    abstraction: str
    log_evidence: float
    stats: Any = None
    merge_stats: Any = None
    demo: str | None = None

    @property
    def n(self) -> int:
        """Number of steps."""
        return self.end - self.start

    def __repr__(self) -> str:
        where = f"{self.demo!r}, " if self.demo is not None else ""
        return (f"Segment({where}[{self.start}:{self.end}], {self.abstraction!r}, "
                f"log_evidence={self.log_evidence:.4g})")

    def to_dict(self, with_stats: bool = True) -> dict[str, Any]:
        out = {"start": self.start, "end": self.end, "abstraction": self.abstraction,
               "n": self.n, "log_evidence": self.log_evidence}
        if self.demo is not None:
            out["demo"] = self.demo
        if with_stats:
            out["stats"] = stats_to_json(self.stats)
            out["merge_stats"] = stats_to_json(self.merge_stats)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], model=None, merge_model=None) -> Segment:
        return cls(start=int(d["start"]), end=int(d["end"]), abstraction=d["abstraction"],
                   log_evidence=float(d["log_evidence"]),
                   stats=stats_from_json(d.get("stats"), model),
                   merge_stats=stats_from_json(d.get("merge_stats"), merge_model),
                   demo=d.get("demo"))


@dataclasses.dataclass(frozen=True)
class SkillChain:
    """A demonstration segmented into a chain of skills.

    Attributes:
        segments: the segments, in time order, tiling the demonstration.
        log_map: the log joint probability of the segmentation (see
            :mod:`cst_bayes.inference.score` for the exact convention).
        method: ``"online"`` or ``"exact"`` (or another detector's name).
        config: the configuration as a plain dict (``CSTConfig.to_dict()``), or None.
        demo: name of the demonstration.
    """

    segments: tuple[Segment, ...]
    log_map: float
    method: str
    config: dict[str, Any] | None = None
    demo: str | None = None

    def __len__(self) -> int:
        return len(self.segments)

    def __repr__(self) -> str:
        """What a table user expects to see: counts, labels and spans, never statistics.

        >>> SkillChain.from_labels([0, 40], ["a", "b"], 100, demo="d")
        SkillChain('d', 2 segments over 100 steps, given, log_map=nan: a[0:40] b[40:100])
        """
        T = self.segments[-1].end if self.segments else 0
        spans = " ".join(f"{s.abstraction}[{s.start}:{s.end}]" for s in self.segments[:8])
        more = f" ... (+{len(self) - 8})" if len(self) > 8 else ""
        name = f"{self.demo!r}, " if self.demo is not None else ""
        return (f"SkillChain({name}{len(self)} segments over {T} steps, {self.method}, "
                f"log_map={self.log_map:.6g}: {spans}{more})")

    def __iter__(self):
        return iter(self.segments)

    def __getitem__(self, i: int) -> Segment:
        return self.segments[i]

    @property
    def changepoints(self) -> list[int]:
        """Start steps of every segment but the first."""
        return [s.start for s in self.segments[1:]]

    @property
    def abstractions(self) -> list[str]:
        return [s.abstraction for s in self.segments]

    def to_dataframe(self) -> pd.DataFrame:
        """One row per segment: start, end, n, abstraction, log_evidence."""
        return pd.DataFrame(
            [s.to_dict(with_stats=False) for s in self.segments],
            columns=["start", "end", "n", "abstraction", "log_evidence", "demo"][
                : 5 + (self.demo is not None or any(s.demo for s in self.segments))
            ],
        )

    def to_json(self, with_stats: bool = True) -> str:
        return json.dumps({
            "method": self.method, "log_map": self.log_map, "demo": self.demo,
            "config": self.config,
            "segments": [s.to_dict(with_stats) for s in self.segments],
        }, indent=1)

    @classmethod
    def from_json(cls, text: str, model=None, merge_model=None) -> SkillChain:
        d = json.loads(text)
        return cls(segments=tuple(Segment.from_dict(s, model, merge_model) for s in d["segments"]),
                   log_map=float(d["log_map"]), method=d["method"], config=d.get("config"),
                   demo=d.get("demo"))

    @classmethod
    def from_labels(cls, starts: Sequence[int], labels: Sequence[str], T: int, **kw) -> SkillChain:
        """A chain with no statistics from changepoint starts and labels (for tests, plots)."""
        ends = list(starts[1:]) + [T]
        segs = tuple(Segment(int(s), int(e), lab, float("nan"))
                     for s, e, lab in zip(starts, ends, labels, strict=True))
        return cls(segs, kw.pop("log_map", float("nan")), kw.pop("method", "given"), **kw)
