"""Wait-skill excision (the paper's footnote 7).

On the uBot, "a delay starting the robot moving after opening the door caused a 'wait skill' to
appear in the segmentation, where the robot did nothing. We excised these skills before merging."
A wait segment is explained by its abstraction only through the passing of time (the return keeps
falling while the state stands still), so it is no skill: it has no goal a policy could reach,
and left in a chain it blocks the backwards merge of Figure 7 at that point.

Rule: a segment is a wait when, for every one of its abstraction's columns, the largest change
between any two of its states (``max - min`` over the segment) is at most ``[merge]
wait_tolerance``, in the column's own units (raw values, not the scaled state). Sensor noise
moves a standing robot's readings too, so set the tolerance above the noise's spread over a
segment (a few standard deviations) and below the distance a moving robot covers in a few steps.

Excised segments are removed from the chain (its neighbours become consecutive skills: the one
before a wait now leads to the one after it) and reported as :class:`ExcisedWait` records.

>>> import numpy as np, pandas as pd
>>> from cst_bayes import Demonstration, Segment, SkillChain
>>> from cst_bayes.abstraction import AbstractionLibrary
>>> x = np.r_[np.linspace(0, 5, 10), np.full(10, 5.0), np.linspace(5, 9, 10)]
>>> demo = Demonstration(pd.DataFrame({"x": x, "reward": -1.0}), name="d")
>>> lib = AbstractionLibrary.from_config(
...     [{"name": "pos", "columns": ["x"], "basis": "fourier", "ranges": [[0, 10]]}])
>>> chain = SkillChain.from_labels([0, 10, 20], ["pos"] * 3, 30, demo="d")
>>> kept, waits = excise_waits(chain, demo, lib, tolerance=0.1)
>>> [(s.start, s.end) for s in kept], [(w.start, w.end) for w in waits]
([(0, 10), (20, 30)], [(10, 20)])
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from cst_bayes.errors import ConfigError
from cst_bayes.segmentation.chain import Segment, SkillChain

__all__ = ["ExcisedWait", "state_movement", "is_wait", "excise_waits"]


@dataclasses.dataclass(frozen=True)
class ExcisedWait:
    """A wait segment removed before merging.

    Attributes:
        demo: the demonstration's name.
        start: first step.
        end: last step + 1.
        abstraction: the abstraction the segmentation gave it.
        movement: the largest per-column change over the segment (``max - min``), column units.
        tolerance: the tolerance it was within.
    """

    demo: str | None
    start: int
    end: int
    abstraction: str
    movement: float
    tolerance: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def state_movement(states: np.ndarray) -> float:
    """Largest change of any column over the rows: ``max_j (max_t x_tj - min_t x_tj)``."""
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[0] == 0 or states.shape[1] == 0:
        return 0.0
    return float(np.max(states.max(axis=0) - states.min(axis=0)))


def is_wait(segment: Segment, demo, library, tolerance: float) -> tuple[bool, float]:
    """Whether ``segment`` is a wait skill, and its movement (see the module docstring)."""
    states = demo.states(library[segment.abstraction].columns)[segment.start:segment.end]
    movement = state_movement(states)
    return movement <= tolerance, movement


def excise_waits(
    chain: SkillChain, demo, library, tolerance: float
) -> tuple[SkillChain, list[ExcisedWait]]:
    """Remove the wait segments of ``chain``.

    Args:
        chain: a segmented demonstration.
        demo: its :class:`~cst_bayes.Demonstration`.
        library: an abstraction library with every abstraction the chain uses (for the columns).
        tolerance: ``[merge] wait_tolerance`` (>= 0), in column units.

    Returns:
        ``(kept, excised)``: the chain without its wait segments (``log_map``, ``method`` and
        ``config`` unchanged: they describe the segmentation as found) and the records of what
        was removed, in time order.
    """
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ConfigError(f"[merge] wait_tolerance must be a finite number >= 0, got {tolerance!r}")
    kept, excised = [], []
    for seg in chain.segments:
        wait, movement = is_wait(seg, demo, library, tolerance)
        if wait:
            excised.append(ExcisedWait(seg.demo or chain.demo or demo.name, seg.start, seg.end,
                                       seg.abstraction, movement, float(tolerance)))
        else:
            kept.append(seg)
    return dataclasses.replace(chain, segments=tuple(kept)), excised
